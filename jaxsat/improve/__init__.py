"""Improvement passes over a whole schedule: each move is re-checked in float64 and kept only if it
raises the expected value, so a pass never returns less than it was given.

- `subproblem`: one orbit alone, with every task's profit discounted by the other orbits' chance of
  seeing it (the orbit's exact share of the objective when the other orbits are fixed);
- `recreate_pass` (the default): batched ruin and recreate, one compiled call per bucket over
  every instance, B candidate moves per step (`core/recreate.py`, `engine/recreate.py`);
- `orbit_ascent`: coordinate ascent over orbits: every orbit of every instance re-solved in one
  batched, compiled MCTS call (or exactly, where the orbit's window sets can be enumerated), the
  answers accepted one orbit at a time, repeated in sweeps.
"""

from .orbit_ascent import AscentResult, orbit_ascent
from .recreate import RecreateResult, recreate_pass
from .subproblem import orbit_share, orbit_subproblem

__all__ = ["AscentResult", "RecreateResult", "orbit_ascent", "orbit_share", "orbit_subproblem", "recreate_pass"]
