"""Coordinate ascent over orbits: re-solve one orbit at a time with the others fixed.

A sweep, for every instance:
  1. orbits whose window sets can be enumerated (sparse orbits) get their exact best response:
     the enumerated set with the highest discounted profit (`exact.orbit_window_sets`, the CP-SAT
     model's enumeration), one orbit after the other, each seeing the moves before it;
  2. every other orbit gets the one-orbit greedy's answers (`_greedy_moves`: refilled from empty,
     continued, and ruin-and-recreate without each observation in turn);
  3. where steps 1-2 kept nothing, every such orbit of every such instance becomes a one-orbit
     subproblem (`subproblem.py`), all solved in one batched, compiled MCTS call per bucket;
  4. every answer is re-valued with the checker's formula against the schedule as it stands and
     kept only if the expected value rises.
After two sweeps with no kept move an instance is at a local optimum: it is remembered, a joint
exact move of two random enumerable orbits is tried (`_pair_move`), and failing that the ascent
restarts from a perturbed copy of the best schedule so far (`_kick`: iterated local search), until
the sweeps or the time run out. The best schedule seen is returned.

Why it pays: the main search builds the schedule orbit after orbit in time order and decides early
orbits without seeing later ones; greedy insertion fills every orbit at once but never revisits a
choice. A one-orbit subproblem with discounted profits knows exactly what the other orbits already
see, so redundancy is placed where it is worth most (docs/RESULTS.md measures each stage).
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..baselines.exact import orbit_window_sets
from ..baselines.greedy import greedy_until
from ..check import expected_value
from ..core.search import SearchConfig
from ..engine import Solver
from ..instance import Instance
from ..problem import bucket_shape
from ..schedule import realize_orbit
from .subproblem import orbit_share, orbit_subproblem, outside_failure, window_gains

# Enumeration limits for the exact best response: beyond these an orbit goes to the search. An
# orbit of more than MAX_WINDOWS windows is not tried (none of the 9-60 or larger sets' orbits
# enumerate); below it the search may visit STATE_BUDGET / W states, each costing ~W steps, so a
# failed attempt costs about the same (~0.1 s) whatever the orbit's size (measured on 9-40, 21-60).
MAX_WINDOWS = 24
DROP_ONE_MOVES = 3  # per orbit and sweep: enough to keep sweeps fast on 100-window orbits
RUIN_AND_RECREATE = True  # half the restarts are ruin-and-recreate (`_ruin_and_recreate`), half `_kick`
MAX_SETS = 3000
STATE_BUDGET = 200_000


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
    cpu_per_wall: float = 0.0  # process CPU seconds / wall seconds over the pass: how busy the cores were
    simulations_per_orbit: int = 1  # the one-orbit search's tree capacity
    batch_rollouts: int = 128  # its rollouts per expansion

    @property
    def rollouts(self) -> int:
        return self.simulations * self.batch_rollouts

    def details(self) -> dict:
        return {"name": "orbits", "start_value": self.start_value, "sweeps": self.sweeps, "moves": self.moves,
                "kicks": self.kicks, "exact_orbits": self.exact_orbits, "simulations": self.simulations,
                "simulations_per_orbit": self.simulations_per_orbit, "batch_rollouts": self.batch_rollouts}


def _set_matrix(orbit) -> tuple[list[tuple[int, ...]], np.ndarray] | None:
    """(sets, [S, W] 0/1 membership) of the orbit's maximal window sets, or None when too many."""
    if orbit.num_windows > MAX_WINDOWS:
        return None
    sets = orbit_window_sets(orbit, MAX_SETS, STATE_BUDGET // max(1, orbit.num_windows))
    if sets is None:
        return None
    member = np.zeros((len(sets), orbit.num_windows))
    for r, seq in enumerate(sets):
        member[r, list(seq)] = 1.0
    return sets, member


def _exact_response(inst: Instance, windows: list[list[int]], k: int, table) -> list[int]:
    sets, member = table
    return list(sets[int(np.argmax(member @ window_gains(inst, windows, k)))])


def _replayed(orbit, seq: list[int]) -> list[int]:
    """`seq` less whatever no longer fits after a removal (earliest-start replay)."""
    return [j for j, _ in realize_orbit(orbit, seq)[0]]


def _improves(value: float, than: float) -> bool:
    """The ascent's acceptance rule: a rise beyond float noise."""
    return value > than + 1e-9 * max(1.0, abs(than))


def orbit_ascent(
    instances: Sequence[Instance],
    starts: Sequence[list[list[int]]],
    config: SearchConfig,
    seed: int = 0,
    max_sweeps: int = 8,
    time_limit: float | None = None,
    progress=None,
    devices: int = 1,
    targets: Sequence[float] | None = None,
) -> list[AscentResult]:
    """Improve each instance's schedule `starts[i]` (window sequences per orbit) by orbit ascent.

    `config` is the one-orbit search's. `time_limit`: seconds for the whole pass, compile time
    excluded (None: `max_sweeps` sweeps, deterministic for a fixed seed). `targets`: stop before a
    sweep once every instance's best value reaches its target."""
    t0, cpu0 = time.perf_counter(), time.process_time()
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
    solvers = {shape: Solver(config, seed=seed, shape=shape, devices=devices) for shape in shapes}
    sweeps, moves, kicks, simulations = ([0] * len(instances) for _ in range(4))
    idle = [0] * len(instances)
    rngs = [np.random.default_rng([seed, zlib.crc32(inst.name.encode())]) for inst in instances]

    def keep_if_better(a: int, k: int, seq: list[int]) -> None:
        trial = list(current[a])
        trial[k] = seq
        value = expected_value(instances[a], trial)
        if _improves(value, values[a]):
            current[a], values[a] = trial, value
            moves[a] += 1
            kept[a] = True

    for sweep in range(max_sweeps):
        if remaining() <= 0:
            break
        if targets is not None and all(max(v, b[0]) >= t for v, b, t in zip(values, best, targets)):
            break  # every instance within its target (solve's --gap-limit)
        for a in range(len(instances)):
            if idle[a] >= 2:  # a local optimum: remember it; try a joint move of two orbits, else restart
                if values[a] > best[a][0]:
                    best[a] = (values[a], [list(seq) for seq in current[a]])
                pair = _pair_move(instances[a], current[a], tables[a], rngs[a])
                pair_value = expected_value(instances[a], pair) if pair is not None else None
                if pair is not None and _improves(pair_value, values[a]):
                    current[a], values[a] = pair, pair_value
                    moves[a] += 1
                    idle[a] = 0
                    continue
                current[a] = _kick(instances[a], best[a][1], tables[a], rngs[a])
                if RUIN_AND_RECREATE and rngs[a].random() < 0.5:
                    current[a] = _ruin_and_recreate(instances[a], best[a][1], rngs[a])
                values[a] = expected_value(instances[a], current[a])
                kicks[a] += 1
                idle[a] = 0
        kept = {a: False for a in range(len(instances))}
        for a in range(len(instances)):
            sweeps[a] += 1
            for k, table in enumerate(tables[a]):
                if table is not None:
                    keep_if_better(a, k, _exact_response(instances[a], current[a], k, table))
            for k in searched[a]:  # one-orbit greedy moves: cheap, and often right where the search is slow
                for seq in _greedy_moves(orbit_subproblem(instances[a], current[a], k, "greedy"), current[a][k], rngs[a]):
                    keep_if_better(a, k, seq)
        # The one-orbit search only where the cheap moves found nothing this sweep.
        stalled = [a for a in range(len(instances)) if not kept[a]]
        for shape, solver in solvers.items():
            jobs = [(a, k) for a in stalled if shapes[a] == shape for k in searched[a]]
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
    wall = time.perf_counter() - t0
    busy = (time.process_time() - cpu0) / max(wall, 1e-9)
    seconds = (wall - compile_seconds) / max(1, len(instances))
    return [
        AscentResult(best[a][1], best[a][0], start_values[a], sweeps[a], moves[a], kicks[a],
                     sum(t is not None for t in tables[a]), simulations[a], seconds, compile_seconds, busy,
                     config.simulations, config.batch_rollouts)
        for a in range(len(instances))
    ]


def _greedy_moves(sub: Instance, seq: list[int], rng: np.random.Generator):
    """Candidate sequences for a one-orbit subproblem from greedy insertion: refilled from empty,
    continued from `seq`, and continued from `seq` less one of its observations, for
    DROP_ONE_MOVES random ones (ruin and recreate; the removal replayed, so every candidate is
    feasible)."""
    orbit = sub.orbits[0]
    yield greedy_until(sub, None)[0][0]
    yield greedy_until(sub, None, [seq])[0][0]
    for drop in rng.permutation(len(seq))[:DROP_ONE_MOVES]:
        yield greedy_until(sub, None, [_replayed(orbit, seq[:drop] + seq[drop + 1:])])[0][0]


def _pair_move(inst: Instance, windows: list[list[int]], tables, rng: np.random.Generator) -> list[list[int]] | None:
    """The exact joint best response of two random enumerable orbits k, m (the others fixed), or
    None with fewer than two. Values every pair of their window sets at once:
    share_k[s] + share_l[s'] - sum over tasks in both of w_i f_i p_ik p_il, with f_i the failure
    probability outside k and m (a [S_k, S_m] matrix product)."""
    enumerable = [k for k, t in enumerate(tables) if t is not None]
    if len(enumerable) < 2:
        return None
    k, m = (int(x) for x in rng.choice(enumerable, size=2, replace=False))
    fixed = [seq if o not in (k, m) else [] for o, seq in enumerate(windows)]
    weight = inst.profit * outside_failure(inst, fixed, k)  # orbit m is empty in `fixed`: f outside k and m

    def task_matrix(o):  # [S, n]: p of the window observing task t in set s, else 0
        sets, member = tables[o]
        orbit = inst.orbits[o]
        onehot = np.zeros((orbit.num_windows, inst.num_tasks))
        onehot[np.arange(orbit.num_windows), orbit.task] = orbit.p
        return sets, member @ onehot

    sets_k, pk = task_matrix(k)
    sets_l, pl = task_matrix(m)
    total = (pk @ weight)[:, None] + (pl @ weight)[None, :] - (pk * weight) @ pl.T
    r, c = np.unravel_index(int(np.argmax(total)), total.shape)
    out = [list(seq) for seq in windows]
    out[k], out[m] = list(sets_k[r]), list(sets_l[c])
    return out


def _kick(inst: Instance, windows: list[list[int]], tables, rng: np.random.Generator) -> list[list[int]]:
    """A perturbed copy of `windows` to restart the ascent from (iterated local search): one random
    orbit gets, if enumerable, a random one of its five best sets other than its own (by discounted
    profit), else a random half of its observations dropped (replayed, so still feasible)."""
    out = [list(seq) for seq in windows]
    k = int(rng.integers(inst.num_orbits))
    orbit = inst.orbits[k]
    if tables[k] is not None:
        sets, member = tables[k]
        ranked = [r for r in np.argsort(-(member @ window_gains(inst, out, k)), kind="stable")[:6] if list(sets[r]) != out[k]]
        if ranked:
            out[k] = list(sets[ranked[int(rng.integers(len(ranked)))]])
    else:
        out[k] = _replayed(orbit, [j for j in out[k] if rng.random() < 0.5])
    return out


def _ruin_and_recreate(inst: Instance, windows: list[list[int]], rng: np.random.Generator) -> list[list[int]]:
    """A larger restart: every observation of the best schedule dropped with probability q (drawn
    in 5-30 %), each orbit replayed (still feasible), then greedy insertion over the whole instance
    continued from what is left."""
    q = rng.uniform(0.05, 0.3)
    rest = [_replayed(o, [j for j in seq if rng.random() >= q]) for o, seq in zip(inst.orbits, windows)]
    return greedy_until(inst, None, rest)[0]
