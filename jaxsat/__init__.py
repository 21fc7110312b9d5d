"""jaxsat: earth-observation scheduling under cloud cover with batched MCTS in JAX.

The package reads as the data flow:
  instance (file -> Instance) -> problem (-> padded `Problem` arrays, shape buckets) ->
  core (pure JAX: env step, rollout, fused kernel, tree, variants, search; unbatched, no devices) ->
  engine (jit / shard_map, the executable cache, fixed and timed budgets) -> pipeline (warm start ->
  search -> orbit ascent) -> schedule (-> checked document) -> check (the NumPy verdict) ->
  results (atomic files, reuse, summary.csv) ; `solve` composes these for `jaxsat solve`.
Beside it: settings (the typed settings), errors (every bad input), solver_info (the solver block),
bound (the Lagrangian upper bound), baselines (greedy, CP-SAT), improve (orbit ascent), io (the
ONERA importer), clouds (Monte Carlo cloud realisations), viz (pictures), parallel (devices,
layouts, processes), experiments (the paper's protocol), bench, generate, memory, cli. Importing
jaxsat does not start JAX's backend.
"""

from .check import CheckReport, check_schedule, expected_value
from .core import SearchConfig, SearchOutput, batched_search
from .engine import Solver, SolveResult, instance_key
from .errors import ConfigError, FlagError, InputError, InstanceError, OutputError
from .instance import Instance, Orbit, load_instance, parse_instance
from .pipeline import solve_instances
from .problem import Problem, bucket_shape, pad_instance, stack_problems
from .settings import Settings

__version__ = "0.1.0"

__all__ = [
    "CheckReport",
    "ConfigError",
    "FlagError",
    "InputError",
    "Instance",
    "InstanceError",
    "Orbit",
    "OutputError",
    "Problem",
    "SearchConfig",
    "SearchOutput",
    "Settings",
    "SolveResult",
    "Solver",
    "batched_search",
    "bucket_shape",
    "check_schedule",
    "expected_value",
    "instance_key",
    "load_instance",
    "pad_instance",
    "parse_instance",
    "solve_instances",
    "stack_problems",
]
