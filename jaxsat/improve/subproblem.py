"""One orbit's part of the objective with the other orbits fixed.

With every other orbit's observations fixed, the expected value is

    sum_i w_i (1 - f_i (1 - p_i^k [i observed in k])) = const + sum_{i observed in k} w_i f_i p_i^k,

where f_i is the probability that every observation of task i outside orbit k fails. So orbit k's
best response is a one-orbit instance with profits w_i f_i: exactly what the search (or the exact
enumeration) already solves, with no new kernel.
"""

from __future__ import annotations

import numpy as np

from ..check import failure_product
from ..instance import Instance


def outside_failure(inst: Instance, windows: list[list[int]], k: int) -> np.ndarray:
    """[n] float64: per task, the probability that every observation outside orbit k fails."""
    return failure_product(inst, windows, skip_orbit=k)


def window_gains(inst: Instance, windows: list[list[int]], k: int) -> np.ndarray:
    """[W_k] float64: what observing each window of orbit k adds to the objective, the other
    orbits fixed (w_i f_i p_i^k: the subproblem's profit times the window's p)."""
    orbit = inst.orbits[k]
    return inst.profit[orbit.task] * outside_failure(inst, windows, k)[orbit.task] * orbit.p


def orbit_subproblem(inst: Instance, windows: list[list[int]], k: int, name: str) -> Instance:
    """Orbit k of `inst` alone, each task's profit times its outside failure probability."""
    return Instance(name=name, profit=inst.profit * outside_failure(inst, windows, k), orbits=(inst.orbits[k],), source=inst.source)


def orbit_share(sub: Instance, seq: list[int]) -> float:
    """Orbit k's share of the objective (the constant left out) for window sequence `seq`."""
    orbit = sub.orbits[0]
    return float(sum(sub.profit[orbit.task[j]] * orbit.p[j] for j in seq))
