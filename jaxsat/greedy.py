"""Greedy insertion baseline (plain Python/NumPy, deterministic).

Start from empty orbits. Repeatedly insert the one observation with the best ratio

    marginal expected profit / budget fraction it uses,
    gain = w_i * (prob. every observation of task i so far fails) * p,
    cost = memory_need / memory_capacity + (energy_need + added slew) / energy_capacity,

over every window not yet used, at the position in its orbit's sequence (earliest-start replay,
setup times and both budgets checked) that adds the least slew energy. Stop when no insertion is
feasible or gains nothing. A task's later windows are still candidates after it is observed (their
gain shrinks by the failure product), which is how redundancy against clouds enters.

Only the orbit that changed is re-evaluated after an insertion, so the cost per insertion is
about (windows in that orbit) x (its sequence length)^2 plus a scan of the cached candidates.
"""

from __future__ import annotations

import time

import numpy as np

from .instance import Instance, Orbit
from .schedule import realize, realize_orbit


def _fits(orbit: Orbit, seq: list[int]) -> tuple[bool, float, float]:
    """(feasible, memory, energy) of `seq` by earliest-start replay."""
    _, dropped, mem, energy = realize_orbit(orbit, seq)
    return dropped == 0, mem, energy


def _best_insertion(orbit: Orbit, seq: list[int], energy_now: float, j: int):
    """(position, cost) of the cheapest feasible insertion of window j into seq, or None."""
    best = None
    for pos in range(len(seq) + 1):
        trial = seq[:pos] + [j] + seq[pos:]
        ok, mem, energy = _fits(orbit, trial)
        if ok and (best is None or energy < best[1]):
            best = (pos, energy)
    if best is None:
        return None
    pos, energy = best
    cost = orbit.memory_rate * orbit.duration[j] / max(orbit.memory_capacity, 1e-12)
    cost += (energy - energy_now) / max(orbit.energy_capacity, 1e-12)
    return pos, cost


def greedy_windows(inst: Instance) -> list[list[int]]:
    """Window sequences per orbit chosen by greedy insertion."""
    return greedy_until(inst, None)[0]


def greedy_until(inst: Instance, deadline: float | None) -> tuple[list[list[int]], bool]:
    """(window sequences, complete): greedy insertion that stops inserting at `deadline` (a
    `time.perf_counter()` value; None: never). A stopped schedule is feasible, only shorter."""
    seqs: list[list[int]] = [[] for _ in inst.orbits]
    energy_used = [0.0] * inst.num_orbits
    fail = np.ones(inst.num_tasks)
    options: list[dict[int, tuple[int, float]]] = []

    def refresh(k: int) -> None:
        o = inst.orbits[k]
        used = set(seqs[k])
        options[k] = {j: ins for j in range(o.num_windows) if j not in used and (ins := _best_insertion(o, seqs[k], energy_used[k], j))}

    for k in range(inst.num_orbits):
        options.append({})
        refresh(k)
    while deadline is None or time.perf_counter() < deadline:
        best = None
        for k, opts in enumerate(options):
            o = inst.orbits[k]
            for j, (pos, cost) in opts.items():
                gain = inst.profit[o.task[j]] * fail[o.task[j]] * o.p[j]
                if gain <= 0:
                    continue
                score = gain / (cost + 1e-9)
                if best is None or score > best[0]:
                    best = (score, k, j, pos)
        if best is None:
            return seqs, True
        _, k, j, pos = best
        seqs[k].insert(pos, j)
        fail[inst.orbits[k].task[j]] *= 1.0 - inst.orbits[k].p[j]
        energy_used[k] = _fits(inst.orbits[k], seqs[k])[2]
        refresh(k)
    return seqs, False


def solve_greedy(inst: Instance):
    """A checked `SolveResult` of the greedy schedule."""
    from .provenance import runtime_info
    from .schedule import checked_document
    from .solve import SolveResult

    t0 = time.perf_counter()
    plan = realize(inst, greedy_windows(inst))
    seconds = time.perf_counter() - t0
    solver = {"name": "greedy", "variant": "greedy", "repaired": plan.repaired, "times": {"seconds": seconds}, **runtime_info()}
    document, report = checked_document(inst, plan, solver)
    return SolveResult(inst, document, report, "greedy", 0, seconds, 0.0, None)
