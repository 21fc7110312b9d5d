"""Exact reference: the m-SatCSP as a CP-SAT model (OR-Tools).

Per orbit, a circuit over {orbit start/end node} ∪ windows: an arc a -> b means "b right after a",
a window's self-loop means "not observed", the start node's self-loop means "empty orbit". Arc
literals enforce start precedence with setup time and carry the slew energy; memory and energy
budgets are linear in the window and arc literals; agile windows are start-variable domains.

The objective is exact: for each task, one boolean per subset of the orbits it has windows in
(exactly one is true, and "observed in orbit k" equals the sum of the subsets containing k), with
weight w_i (1 - prod_{k in S} (1 - p_ik)). A task with more than `max_subset_orbits` windows would
need too many subsets; it gets the concave over-estimate min(w_i, sum_k w_i p_ik [observed in k])
instead, so the model's optimum becomes an upper *bound* (status FEASIBLE, never OPTIMAL).

CP-SAT works in integers. Times are scaled by `time_scale` and rounded towards feasibility (start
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

from .instance import Instance
from .provenance import runtime_info
from .schedule import checked_document, realize


def _up(x: float, scale: float) -> int:
    v = x * scale
    r = round(v)
    return int(r) if abs(v - r) <= 1e-6 * max(1.0, abs(v)) else math.ceil(v)


def _down(x: float, scale: float) -> int:
    v = x * scale
    r = round(v)
    return int(r) if abs(v - r) <= 1e-6 * max(1.0, abs(v)) else math.floor(v)


@dataclass
class ExactResult:
    document: dict  # checked jaxsat.schedule.v1 document
    status: str  # OPTIMAL, FEASIBLE, INFEASIBLE, UNKNOWN, MODEL_INVALID
    value: float  # the checker's value of the schedule
    bound: float  # CP-SAT's best bound on the (possibly relaxed) objective
    seconds: float
    relaxed_tasks: list[int] = field(default_factory=list)


def solve_exact(
    inst: Instance,
    time_limit: float = 60.0,
    seed: int = 0,
    workers: int = 1,
    deterministic: bool = False,
    time_scale: float = 1000.0,
    value_scale: float = 1e6,
    max_subset_orbits: int = 10,
) -> ExactResult:
    from ortools.sat.python import cp_model

    model = cp_model.CpModel()
    chosen: dict[tuple[int, int], object] = {}
    arcs_of: list[dict[tuple[int, int], object]] = []
    for k, o in enumerate(inst.orbits):
        arcs_of.append(_orbit_circuit(model, o, k, time_scale, chosen))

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
    t0 = time.perf_counter()
    code = solver.Solve(model)
    seconds = time.perf_counter() - t0
    status = solver.StatusName(code)
    if relaxed and status == "OPTIMAL":
        status = "FEASIBLE"  # optimal for the relaxation only: its objective is a bound

    if code in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        windows = [_orbit_order(solver, arcs) for arcs in arcs_of]
        bound = solver.BestObjectiveBound() / value_scale
    else:
        windows = [[] for _ in inst.orbits]
        bound = float("nan")
    plan = realize(inst, windows)
    solver_info = {
        "name": "cp-sat",
        "status": status,
        "objective": solver.ObjectiveValue() / value_scale if code in (cp_model.OPTIMAL, cp_model.FEASIBLE) else None,
        "best_bound": bound,
        "relaxed_tasks": relaxed,
        "time_limit": time_limit,
        "deterministic_time": deterministic,
        "workers": workers,
        "seed": seed,
        "time_scale": time_scale,
        "value_scale": value_scale,
        "repaired": plan.repaired,
        "times": {"solve_seconds": seconds},
        **runtime_info(),
    }
    solver_info["versions"] = {**solver_info["versions"], "ortools": _ortools_version()}
    document, report = checked_document(inst, plan, solver_info)
    return ExactResult(document, status, report.value, bound, seconds, relaxed)


def _ortools_version() -> str:
    import ortools

    return ortools.__version__


def _orbit_circuit(model, o, k: int, scale: float, chosen: dict) -> dict:
    """Add orbit k's circuit, precedences and budgets; returns {(a, b): literal} (node 0 = start)."""
    w = o.num_windows
    if w == 0:
        return {}
    lo = [_up(o.start[j], scale) for j in range(w)]
    hi = [_down(o.latest_start[j], scale) for j in range(w)]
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
