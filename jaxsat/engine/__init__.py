"""The engine: the pure search of `jaxsat.core` compiled (jit, shard_map over the devices of
`jaxsat.parallel`), cached per shape bucket, and run for fixed budgets or under a time limit.

- `compiled`: one executable pair per (config, kernel, shapes, layout); c is a runtime argument;
- `solver`: bucketing, the anytime / timed loops and the checked per-instance results.
"""

from .compiled import CompiledSearch, compiled_search, release_compiled
from .solver import Solver, SolveResult, instance_key

__all__ = ["CompiledSearch", "SolveResult", "Solver", "compiled_search", "instance_key", "release_compiled"]
