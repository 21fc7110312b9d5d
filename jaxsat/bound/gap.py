"""A schedule's gap to an upper bound, and which of two valid bounds a result carries."""

from __future__ import annotations

import math


def relative_gap(value: float, bound: float) -> float:
    """1 - value / bound: how far `value` is below the bound, as a share of it (0 for a bound of 0:
    no profit to miss)."""
    return 1.0 - value / bound if bound > 0 else 0.0


def lower_bound(lagrange: float, solver_bound: float) -> tuple[float, str]:
    """(bound, method) of the lower of the Lagrangian bound and an unproven CP-SAT attempt's
    (NaN: none): both hold, so the lower is the one written ("cp-sat" where it is CP-SAT's)."""
    if math.isfinite(solver_bound) and solver_bound < lagrange:
        return solver_bound, "cp-sat"
    return lagrange, "lagrange"
