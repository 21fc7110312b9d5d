"""The references the search is measured against: greedy insertion (NumPy) and CP-SAT (OR-Tools,
optional: `pip install 'jaxsat[exact]'`; imported only when used)."""

from .greedy import greedy_until, greedy_windows, solve_greedy

__all__ = ["greedy_until", "greedy_windows", "solve_greedy"]
