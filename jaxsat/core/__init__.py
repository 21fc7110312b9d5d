"""The pure search: JAX only, unbatched, no devices, no I/O.

env (the step over the window graph) -> rollout (the random stream, policies, the reference
rollout) -> kernel (the fused B-lane rollout) -> tree (the array tree and its backup) -> variants
(avg / max / rollout: how the tree is read) -> search (select, expand, evaluate, back up; vmapped at
one edge). Devices, compilation and time limits live in `jaxsat.engine` and `jaxsat.parallel`.
sums holds the two sums whose bits must not depend on the batch (over tasks, over an expansion's
lanes), so that 1 and D devices give the same trees. recreate is the improver's step.
"""

from .env import State
from .kernel import batch_rollout_values
from .rollout import POLICIES, reference_rollout_values, rollout
from .search import (
    ROLLOUT_KERNELS,
    Evaluate,
    SearchConfig,
    SearchOutput,
    batched_advance,
    batched_search,
    evaluator,
    new_tree,
    search,
)
from .tree import Tree, tree_bytes
from .variants import VARIANTS, Variant

__all__ = [
    "POLICIES",
    "ROLLOUT_KERNELS",
    "VARIANTS",
    "Evaluate",
    "SearchConfig",
    "SearchOutput",
    "State",
    "Tree",
    "Variant",
    "batch_rollout_values",
    "batched_advance",
    "batched_search",
    "evaluator",
    "new_tree",
    "reference_rollout_values",
    "rollout",
    "search",
    "tree_bytes",
]
