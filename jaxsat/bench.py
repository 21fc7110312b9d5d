"""`jaxsat bench`: rollouts per second of the kernel, of the full search, and of stock mctx.

Every figure is the median of several timed repetitions after a warm-up call, all measured in the
same process on the same instances, so ratios between them are meaningful on a noisy machine.

- kernel: `batch_rollout_values` from the root of each of K instances, B rollouts each;
- search: the compiled search `solve` runs (S simulations x B rollouts on each of K instances,
  laid out over the devices as in `solve`), every rollout inside the select/expand/rollout/backup
  loop counted; per device too, and process CPU time / wall time (about D when every core works);
- mctx: stock `mctx.search` over the same K instances with a UCT interior selector and, as the
  value of each new node, the mean of B rollouts of the same kernel.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec

from .core import env
from .core.kernel import batch_rollout_values
from .core.rollout import end_when_stuck
from .core.search import SearchConfig
from .core.tree import tree_bytes
from .engine import Solver, instance_key
from .errors import FlagError
from .instance import Instance
from .parallel.layout import AXIS, Layout, shard
from .problem import Problem, bucket_shape, pad_instance, stack_problems
from .provenance import runtime_info


@dataclass
class Timing:
    first_call_s: float  # compile + first run
    median_s: float
    runs_s: list[float]
    cpu_s: float = 0.0  # process CPU time over the timed runs (all threads)

    @property
    def cores_busy(self) -> float:
        """Process CPU time / wall time over the timed runs: about D when every device's core works."""
        return self.cpu_s / sum(self.runs_s)


def time_calls(fn: Callable, make_args: Callable[[int], tuple], repeats: int) -> Timing:
    """Warm up with args(0) (compiles), then time `repeats` calls on args(1..repeats)."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*make_args(0)))
    first = time.perf_counter() - t0
    runs, cpu = [], 0.0
    for r in range(1, repeats + 1):
        args = jax.block_until_ready(make_args(r))
        c0, t0 = time.process_time(), time.perf_counter()
        jax.block_until_ready(fn(*args))
        runs.append(time.perf_counter() - t0)
        cpu += time.process_time() - c0
    return Timing(first, statistics.median(runs), runs, cpu)


def _kernel(problems: Problem, lane_keys, policy: str):
    """[K, B] rollout values from each instance's root; lane_keys [K, B, 2]."""

    def one(problem, keys):
        return batch_rollout_values(problem, env.init(problem), keys, policy)

    return jax.vmap(one)(problems, lane_keys)


def kernel_over_devices(devices: int, policy: str):
    """`_kernel` with the lane axis split over `devices` (problems replicated)."""
    if devices == 1:
        return jax.jit(partial(_kernel, policy=policy))
    layout = Layout(devices, "lanes", 0)
    lanes = PartitionSpec(None, AXIS)
    return jax.jit(shard(layout, partial(_kernel, policy=policy), (PartitionSpec(), lanes), lanes))


def mctx_search(problems: Problem, keys, config: SearchConfig):
    """Stock mctx.search with UCT selection and rollout values, batched over K instances."""
    import mctx

    num_actions = problems.task.shape[-1] + 1
    b = config.batch_rollouts
    pruned = end_when_stuck(config.rollout_policy)

    def leaf_value(problem, state, key):
        return jnp.mean(batch_rollout_values(problem, state, jax.random.split(key, b), config.rollout_policy))

    def recurrent_fn(params, rng_key, action, embedding):
        state, _ = embedding
        k = action.shape[0]

        def one(problem, s, a, key):
            nxt = env.step(problem, s, a)
            nxt = jax.tree.map(lambda x, y: jnp.where(s.done, x, y), s, nxt)  # terminal is absorbing
            return nxt, env.legal_actions(problem, nxt, pruned), leaf_value(problem, nxt, key)

        nxt, legal, value = jax.vmap(one)(params, state, action, jax.random.split(rng_key, k))
        out = mctx.RecurrentFnOutput(
            reward=jnp.zeros(k),
            discount=jnp.where(nxt.done, 0.0, 1.0),
            prior_logits=jnp.zeros((k, num_actions)),
            value=value,
        )
        return out, (nxt, legal)

    def uct(rng_key, tree, node_index, depth=None):
        del rng_key, depth
        _, legal = jax.tree.map(lambda x: x[node_index], tree.embeddings)
        n = tree.children_visits[node_index].astype(jnp.float32)
        parent_visits = jnp.maximum(tree.node_visits[node_index], 1).astype(jnp.float32)
        score = tree.qvalues(node_index) + config.c * jnp.sqrt(jnp.log(parent_visits) / jnp.maximum(n, 1.0))
        score = jnp.where(n == 0, jnp.inf, score)
        return jnp.argmax(jnp.where(legal, score, -jnp.inf)).astype(jnp.int32)

    root_states = jax.vmap(env.init)(problems)
    root_legal = jax.vmap(partial(env.legal_actions, end_when_stuck=pruned))(problems, root_states)
    k = keys.shape[0]
    root_values = jax.vmap(leaf_value)(problems, root_states, keys)
    root = mctx.RootFnOutput(prior_logits=jnp.zeros((k, num_actions)), value=root_values, embedding=(root_states, root_legal))
    tree = mctx.search(
        params=problems,
        rng_key=keys[0],
        root=root,
        recurrent_fn=recurrent_fn,
        root_action_selection_fn=uct,
        interior_action_selection_fn=uct,
        num_simulations=config.simulations,
        invalid_actions=~root_legal,
    )
    return tree.node_values[:, 0]


def bench_instances(files: Sequence[Path], set_name: str | None, count: int | None) -> list[Instance]:
    """The instances `jaxsat bench` measures: `count` generated ones of `set_name` (default 1), or
    the files, repeated up to `count` (default: each once)."""
    from .generate import generate_instance, require_known_set
    from .instance import load_instance

    if set_name is not None:
        if files:
            raise FlagError("--set", set_name, "give instance files or --set, not both")
        require_known_set(set_name)
        return [generate_instance(set_name, i, 0) for i in range(count or 1)]
    if not files:
        raise FlagError("bench", "FILES", "give instance files or --set NAME")
    loaded = [load_instance(f) for f in files]
    return [loaded[i % len(loaded)] for i in range(count or len(loaded))]


def run_bench(instances: Sequence[Instance], config: SearchConfig, repeats: int = 5, with_mctx: bool = True,
              devices: int = 1) -> dict:
    """Measure the three throughputs on `instances` (one bucket: all padded to the largest shape).
    The kernel and the full search run on `devices` XLA devices the way `solve` lays them out
    (parallel/layout.py); stock mctx on one."""
    shape = tuple(max(dims) for dims in zip(*(bucket_shape(i) for i in instances)))
    problems = stack_problems([pad_instance(i, shape) for i in instances])
    k, b, s = len(instances), config.batch_rollouts, config.simulations
    base = jnp.stack([instance_key(0, i.name) for i in instances])

    def keys_for(rep: int):
        return (problems, jax.vmap(lambda key: jax.random.fold_in(key, rep))(base))

    lanes_padded = -(-b // devices) * devices  # extra lanes are computed and not counted

    def lane_keys_for(rep: int):
        problems_, keys = keys_for(rep)
        return (problems_, jax.vmap(lambda key: jax.random.split(key, lanes_padded))(keys))

    kernel = time_calls(kernel_over_devices(devices, config.rollout_policy), lane_keys_for, repeats)

    # The search exactly as `solve` sets it up: rows padded for the device layout, keys by name.
    padded, padded_keys, compiled, compile_s = Solver(config, seed=0, shape=shape, devices=devices).compiled_bucket(
        instances, shape, list(range(k)))
    layout = compiled.layout
    c, first, last = jnp.float32(config.c), jnp.int32(0), jnp.int32(s)

    def search(problems_, keys):
        return compiled.advance(problems_, keys, compiled.new_trees(problems_), first, last, c)

    def search_args(rep: int):
        return (padded, jax.vmap(lambda key: jax.random.fold_in(key, rep))(padded_keys))

    full = time_calls(search, search_args, repeats)

    result = {
        "instances": [i.name for i in instances],
        "bucket": {"orbits": shape[0], "windows": shape[1], "tasks": shape[2], "batch": k},
        "batch_rollouts": b,
        "rollout_policy": config.rollout_policy,
        "simulations": s,
        "repeats": repeats,
        "devices_used": devices,
        "layout": layout.mode,
        "rollouts_per_s": k * b / kernel.median_s,
        "search_rollouts_per_s": k * s * b / full.median_s,
        "search_rollouts_per_s_per_device": k * s * b / full.median_s / devices,
        "search_cores_busy": full.cores_busy,
        "kernel_cores_busy": kernel.cores_busy,
        "search_seconds_per_instance": full.median_s / k,
        "compile_s": compile_s,
        "kernel_runs_s": kernel.runs_s,
        "search_runs_s": full.runs_s,
        "tree_bytes_per_instance": tree_bytes(shape, s + 1),
    }
    if with_mctx:
        mc = time_calls(jax.jit(partial(mctx_search, config=config)), keys_for, repeats)
        result["mctx_rollouts_per_s"] = k * (s + 1) * b / mc.median_s  # + the root's own evaluation
        result["mctx_runs_s"] = mc.runs_s
        result["search_over_mctx"] = result["search_rollouts_per_s"] / result["mctx_rollouts_per_s"]
    info = runtime_info()
    result.update(jax_version=jax.__version__, devices=info["devices"], cpu_count=os.cpu_count(), versions=info["versions"])
    return result


def format_table(r: dict) -> str:
    d = r["devices_used"]
    rows = [
        ("instances x batch-rollouts", f"{r['bucket']['batch']} x {r['batch_rollouts']}"),
        ("bucket (orbits, windows, tasks)", f"{r['bucket']['orbits']}, {r['bucket']['windows']}, {r['bucket']['tasks']}"),
        ("devices used (layout)", f"{d} ({r['layout']})"),
        ("kernel rollouts/s", f"{r['rollouts_per_s']:,.0f}  (CPU time / wall {r['kernel_cores_busy']:.2f})"),
        (f"search rollouts/s ({r['simulations']} sims)", f"{r['search_rollouts_per_s']:,.0f}  (CPU time / wall {r['search_cores_busy']:.2f})"),
        ("search rollouts/s per device", f"{r['search_rollouts_per_s_per_device']:,.0f}"),
    ]
    if "mctx_rollouts_per_s" in r:
        rows.append(("stock mctx rollouts/s", f"{r['mctx_rollouts_per_s']:,.0f}"))
        rows.append(("search / mctx", f"{r['search_over_mctx']:.1f}x"))
    rows += [
        ("search seconds per instance", f"{r['search_seconds_per_instance']:.3f}"),
        ("compile seconds (search)", f"{r['compile_s']:.2f}"),
        ("tree MiB per instance", f"{r['tree_bytes_per_instance'] / 2**20:.2f}"),
        ("jax / devices / cpus", f"{r['jax_version']} / {', '.join(r['devices'])} / {r['cpu_count']}"),
    ]
    width = max(len(a) for a, _ in rows)
    return "\n".join(f"{a.ljust(width)}  {b}" for a, b in rows) + f"\n(medians of {r['repeats']} runs after warm-up)"
