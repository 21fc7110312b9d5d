"""Coordinate ascent over orbits: re-solve one orbit at a time with the others fixed.

A sweep, for every instance still improving:
  1. orbits whose window sets can be enumerated (sparse orbits) get their exact best response:
     the enumerated set with the highest discounted profit (`exact.orbit_window_sets`, the CP-SAT
     model's enumeration), one orbit after the other, each seeing the moves before it;
  2. every other orbit of every instance becomes a one-orbit subproblem (`subproblem.py`); all of
     them are solved in one batched, compiled MCTS call (one shape for the whole run, so one compile);
  3. the answers are accepted one orbit at a time, each re-valued with the checker's formula against
     the schedule as it stands, and kept only if the expected value rises.
After two sweeps with no kept move an instance is at a local optimum: it is remembered, and the
ascent restarts from a perturbed copy of the best schedule so far (`_kick`: iterated local search),
until the sweeps or the time run out. The best schedule seen is returned.

Why it pays: the main search builds the schedule orbit after orbit in time order and decides early
orbits without seeing later ones; greedy insertion fills every orbit at once but never revisits a
choice. A one-orbit subproblem with discounted profits knows exactly what the other orbits already
see, so redundancy is placed where it is worth most (docs/RESULTS.md measures each stage).
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..check import expected_value
from ..exact import orbit_window_sets
from ..instance import Instance
from ..padding import bucket_shape
from ..schedule import realize_orbit
from ..search import SearchConfig
from ..solve import Solver
from .subproblem import orbit_share, orbit_subproblem, outside_failure

# Enumeration limits for the exact best response: beyond these an orbit goes to the search. An
# orbit of more than MAX_WINDOWS windows is not tried (none of the 9-60 or larger sets' orbits
# enumerate, and trying costs ~0.1 s per orbit); below it the state limit keeps a failed attempt
# under ~0.1 s (measured on 9-40, 21-60).
MAX_WINDOWS = 40
MAX_SETS = 2000
MAX_STATES = 4000


@dataclass
class AscentResult:
    windows: list[list[int]]  # per orbit, the window sequence (feasible order)
    value: float  # the checker's formula on `windows`
    start_value: float  # the value it started from
    sweeps: int  # sweeps run on this instance
    moves: int  # orbit replacements kept
    kicks: int  # restarts from a perturbed best schedule (iterated local search)
    exact_orbits: int  # orbits answered by enumeration instead of the search
    simulations: int  # one-orbit search simulations spent on this instance (all its orbits, all sweeps)
    seconds: float  # this instance's share of the pass's time, compile excluded
    compile_seconds: float  # compile time of the pass's one-orbit searches (0 when reused)


def _set_matrix(orbit) -> tuple[list[tuple[int, ...]], np.ndarray] | None:
    """(sets, [S, W] 0/1 membership) of the orbit's maximal window sets, or None when too many."""
    if orbit.num_windows > MAX_WINDOWS:
        return None
    sets = orbit_window_sets(orbit, MAX_SETS, MAX_STATES)
    if sets is None:
        return None
    member = np.zeros((len(sets), orbit.num_windows))
    for r, seq in enumerate(sets):
        member[r, list(seq)] = 1.0
    return sets, member


def _exact_response(inst: Instance, windows: list[list[int]], k: int, table) -> list[int]:
    sets, member = table
    orbit = inst.orbits[k]
    gain = inst.profit[orbit.task] * outside_failure(inst, windows, k)[orbit.task] * orbit.p
    return list(sets[int(np.argmax(member @ gain))])


def orbit_ascent(
    instances: Sequence[Instance],
    starts: Sequence[list[list[int]]],
    config: SearchConfig,
    seed: int = 0,
    max_sweeps: int = 8,
    time_limit: float | None = None,
    progress=None,
) -> list[AscentResult]:
    """Improve each instance's schedule `starts[i]` (window sequences per orbit) by orbit ascent.

    `config` is the one-orbit search's. `time_limit`: seconds for the whole pass, compile time
    excluded (None: `max_sweeps` sweeps, deterministic for a fixed seed)."""
    t0 = time.perf_counter()
    compile_seconds = 0.0

    def remaining() -> float:
        return float("inf") if time_limit is None else time_limit - (time.perf_counter() - t0 - compile_seconds)

    current = [[list(seq) for seq in start] for start in starts]
    values = [expected_value(inst, w) for inst, w in zip(instances, current)]
    start_values = list(values)
    best = [(v, [list(seq) for seq in w]) for v, w in zip(values, current)]
    tables = [[_set_matrix(o) for o in inst.orbits] for inst in instances]
    searched = [[k for k, t in enumerate(tab) if t is None] for tab in tables]
    # A subproblem is padded to its instance's own bucket (one orbit padded to 8): one compile per
    # bucket for the whole run, and an instance gets the same answers alone or in a batch.
    shapes = [(8,) + bucket_shape(inst)[1:] for inst in instances]
    solvers = {shape: Solver(config, seed=seed, shape=shape) for shape in shapes}
    sweeps, moves, kicks, simulations = ([0] * len(instances) for _ in range(4))
    idle = [0] * len(instances)
    rngs = [np.random.default_rng([seed, zlib.crc32(inst.name.encode())]) for inst in instances]

    def keep_if_better(a: int, k: int, seq: list[int]) -> None:
        trial = list(current[a])
        trial[k] = seq
        value = expected_value(instances[a], trial)
        if value > values[a] + 1e-9 * max(1.0, abs(values[a])):
            current[a], values[a] = trial, value
            moves[a] += 1
            kept[a] = True

    for sweep in range(max_sweeps):
        if remaining() <= 0:
            break
        for a in range(len(instances)):
            if idle[a] >= 2:  # a local optimum: remember it, and restart from a kicked copy of the best
                if values[a] > best[a][0]:
                    best[a] = (values[a], [list(seq) for seq in current[a]])
                current[a] = _kick(instances[a], best[a][1], tables[a], rngs[a])
                values[a] = expected_value(instances[a], current[a])
                kicks[a] += 1
                idle[a] = 0
        kept = {a: False for a in range(len(instances))}
        for a in range(len(instances)):
            sweeps[a] += 1
            for k, table in enumerate(tables[a]):
                if table is not None:
                    keep_if_better(a, k, _exact_response(instances[a], current[a], k, table))
        for shape, solver in solvers.items():
            jobs = [(a, k) for a in range(len(instances)) if shapes[a] == shape for k in searched[a]]
            if not jobs:
                continue
            subs = [orbit_subproblem(instances[a], current[a], k, f"{instances[a].name}#orbit{k}#sweep{sweep}") for a, k in jobs]
            if time_limit is None:
                answers = solver.solve(subs)
            else:
                answers = solver.solve_timed(subs, max(0.0, remaining()))
            compile_seconds += answers[0].compile_seconds
            for (a, k), sub, r in zip(jobs, subs, answers):
                simulations[a] += r.simulations
                seq = [obs["window"] for obs in r.document["orbits"][0]]
                if orbit_share(sub, seq) > orbit_share(sub, current[a][k]):
                    keep_if_better(a, k, seq)
        for a in range(len(instances)):
            idle[a] = 0 if kept[a] else idle[a] + 1
        if progress is not None:
            progress(sweep=sweep + 1, instances=len(instances), best=float(np.mean([max(v, b[0]) for v, b in zip(values, best)])),
                     elapsed=time.perf_counter() - t0 - compile_seconds)
    for a in range(len(instances)):
        if values[a] > best[a][0]:
            best[a] = (values[a], current[a])
    seconds = (time.perf_counter() - t0 - compile_seconds) / max(1, len(instances))
    return [
        AscentResult(best[a][1], best[a][0], start_values[a], sweeps[a], moves[a], kicks[a],
                     sum(t is not None for t in tables[a]), simulations[a], seconds, compile_seconds)
        for a in range(len(instances))
    ]


def _kick(inst: Instance, windows: list[list[int]], tables, rng: np.random.Generator) -> list[list[int]]:
    """A perturbed copy of `windows` to restart the ascent from (iterated local search): one random
    orbit gets, if enumerable, a random one of its five best sets other than its own (by discounted
    profit), else a random half of its observations dropped (replayed, so still feasible)."""
    out = [list(seq) for seq in windows]
    k = int(rng.integers(inst.num_orbits))
    orbit = inst.orbits[k]
    if tables[k] is not None:
        sets, member = tables[k]
        gain = inst.profit[orbit.task] * outside_failure(inst, out, k)[orbit.task] * orbit.p
        ranked = [r for r in np.argsort(-(member @ gain), kind="stable")[:6] if list(sets[r]) != out[k]]
        if ranked:
            out[k] = list(sets[ranked[int(rng.integers(len(ranked)))]])
    else:
        keep = [j for j in out[k] if rng.random() < 0.5]
        out[k] = [j for j, _ in realize_orbit(orbit, keep)[0]]
    return out
