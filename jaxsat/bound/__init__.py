"""Upper bounds on the expected profit: how far any schedule can still be from the optimum.

- `lagrange`: Lagrangian decomposition by orbit (task prices, one longest-path DP per orbit, budget
  prices), minimised by subgradient steps in JAX over every orbit of every instance at once;
- `gap`: a schedule's gap to a bound, and the lower of two valid bounds;
- `rows`: what `jaxsat bound` prints (a schedule's value, the bound, the gap).
"""

from .lagrange import BoundResult, DualProblem, compile_in_background, dual_problem, dual_value, lagrangian_bounds, longest_path
from .rows import bound_rows

__all__ = ["BoundResult", "bound_rows", "compile_in_background", "DualProblem", "dual_problem", "dual_value", "lagrangian_bounds",
           "longest_path"]
