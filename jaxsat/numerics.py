"""The one feasibility arithmetic every float64 stage shares (checker, realisation, greedy, CP-SAT).

Times. Every time comparison is made in *orbit-local* time: the orbit's origin (its earliest window
start, `Orbit.origin`) is subtracted in float64 first, and a bound may be exceeded by at most
`TIME_TOL` seconds, an absolute amount. A tolerance relative to the timestamp would grow with it:
with epoch-second times (t ~ 1.7e9) a 1e-9 relative slack is 1.7 s, enough to start an
observation before its window opens. Subtracting two float64 times of similar magnitude is exact,
so local times carry the file's own resolution, which validation bounds: every time must lie within
±`MAX_ABS_TIME` seconds (2^32 s, about 136 years of epoch seconds), where float64 resolves better
than `TIME_TOL` / 2; beyond it, durations vanish against magnitudes and the instance is refused.

Budgets. Memory and energy totals are compared with `budget_tolerance(capacity)`: an absolute part
for decimal rounding of small budgets and a relative part for large ones (budgets are amounts, not
positions, so relative slack does not move anything in time).
"""

from __future__ import annotations

TIME_TOL = 1e-6  # seconds a start may pass a bound by (decimal inputs such as 294.1 + 11.6)
MAX_ABS_TIME = float(2**32)  # seconds; float64's spacing there is 2^-20 s < TIME_TOL / 2

BUDGET_ABS_TOL = 1e-6
BUDGET_REL_TOL = 1e-9


def budget_tolerance(capacity: float) -> float:
    """Allowed excess of a memory or energy total over `capacity`."""
    return BUDGET_ABS_TOL + BUDGET_REL_TOL * abs(capacity)
