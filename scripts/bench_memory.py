"""Memory of one compiled search per set shape (XLA's own accounting) and the largest batch in 24 GiB.

    .venv/bin/python scripts/bench_memory.py [SIMULATIONS ...]      (default: 256 4096)

For each set shape and simulation count it compiles `batched_search` for K = 1 and K = 4 instances
(B = 512), reads `memory_analysis()` (arguments + outputs + temporaries), takes the per-instance
slope, and reports how many instances fit in 24 GiB.
"""

import sys
from functools import partial

import jax
import jax.numpy as jnp
from jaxsat.core.search import SearchConfig, batched_search
from jaxsat.core.tree import tree_bytes
from jaxsat.generate import generate_instance
from jaxsat.problem import bucket_shape, pad_instance, stack_problems

GIB = 2**30


def compiled_bytes(shape, k, config):
    inst = generate_instance(SET, 0, 0)
    problems = stack_problems([pad_instance(inst, shape)] * k)
    keys = jnp.stack([jax.random.PRNGKey(i) for i in range(k)])
    m = jax.jit(partial(batched_search, config=config)).lower(problems, keys).compile().memory_analysis()
    return m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes


sims = [int(s) for s in sys.argv[1:]] or [256, 4096]
print("| set | bucket (M, W, N) | simulations | tree MiB / instance | compiled MiB, K=1 | MiB per extra instance | instances in 24 GiB |")
print("|---|---|---|---|---|---|---|")
for SET in ("9-10", "9-60", "21-200", "42-200", "15-500"):
    shape = bucket_shape(generate_instance(SET, 0, 0))
    for s in sims:
        config = SearchConfig(simulations=s, batch_rollouts=512)
        one, four = compiled_bytes(shape, 1, config), compiled_bytes(shape, 4, config)
        per = max((four - one) / 3, 1)
        fit = int((24 * GIB - (one - per)) // per)
        print(f"| {SET} | {shape} | {s} | {tree_bytes(shape, s + 1) / 2**20:.2f} | {one / 2**20:.1f} | {per / 2**20:.2f} | {fit:,} |")
