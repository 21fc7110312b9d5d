"""Exact reference: the m-SatCSP as a CP-SAT or a MIP model (OR-Tools).

Three models of an orbit's feasible schedules, the same objective; "auto" picks the first that
applies to every orbit of the instance:

- "flow" (fixed windows): with no slack in any window an observation's start and finish are the
  window's, so "b may follow a" (a's end + setup <= b's start, the checker's float64 arithmetic) is
  a fixed arc and an orbit's schedule is a path through that acyclic arc graph: one unit of flow
  from the orbit's start to its end, through every observed window; slew energy on the arcs, memory
  and energy as knapsack rows. Without the budgets this is a network matrix, so the LP relaxation
  is the convex hull of the orbit's paths; with them it stays within a few tenths of a percent of
  the optimum on the 9-orbit sets (a 9-60 file: LP 278.11, optimum 277.19), where CP-SAT's bound on
  the same model stalls (433 after 60 s on 2 workers). So it is solved by SCIP, an LP-based branch
  and bound (bundled with OR-Tools, one thread), in floating point with the relative gap set to 0:
  OPTIMAL means SCIP closed the gap within its tolerances (feasibility 1e-6); the schedule's value
  is the checker's, and a solution the checker has to repair is never called OPTIMAL. Arc graphs
  with a cycle (zero-length windows within the tolerance of each other) are left to the others.
- "sets" (agile windows, small orbits): every window set an orbit can observe is enumerated in
  float64 with the checker's arithmetic (breadth-first by set size, Pareto-pruned on finish time
  and energy per (set, last window)); sets that some one-window extension keeps feasible are
  dropped, since adding an observation never lowers the objective. The model picks exactly one set
  per orbit (CP-SAT). This is each orbit's convex hull. Used when every orbit has at most
  `max_sets` such sets and the enumeration visits at most `max_states` states.
- "circuit" (any orbit): per orbit, a CP-SAT circuit over {orbit start/end node} ∪ windows: an arc
  a -> b means "b right after a", a window's self-loop means "not observed", the start node's
  self-loop means "empty orbit". Arc literals enforce start precedence with setup time and carry
  the slew energy; memory and energy budgets are linear in the window and arc literals; agile
  windows are start-variable domains.

The objective is exact: for each task, one boolean per subset of the orbits it has windows in
(exactly one is true, and "observed in orbit k" equals the sum of the subsets containing k), with
weight w_i (1 - prod_{k in S} (1 - p_ik)). A task with more than `max_subset_orbits` windows would
need too many subsets; it gets the concave over-estimate min(w_i, sum_k w_i p_ik [observed in k])
instead, so the model's optimum becomes an upper *bound* (status FEASIBLE, never OPTIMAL).

CP-SAT works in integers, and the scales come from the data. In the circuit model each orbit's
times (orbit-local starts, durations, setups), its memory and its energy quantities each get the
smallest power of ten (1 .. 1e9, keeping every scaled number <= 2^50) at which all of them are
integers (a value within 1e-6 of an integer, or within its float64 noise, is that integer: 0.1 s
at scale 10 is 1). Then the integer orbit model is the float one, within the checker's
tolerances. Where no such scale exists (0.1234567891 s), numbers are rounded towards feasibility
(start domains inward, durations, setups and needs up, capacities down) at the finest scale up to
1e6: every solution is still feasible, but the model is a restriction, so its optimum is neither
called OPTIMAL nor reported as a bound (`rounded_orbits` in the solver block says which). A budget
that the orbit's windows cannot exhaust is left out. Objective weights are integers in units of
the largest profit / U, U = min(1e12, 2^52 / (tasks + 1)), so that 1e-8 and 4e12 profits are
modelled alike; the rounding moves the objective by at most half a unit per term, and that is
added to CP-SAT's bound before it is reported.

OPTIMAL is reported only as a proof about the float64 problem: the model is exact (no relaxed
task, no rounded orbit), the checker did not have to repair the solution, and the checker's value
reaches the reported bound within 1e-6 of the largest profit. Otherwise the status says FEASIBLE
and `not_optimal_because` says why. A model the solver rejects (MODEL_INVALID) is an error.

Reproducibility: CP-SAT's `random_seed` is set. With one worker (the default) a solve that ends
before its limit (OPTIMAL, or proven infeasible) is reproducible; a solve stopped by a wall-clock
limit may stop at a different point. With `deterministic=True` the limit counts CP-SAT's
deterministic time instead, and `workers` > 1 are interleaved (`interleave_search`: they take
turns on one thread), so the same seed and inputs give the same schedule (here 60 deterministic
units took 180-210 wall seconds on 9-20). Under a wall-clock limit `workers` > 1 run side by side
(CP-SAT's parallel search, several times faster than interleaving them): the proven value is
reproducible, but among optima of equal value the schedule is whichever worker found it.
SCIP is deterministic given its seed (`randomization/randomseedshift`) but has no deterministic
time limit: "auto" with `deterministic` skips the flow model. With `workers` > 1 the flow model
runs that many processes and takes the first proof: SCIP with seeds seed, seed + 1, ..., and with
"auto", where every orbit enumerates (at most PORTFOLIO_SETS window sets in all), CP-SAT on the
sets model in the last one (on 9-40 each proves files the other does not within 60 s). The proven
value is reproducible, but among optima of equal value the schedule is whichever run finished
first. SCIP's limit is `time_limit` less each process' model building; starting the processes
(about 1.5 s of imports) comes on top.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ..check import document_windows, expected_value
from ..errors import InstanceError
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


def _snap_width(noise: float, scale: float) -> float:
    """The snap width at `scale` of quantities carrying `noise` (in their own units)."""
    return max(_SNAP, noise * scale)


def _time_noise(o) -> float:
    """The float64 noise of `o`'s orbit-local times and durations, in seconds: t - origin and
    end - start carry the spacing of the absolute times (epoch seconds: 2.4e-7 s)."""
    if not o.num_windows:
        return 0.0
    return 4.0 * float(np.spacing(max(np.abs(o.start).max(), np.abs(o.end).max())))


@dataclass
class ExactResult:
    document: dict  # checked jaxsat.schedule.v1 document
    status: str  # OPTIMAL, FEASIBLE, INFEASIBLE, UNKNOWN, MODEL_INVALID
    value: float  # the checker's value of the schedule
    bound: float  # CP-SAT's best bound on the (possibly relaxed) objective, with or without a solution; NaN where none
    seconds: float
    relaxed_tasks: list[int] = field(default_factory=list)
    model: str = "circuit"  # which orbit model was used: "sets" or "circuit"
    not_optimal_because: str | None = None  # why the solver's OPTIMAL is not a proof, where it is not

    @property
    def windows(self) -> list[list[int]] | None:
        """Per orbit the schedule's window sequence, or None where the solver found no solution."""
        return document_windows(self.document) if self.status in ("OPTIMAL", "FEASIBLE") else None

    def lines(self, name: str, time_limit: float, lagrangian: dict | None = None) -> list[str]:
        """What `jaxsat exact` prints about the result (`lagrangian`: the bound printed beside)."""
        note = f" (relaxed objective for {len(self.relaxed_tasks)} tasks: bound only)" if self.relaxed_tasks else ""
        if self.status == "UNKNOWN":
            note += f"; no solution within {time_limit:g} s: the schedule written is empty"
        if self.not_optimal_because:
            note += f"; the solver's OPTIMAL is not a proof: {self.not_optimal_because}"
        bound = _number(self.bound) if self.bound == self.bound else "none"
        solver = "SCIP" if self.model == "flow" else "CP-SAT"
        beside = f", Lagrangian bound {_number(lagrangian['value'])}" if lagrangian else ""
        return [f"{name}: status {self.status}, value {_number(self.value)}, best bound {bound}{beside}, {self.seconds:.2f} s, "
                f"{self.model} model ({solver}){note}"]


def _number(v: float) -> str:
    """Six decimals, or six significant digits for values too small to show that way (1e-8 profits)."""
    return f"{v:.6f}" if v == 0 or abs(v) >= 1e-3 else f"{v:.6g}"


def solve_exact(
    inst: Instance,
    time_limit: float = 60.0,
    seed: int = 0,
    workers: int = 1,
    deterministic: bool = False,
    max_subset_orbits: int = 10,
    model_kind: str = "auto",
    max_sets: int = 20_000,
    hint: list[list[int]] | None = None,
    details: dict | None = None,
    window_sets: list[list[tuple[int, ...]]] | None = None,
    limit_includes_build: bool = False,
) -> ExactResult:
    """Solve `inst`; `model_kind` is "auto" (flow where every orbit has fixed windows, else sets
    where every orbit enumerates within `max_sets`, else circuit), "sets" or "flow" (an error if it
    does not apply) or "circuit". `hint`: a feasible schedule's window sequences per orbit (e.g.
    greedy's), given to the solver as its first solution to try. `details`: extra fields for the
    schedule's solver block (the CLI's Lagrangian bound). `window_sets`: every orbit's
    `orbit_window_sets`, already enumerated (bound/proof.py): the sets model on them, whatever
    `model_kind` says. `limit_includes_build`: a wall-clock `time_limit` counts the model's
    building too (CP-SAT gets what is left; the proofs' shares, where building a 100,000-set model
    takes 1-2 s), else CP-SAT gets all of it.

    With `deterministic`, "auto" never picks flow: SCIP has no deterministic time limit, so a flow
    solve stopped by its limit is not reproducible (one that finishes is)."""
    if model_kind not in EXACT_MODELS:
        raise ValueError(f"model_kind must be one of {', '.join(EXACT_MODELS)}, got {model_kind!r}")
    t_build = time.perf_counter()
    if window_sets is not None:  # the sets model, whatever `model_kind` says
        return _solve_cpsat(inst, window_sets, time_limit, seed, workers, deterministic, max_subset_orbits, hint, t_build,
                            details or {}, limit_includes_build)
    if model_kind == "flow" and deterministic:
        raise ValueError("the flow model (SCIP) has no deterministic time limit; use sets or circuit")
    if model_kind == "flow" or (model_kind == "auto" and not deterministic):
        arcs = [flow_arcs(o) for o in inst.orbits]
        if all(a is not None for a in arcs):
            # "auto" with 2 or more workers: one of them runs the sets model where the orbits
            # enumerate (on 9-40, CP-SAT there and SCIP here each prove files the other does not
            # within 60 s); its enumeration's seconds come out of the limit
            e0 = time.perf_counter()
            sets = instance_window_sets(inst, PORTFOLIO_SETS) if model_kind == "auto" and workers > 1 else None
            return _solve_flow(inst, arcs, max(0.0, time_limit - (time.perf_counter() - e0)), seed, workers, max_subset_orbits, hint,
                               t_build, details or {}, sets)
        if model_kind == "flow":
            raise ValueError(f"{inst.name}: the flow model needs fixed windows (no slack) in every orbit; use the circuit model")
    if model_kind in ("auto", "sets"):
        window_sets = []
        for o in inst.orbits:  # stop at the first orbit too dense to enumerate
            window_sets.append(orbit_window_sets(o, max_sets))
            if window_sets[-1] is None:
                break
        if window_sets[-1:] == [None]:
            if model_kind == "sets":
                raise ValueError(f"{inst.name}: an orbit has more than {max_sets} window sets; use the circuit model")
            window_sets = None
    return _solve_cpsat(inst, window_sets, time_limit, seed, workers, deterministic, max_subset_orbits, hint, t_build,
                        details or {}, limit_includes_build)


EXACT_MODELS = ("auto", "sets", "flow", "circuit")


def _task_terms(inst: Instance, observed: Iterable[tuple[int, int]], max_subset_orbits: int):
    """Per task with windows, in task order: (task, its windows [(orbit, window)], the gain
    w_i (1 - prod_S (1 - p)) of every subset S of them, or None where there are more than
    `max_subset_orbits` windows: the objective relaxes that task, see the module doc)."""
    windows_of_task: dict[int, list[tuple[int, int]]] = {}
    for k, j in observed:
        windows_of_task.setdefault(int(inst.orbits[k].task[j]), []).append((k, j))
    for i, windows in sorted(windows_of_task.items()):
        w = float(inst.profit[i])
        p = [float(inst.orbits[k].p[j]) for k, j in windows]
        if len(windows) > max_subset_orbits:
            yield i, windows, None
            continue
        subsets = [
            (subset, w * (1.0 - float(np.prod([1.0 - p[s] for s in subset]))))
            for r in range(len(windows) + 1)
            for subset in itertools.combinations(range(len(windows)), r)
        ]
        yield i, windows, subsets


def _solve_cpsat(inst, window_sets, time_limit, seed, workers, deterministic, max_subset_orbits, hint, t_build,
                 extra: dict, limit_includes_build: bool = False) -> ExactResult:
    """The sets model (`window_sets` given) or the circuit model, solved by CP-SAT."""
    from ortools.sat.python import cp_model

    used_model = "circuit" if window_sets is None else "sets"
    model = cp_model.CpModel()
    chosen: dict[tuple[int, int], object] = {}
    arcs_of: list[dict[tuple[int, int], object]] = []
    picks_of: list[list[tuple[tuple[int, ...], object]]] = []
    scales: list[dict] = []
    for k, o in enumerate(inst.orbits):
        if window_sets is None:
            arcs, orbit_scales = _orbit_circuit(model, o, k, chosen)
            arcs_of.append(arcs)
            scales.append(orbit_scales)
        else:
            picks_of.append(_orbit_sets(model, window_sets[k], k, o.num_windows, chosen))
    rounded = [k for k, s in enumerate(scales) if not s["exact"]]
    value_scale = _value_scale(inst)
    rounding = 0.0  # the most the integer weights can move the objective, in scaled units

    objective = []
    relaxed: list[int] = []
    for i, windows, subsets in _task_terms(inst, chosen, max_subset_orbits):
        if subsets is not None:
            ys = []
            for subset, gain in subsets:
                y = model.NewBoolVar(f"y_{i}_{'_'.join(map(str, subset))}")
                ys.append((subset, y))
                objective.append((round(gain * value_scale), y))
            model.AddExactlyOne(y for _, y in ys)
            rounding += 0.5  # one subset's weight counts
            for n, kj in enumerate(windows):
                model.Add(chosen[kj] == sum(y for subset, y in ys if n in subset))
        else:
            relaxed.append(i)
            w = float(inst.profit[i])
            z = model.NewIntVar(0, round(w * value_scale), f"z_{i}")
            model.Add(z <= sum(round(w * float(inst.orbits[k].p[j]) * value_scale) * chosen[(k, j)] for k, j in windows))
            objective.append((1, z))
            rounding += 0.5 * len(windows)
    model.Maximize(sum(c * v for c, v in objective))
    if hint is not None:
        if window_sets is None:
            for arcs, seq in zip(arcs_of, hint):
                _hint_circuit(model, arcs, seq)
        else:
            for picks, seq in zip(picks_of, hint):
                _hint_sets(model, picks, seq)

    invalid = model.validate()
    if invalid:
        raise ExactModelError(inst.source, f"{used_model} model", f"CP-SAT rejects the model (MODEL_INVALID): {invalid}")
    solver = cp_model.CpSolver()
    params = solver.parameters
    params.random_seed = solver_seed(seed)
    params.num_workers = workers
    # Interleaved workers take turns on one thread: reproducible wherever the search stops, so the
    # deterministic limit keeps them. Under a wall-clock limit a stop is not reproducible anyway, and
    # CP-SAT's own parallel workers search side by side: the ten 9-30 files (sets model) are proven
    # in 19.4 s in all against 92.4 s interleaved (one worker: 16.7 s), and ONERA-50's circuit model
    # reaches 16.39 in 20 s where one worker finds nothing in 60 s (docs/RESULTS.md, "The exact
    # reference").
    interleave = workers > 1 and deterministic
    params.interleave_search = interleave
    if window_sets is not None:
        # CP-SAT's presolve cost the sets model more than it saved: off, the 9-20 files were proven
        # in 0.1-0.7 s instead of 0.3-3.1 s (one file not within 3 s), the 9-30 files in 1.0-5.4 s
        # where 2 of 10 were within 10 s (1 worker; docs/RESULTS.md, "Proofs of small instances").
        # Without presolve the hint is also kept as given.
        params.cp_model_presolve = False
    if deterministic:
        params.max_deterministic_time = time_limit
    else:
        params.max_time_in_seconds = max(0.0, time_limit - (time.perf_counter() - t_build)) if limit_includes_build else time_limit
    build_seconds = time.perf_counter() - t_build
    t0 = time.perf_counter()
    code = solver.Solve(model)
    seconds = time.perf_counter() - t0
    status = solver.StatusName(code)
    if status == "MODEL_INVALID":
        raise ExactModelError(inst.source, f"{used_model} model", "CP-SAT rejects the model (MODEL_INVALID)")

    solved = code in (cp_model.OPTIMAL, cp_model.FEASIBLE)
    if solved:
        if window_sets is None:
            windows = [_orbit_order(solver, arcs) for arcs in arcs_of]
        else:
            windows = [next(list(seq) for seq, lit in picks if solver.BooleanValue(lit)) for picks in picks_of]
    else:
        windows = [[] for _ in inst.orbits]
    # A bound on the float objective: the integer model's, plus what rounding the weights can hide.
    # CP-SAT's bound holds without a solution too, once it has loaded the model (UNKNOWN: on
    # 9-40_s0_07, stopped at its share without taking its hint, it had bounded the optimum to
    # 1e-10, where the Lagrangian bound is 0.26 % above it). Stopped before that (a limit spent on
    # building the model) it reports 0, no bound at all: no booleans loaded, no bound kept.
    loaded = solved or solver.ResponseProto().num_booleans > 0
    bound = (solver.BestObjectiveBound() + rounding) / value_scale if loaded and not rounded else float("nan")
    if not np.isfinite(bound):
        bound = float("nan")
    plan = realize(inst, windows)
    status, why = _certify(inst, plan, status, bound, relaxed, rounded)
    details = {
        "model": used_model,
        "window_sets": sum(len(ws) for ws in window_sets) if window_sets is not None else None,
        "status": status,
        "not_optimal_because": why,
        "objective": solver.ObjectiveValue() / value_scale if solved else None,
        "best_bound": bound if np.isfinite(bound) else None,  # strict JSON: no NaN
        "relaxed_tasks": relaxed,
        "rounded_orbits": rounded,
        "time_limit": time_limit,
        "deterministic_time": deterministic,
        "workers": workers,
        "interleave_search": interleave,  # the workers take turns (deterministic limit) or run side by side
        "solver_seed": solver_seed(seed),
        "value_scale": value_scale,
        "orbit_scales": scales or None,
        **extra,
    }
    return _result(inst, plan, "cp-sat", status, bound, seconds, build_seconds, seed, relaxed, used_model, details)


class ExactModelError(InstanceError):
    """The solver rejected the model built from an instance (MODEL_INVALID): exit 2, nothing written."""


def solver_seed(seed: int) -> int:
    """The seed given to CP-SAT (`random_seed`) and SCIP (`randomseedshift`): both take 0..2^31-1,
    jaxsat's seeds go to 2^32-1."""
    return seed % 2**31


def _value_scale(inst: Instance) -> float:
    """Objective units per unit of profit: the largest profit is U units, U = min(1e12, 2^52 / (n + 1)),
    so the objective's integers stay below 2^52 whatever the profits' magnitude."""
    top = float(np.max(inst.profit, initial=0.0))
    return min(1e12, 2.0**52 / (inst.num_tasks + 1)) / top if top > 0 else 1.0


def _certify(inst: Instance, plan, status: str, bound: float, relaxed: list[int], rounded: list[int]) -> tuple[str, str | None]:
    """(status, why it is not OPTIMAL): the solver's OPTIMAL stands only as a proof about the float64
    problem (module doc)."""
    if status != "OPTIMAL":
        return status, None
    value = expected_value(inst, plan.windows)
    tol = 1e-6 * max(abs(value), float(np.max(inst.profit, initial=0.0)))
    why = ("the objective of some tasks is relaxed" if relaxed
           else "times or budgets were rounded: the model is a restriction" if rounded
           else "the checker had to repair the solution" if plan.repaired
           else f"the checked value {value!r} is below the bound {bound!r}" if not value >= bound - tol
           else None)
    return ("FEASIBLE", why) if why else ("OPTIMAL", None)


def _result(inst, plan, name, status, bound, seconds, build_seconds, seed, relaxed, used_model, details) -> ExactResult:
    """The checked schedule of `plan` (the solution realised in float64) with the solver block, as an ExactResult."""
    info = SolverInfo(
        name=name,
        variant=name,
        winner=name,
        seed=seed,
        repaired=plan.repaired,
        times={"solve_seconds": seconds, "build_seconds": build_seconds},
        details=details,
        versions={"ortools": _ortools_version()},
    )
    document, report = checked_document(inst, plan, info.as_dict())
    return ExactResult(document, status, report.value, bound, seconds, relaxed, used_model, details.get("not_optimal_because"))


def flow_arcs(o) -> list[tuple[int, int]] | None:
    """Every (a, b) such that window b may be observed right after window a, for an orbit whose
    windows are all fixed; None when a window has slack, or when the arcs close a cycle (only
    zero-length windows within the tolerance of each other can), since a flow would then allow a
    loop apart from the orbit's path.

    The arithmetic is `schedule.realize_orbit`'s: a fixed window is observed at its start, so it is
    ready at (start - origin) + duration whatever came before it."""
    if np.any(o.latest_start != o.start):
        return None
    start = o.start - o.origin
    ready = start + o.duration
    follows = np.maximum(start[None, :], ready[:, None] + o.setup_time) <= (o.latest_start - o.origin)[None, :] + TIME_TOL
    np.fill_diagonal(follows, False)
    indegree = follows.sum(axis=0)
    free = [j for j in range(o.num_windows) if indegree[j] == 0]
    seen = 0
    while free:  # Kahn's order: every window is reached iff there is no cycle
        a = free.pop()
        seen += 1
        for b in np.flatnonzero(follows[a]):
            indegree[b] -= 1
            if indegree[b] == 0:
                free.append(int(b))
    if seen < o.num_windows:
        return None
    return [(int(a), int(b)) for a, b in zip(*np.nonzero(follows))]


def _solve_flow(inst, arcs_of, time_limit, seed, workers, max_subset_orbits, hint, t_build, extra: dict,
                window_sets=None) -> ExactResult:
    """The flow model (module doc), solved by SCIP through OR-Tools' linear solver wrapper; with
    `workers` > 1, a portfolio: that many runs in their own processes, SCIP with seeds seed,
    seed + 1, ... and, given `window_sets`, CP-SAT on the sets model in the last one; the first to
    prove the optimum wins; otherwise the best solution found and the lowest bound (every run's
    bound is valid)."""
    build_seconds = time.perf_counter() - t_build
    t0 = time.perf_counter()
    args = (inst, arcs_of, time_limit, max_subset_orbits, hint)
    jobs = [("flow", seed + r) for r in range(workers - (window_sets is not None))] + [("sets", seed)] * (window_sets is not None)
    runs = [_flow_run(*args, seed)] if len(jobs) == 1 else _portfolio(args, jobs, time_limit, window_sets, extra)
    seconds = time.perf_counter() - t0
    portfolio = [{"model": r["model"], "seed": r["seed"], "status": r["status"]} for r in runs] if len(jobs) > 1 else None
    proved = [r for r in runs if r["status"] == "OPTIMAL"]
    if proved and proved[0]["model"] == "sets":  # certified in its process (_solve_cpsat)
        won = proved[0]["result"]
        # its solve seconds are the portfolio's wall time, as a flow winner's are; CP-SAT's own beside them
        times = {**won.document["solver"]["times"], "solve_seconds": seconds,
                 "cp_sat_seconds": won.document["solver"]["times"]["solve_seconds"]}
        block = {**won.document["solver"], "workers": workers, "portfolio": portfolio, "times": times}
        return dataclasses.replace(won, document={**won.document, "solver": block}, seconds=seconds)
    solved = [r for r in runs if r["windows"] is not None]
    best = proved[0] if proved else max(solved, key=lambda r: r["objective"]) if solved else runs[0]
    status = best["status"]
    bounds = [r["bound"] for r in runs if np.isfinite(r["bound"])]  # every run's bound holds, solution or not
    bound = best["bound"] if proved else min(bounds) if bounds else float("nan")
    windows = best["windows"] if best["windows"] is not None else [[] for _ in inst.orbits]
    relaxed = best["relaxed"]
    plan = realize(inst, windows)
    if status in ("MODEL_INVALID", "ABNORMAL"):
        raise ExactModelError(inst.source, "flow model", f"SCIP rejects the model ({status})")
    status, why = _certify(inst, plan, status, bound, relaxed, [])
    details = {
        "model": "flow",
        "arcs": sum(len(a) for a in arcs_of),
        "status": status,
        "not_optimal_because": why,
        "solver_seed": solver_seed(best["seed"]),
        "objective": best["objective"],
        "best_bound": bound if np.isfinite(bound) else None,
        "relaxed_tasks": relaxed,
        "time_limit": time_limit,
        "deterministic_time": False,
        "workers": workers,  # SCIP runs one thread per run: `workers` runs side by side
        "portfolio": portfolio,  # each run's model, seed and status (None: one run)
        "winning_model": best["model"],
        "winning_seed": best["seed"],
        "mip_solver": best["version"],
        "relative_gap_limit": 0.0,
        **extra,
    }
    return _result(inst, plan, "scip", status, bound, seconds, build_seconds, seed, relaxed, "flow", details)


def _portfolio(args: tuple, jobs: list[tuple[str, int]], time_limit: float, window_sets=None, extra=None) -> list[dict]:
    """Every (model, seed) of `jobs` in a spawned process (SCIP and this CP-SAT run are one thread
    each, and a fork would copy a started JAX runtime): `_flow_run(*args, seed)` for "flow",
    `_sets_run` for "sets"; returns as soon as one proves the optimum (the others are stopped),
    else when all are done. A run lost without an answer counts as UNKNOWN."""
    import multiprocessing as mp
    import queue

    ctx = mp.get_context("spawn")
    answers = ctx.Queue()
    procs = [ctx.Process(target=_portfolio_process, args=(answers, n, model, args, seed, window_sets, extra), daemon=True)
             for n, (model, seed) in enumerate(jobs)]
    for p in procs:
        p.start()
    runs: list[dict] = []
    deadline = time.perf_counter() + time_limit + 60.0  # start-up and model building on top of the solvers' limit
    try:
        while len(runs) < len(procs) and not any(r["status"] == "OPTIMAL" for r in runs):
            try:
                runs.append(answers.get(timeout=max(0.1, min(1.0, deadline - time.perf_counter()))))
            except queue.Empty:
                if time.perf_counter() > deadline or not any(p.is_alive() for p in procs) and answers.empty():
                    break
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
    lost = [n for n in range(len(jobs)) if n not in {r["job"] for r in runs}]
    runs += [{"job": n, "model": jobs[n][0], "seed": jobs[n][1], "status": "UNKNOWN", "windows": None, "bound": float("nan"),
              "objective": None, "relaxed": [], "version": ""} for n in lost]
    return sorted(runs, key=lambda r: (r["status"] != "OPTIMAL", r["job"]))


def _portfolio_process(answers, n: int, model: str, args: tuple, seed: int, window_sets, extra) -> None:
    run = _flow_run(*args, seed) if model == "flow" else _sets_run(args, seed, window_sets, extra)
    answers.put({**run, "job": n})


def _sets_run(args: tuple, seed: int, window_sets, extra) -> dict:
    """The sets model on one CP-SAT worker, as a portfolio run (`result`: its checked ExactResult,
    status certified)."""
    inst, _, time_limit, max_subset_orbits, hint = args
    r = _solve_cpsat(inst, window_sets, time_limit, seed, 1, False, max_subset_orbits, hint, time.perf_counter(), extra or {})
    return {"model": "sets", "seed": seed, "status": r.status, "result": r, "relaxed": r.relaxed_tasks, "windows": r.windows,
            "bound": r.bound, "objective": r.value if r.windows is not None else None, "version": f"CP-SAT {_ortools_version()}"}


def _flow_run(inst, arcs_of, time_limit, max_subset_orbits, hint, seed) -> dict:
    """Build the flow model and solve it once with SCIP: {seed, status, windows (None without a
    solution), bound, objective, relaxed (tasks), version}."""
    from ortools.linear_solver import pywraplp

    t_build = time.perf_counter()
    solver = pywraplp.Solver.CreateSolver("SCIP")
    x: dict[tuple[int, int], object] = {}
    paths = []  # per orbit: (first [W], arc literals {(a, b): var}, last [W], empty)
    for k, (o, arcs) in enumerate(zip(inst.orbits, arcs_of)):
        w = o.num_windows
        for j in range(w):
            x[(k, j)] = solver.BoolVar(f"x_{k}_{j}")
        lits = {(a, b): solver.BoolVar(f"arc_{k}_{a}_{b}") for a, b in arcs}
        first = [solver.BoolVar(f"first_{k}_{j}") for j in range(w)]
        last = [solver.BoolVar(f"last_{k}_{j}") for j in range(w)]
        empty = solver.BoolVar(f"empty_{k}")
        into: list[list] = [[] for _ in range(w)]
        out: list[list] = [[] for _ in range(w)]
        for (a, b), lit in lits.items():
            out[a].append(lit)
            into[b].append(lit)
        solver.Add(solver.Sum(first) + empty == 1)
        solver.Add(solver.Sum(last) + empty == 1)
        for j in range(w):
            solver.Add(solver.Sum(into[j]) + first[j] == x[(k, j)])
            solver.Add(solver.Sum(out[j]) + last[j] == x[(k, j)])
        need = o.duration * o.memory_rate
        solver.Add(solver.Sum([float(need[j]) * x[(k, j)] for j in range(w)])
                   <= o.memory_capacity + budget_tolerance(o.memory_capacity))
        energy = o.duration * o.energy_rate
        solver.Add(solver.Sum([float(energy[j]) * x[(k, j)] for j in range(w)]
                              + [float(o.slew_energy[a, b]) * lit for (a, b), lit in lits.items()])
                   <= o.energy_capacity + budget_tolerance(o.energy_capacity))
        paths.append((first, lits, last, empty))

    # The objective in units of the largest profit: SCIP's tolerances are absolute (1e-9 on the
    # objective, 1e-6 on rows), so profits of 1e-8 or 1e12 would otherwise vanish in them or swamp them.
    unit = float(np.max(inst.profit)) if inst.num_tasks and np.max(inst.profit) > 0 else 1.0
    objective = []
    relaxed: list[int] = []
    hinted = set() if hint is None else {(k, j) for k, seq in enumerate(hint) for j in seq}
    hint_vars, hint_values = [], []
    for i, windows, subsets in _task_terms(inst, x, max_subset_orbits):
        if subsets is None:
            relaxed.append(i)
            w = float(inst.profit[i])
            z = solver.NumVar(0.0, w / unit, f"z_{i}")
            solver.Add(z <= solver.Sum([w / unit * float(inst.orbits[k].p[j]) * x[(k, j)] for k, j in windows]))
            objective.append(z)
            continue
        # Continuous: once the x are 0/1 the one subset whose members are the observed windows is the
        # only solution, so the y need no branching.
        ys = [(subset, solver.NumVar(0.0, 1.0, f"y_{i}_{'_'.join(map(str, subset))}")) for subset, _ in subsets]
        solver.Add(solver.Sum([y for _, y in ys]) == 1)
        for n, kj in enumerate(windows):
            solver.Add(solver.Sum([y for subset, y in ys if n in subset]) == x[kj])
        objective.extend(gain / unit * y for (_, gain), (_, y) in zip(subsets, ys))
        if hint is not None:
            on = tuple(n for n, kj in enumerate(windows) if kj in hinted)
            hint_vars += [y for _, y in ys]
            hint_values += [float(subset == on) for subset, _ in ys]
    solver.Maximize(solver.Sum(objective))
    if hint is not None:
        for k, ((first, lits, last, empty), seq) in enumerate(zip(paths, hint)):
            steps = set(zip(seq, seq[1:]))
            hint_vars += [x[(k, j)] for j in range(len(first))] + first + last + [empty] + list(lits.values())
            hint_values += ([float(j in seq) for j in range(len(first))] + [float(bool(seq) and seq[0] == j) for j in range(len(first))]
                            + [float(bool(seq) and seq[-1] == j) for j in range(len(first))] + [float(not seq)]
                            + [float(key in steps) for key in lits])
        solver.SetHint(hint_vars, hint_values)

    solver.SetSolverSpecificParametersAsString(f"randomization/randomseedshift = {solver_seed(seed)}\n")
    solver.SetTimeLimit(max(1, int((time_limit - (time.perf_counter() - t_build)) * 1000)))
    params = pywraplp.MPSolverParameters()
    params.SetDoubleParam(pywraplp.MPSolverParameters.RELATIVE_MIP_GAP, 0.0)  # the wrapper's default is 1e-4
    code = solver.Solve(params)
    solved = code in (pywraplp.Solver.OPTIMAL, pywraplp.Solver.FEASIBLE)
    return {"model": "flow", "seed": seed, "status": _MIP_STATUS.get(code, "UNKNOWN"), "windows": [_flow_order(path) for path in paths] if solved else None,
            "bound": unit * float(solver.Objective().BestBound()) if solved else float("nan"),
            "objective": unit * float(solver.Objective().Value()) if solved else None, "relaxed": relaxed,
            "version": solver.SolverVersion()}


def _flow_order(path) -> list[int]:
    """Window indices along the orbit's unit of flow."""
    first, lits, _, _ = path
    nxt = {a: b for (a, b), lit in lits.items() if lit.solution_value() > 0.5}
    node = next((j for j, lit in enumerate(first) if lit.solution_value() > 0.5), None)
    order = []
    while node is not None and len(order) <= len(first):
        order.append(node)
        node = nxt.get(node)
    return order


_MIP_STATUS = {0: "OPTIMAL", 1: "FEASIBLE", 2: "INFEASIBLE", 3: "UNBOUNDED", 4: "ABNORMAL", 5: "MODEL_INVALID", 6: "UNKNOWN"}


def _ortools_version() -> str:
    import ortools

    return ortools.__version__


# The enumeration may do this much work (states kept x the orbit's windows: 0.1-0.2 s per million
# on 9-30, 0.06-0.1 s on 9-40) per window set allowed, over all orbits: the default 150,000 sets
# allow 30 million, ~2 s, and a dense instance is turned down within that (9-50, 9-60: 0.6-2.1 s).
# The 9-20 files took 19-64 thousand, the 9-30 files 0.21-1.6 million, the 9-40 files 3-23
# million (with no cap on the sets). At 100 two 9-40 files (95 and 137 thousand sets, proven in
# 12-15 s) were turned down for their work, not their sets.
WORK_PER_SET = 200
# A task with more windows than this has no exact objective in the model (`max_subset_orbits`:
# one boolean per subset of them): such an instance cannot be proven, and is not tried.
MAX_TASK_WINDOWS = 10


def instance_window_sets(inst: Instance, max_sets: int, deadline: float | None = None) -> list[list[tuple[int, ...]]] | None:
    """Every orbit's `orbit_window_sets`, or None where the instance is not for the sets model:
    more than `max_sets` sets in all, more than WORK_PER_SET x `max_sets` steps of enumeration,
    past `deadline`, or a task with more than MAX_TASK_WINDOWS windows. Orbits with the most
    windows go first, so a dense instance is turned down at its densest orbit (the proofs of
    bound/proof.py and the flow model's portfolio use it)."""
    if max_sets <= 0:
        return None
    tasks = np.concatenate([o.task for o in inst.orbits] + [np.zeros(0, np.int64)])
    if tasks.size and np.bincount(tasks).max() > MAX_TASK_WINDOWS:
        return None
    found: list = [None] * len(inst.orbits)
    total, work = 0, WORK_PER_SET * max_sets
    for k in sorted(range(len(inst.orbits)), key=lambda k: -inst.orbits[k].num_windows):
        o, stats = inst.orbits[k], {}
        sets = orbit_window_sets(o, max_sets - total, work // max(1, o.num_windows), deadline, stats)
        if sets is None:
            return None
        found[k] = sets
        total += len(sets)
        work -= stats["states"] * max(1, o.num_windows)
    return found


# The most window sets the flow model's portfolio gives its CP-SAT run (solve's --proof-sets default).
PORTFOLIO_SETS = 150_000


def orbit_window_sets(o, max_sets: int, max_states: int | None = None, deadline: float | None = None,
                      stats: dict | None = None) -> list[tuple[int, ...]] | None:
    """A feasible order of every window set of orbit `o` that no single extra window keeps feasible
    (a superset of the maximal feasible sets; the empty set when nothing fits), or None when there
    are more than `max_sets` of them, the search keeps more than `max_states` (default 5 x
    `max_sets`) states, one set size extends to more than `_CHILDREN_PER_STATE` x `max_states`
    sequences (a memory guard), or `time.perf_counter()` passes `deadline` (checked every chunk).
    `stats`, where given, receives the states kept ("states").

    Breadth-first by set size: a state is (set, last window, finish time, memory, energy) with its
    order; each size's states are Pareto-pruned per (set, last window) on (finish, energy), which
    keeps every set that has a feasible order (a pruned state's extensions fit the state that
    prunes it), then every state is extended by every window at once. A set of size L is dropped
    where a set of size L + 1 holds it plus one window. The arithmetic is
    `schedule.realize_orbit`'s: earliest starts in float64, the checker's tolerance. (It replaced
    a depth-first loop over single states, 6-12x slower on 9-30 and 9-40 for the same sets.)"""
    w = o.num_windows
    dur = o.duration
    memory_need = o.memory_rate * dur
    energy_need = o.energy_rate * dur
    memory_cap = o.memory_capacity + budget_tolerance(o.memory_capacity)
    energy_cap = o.energy_capacity + budget_tolerance(o.energy_capacity)
    start = o.start - o.origin  # orbit-local times (numerics.py)
    latest_start = o.latest_start - o.origin
    latest = latest_start + TIME_TOL
    cap = 5 * max_sets if max_states is None else max_states
    chunk_rows = max(1, _CHUNK // max(1, w))
    bits = _MaskBits(w)
    first = np.flatnonzero((memory_need <= memory_cap) & (energy_need <= energy_cap) & (start <= latest))
    level = _Level(first[:, None], first, start[first] + dur[first], memory_need[first], energy_need[first],
                   bits.toggle(np.zeros((len(first), bits.words), np.uint64), first))
    kept: list[tuple[int, ...]] = [] if len(first) else [()]
    smaller = None  # the previous size's distinct sets: (words [U, K], one order each [U, L - 1])
    states = 0
    if stats is not None:
        stats["states"] = 0
    while len(level.last):
        level = level.pareto(w)
        states += len(level.last)
        if stats is not None:
            stats["states"] = states
        if states > cap or (deadline is not None and time.perf_counter() > deadline):
            return None
        sets = level.distinct_sets()
        if smaller is not None:
            kept += bits.not_extended(smaller, *sets)
            if len(kept) > max_sets:
                return None
        smaller = sets
        # every state extended by every window at once, in row chunks that bound the matrices' size
        parts = []
        for lo in range(0, len(level.last), chunk_rows):
            rows = slice(lo, lo + chunk_rows)
            seq, last = level.seq[rows], level.last[rows]
            mem2 = level.memory[rows, None] + memory_need[None, :]
            e2 = level.energy[rows, None] + energy_need[None, :] + o.slew_energy[last]
            earliest = np.maximum(start[None, :], level.ready[rows, None] + o.setup_time[last])
            fits = (mem2 <= memory_cap) & (e2 <= energy_cap) & (earliest <= latest[None, :])
            fits[np.arange(len(last))[:, None], seq] = False
            s, j = np.nonzero(fits)
            parts.append((s + lo, j, np.minimum(earliest[s, j], latest_start[j]) + dur[j], mem2[s, j], e2[s, j]))
            if sum(len(p[1]) for p in parts) > _CHILDREN_PER_STATE * cap or (
                    deadline is not None and time.perf_counter() > deadline):
                return None
        s, j, finish, mem, energy = (np.concatenate(x) for x in zip(*parts))
        level = _Level(np.hstack([level.seq[s], j[:, None]]), j, finish, mem, energy, bits.toggle(level.words[s], j))
    if smaller is not None:
        kept += [tuple(r) for r in smaller[1].tolist()]
    return kept if len(kept) <= max_sets else None


_CHUNK = 1 << 18  # (states x windows) elements per extension chunk
_CHILDREN_PER_STATE = 16  # a memory guard: one size's extensions, before pruning, per state allowed


class _MaskBits:
    """Window sets of an orbit with `w` windows as rows of ceil(w / 64) uint64 words."""

    def __init__(self, w: int):
        self.word = np.arange(w) // 64
        self.bit = np.left_shift(np.uint64(1), (np.arange(w) % 64).astype(np.uint64))
        self.words = max(1, -(-w // 64))

    def toggle(self, words: np.ndarray, j: np.ndarray) -> np.ndarray:
        """A copy of `words` with window j[n] flipped in row n: added where absent, removed where held."""
        out = words.copy()
        out[np.arange(len(j)), self.word[j]] ^= self.bit[j]
        return out

    def not_extended(self, smaller, words: np.ndarray, seqs: np.ndarray) -> list[tuple[int, ...]]:
        """The orders of `smaller`'s sets that no set in `words` holds plus one window."""
        small_words, small_seqs = smaller
        size = seqs.shape[1]
        less_one = self.toggle(np.repeat(words, size, axis=0), seqs.reshape(-1))  # every set less each of its windows
        ids = mask_ids(np.vstack([small_words, less_one]))
        extended = np.isin(ids[: len(small_words)], ids[len(small_words):])
        return [tuple(r) for r in small_seqs[~extended].tolist()]


def mask_ids(words: np.ndarray) -> np.ndarray:
    """[N, K] words -> [N] ids, equal where the rows are, increasing with the rows' order."""
    if words.shape[1] == 1:
        return np.unique(words[:, 0], return_inverse=True)[1].reshape(-1)
    return np.unique(words, axis=0, return_inverse=True)[1].reshape(-1)


@dataclass
class _Level:
    """The states of one set size L (N of them) in orbit_window_sets."""

    seq: np.ndarray  # [N, L] int: the windows in order
    last: np.ndarray  # [N] int: seq[:, -1]
    ready: np.ndarray  # [N] float64: the last observation's finish, orbit-local
    memory: np.ndarray  # [N] float64
    energy: np.ndarray  # [N] float64: observations and slews
    words: np.ndarray  # [N, K] uint64: the set

    def pareto(self, w: int) -> _Level:
        """The states no other state of the same (set, last) beats on both finish and energy (of
        equal ones, one): sorted by (set, last, finish, energy), a state stays where every earlier
        state of its group used more energy."""
        group = mask_ids(self.words) * max(1, w) + self.last
        order = np.lexsort((self.energy, self.ready, group))
        group = group[order]
        energy_rank = np.unique(self.energy[order], return_inverse=True)[1].reshape(-1)
        # a running minimum of the energy ranks that restarts at each group: every group's keys lie
        # below the previous group's
        key = energy_rank - (np.cumsum(np.r_[True, group[1:] != group[:-1]]) - 1) * (len(order) + 1)
        earlier = np.r_[np.iinfo(np.int64).max, np.minimum.accumulate(key)[:-1]]
        keep = order[earlier > key]
        return _Level(self.seq[keep], self.last[keep], self.ready[keep], self.memory[keep], self.energy[keep],
                      self.words[keep])

    def distinct_sets(self) -> tuple[np.ndarray, np.ndarray]:
        """(words [U, K], one order each [U, L]) of the U distinct sets, in the words' order."""
        _, first = np.unique(mask_ids(self.words), return_index=True)
        return self.words[first], self.seq[first]


def _orbit_sets(model, sets: list[tuple[int, ...]], k: int, w: int, chosen: dict) -> list[tuple[tuple[int, ...], object]]:
    """Exactly one window set per orbit; window j is observed iff the chosen set holds it."""
    from ortools.sat.python import cp_model

    picks = [(seq, model.NewBoolVar(f"set_{k}_{n}")) for n, seq in enumerate(sets)]
    model.AddExactlyOne(lit for _, lit in picks)
    holding: list[list] = [[] for _ in range(w)]  # one pass over the sets, not one per window
    for seq, lit in picks:
        for j in seq:
            holding[j].append(lit)
    for j in range(w):
        if holding[j]:
            chosen[(k, j)] = cp_model.LinearExpr.Sum(holding[j])
    return picks


_SCALES = tuple(10.0**k for k in range(10))  # the integer models' candidate scales
_MAX_SCALED = 2.0**50  # the largest scaled number: sums of them stay far below 2^63
_FINEST_ROUNDED = 1e6  # the scale where no exact one exists (the old default was 1e3)


def _exact_scale(values: np.ndarray, snap_of) -> tuple[float, bool]:
    """(scale, exact): the smallest power of ten at which every value is an integer (within
    `snap_of(scale)`), or, where none is, the finest <= 1e6 that keeps them <= 2^50, and False."""
    values = np.abs(np.asarray(values, dtype=np.float64).ravel())
    top = float(values.max(initial=0.0))
    fits = [s for s in _SCALES if top * s <= _MAX_SCALED] or [_SCALES[0]]
    for s in fits:
        v = values * s
        if np.all(np.abs(v - np.round(v)) <= snap_of(s)):
            return s, True
    return max((s for s in fits if s <= _FINEST_ROUNDED), default=fits[0]), False


def _orbit_circuit(model, o, k: int, chosen: dict) -> tuple[dict, dict]:
    """Add orbit k's circuit, precedences and budgets; returns ({(a, b): literal} (node 0 = start),
    {time, memory, energy: the scales used, exact: whether all three are exact})."""
    w = o.num_windows
    if w == 0:
        return {}, {"time": 1.0, "memory": 1.0, "energy": 1.0, "exact": True}
    start, latest = o.start - o.origin, o.latest_start - o.origin
    horizon = float(latest.max() - start.min()) + float(o.duration.max())
    # Setups or slews that no pair can afford never enter the model, so they do not decide the scale.
    setups = o.setup_time[~np.eye(w, dtype=bool) & (o.setup_time <= horizon)]
    # Snap widths (scaled units): the times' float64 noise, and the budgets' share of it (a need is
    # rate x duration), at least _SNAP. The exactness test and the rounding use the same widths.
    noise = _time_noise(o)
    time_snap = partial(_snap_width, noise)
    memory_snap = partial(_snap_width, noise * o.memory_rate)
    energy_snap = partial(_snap_width, noise * o.energy_rate)
    time_scale, time_exact = _exact_scale(np.concatenate([start, latest, o.duration, setups]), time_snap)
    snap = time_snap(time_scale)
    lo = [_up(start[j], time_scale, snap) for j in range(w)]
    hi = [_down(latest[j], time_scale, snap) for j in range(w)]
    dur = [_up(o.duration[j], time_scale, snap) for j in range(w)]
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
    memory = o.memory_rate * o.duration
    energy = o.energy_rate * o.duration
    pairs = []
    for a in range(w):
        for b in range(w):
            if a != b and o.setup_time[a, b] <= horizon and o.slew_energy[a, b] <= o.energy_capacity + budget_tolerance(o.energy_capacity):
                gap = dur[a] + _up(o.setup_time[a, b], time_scale, snap)
                if lo[a] + gap <= hi[b]:  # else b can never follow a
                    pairs.append((a, b, gap))
    slews = np.array([o.slew_energy[a, b] for a, b, _ in pairs])
    # A budget binds only if the orbit's windows (and its costliest slews) can exceed it.
    memory_binds = float(memory.sum()) > o.memory_capacity
    energy_binds = float(energy.sum()) + float(np.sort(slews)[::-1][:w].sum()) > o.energy_capacity
    memory_scale, memory_exact = _exact_scale(np.append(memory, o.memory_capacity), memory_snap) if memory_binds else (1.0, True)
    energy_scale, energy_exact = _exact_scale(np.concatenate([energy, slews, [o.energy_capacity]]), energy_snap) \
        if energy_binds else (1.0, True)
    msnap, esnap = memory_snap(memory_scale), energy_snap(energy_scale)
    energy_terms = []
    for a, b, gap in pairs:
        x = model.NewBoolVar(f"x_{k}_{a}_{b}")
        arcs[(a + 1, b + 1)] = x
        model.Add(starts[b] >= starts[a] + gap).OnlyEnforceIf(x)
        if energy_binds:
            energy_terms.append(_up(o.slew_energy[a, b], energy_scale, esnap) * x)
    model.AddCircuit([(a, b, lit) for (a, b), lit in arcs.items()])
    if memory_binds:
        model.Add(sum(_up(memory[j], memory_scale, msnap) * chosen[(k, j)] for j in range(w))
                  <= _down(o.memory_capacity, memory_scale, msnap))
    if energy_binds:
        model.Add(sum(_up(energy[j], energy_scale, esnap) * chosen[(k, j)] for j in range(w)) + sum(energy_terms)
                  <= _down(o.energy_capacity, energy_scale, esnap))
    return arcs, {"time": time_scale, "memory": memory_scale, "energy": energy_scale,
                  "exact": time_exact and memory_exact and energy_exact}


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
