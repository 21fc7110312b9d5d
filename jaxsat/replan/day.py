"""The closed-loop day (`jaxsat day`): what re-planning every H hours earns over a static plan.

For D simulated days of one instance (truth and forecasts from weather.py, same draws for every
policy, so the comparisons are paired):
- static: the plan made once from the instance's p (given, or solved with the settings), executed as is;
- re-plan every H: the same plan, re-planned at t0, t0 + H, ... (t0 = the first window's opening)
  with the outcomes so far and the forecast issued then (replan.replan_many: all D days of one
  re-plan time in one call, so one compiled search per bucket serves them all);
- clairvoyant: the same solver on the day's truth (only the clear windows, at p = 1; with repair
  started from the static plan's clear part), a heuristic reference, so a lower estimate of what
  perfect knowledge is worth.
A day's realised profit is Sum_i w_i [some executed observation of i was clear]. Results are means
and standard errors over the days; a gain is the mean of the paired differences.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..check import document_windows
from ..errors import FlagError
from ..instance import Instance
from ..memory import estimate, physical_memory
from ..pipeline import solve_instances
from ..problem import bucket_shape
from ..schedule import plan_value, realize
from ..settings import Settings
from .replan import Day, replan_many, solve_in_batches
from .residual import DayClock, only_windows, with_p
from .weather import Weather

DAY_FORMAT = "jaxsat.day.v1"
MAX_REPLANS = 1000  # re-plan times per day and policy
DAY_MEMORY_SHARE = 0.25  # of the machine's memory, for one batched solve of days
# `jaxsat day`'s defaults (configs/replan.toml holds the same): hundreds of days per re-plan time
# in one batched call, each re-solve started from the plan it replaces (repair): no greedy rebuild
# (1.6 s per ONERA-500 day), one tree simulation, a short batched recreate pass, no bound.
DAY_SETTINGS = Settings().replace(warm_start="none", simulations=1, batch_rollouts=8, recreate_steps=50, recreate_lanes=32,
                                  recreate_chains=1, bound_iterations=0, proof_sets=0)


@dataclass
class PolicyResult:
    realised: np.ndarray  # [D] realised profit per day
    expected: np.ndarray  # [D] the final plan's expected value given what was known at its last re-plan
    replans: int = 0  # re-plan times per day
    kept_previous: int = 0  # re-plans (over all days) that kept the previous plan's remainder
    seconds: float = 0.0

    def summary(self, static: PolicyResult | None = None, clairvoyant: PolicyResult | None = None) -> dict:
        out = {"mean": float(self.realised.mean()), "se": _se(self.realised), "expected_mean": float(self.expected.mean()),
               "replans_per_day": self.replans, "kept_previous": self.kept_previous, "seconds": self.seconds}
        if static is not None and self is not static:
            diff = self.realised - static.realised
            out["gain"] = {"mean": float(diff.mean()), "se": _se(diff),
                           "ci95": [float(diff.mean() - 1.96 * _se(diff)), float(diff.mean() + 1.96 * _se(diff))]}
            if clairvoyant is not None and self is not clairvoyant:
                gap = float((clairvoyant.realised - static.realised).mean())
                out["gap_closed"] = float(diff.mean()) / gap if gap > 0 else None
        return out


@dataclass
class DayResult:
    policies: dict[str, PolicyResult]  # "static", "replan-<H>h", ..., "clairvoyant"
    weather: Weather
    static_expected: float  # the static plan's expected value under the instance's p
    seconds: float
    details: dict = field(default_factory=dict)


def _se(x: np.ndarray) -> float:
    return float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else 0.0


def replan_times(first: float, last: float, every: float) -> list[float]:
    """t0, t0 + H, ... before the last window closes (t0 alone for a day without length)."""
    count = max(1, math.ceil((last - first) / every))
    return [first + i * every for i in range(min(count, MAX_REPLANS + 1))]


@dataclass(frozen=True)
class DayConfig:
    """What a closed-loop run simulates (the solver's settings are separate: `Settings`)."""

    days: int = 200
    every_hours: tuple[float, ...] = (3.0, 6.0)  # one re-planning policy per value
    lead_scale_hours: float = 6.0  # tau: lead time adding error variance 1 (weather.py)
    error_floor: float = 0.5  # f: the error variance no forecast resolves
    orbit_period: float | None = None  # DayClock
    repair: bool = True  # every re-plan (and the clairvoyant) also starts from the plan it replaces
    seed: int = 0  # the weather's draws


def closed_loop(inst: Instance, settings: Settings, config: DayConfig, plan: list[list[int]] | None = None,
                progress=None) -> DayResult:
    """Static, re-plan every H hours (each of `config.every_hours`) and clairvoyant over the days.
    `plan`: the static plan's window sequences (default: solved here with `settings`)."""
    t_start = time.perf_counter()
    clock = DayClock.of(inst, config.orbit_period)
    first, last = clock.horizon(inst)
    schedules = {f"replan-{h:g}h": replan_times(first, last, h * 3600.0) for h in config.every_hours}
    for h, times in zip(config.every_hours, schedules.values()):
        if len(times) > MAX_REPLANS:
            raise FlagError("jaxsat day", "--every", f"{h:g} h gives {len(times)} re-plans in a {(last - first) / 3600:g} h day "
                                                     f"(at most {MAX_REPLANS})")
    days = config.days
    weather = Weather.draw(inst, clock, days, sorted({t for ts in schedules.values() for t in ts}),
                           config.lead_scale_hours * 3600.0, config.seed, config.error_floor)
    sizes = np.cumsum([0] + [o.num_windows for o in inst.orbits])
    shape = bucket_shape(inst)  # every re-plan's residuals padded to the day's bucket: one compile for the run
    batch = days_per_call(inst, settings, days)

    def per_orbit(flat: np.ndarray) -> list[np.ndarray]:
        return [flat[sizes[k]:sizes[k + 1]] for k in range(inst.num_orbits)]

    def named(d: int) -> str:
        return f"{inst.name}~day{d:04d}"  # the solver's key per day: independent streams

    t0 = time.perf_counter()
    if plan is None:
        plan = document_windows(solve_instances([inst], settings)[0].document)
    static_plan = realize(inst, plan)
    static_value = plan_value(inst, static_plan)
    results = {"static": PolicyResult(_realised(inst, [static_plan.orbits] * days, weather.clear, sizes),
                                      np.full(days, static_value), seconds=time.perf_counter() - t0)}

    for name, times in schedules.items():
        t0 = time.perf_counter()
        plans = [static_plan.orbits] * days
        belief = np.tile(np.concatenate([o.p for o in inst.orbits]), (days, 1))
        kept, expected = 0, np.full(days, static_value)
        for number, t in enumerate(times, 1):
            forecast = weather.at(t)
            belief = np.where(np.isnan(forecast), belief, forecast)
            belief = _fold_outcomes(inst, clock, plans, t, weather.clear, belief, sizes)
            out = replan_many([Day(with_p(inst, per_orbit(belief[d]), named(d)), plans[d], clock, t) for d in range(days)],
                              settings, shape=shape, repair=config.repair, max_batch=batch)
            plans = [r.plan.orbits for r in out]
            expected = np.array([r.report.value for r in out])
            kept += sum(r.kept == "previous" for r in out)
            if progress is not None:
                progress(f"{name}: re-plan {number}/{len(times)} at t = {t:g} s done")
        results[name] = PolicyResult(_realised(inst, plans, weather.clear, sizes), expected, len(times), kept,
                                     time.perf_counter() - t0)

    t0 = time.perf_counter()
    truths = [only_windows(inst, per_orbit(weather.clear[d]), named(d)) for d in range(days)]
    # With repair the clairvoyant too starts from the static plan (its clear observations).
    hints = [_kept_windows(plan, per_orbit(weather.clear[d])) for d in range(days)] if config.repair else None
    values = np.array([r.report.value for r in solve_in_batches(truths, settings, shape, hints, batch)])
    results["clairvoyant"] = PolicyResult(values, values, seconds=time.perf_counter() - t0)
    details = {"first": first, "last": last, "replan_times": schedules, "days_per_call": batch, "normalized": settings.normalize}
    if settings.normalize:  # every number as a share of the total profit
        total = float(inst.profit.sum())
        for r in results.values():
            r.realised, r.expected = r.realised / total, r.expected / total
        static_value /= total
    return DayResult(results, weather, static_value, time.perf_counter() - t_start, details)


def days_per_call(inst: Instance, settings: Settings, days: int) -> int:
    """How many days one batched solve takes: all of them, unless their padded problems and search
    arrays (memory.estimate, three times over for the host copies) would pass DAY_MEMORY_SHARE of
    the machine's memory; then equal calls of fewer days."""
    need = 3 * estimate([inst], settings)[0]
    most = max(1, int(DAY_MEMORY_SHARE * physical_memory() // max(need, 1)))
    calls = math.ceil(days / most)
    return math.ceil(days / calls)


def _kept_windows(plan: list[list[int]], keep: list[np.ndarray]) -> list[list[int]]:
    """`plan`'s window sequences in the ids of `only_windows(inst, keep)` (windows not kept left out)."""
    out = []
    for seq, mask in zip(plan, keep):
        index = np.cumsum(mask) - 1
        out.append([int(index[j]) for j in seq if mask[j]])
    return out


def _fold_outcomes(inst: Instance, clock: DayClock, plans, t: float, clear: np.ndarray, belief: np.ndarray,
                   sizes: np.ndarray) -> np.ndarray:
    """`belief` [D, V] with the truth (1 / 0) for every planned observation over by time t."""
    belief = belief.copy()
    for d, plan in enumerate(plans):
        for k, seq in enumerate(plan):
            local = clock.local(k, t)
            for j, start in seq:
                if start + inst.orbits[k].duration[j] <= local:
                    belief[d, sizes[k] + j] = float(clear[d, sizes[k] + j])
    return belief


def _realised(inst: Instance, plans, clear: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """[D] Sum_i w_i [some observation of i in day d's plan was clear]."""
    out = np.zeros(len(plans))
    for d, plan in enumerate(plans):
        seen = np.zeros(inst.num_tasks, dtype=bool)
        for k, seq in enumerate(plan):
            for j, _ in seq:
                seen[inst.orbits[k].task[j]] |= bool(clear[d, sizes[k] + j])
        out[d] = float(inst.profit[seen].sum())
    return out


def day_document(inst: Instance, result: DayResult, settings: Settings, config: DayConfig, plan_file: str | None = None) -> dict:
    """The `jaxsat.day.v1` record: settings, seed, versions, per-policy summaries and per-day profits."""
    from ..provenance import runtime_info

    static, clairvoyant = result.policies["static"], result.policies["clairvoyant"]
    return {
        "format": DAY_FORMAT,
        "instance": inst.name,
        "instance_sha256": inst.digest,
        "days": config.days,
        "every_hours": list(config.every_hours),
        "repair": config.repair,
        "static_plan": plan_file or "solved with config",
        "weather": {"model": "latent Gaussian sky, Brownian forecast error in lead time (docs/replan.md)",
                    "lead_scale_hours": config.lead_scale_hours, "error_floor": config.error_floor, "seed": config.seed},
        "orbit_period": config.orbit_period,
        "horizon": [result.details["first"], result.details["last"]],
        "replan_times": result.details["replan_times"],
        "static_expected_value": result.static_expected,
        "normalized": result.details["normalized"],  # values / the total profit
        "policies": {name: {**r.summary(static, clairvoyant), "realised": r.realised.tolist()}
                     for name, r in result.policies.items()},
        "seconds": result.seconds,
        "days_per_call": result.details["days_per_call"],
        "seed": settings.seed,
        "config": settings.as_dict(),
        **runtime_info(),
    }


def summary_lines(inst: Instance, result: DayResult, days: int) -> list[str]:
    """The printed table: realised profit per policy, its gain over static and the gap it closes."""
    from ..results import table

    static, clairvoyant = result.policies["static"], result.policies["clairvoyant"]
    rows = []
    for name, r in result.policies.items():
        s = r.summary(static, clairvoyant)
        gain = s.get("gain")
        rows.append({"policy": name, "realised": f"{s['mean']:.3f} ± {s['se']:.3f}",
                     "gain vs static (95% CI)": "-" if gain is None else f"{gain['mean']:+.3f} [{gain['ci95'][0]:+.3f}, {gain['ci95'][1]:+.3f}]",
                     "gap closed": "-" if s.get("gap_closed") is None else f"{100 * s['gap_closed']:.1f} %",
                     "re-plans/day": r.replans, "seconds": f"{r.seconds:.1f}"})
    head = (f"{inst.name}: {days} simulated days; realised profit, mean ± standard error "
            f"(static plan's expected value {result.static_expected:.3f})")
    return [head, table(rows, columns=list(rows[0]))]
