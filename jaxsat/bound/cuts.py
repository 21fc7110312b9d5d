"""Time cuts: how much observing and slewing a stretch of an agile orbit can hold.

An unsequenced orbit term (the knapsack of `lagrange.longest_path(ordered=False)`) may pick any
windows within memory, whatever the time: on ONERA-500, after 160 dual steps from greedy, 75 of
the 104 orbits picked windows whose durations plus least setups (below) exceed the orbit's span,
up to 4.6x it. Every feasible sequence obeys a budget of time, though. Let sigma_v be the least
setup out of window v into a window that can follow it (u != v with start_v + d_v + setup_vu <=
latest_u, the checker's tolerances aside); the observation after v starts at least d_v + sigma_v
after v does. So for ANY set I of an orbit's windows, the observations of a feasible schedule in
I satisfy

    sum_{v in I observed} tau_v <= max_{v in I} (latest_v + tau_v) - min_{v in I} start_v,
    tau_v = d_v + sigma_v,

(the first observed member starts no earlier than the least start in I, each member's tau_v
passes before the next observation starts, the windows between members only add time, and the last
member starts by its latest start). Each cut is one more priced budget of the orbit, like memory
and energy (`lagrange.dual_value`: prize - xi_q tau_v for v in I_q, plus xi_q times the capacity),
so the bound stays valid for any prices xi >= 0.

The sets are stretches of the orbit's start times: I_[a, b] holds the windows whose earliest start
is in [a, b], for the whole orbit and for `levels` halvings of it, each level's pieces overlapping
by half (1 + 3 + 7 + ... cuts; sets of one window, always within their room, are dropped). The
tolerances are paid for: every transition may be short by TIME_TOL and every start outside its
window by TIME_TOL, so tau_v takes TIME_TOL off and each capacity adds (W + 4) TIME_TOL.
"""

from __future__ import annotations

import numpy as np

from ..numerics import TIME_TOL

# Halvings of an orbit's time line that get their own cuts (0: one cut per orbit). ONERA-500, 160
# dual steps from greedy: see docs/RESULTS.md "Time cuts".
CUT_LEVELS = 2


def cut_count(levels: int = CUT_LEVELS) -> int:
    """Cuts per orbit before duplicates are dropped: 1 + 3 + 7 + ... over `levels` halvings."""
    return sum(max(1, 2 ** (level + 1) - 1) for level in range(levels + 1))


def least_setups(o, order: np.ndarray) -> np.ndarray:
    """[w] sigma_v: the least setup out of each window (in `order`) into one that can follow it
    (0 where none can: such a window can only be last)."""
    start = o.start[order] - o.origin
    latest = o.latest_start[order] - o.origin
    dur = o.duration[order]
    setup = o.setup_time[np.ix_(order, order)]
    can = start[:, None] + dur[:, None] + setup <= latest[None, :] + 3 * TIME_TOL
    np.fill_diagonal(can, False)
    least = np.where(can, setup, np.inf).min(axis=1) if len(order) else np.zeros(0)
    return np.where(np.isfinite(least), least, 0.0)


def time_cuts(o, order: np.ndarray, levels: int = CUT_LEVELS) -> tuple[np.ndarray, np.ndarray]:
    """([Q, w] tau_v where window v (in `order`) is in cut q, else 0; [Q] capacity) of an orbit,
    duplicate and empty sets dropped (Q <= cut_count(levels))."""
    w = len(order)
    if w == 0:
        return np.zeros((0, 0)), np.zeros(0)
    start = o.start[order] - o.origin
    latest = o.latest_start[order] - o.origin
    tau = o.duration[order] + least_setups(o, order) - TIME_TOL
    reach = latest + tau
    first, last = float(start.min()), float(start.max())
    sets, seen = [], set()
    for level in range(levels + 1):
        length = (last - first) / 2**level
        for piece in range(max(1, 2 ** (level + 1) - 1)):
            a = first + piece * length / 2
            inside = (start >= a - TIME_TOL) & (start <= a + length + TIME_TOL)
            key = inside.tobytes()
            if inside.sum() > 1 and key not in seen:  # one window alone always fits
                seen.add(key)
                sets.append(inside)
    if not sets:
        return np.zeros((0, w)), np.zeros(0)
    member = np.array(sets)
    capacity = np.array([reach[s].max() - start[s].min() for s in sets]) + (w + 4) * TIME_TOL
    return np.where(member, tau[None, :], 0.0), capacity
