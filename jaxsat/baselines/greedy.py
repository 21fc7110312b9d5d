"""Greedy insertion baseline (plain Python/NumPy, deterministic).

Start from empty orbits. Repeatedly insert the one observation with the best ratio

    marginal expected profit / budget fraction it uses,
    gain = w_i * (prob. every observation of task i so far fails) * p,
    cost = memory_need / memory_capacity + (energy_need + added slew) / energy_capacity,

over every window not yet used, at the position in its orbit's sequence (earliest-start replay,
setup times and both budgets checked) that adds the least slew energy. Stop when no insertion is
feasible or gains nothing. A task's later windows are still candidates after it is observed (their
gain shrinks by the failure product), which is how redundancy against clouds enters.

Only the orbit that changed is re-evaluated after an insertion, and that in array operations over
every (window, position) pair at once (`best_insertions`), so an insertion costs about (windows in
that orbit) x (its sequence length) element operations: 15-500 in 0.3 s where replaying every trial
took 279 s (docs/BENCHMARKS.md). The choice among every orbit's candidates is one argmax over a
flat score array, so ONERA's hundred revolutions cost no Python loop per insertion (ONERA-500:
2.35 -> 0.76 s). tests/reference.py keeps the plain version; the two agree window for window.
"""

from __future__ import annotations

import time

import numpy as np

from ..check import failure_product
from ..engine.solver import SolveResult
from ..instance import Instance, Orbit
from ..numerics import TIME_TOL, budget_tolerance
from ..schedule import checked_document, realize, realize_orbit
from ..solver_info import SolverInfo


def _fits(orbit: Orbit, seq: list[int]) -> tuple[bool, float, float]:
    """(feasible, memory, energy) of `seq` by earliest-start replay."""
    _, dropped, mem, energy = realize_orbit(orbit, seq)
    return dropped == 0, mem, energy


def best_insertions(orbit: Orbit, seq: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """([W] position, [W] cost) of the cheapest feasible insertion of every window into `seq`
    (cost inf where none fits, or the window is already in `seq`), all windows and positions at once.

    `seq` is replayed once (`realize_orbit`: earliest starts, the checker's arithmetic); then each
    gap between neighbours a and b is summarised by when a is done and by how late b may start
    without pushing anything after it out of its window (its latest feasible start, a backward
    pass). Window j fits between them iff it can start by its own latest start after a's setup and
    b can still start by its latest feasible start after j's; the energy added is j's observation
    plus slew[a][j] + slew[j][b] - slew[a][b]. This is the replay of every trial sequence that the
    plain version ran, in O(W x L) array operations instead of O(W x L^2) Python steps."""
    w, n_seq = orbit.num_windows, len(seq)
    if w == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    origin, dur = orbit.origin, orbit.duration
    start, latest = orbit.start - origin, orbit.latest_start - origin
    kept, _, mem_now, energy_now = realize_orbit(orbit, seq)
    seq_arr = np.asarray(seq, dtype=np.int64)
    local = np.array([t - origin for _, t in kept])
    # Latest feasible start of each sequence member, given the members after it.
    slack = np.empty(n_seq)
    for i in range(n_seq - 1, -1, -1):
        own = latest[seq_arr[i]]
        slack[i] = own if i == n_seq - 1 else min(own, slack[i + 1] - dur[seq_arr[i]] - orbit.setup_time[seq_arr[i], seq_arr[i + 1]])
    # Gap p lies between a = seq[p-1] (absent for p = 0) and b = seq[p] (absent for p = n_seq): [L+1].
    has_a, has_b = np.arange(n_seq + 1) > 0, np.arange(n_seq + 1) < n_seq
    a = np.where(has_a, np.r_[0, seq_arr][: n_seq + 1], 0)
    b = np.where(has_b, np.r_[seq_arr, 0][: n_seq + 1], 0)
    ready_a = np.where(has_a, np.r_[0.0, local + dur[seq_arr]][: n_seq + 1], -np.inf)
    slack_b = np.where(has_b, np.r_[slack, 0.0][: n_seq + 1], np.inf)
    st_aj = np.where(has_a[None, :], orbit.setup_time[a].T, 0.0)  # [W, L+1]: setup a -> j
    earliest = np.maximum(start[:, None], ready_a[None, :] + st_aj)
    fits = earliest <= latest[:, None] + TIME_TOL
    begin = np.minimum(earliest, latest[:, None])
    st_jb = np.where(has_b[None, :], orbit.setup_time[:, b], 0.0)  # [W, L+1]: setup j -> b
    b_start = np.maximum(np.where(has_b, start[b], -np.inf)[None, :], begin + dur[:, None] + st_jb)
    fits &= ~has_b[None, :] | (b_start <= slack_b[None, :] + TIME_TOL)
    slew = (np.where(has_a[None, :], orbit.slew_energy[a].T, 0.0) + np.where(has_b[None, :], orbit.slew_energy[:, b], 0.0)
            - np.where(has_a & has_b, orbit.slew_energy[a, b], 0.0)[None, :])
    energy = energy_now + orbit.energy_rate * dur[:, None] + slew
    fits &= energy <= orbit.energy_capacity + budget_tolerance(orbit.energy_capacity)
    fits &= (mem_now + orbit.memory_rate * dur <= orbit.memory_capacity + budget_tolerance(orbit.memory_capacity))[:, None]
    fits[seq_arr] = False
    energy = np.where(fits, energy, np.inf)
    pos = np.argmin(energy, axis=1)  # the first of the cheapest positions, as the plain version
    added = energy[np.arange(w), pos] - energy_now
    cost = orbit.memory_rate * dur / max(orbit.memory_capacity, 1e-12) + added / max(orbit.energy_capacity, 1e-12)
    return pos, np.where(np.any(fits, axis=1), cost, np.inf)


def greedy_windows(inst: Instance) -> list[list[int]]:
    """Window sequences per orbit chosen by greedy insertion."""
    return greedy_until(inst, None)[0]


def greedy_until(inst: Instance, deadline: float | None, start: list[list[int]] | None = None) -> tuple[list[list[int]], bool]:
    """(window sequences, complete): greedy insertion that stops inserting at `deadline` (a
    `time.perf_counter()` value; None: never). A stopped schedule is feasible, only shorter.
    With `start` (feasible sequences per orbit) the insertion continues from that schedule."""
    seqs: list[list[int]] = [list(seq) for seq in start] if start is not None else [[] for _ in inst.orbits]
    fail = failure_product(inst, seqs)
    # Every orbit's windows side by side, in (orbit, window) order, so that one argmax over the
    # flat scores picks the first best, as a scan over the orbits would; an insertion rewrites its
    # orbit's slice of `cost` and `position` only. (Per-orbit lists rebuilt every insertion took
    # 1.5 of ONERA-500's 2.1 s.)
    offsets = np.cumsum([0] + [o.num_windows for o in inst.orbits])
    task = np.concatenate([o.task for o in inst.orbits]).astype(np.int64)
    p = np.concatenate([o.p for o in inst.orbits])
    profit = np.asarray(inst.profit, dtype=float)[task]
    position = np.zeros(offsets[-1], dtype=np.int64)
    cost = np.full(offsets[-1], np.inf)
    for k, (o, seq) in enumerate(zip(inst.orbits, seqs)):
        position[offsets[k]:offsets[k + 1]], cost[offsets[k]:offsets[k + 1]] = best_insertions(o, seq)
    while deadline is None or time.perf_counter() < deadline:
        gains = profit * fail[task] * p
        scores = np.where((gains > 0) & np.isfinite(cost), gains / (cost + 1e-9), -np.inf)
        if not scores.size or scores.max() == -np.inf:
            return seqs, True
        flat = int(np.argmax(scores))
        k = int(np.searchsorted(offsets[1:], flat, side="right"))
        j = flat - int(offsets[k])
        seqs[k].insert(int(position[flat]), j)
        fail[task[flat]] *= 1.0 - p[flat]
        position[offsets[k]:offsets[k + 1]], cost[offsets[k]:offsets[k + 1]] = best_insertions(inst.orbits[k], seqs[k])
    return seqs, False


def solve_greedy(inst: Instance):
    """A checked `SolveResult` of the greedy schedule."""
    t0 = time.perf_counter()
    plan = realize(inst, greedy_windows(inst))
    seconds = time.perf_counter() - t0
    info = SolverInfo(name="greedy", variant="greedy", winner="greedy", repaired=plan.repaired, times={"seconds": seconds})
    document, report = checked_document(inst, plan, info.as_dict())
    return SolveResult(inst, document, report, "greedy", 0, seconds, 0.0, None, info=info)
