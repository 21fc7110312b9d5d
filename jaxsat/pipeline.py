"""What `jaxsat solve` runs: warm start → batched MCTS → improvement pass, every stage checked.

1. warm start (`warm_start = "greedy"`): the greedy insertion schedule of each instance (NumPy);
   then, on instances small enough (`proof_sets`), an exact proof (bound/proof.py, CP-SAT hinted
   with that schedule): a proven optimum is the instance's schedule and bound, and the stages
   below run only for the instances left;
2. the main search (`engine.Solver`): the batched MCTS of `core/search.py` over all instances at once,
   for `simulations` simulations or its share (`search_share`) of `time_limit`;
3. the better of the two, by the checker's value, is the start of the improvement pass, which
   never returns less than its start: `improve = "recreate"` (the default) is the batched ruin and
   recreate of `core/recreate.py`, B randomised completions per instance and step on every device;
   `improve = "orbits"` is the NumPy orbit ascent of `improve/orbit_ascent.py` (configs/ascent.toml,
   the default until the recreate pass replaced it).
The result carries the checker's value of the final schedule and, in its `solver` block, the value
and seconds of every stage, so a reader sees what each one earned (docs/RESULTS.md, ablation).

With `warm_start = "none"` and `improve = "none"` this is exactly the main search (the paper's
configurations, configs/paper-*.toml). A time limit counts search time over the whole call (all
files, all stages), compile time excluded.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from .baselines.greedy import greedy_until
from .bound import compile_in_background, lagrangian_bounds
from .bound.gap import lower_bound, relative_gap
from .bound.proof import prove_all
from .check import document_windows, expected_value
from .engine import Solver, SolveResult
from .improve import orbit_ascent, recreate_pass
from .instance import Instance
from .parallel.devices import available_cores
from .parallel.devices import resolve as resolve_devices
from .schedule import checked_document, plan_value, realize
from .settings import Settings
from .solver_info import SolverInfo

# The greedy warm start may use at most this share of a time limit; where it needs more (15-300,
# 15-500: minutes per instance) it stops early and its partial, feasible schedule is the candidate.
WARM_START_SHARE = 0.3
# With a time limit, the upper bound (bound/lagrange.py) gets this share of it, after the search.
BOUND_SHARE = 0.1
# ... and the proofs of small instances (bound/proof.py) at most this share, before the search:
# what they leave unused goes to the search. Only instances whose window sets fit `proof_sets`
# spend it (the dense ones are turned down in the enumeration's 20 % of it); for those a proof is
# worth more than the search's last 30 %: 9-30 at 10 s per file, 9 of 10 proven with 30 %
# against 5 with 10 % (the tenth, searched, reached its optimum too).
PROOF_SHARE = 0.3
# Dual steps between the bound's clock checks, with a time limit (True) and without.
BOUND_CHUNK = {True: 10, False: 50}
# The `winner` a schedule names when the improvement pass raised it (summary.csv's column).
WINNER = {"recreate": "recreate", "orbits": "ascent"}


def solve_instances(instances: Sequence[Instance], settings: Settings, progress=None,
                    shape: tuple[int, int, int] | None = None, hints: Sequence[list | None] | None = None) -> list[SolveResult]:
    """Checked results in input order, each with its upper bound and gap (`bound_iterations` > 0;
    under a time limit the bound's share, BOUND_SHARE of it, comes out of the search's time).

    Instances proven optimal after the warm start (`proof_sets`) are done there: their result is
    the proof's schedule, with the proven optimum as its bound. The rest go on as below.

    With `gap_limit` the bound comes first, from the warm start's schedules, and the improvement
    pass stops once every instance's value is within the limit of its bound (checked between
    chunks); that bound is the one written. Otherwise the bound comes last, aimed at the final
    schedules' values (a little tighter for the same iterations)."""
    limit = settings.time_limit
    reserve = BOUND_SHARE * limit if limit is not None and settings.bound_iterations > 0 else None
    search_limit = None if limit is None else limit - (reserve or 0.0)
    warm = _warm_start(instances, settings, search_limit)
    t0 = time.perf_counter()
    starts = _proof_hints(instances, warm, hints)
    attempts = _prove(instances, settings, starts, None if limit is None else PROOF_SHARE * limit)
    # the open instances' search loses the proofs' time and the proven instances' share of the warm start
    left = [i for i, a in enumerate(attempts) if a is None or not a.proven]
    spent = time.perf_counter() - t0 + warm.seconds * (len(instances) - len(left)) / max(1, len(instances))
    if search_limit is not None:
        search_limit = max(0.0, search_limit - spent)
    out: list = [_proven(inst, a, settings, warm, i) if a is not None and a.proven else None
                 for i, (inst, a) in enumerate(zip(instances, attempts))]
    if left:
        # an attempt that found no proof may still have found a better schedule than its hint: the search starts there
        better = [_better(instances[i], attempts[i], starts[i]) for i in left]
        open_hints = [attempts[i].windows if b else None if hints is None else hints[i] for i, b in zip(left, better)]
        hint_names = ["cp-sat" if b else "hint" for b in better]
        sub = WarmStart([warm.windows[i] for i in left], [warm.complete[i] for i in left], warm.seconds * len(left) / len(instances))
        known = [attempts[i].solver_bound if attempts[i] is not None else math.nan for i in left]
        solved = _solve_open([instances[i] for i in left], settings, progress, shape,
                             open_hints if any(h is not None for h in open_hints) else None, sub, reserve, search_limit, hint_names,
                             known)
        for i, r in zip(left, solved):
            out[i] = _with_attempt(r, attempts[i]) if attempts[i] is not None else r
    return out


def _solve_open(instances: Sequence[Instance], settings: Settings, progress, shape, hints, warm: WarmStart,
                reserve: float | None, search_limit: float | None, hint_names: Sequence[str] | None = None,
                known_bounds: Sequence[float] | None = None) -> list[SolveResult]:
    """The search, the improvement pass and the bound of the instances no proof closed; `hint_names`:
    where each hint came from ("hint": the caller, "cp-sat": a proof attempt's schedule);
    `known_bounds`: per instance a bound already known (an unproven CP-SAT attempt's, NaN: none),
    which the gap limit's targets and the written bound take where it is below the Lagrangian one."""
    known = known_bounds if known_bounds is not None else [math.nan] * len(instances)
    # Under a time limit the bound's dual step compiles beside the search, so that its share of
    # the limit buys steps (on 21-120 the compile alone took 1.4 s of a 3 s share). Not beside
    # the greedy warm start: its tracing holds the interpreter that greedy's Python loop needs
    # (15-300 at 2 s per instance: greedy cut at its deadline on all 3 instances, 1273 of 1523).
    compiling = (compile_in_background(instances, settings.bound_iterations, BOUND_CHUNK[True], share=reserve,
                                       devices=resolve_devices(settings.devices))
                 if reserve is not None and settings.gap_limit is None else None)
    if settings.gap_limit is None:
        results = _search(instances, settings, search_limit, progress, warm, shape=shape, hints=hints, hint_names=hint_names)
        prepared = compiling() if compiling is not None else None
        return _with_bounds(results, settings, reserve, known, prepared) if settings.bound_iterations > 0 else results
    starts = warm.windows if settings.warm_start == "greedy" else [[[] for _ in inst.orbits] for inst in instances]
    early = _bounds(instances, starts, [expected_value(inst, w) for inst, w in zip(instances, starts)], settings, reserve)
    targets = [(1.0 - settings.gap_limit / 100.0) * lower_bound(b.bound, k)[0] for b, k in zip(early, known)]
    return _attach_bounds(_search(instances, settings, search_limit, progress, warm, targets, shape, hints, hint_names), early,
                          settings, known)


@dataclass
class WarmStart:
    windows: list  # per instance, greedy's window sequences (None without a warm start)
    complete: list  # per instance, whether greedy finished before its deadline
    seconds: float  # wall time of the whole stage


def _warm_start(instances: Sequence[Instance], settings: Settings, limit: float | None) -> WarmStart:
    """Stage 1: greedy insertion per instance (none with `warm_start = "none"`); with a limit, each
    instance's greedy may use its share of WARM_START_SHARE of it."""
    t0 = time.perf_counter()
    windows, complete = [None] * len(instances), [None] * len(instances)
    if settings.warm_start == "greedy":
        for i, inst in enumerate(instances):
            deadline = None if limit is None else time.perf_counter() + limit * WARM_START_SHARE / len(instances)
            windows[i], complete[i] = greedy_until(inst, deadline)
    return WarmStart(windows, complete, time.perf_counter() - t0)


def _proof_hints(instances: Sequence[Instance], warm: WarmStart, hints) -> list:
    """Per instance the better of greedy's schedule and the caller's hint (None without either)."""
    starts = []
    for i, inst in enumerate(instances):
        best = warm.windows[i]
        hint = hints[i] if hints is not None else None
        if hint is not None and (best is None or plan_value(inst, realize(inst, hint)) > plan_value(inst, realize(inst, best))):
            best = hint
        starts.append(best)
    return starts


def _prove(instances: Sequence[Instance], settings: Settings, starts, seconds: float | None) -> list:
    """Per instance CP-SAT's Attempt (bound/proof.py), or None where it was not tried, each hinted
    with `starts`; `seconds`: the proofs' share of the time limit. One CP-SAT attempt per core at a time."""
    if settings.proof_sets == 0:
        return [None] * len(instances)
    return prove_all(instances, starts, settings.proof_sets, seconds, settings.proof_effort, settings.seed, available_cores())


def _better(inst: Instance, attempt, start) -> bool:
    """Whether an unproven attempt found a schedule above `start` (its hint)."""
    if attempt is None or attempt.windows is None:
        return False
    return start is None or attempt.value > plan_value(inst, realize(inst, start)) + 1e-9 * max(1.0, attempt.value)


def _with_attempt(r: SolveResult, attempt) -> SolveResult:
    """An open instance's result with its proof attempt in the solver block (`proof`, `times.proof_seconds`)."""
    info = r.info.replace(details={**r.info.details, "proof": attempt.block()},
                          times={**r.info.times, "proof_seconds": attempt.seconds})
    return dataclasses.replace(r, document={**r.document, "solver": info.as_dict()}, info=info)


def _proven(inst: Instance, proof, settings: Settings, warm: WarmStart, i: int) -> SolveResult:
    """The checked result of a proven instance: the proof's schedule, its bound the proven optimum."""
    greedy_seconds = warm.seconds / len(warm.windows)
    plan = realize(inst, proof.windows)
    details: dict = {"time_limit": settings.time_limit, "proof": proof.block()}
    if warm.windows[i] is not None:
        value = checked_document(inst, realize(inst, warm.windows[i]), {"name": "greedy"})[1].value
        details["warm_start"] = {"name": "greedy", "value": value, "complete": warm.complete[i]}
    details["rollouts_total"] = 0
    details["bound"] = {"method": "proof", "value": proof.bound, "gap": relative_gap(proof.value, proof.bound)}
    if settings.gap_limit is not None:
        details["bound"].update(gap_limit=settings.gap_limit / 100.0, within_gap_limit=True)
    seconds = greedy_seconds + proof.seconds
    info = SolverInfo(name="cp-sat", variant=settings.variant, winner="proof", seed=settings.seed, repaired=plan.repaired,
                      times={"seconds": seconds, "greedy_seconds": greedy_seconds, "proof_seconds": proof.seconds,
                             "compile_seconds": 0.0},
                      details=details, versions={"ortools": proof.details.get("versions", {}).get("ortools")})
    document, report = checked_document(inst, plan, info.as_dict())
    return SolveResult(inst, document, report, "proof", 0, seconds, 0.0, None, 0, info)


def _search(instances: Sequence[Instance], settings: Settings, limit: float | None, progress, warm_start: WarmStart,
            targets: Sequence[float] | None = None, shape: tuple[int, int, int] | None = None,
            hints: Sequence[list | None] | None = None, hint_names: Sequence[str] | None = None) -> list[SolveResult]:
    """The stages of the module doc under `limit` seconds (the warm start's included); the
    improvement pass stops once every instance reaches its `targets` value. A hint better than
    the search's and greedy's schedules is the pass's start, named `hint_names[i]` ("hint")."""
    devices = resolve_devices(settings.devices)
    solver = Solver(settings.search_config(), seed=settings.seed, devices=devices, shape=shape)
    warm = settings.warm_start == "greedy"
    improve = settings.improve != "none"
    if not warm and not improve:
        return solver.solve(instances) if limit is None else solver.solve_timed(instances, limit, progress)

    greedy, complete, greedy_seconds = warm_start.windows, warm_start.complete, warm_start.seconds
    left = None if limit is None else max(0.0, limit - greedy_seconds)
    if left is None:
        searched = solver.solve(instances)
    else:
        searched = solver.solve_timed(instances, left * (settings.search_share if improve else 1.0), progress)
    starts, origins, greedy_values = [], [], []
    for inst, g, r in zip(instances, greedy, searched):
        tree_windows = document_windows(r.document)
        g_value = checked_document(inst, realize(inst, g), {"name": "greedy"})[1].value if warm else None
        greedy_values.append(g_value)
        if warm and g_value > r.report.value:
            starts.append([list(seq) for seq in g])
            origins.append("greedy")
        else:
            starts.append(tree_windows)
            origins.append(r.winner)
        hint = hints[len(starts) - 1] if hints is not None else None
        if hint is not None and improve and plan_value(inst, realize(inst, hint)) > max(r.report.value, g_value or -1.0):
            starts[-1], origins[-1] = [list(seq) for seq in hint], "hint" if hint_names is None else hint_names[len(starts) - 1]

    improved = None
    if improve:
        spent = greedy_seconds + sum(r.seconds for r in searched)
        improved = _improve(instances, starts, settings, devices, None if limit is None else max(0.0, limit - spent), progress,
                            targets, shape)

    results = []
    for i, (inst, r) in enumerate(zip(instances, searched)):
        windows, winner = starts[i], origins[i]
        seconds = r.seconds + greedy_seconds / len(instances)
        details = {**r.info.details, "search_time_limit": r.info.details["time_limit"], "time_limit": settings.time_limit}
        if warm:
            details["warm_start"] = {"name": "greedy", "value": greedy_values[i], "complete": complete[i]}
        details["search_value"] = r.report.value
        times = {**r.info.times, "seconds": seconds, "greedy_seconds": greedy_seconds / len(instances)}
        rollouts = r.rollouts
        if improved is not None:
            a = improved[i]
            if a.value > a.start_value:
                windows, winner = a.windows, WINNER[settings.improve]
            seconds += a.seconds
            # improve_cpu_per_wall: process CPU time / wall time over the pass (how busy the cores were)
            times.update(seconds=seconds, compile_seconds=times["compile_seconds"] + a.compile_seconds, improve_seconds=a.seconds,
                         improve_cpu_per_wall=a.cpu_per_wall)
            details["improve"] = {**a.details(), "start": origins[i]}
            rollouts += a.rollouts
        details["rollouts_total"] = rollouts
        plan = realize(inst, windows)
        info = r.info.replace(winner=winner, repaired=r.info.repaired + plan.repaired, times=times, details=details)
        document, report = checked_document(inst, plan, info.as_dict())
        results.append(dataclasses.replace(r, document=document, report=report, winner=winner, seconds=seconds, rollouts=rollouts,
                                           compile_seconds=times["compile_seconds"], info=info))
    return results


def _improve(instances, starts, settings: Settings, devices: int, time_limit: float | None, progress, targets=None, shape=None):
    """The improvement pass `settings.improve` from `starts`: per instance a result with windows,
    value, start_value, seconds, compile_seconds, rollouts and details()."""
    if settings.improve == "recreate":
        steps = settings.recreate_steps if time_limit is None else 2**31 - 1  # with a limit: until the time is spent
        return recreate_pass(instances, starts, settings.recreate_lanes, steps, settings.seed,
                             time_limit, devices, settings.recreate_completion, settings.recreate_tolerance,
                             settings.recreate_orbits, settings.recreate_chains, progress, targets,
                             settings.recreate_every_orbit, shape, settings.recreate_reach,
                             settings.recreate_span, settings.recreate_long_every, settings.recreate_orbit_walk,
                             settings.recreate_pair_every)
    return orbit_ascent(instances, starts, settings.improve_config(), seed=settings.seed, devices=devices,
                        max_sweeps=settings.improve_sweeps if time_limit is None else 1_000_000, time_limit=time_limit,
                        progress=progress, targets=targets)


def _with_bounds(results: list[SolveResult], settings: Settings, time_limit: float | None, known: Sequence[float],
                 prepared=None) -> list[SolveResult]:
    """Each result with the Lagrangian upper bound of its instance, started from the final
    schedules' marginal values and aimed at their values; `time_limit` caps its seconds."""
    windows = [document_windows(r.document) for r in results]
    bounds = _bounds([r.instance for r in results], windows, [r.report.value for r in results], settings, time_limit, prepared)
    return _attach_bounds(results, bounds, settings, known)


def _bounds(instances, starts, values, settings: Settings, time_limit: float | None, prepared=None):
    """The Lagrangian bounds of `instances`, all in one batched call, from `starts` (window
    sequences); `prepared`: their batch, built beside the search (compile_in_background)."""
    return lagrangian_bounds(instances, values, settings.bound_iterations, chunk=BOUND_CHUNK[time_limit is not None],
                             time_limit=time_limit, starts=starts, prepared=prepared, devices=resolve_devices(settings.devices))


def _attach_bounds(results: list[SolveResult], bounds, settings: Settings, known: Sequence[float]) -> list[SolveResult]:
    """Each result with its bound and the gap 1 - value / bound in its solver block ("bound"): the
    Lagrangian bound, or `known`'s (an unproven CP-SAT attempt's; NaN: none) where that is lower
    (both are valid: method "cp-sat", the Lagrangian's beside it as `lagrange_value`). On
    9-40_s0_08 at 10 s per file the attempt stopped 0.11 % above the optimum where the Lagrangian
    bound was 0.73 % above it (docs/RESULTS.md, "CP-SAT's bound where it stops short of a proof")."""
    out = []
    for r, b, k in zip(results, bounds, known):
        value, method = lower_bound(b.bound, k)
        gap = relative_gap(r.report.value, value)
        block = {"method": method, "value": value, "gap": gap, "iterations": b.iterations, "memory_labels": b.labels,
                 "orbit_term": b.orbit_term, "grid_step": b.grid_step}
        if settings.gap_limit is not None:  # the bound came first, from the warm start; was the limit met?
            block.update(gap_limit=settings.gap_limit / 100.0, within_gap_limit=bool(gap <= settings.gap_limit / 100.0))
        if method == "cp-sat":
            block["lagrange_value"] = b.bound
        # The limit the user gave (the search's own share stays in search_time_limit).
        limits = {"search_time_limit": r.info.details.get("search_time_limit", r.info.details.get("time_limit")),
                  "time_limit": settings.time_limit}
        info = r.info.replace(details={**r.info.details, **limits, "bound": block}, times={**r.info.times, "bound_seconds": b.seconds})
        out.append(dataclasses.replace(r, document={**r.document, "solver": info.as_dict()}, info=info))
    return out
