"""`jaxsat replan` as a library call: fix what was executed, re-solve the rest, check the whole day.

replan_many composes the parts for many days at once (the closed loop re-plans hundreds of simulated
days in one call): per day the fixed prefix and the known instance (residual.py) -> the residual
instances, all solved by one `pipeline.solve_instances` call (one compiled search per bucket; in
equal batches where they would not fit in memory at once) ->
each day's plan merged after its fixed part -> the better of it and the previous plan's remainder,
by the checker's value on the known instance (so a re-plan never expects less than keeping the old
plan) -> the checked document of the whole day.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..check import CheckReport, document_windows
from ..errors import FlagError
from ..instance import Instance, instance_to_json
from ..pipeline import solve_instances
from ..results.files import check_output_folder, write_json
from ..schedule import Plan, checked_document, plan_value
from ..settings import Settings
from .files import load_forecast, load_outcomes
from .residual import DayClock, Fixed, Residual, fixed_prefix, known_instance, merge, residual


@dataclass(frozen=True)
class Day:
    """One re-plan's inputs: the day as known (p with outcomes and forecasts folded in), the plan
    being executed (per orbit (window, start) pairs), T on the day's clock."""

    known: Instance
    plan: Fixed
    clock: DayClock
    now: float


@dataclass
class Replanned:
    document: dict  # the checked schedule of the whole day; its value is given what is known
    report: CheckReport  # the checker's verdict on `known`
    plan: Plan
    kept: str  # "replanned" or "previous" (the re-solve did not beat the previous plan's remainder)
    residual: Residual


def replan_many(days: Sequence[Day], settings: Settings, details: Sequence[dict] | None = None,
                shape: tuple[int, int, int] | None = None, repair: bool = False, max_batch: int | None = None) -> list[Replanned]:
    """Re-plan every day at its T with `settings` (the solve pipeline, its time limit shared by
    all days as in `solve`); results in input order. `shape`: every residual padded to that bucket
    (the closed loop gives the day's own, so its re-plans compile once). `repair`: the previous
    plan's remainder is also a start of the improvement pass (pipeline `hints`), not only the
    fallback. `max_batch`: at most that many residuals per pipeline call (solve_in_batches)."""
    residuals = [residual(d.known, fixed_prefix(d.known, d.plan, d.clock, d.now), d.clock, d.now) for d in days]
    hints = [res.windows_of_residual(_remainder(d)) for d, res in zip(days, residuals)] if repair else None
    # Days with no window left are solved too (an empty plan): the batch keeps its size, so the
    # closed loop's re-plans reuse one compiled search.
    solved = solve_in_batches([r.instance for r in residuals], settings, shape, hints, max_batch)
    out = []
    for i, (day, res, inner) in enumerate(zip(days, residuals, solved)):
        previous = _merge_previous(day, res)
        new = merge_result(day.known, res, inner.document)
        values = {"previous_value": plan_value(day.known, previous), "replanned_value": plan_value(day.known, new)}
        kept, plan = ("replanned", new) if values["replanned_value"] >= values["previous_value"] else ("previous", previous)
        block = _solver_block(day, res, kept, inner, values, settings, details[i] if details else {}, repair)
        document, report = checked_document(day.known, plan, block)
        out.append(Replanned(document, report, plan, kept, res))
    return out


def solve_in_batches(instances: Sequence[Instance], settings: Settings, shape: tuple[int, int, int] | None = None,
                     hints: Sequence[list | None] | None = None, max_batch: int | None = None) -> list:
    """`pipeline.solve_instances` in calls of at most `max_batch` instances (all of them in one
    without it), the last call padded with copies of its last instance, so every call has the same
    batch size and compiles once: hundreds of ONERA-sized days do not fit in memory at once."""
    if max_batch is None or len(instances) <= max_batch:
        return solve_instances(instances, settings, shape=shape, hints=hints)
    out: list = []
    for first in range(0, len(instances), max_batch):
        part = list(range(first, min(first + max_batch, len(instances))))
        rows = part + [part[-1]] * (max_batch - len(part))
        solved = solve_instances([instances[i] for i in rows], settings, shape=shape,
                                 hints=None if hints is None else [hints[i] for i in rows])
        out += solved[:len(part)]
    return out


def merge_result(known: Instance, res: Residual, document: dict) -> Plan:
    """A residual schedule document's windows merged after the fixed part (residual.merge)."""
    return merge(known, res, document_windows(document))


def _merge_previous(day: Day, res: Residual) -> Plan:
    """The previous plan's remainder replayed after the fixed part (what keeping it would give)."""
    return merge(day.known, res, res.windows_of_residual(_remainder(day)))


def _remainder(day: Day) -> list[list[int]]:
    """The previous plan's windows that start at or after T, per orbit."""
    return [[j for j, s in seq if s >= day.clock.local(k, day.now)] for k, seq in enumerate(day.plan)]


def _solver_block(day: Day, res: Residual, kept: str, inner, values: dict, settings: Settings, extra: dict, repair: bool) -> dict:
    block = {
        "name": "jaxsat-replan",
        "variant": "replan",
        "now": day.now,
        "orbit_period": day.clock.period,
        "fixed_observations": sum(len(seq) for seq in res.fixed),
        "tasks_done": int((res.remaining_failure == 0).sum()),
        "residual": {"orbits": sum(o.num_windows > 0 for o in res.instance.orbits), "windows": sum(o.num_windows for o in res.instance.orbits),
                     "tasks": int((res.remaining_failure > 0).sum())},
        "kept": kept,
        "repair": repair,
        **values,
        **extra,
        "seed": settings.seed,
        "config": settings.as_dict(),
    }
    block["resolve"] = inner.document["solver"]  # the pipeline's own block: stages, times, versions
    return block


@dataclass(frozen=True)
class ReplanRequest:
    """`jaxsat replan`'s inputs (the instance and schedule already loaded and checked)."""

    instance: Instance
    schedule: dict  # the plan being executed: a schedule the checker accepts for `instance`
    now: float  # T on the day's clock
    out: Path
    settings: Settings
    outcomes: Path | None = None
    forecast: Path | None = None
    orbit_period: float | None = None
    repair: bool = False  # the previous plan's remainder also starts the improvement (replan_many)
    inputs: tuple[Path, ...] = ()  # every file the command reads (instance, schedule, config): never overwritten


def replan_file(request: ReplanRequest) -> list[str]:
    """Re-plan one day and write OUT/NAME.schedule.json (the whole day, checked on the day as known)
    and OUT/NAME.known.json (that instance: `jaxsat check` on the two recomputes the value); returns
    the lines to print. Every input is validated before any work."""
    inst, settings = request.instance, request.settings
    clock = DayClock.of(inst, request.orbit_period)
    first, last = clock.horizon(inst)
    if not first <= request.now <= last:
        raise FlagError("jaxsat replan", "--now", f"{request.now:g} is outside the day's horizon [{first:g}, {last:g}] "
                                                   "(the first window's opening to the last one's closing)")
    plan = [[(o["window"], float(o["start"])) for o in seq] for seq in request.schedule["orbits"]]
    fixed = fixed_prefix(inst, plan, clock, request.now)
    outcomes, outcomes_source = load_outcomes(request.outcomes, inst, fixed, clock, request.now)
    forecast, forecast_source = load_forecast(request.forecast, inst, clock, request.now)
    names = [f"{inst.name}.schedule.json", f"{inst.name}.known.json"]
    check_output_folder(request.out, names, [*request.inputs, *(p for p in (request.outcomes, request.forecast) if p is not None)])
    known = known_instance(inst, outcomes, forecast)
    sources = {"day_instance_sha256": inst.digest, "outcomes": outcomes_source, "forecast": forecast_source}
    r = replan_many([Day(known, plan, clock, request.now)], settings, [sources], repair=request.repair)[0]
    if settings.normalize:
        r.document["normalized_value"] = r.report.value / float(inst.profit.sum())
    request.out.mkdir(parents=True, exist_ok=True)
    write_json(request.out / names[1], instance_to_json(known))
    write_json(request.out / names[0], r.document)
    block = r.document["solver"]
    clear = sum(outcomes.values())
    return [
        f"{inst.name} at T = {request.now:g}: {block['fixed_observations']} observations fixed "
        f"({clear} clear, {len(outcomes) - clear} clouded, {block['fixed_observations'] - len(outcomes)} without an outcome), "
        f"{block['tasks_done']} tasks done, {len(forecast)} windows re-forecast",
        f"rest of the day: {block['residual']['windows']} windows in {block['residual']['orbits']} orbits; "
        f"previous plan {block['previous_value']:.6f}, re-solved {block['replanned_value']:.6f}; kept the {r.kept} one",
        f"expected value of the day given what is known: {r.report.value:.6f}",
        f"checked schedule written to {request.out / names[0]} (the day as known: {request.out / names[1]})",
    ]

