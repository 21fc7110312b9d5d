"""Exact reference: the m-SatCSP as a CP-SAT model (OR-Tools).

Two models of an orbit's feasible schedules, the same objective:

- "sets" (the default where it fits): every window set an orbit can observe is enumerated in
  float64 with the checker's arithmetic (depth-first over sequences, Pareto-pruned on finish time
  and energy per (set, last window)); sets that some one-window extension keeps feasible are
  dropped, since adding an observation never lowers the objective. The model picks exactly one set
  per orbit. This is each orbit's convex hull, so the LP bound is far tighter than the circuit's,
  and CP-SAT proves optima on sets the circuit model cannot (docs/RESULTS.md). Used when every
  orbit has at most `max_sets` such sets and the enumeration visits at most `max_states` states.
- "circuit": per orbit, a circuit over {orbit start/end node} ∪ windows: an arc a -> b means "b right after a",
a window's self-loop means "not observed", the start node's self-loop means "empty orbit". Arc
literals enforce start precedence with setup time and carry the slew energy; memory and energy
budgets are linear in the window and arc literals; agile windows are start-variable domains.
Used for orbits too dense to enumerate ("auto" picks per instance).

The objective is exact: for each task, one boolean per subset of the orbits it has windows in
(exactly one is true, and "observed in orbit k" equals the sum of the subsets containing k), with
weight w_i (1 - prod_{k in S} (1 - p_ik)). A task with more than `max_subset_orbits` windows would
need too many subsets; it gets the concave over-estimate min(w_i, sum_k w_i p_ik [observed in k])
instead, so the model's optimum becomes an upper *bound* (status FEASIBLE, never OPTIMAL).

In the circuit model CP-SAT works in integers. Times are scaled by `time_scale` and rounded towards feasibility (start
domains inward, durations and setups up), budgets likewise (needs up, capacities down), so every
solution is feasible for the float64 checker; a value within 1e-6 of an integer is taken as that
integer, so decimal inputs (e.g. 0.1 s) are not rounded away. Objective weights are scaled by
`value_scale`; the checker recomputes the schedule's true value.

Reproducibility: `random_seed` is set and, with `workers` > 1, the workers are interleaved
(`interleave_search`), so a solve that ends before its limit (OPTIMAL, or proven infeasible) is
reproducible. A solve stopped by a wall-clock limit may stop at a different point; with
`deterministic=True` the limit counts CP-SAT's deterministic time instead, and the same seed and
inputs give the same schedule (here 60 deterministic units took 180-210 wall seconds on 9-20).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..instance import Instance
from ..numerics import TIME_TOL, budget_tolerance
from ..schedule import checked_document, realize
from ..solver_info import SolverInfo

# A scaled value within `snap` of an integer is that integer (decimal inputs such as 0.1 s, and the
# float64 noise of orbit-local times: t - origin carries the spacing of t); otherwise it is rounded
# towards feasibility. Absolute, like every time comparison (numerics.py): a slack relative to the
# value would round epoch-second times by whole seconds.
_SNAP = 1e-6


def _up(x: float, scale: float, snap: float = _SNAP) -> int:
    v = x * scale
    r = round(v)
    return int(r) if abs(v - r) <= snap else math.ceil(v)


def _down(x: float, scale: float, snap: float = _SNAP) -> int:
    v = x * scale
    r = round(v)
    return int(r) if abs(v - r) <= snap else math.floor(v)


def _time_snap(o, scale: float) -> float:
    """Snap width for orbit-local times of `o`: its times' float64 noise, scaled (at least _SNAP)."""
    if not o.num_windows:
        return _SNAP
    magnitude = float(max(np.abs(o.start).max(), np.abs(o.end).max()))
    return max(_SNAP, 4.0 * float(np.spacing(magnitude)) * scale)


@dataclass
class ExactResult:
    document: dict  # checked jaxsat.schedule.v1 document
    status: str  # OPTIMAL, FEASIBLE, INFEASIBLE, UNKNOWN, MODEL_INVALID
    value: float  # the checker's value of the schedule
    bound: float  # CP-SAT's best bound on the (possibly relaxed) objective; NaN when it found no solution
    seconds: float
    relaxed_tasks: list[int] = field(default_factory=list)
    model: str = "circuit"  # which orbit model was used: "sets" or "circuit"

    def lines(self, name: str, time_limit: float) -> list[str]:
        """What `jaxsat exact` prints about the result."""
        note = f" (relaxed objective for {len(self.relaxed_tasks)} tasks: bound only)" if self.relaxed_tasks else ""
        if self.status == "UNKNOWN":
            note += f"; no solution within {time_limit:g} s: the schedule written is empty"
        bound = f"{self.bound:.6f}" if self.bound == self.bound else "none"
        return [f"{name}: status {self.status}, value {self.value:.6f}, best bound {bound}, {self.seconds:.2f} s, {self.model} model{note}"]


def solve_exact(
    inst: Instance,
    time_limit: float = 60.0,
    seed: int = 0,
    workers: int = 1,
    deterministic: bool = False,
    time_scale: float = 1000.0,
    value_scale: float = 1e6,
    max_subset_orbits: int = 10,
    model_kind: str = "auto",
    max_sets: int = 20_000,
    hint: list[list[int]] | None = None,
) -> ExactResult:
    """Solve `inst`; `model_kind` is "auto" (sets where every orbit enumerates within `max_sets`,
    else circuit), "sets" (error if it does not fit) or "circuit". `hint`: a feasible schedule's
    window sequences per orbit (e.g. greedy's), given to CP-SAT as its first solution to try."""
    from ortools.sat.python import cp_model

    if model_kind not in ("auto", "sets", "circuit"):
        raise ValueError(f"model_kind must be auto, sets or circuit, got {model_kind!r}")
    t_build = time.perf_counter()
    window_sets = None
    if model_kind != "circuit":
        window_sets = []
        for o in inst.orbits:  # stop at the first orbit too dense to enumerate
            window_sets.append(orbit_window_sets(o, max_sets))
            if window_sets[-1] is None:
                break
        if window_sets[-1:] == [None]:
            if model_kind == "sets":
                raise ValueError(f"{inst.name}: an orbit has more than {max_sets} window sets; use the circuit model")
            window_sets = None
    used_model = "circuit" if window_sets is None else "sets"

    model = cp_model.CpModel()
    chosen: dict[tuple[int, int], object] = {}
    arcs_of: list[dict[tuple[int, int], object]] = []
    picks_of: list[list[tuple[tuple[int, ...], object]]] = []
    for k, o in enumerate(inst.orbits):
        if window_sets is None:
            arcs_of.append(_orbit_circuit(model, o, k, time_scale, chosen))
        else:
            picks_of.append(_orbit_sets(model, window_sets[k], k, o.num_windows, chosen))

    objective = []
    relaxed: list[int] = []
    windows_of_task: dict[int, list[tuple[int, int]]] = {}
    for (k, j) in chosen:
        windows_of_task.setdefault(int(inst.orbits[k].task[j]), []).append((k, j))
    for i, windows in sorted(windows_of_task.items()):
        w = float(inst.profit[i])
        p = [float(inst.orbits[k].p[j]) for k, j in windows]
        if len(windows) <= max_subset_orbits:
            subsets = []
            for r in range(len(windows) + 1):
                for subset in itertools.combinations(range(len(windows)), r):
                    y = model.NewBoolVar(f"y_{i}_{'_'.join(map(str, subset))}")
                    subsets.append((subset, y))
                    gain = w * (1.0 - float(np.prod([1.0 - p[s] for s in subset])))
                    objective.append((round(gain * value_scale), y))
            model.AddExactlyOne(y for _, y in subsets)
            for n, kj in enumerate(windows):
                model.Add(chosen[kj] == sum(y for subset, y in subsets if n in subset))
        else:
            relaxed.append(i)
            z = model.NewIntVar(0, round(w * value_scale), f"z_{i}")
            model.Add(z <= sum(round(w * pk * value_scale) * chosen[kj] for pk, kj in zip(p, windows)))
            objective.append((1, z))
    model.Maximize(sum(c * v for c, v in objective))
    if hint is not None:
        if window_sets is None:
            for arcs, seq in zip(arcs_of, hint):
                _hint_circuit(model, arcs, seq)
        else:
            for picks, seq in zip(picks_of, hint):
                _hint_sets(model, picks, seq)

    solver = cp_model.CpSolver()
    params = solver.parameters
    params.random_seed = seed
    params.num_workers = workers
    if workers > 1:
        params.interleave_search = True
    if deterministic:
        params.max_deterministic_time = time_limit
    else:
        params.max_time_in_seconds = time_limit
    build_seconds = time.perf_counter() - t_build
    t0 = time.perf_counter()
    code = solver.Solve(model)
    seconds = time.perf_counter() - t0
    status = solver.StatusName(code)
    if relaxed and status == "OPTIMAL":
        status = "FEASIBLE"  # optimal for the relaxation only: its objective is a bound

    if code in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        if window_sets is None:
            windows = [_orbit_order(solver, arcs) for arcs in arcs_of]
        else:
            windows = [next(list(seq) for seq, lit in picks if solver.BooleanValue(lit)) for picks in picks_of]
        bound = solver.BestObjectiveBound() / value_scale
    else:
        windows = [[] for _ in inst.orbits]
        bound = float("nan")
    plan = realize(inst, windows)
    info = SolverInfo(
        name="cp-sat",
        variant="cp-sat",
        winner="cp-sat",
        seed=seed,
        repaired=plan.repaired,
        times={"solve_seconds": seconds, "build_seconds": build_seconds},
        details={
            "model": used_model,
            "window_sets": sum(len(ws) for ws in window_sets) if window_sets is not None else None,
            "status": status,
            "objective": solver.ObjectiveValue() / value_scale if code in (cp_model.OPTIMAL, cp_model.FEASIBLE) else None,
            "best_bound": bound if np.isfinite(bound) else None,  # strict JSON: no NaN
            "relaxed_tasks": relaxed,
            "time_limit": time_limit,
            "deterministic_time": deterministic,
            "workers": workers,
            "time_scale": time_scale,
            "value_scale": value_scale,
        },
        versions={"ortools": _ortools_version()},
    )
    document, report = checked_document(inst, plan, info.as_dict())
    return ExactResult(document, status, report.value, bound, seconds, relaxed, used_model)


def _ortools_version() -> str:
    import ortools

    return ortools.__version__


def orbit_window_sets(o, max_sets: int, max_states: int | None = None) -> list[tuple[int, ...]] | None:
    """A feasible order of every window set of orbit `o` that no single extra window keeps feasible
    (a superset of the maximal feasible sets; the empty set when nothing fits), or None when there
    are more than `max_sets` of them or the search visits more than `max_states` (default 5 x
    `max_sets`) states.

    The arithmetic is `schedule.realize_orbit`'s: earliest starts in float64, the checker's tolerance."""
    w = o.num_windows
    dur = o.duration
    memory_need = o.memory_rate * dur
    energy_need = o.energy_rate * dur
    memory_cap = o.memory_capacity + budget_tolerance(o.memory_capacity)
    energy_cap = o.energy_capacity + budget_tolerance(o.energy_capacity)
    start = o.start - o.origin  # orbit-local times (numerics.py)
    latest_start = o.latest_start - o.origin
    latest = latest_start + TIME_TOL
    found: dict[int, tuple[int, ...]] = {0: ()}
    frontier: dict[tuple[int, int], list[tuple[float, float]]] = {}  # (set, last) -> Pareto (ready, energy)
    stack = [
        (1 << j, j, float(start[j] + dur[j]), memory_need[j], energy_need[j], (j,))
        for j in range(w)
        if memory_need[j] <= memory_cap and energy_need[j] <= energy_cap and start[j] <= latest[j]
    ]
    states = 0
    while stack:
        mask, last, ready, mem, energy, seq = stack.pop()
        points = frontier.setdefault((mask, last), [])
        if any(r <= ready and e <= energy for r, e in points):
            continue  # another order of this set, ending at `last`, finishes earlier with less energy
        points[:] = [(r, e) for r, e in points if not (ready <= r and energy <= e)] + [(ready, energy)]
        states += 1
        if states > (5 * max_sets if max_states is None else max_states):
            return None
        found.setdefault(mask, seq)
        for j in range(w):
            if mask >> j & 1 or mem + memory_need[j] > memory_cap:
                continue
            e2 = energy + energy_need[j] + o.slew_energy[last, j]
            earliest = max(start[j], ready + o.setup_time[last, j])
            if e2 > energy_cap or earliest > latest[j]:
                continue
            begin = min(earliest, latest_start[j])
            stack.append((mask | 1 << j, j, float(begin + dur[j]), mem + memory_need[j], e2, seq + (j,)))
    kept = [seq for mask, seq in found.items() if not any((mask | 1 << j) in found for j in range(w) if not mask >> j & 1)]
    return kept if len(kept) <= max_sets else None


def _orbit_sets(model, sets: list[tuple[int, ...]], k: int, w: int, chosen: dict) -> list[tuple[tuple[int, ...], object]]:
    """Exactly one window set per orbit; window j is observed iff the chosen set holds it."""
    picks = [(seq, model.NewBoolVar(f"set_{k}_{n}")) for n, seq in enumerate(sets)]
    model.AddExactlyOne(lit for _, lit in picks)
    for j in range(w):
        holding = [lit for seq, lit in picks if j in seq]
        if holding:
            chosen[(k, j)] = sum(holding)
    return picks


def _orbit_circuit(model, o, k: int, scale: float, chosen: dict) -> dict:
    """Add orbit k's circuit, precedences and budgets; returns {(a, b): literal} (node 0 = start)."""
    w = o.num_windows
    if w == 0:
        return {}
    snap = _time_snap(o, scale)  # orbit-local times (numerics.py)
    lo = [_up(o.start[j] - o.origin, scale, snap) for j in range(w)]
    hi = [_down(o.latest_start[j] - o.origin, scale, snap) for j in range(w)]
    dur = [_up(o.duration[j], scale) for j in range(w)]
    starts = [model.NewIntVar(lo[j], max(lo[j], hi[j]), f"s_{k}_{j}") for j in range(w)]
    arcs = {(0, 0): model.NewBoolVar(f"empty_{k}")}
    for j in range(w):
        skip = model.NewBoolVar(f"skip_{k}_{j}")
        arcs[(j + 1, j + 1)] = skip
        chosen[(k, j)] = skip.Not()
        if lo[j] > hi[j]:  # rounding left no start time: never observed
            model.Add(skip == 1)
        arcs[(0, j + 1)] = model.NewBoolVar(f"first_{k}_{j}")
        arcs[(j + 1, 0)] = model.NewBoolVar(f"last_{k}_{j}")
    energy_terms = []
    for a in range(w):
        for b in range(w):
            if a == b:
                continue
            gap = dur[a] + _up(o.setup_time[a, b], scale)
            if lo[a] + gap > hi[b]:
                continue  # b can never follow a
            x = model.NewBoolVar(f"x_{k}_{a}_{b}")
            arcs[(a + 1, b + 1)] = x
            model.Add(starts[b] >= starts[a] + gap).OnlyEnforceIf(x)
            energy_terms.append(_up(o.slew_energy[a, b], scale) * x)
    model.AddCircuit([(a, b, lit) for (a, b), lit in arcs.items()])
    model.Add(sum(_up(o.memory_rate * o.duration[j], scale) * chosen[(k, j)] for j in range(w)) <= _down(o.memory_capacity, scale))
    model.Add(
        sum(_up(o.energy_rate * o.duration[j], scale) * chosen[(k, j)] for j in range(w)) + sum(energy_terms)
        <= _down(o.energy_capacity, scale)
    )
    return arcs


def _hint_circuit(model, arcs: dict, seq: list[int]) -> None:
    """Hint the orbit's circuit to follow `seq` (window indices in order); every other arc off."""
    if not arcs:
        return
    nodes = [0] + [j + 1 for j in seq] + [0]
    on = set(zip(nodes, nodes[1:])) if seq else {(0, 0)}
    on |= {(a, a) for (a, b) in arcs if a == b and a != 0 and a - 1 not in seq}
    for key, lit in arcs.items():
        model.AddHint(lit, key in on)


def _hint_sets(model, picks: list, seq: list[int]) -> None:
    """Hint the smallest enumerated window set holding every window of `seq` (sets are maximal, so
    one exists for any feasible sequence)."""
    wanted = set(seq)
    holding = [(len(s), n) for n, (s, _) in enumerate(picks) if wanted <= set(s)]
    if holding:
        best = min(holding)[1]
        for n, (_, lit) in enumerate(picks):
            model.AddHint(lit, n == best)


def _orbit_order(solver, arcs: dict) -> list[int]:
    """Window indices in circuit order from the orbit's start node."""
    if not arcs:
        return []
    nxt = {a: b for (a, b), lit in arcs.items() if a != b and solver.BooleanValue(lit)}
    order, node = [], nxt.get(0)
    while node is not None and node != 0:
        order.append(node - 1)
        node = nxt.get(node)
    return order
