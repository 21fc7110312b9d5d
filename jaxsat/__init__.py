"""jaxsat: earth-observation scheduling under cloud cover with batched MCTS in JAX.

Data flow, one module per stage:
  instance (file -> Instance) -> padding (-> Problem arrays) -> env (step) -> rollout -> tree ->
  search (batched MCTS) -> schedule (-> checked document) -> check (NumPy verdict) -> report.
Sub-packages: io (importers: ONERA EOSP files -> instances), parallel (devices, the sharded layout of
a search, processes), improve (orbit ascent), clouds (Monte Carlo cloud realisations of a schedule),
viz (Gantt chart, histogram). Importing jaxsat does not start JAX's backend (parallel/devices.py).
"""

from .check import CheckReport, check_schedule, expected_value
from .instance import Instance, InstanceError, Orbit, load_instance, parse_instance
from .padding import Problem, bucket_shape, pad_instance, stack_problems
from .search import SearchConfig, SearchOutput, batched_search
from .solve import Solver, SolveResult, instance_key

__version__ = "0.1.0"

__all__ = [
    "CheckReport",
    "Instance",
    "InstanceError",
    "Orbit",
    "Problem",
    "SearchConfig",
    "SearchOutput",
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
    "stack_problems",
]
