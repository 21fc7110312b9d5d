"""The day as known at a time T: what is fixed, what is known, and the instance that is left.

A schedule is executed in time order. At T, on the day's clock (`DayClock`), the observations that
started before T are fixed: those that are over have an outcome (clear: the task's profit is earned;
clouded: nothing), the one in progress has none yet. `known_instance` folds what is known into the
probabilities: a clear outcome is p = 1, a clouded one p = 0, a forecast replaces p for the windows it
names. The checker's expected value on that instance is then the expected profit of the whole day
given what is known: Sum_i w_i (1 - prod (1 - p)) over the day's observations.

`residual` is the smaller instance left to decide. Per task, the fixed observations leave a failure
chance f_i = prod (1 - p) over them; the rest of the day can add at most w_i f_i, so that is the
task's profit in the residual instance (a task seen clear has f_i = 0 and its windows leave). Per
orbit, a window stays if it can still start at or after T and after the last fixed observation plus
its setup (its earliest start moves there), and its task is not already in the orbit's fixed part;
budgets are what the fixed part left. The slew from the last fixed observation to the first new one
is not a pair inside the residual orbit, so its largest value is reserved from the energy. `merge`
replays the residual plan after the fixed part on the known instance (schedule.realize_orbit, the
checker's arithmetic), so the whole day is checked as one schedule.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..instance import Instance, Orbit
from ..numerics import TIME_TOL
from ..schedule import Plan, realize_orbit

Fixed = list[list[tuple[int, float]]]  # per orbit, the fixed (window, start) pairs in execution order


@dataclass(frozen=True)
class DayClock:
    """Where each orbit's times sit on the day's clock: day time = offsets[k] + orbit time.

    Without a period (`orbit_period=None`) every orbit's times already share one clock (imported
    ONERA files count seconds from midnight). With one, orbit k starts at k * period: files whose
    orbits each count from their own start, like every generated set."""

    offsets: tuple[float, ...]  # [M]
    period: float | None = None

    @classmethod
    def of(cls, inst: Instance, orbit_period: float | None = None) -> DayClock:
        period = None if orbit_period is None else float(orbit_period)
        return cls(tuple(0.0 if period is None else k * period for k in range(inst.num_orbits)), period)

    def local(self, k: int, t: float) -> float:
        """Day time `t` on orbit k's own clock."""
        return t - self.offsets[k]

    def horizon(self, inst: Instance) -> tuple[float, float]:
        """(the first window's opening, the last window's closing) on the day's clock."""
        opens = [self.offsets[k] + float(o.start.min()) for k, o in enumerate(inst.orbits) if o.num_windows]
        closes = [self.offsets[k] + float(o.end.max()) for k, o in enumerate(inst.orbits) if o.num_windows]
        return (min(opens), max(closes)) if opens else (0.0, 0.0)


def fixed_prefix(inst: Instance, orbits: Fixed, clock: DayClock, now: float) -> Fixed:
    """Per orbit, the observations of a schedule (as (window, start)) that started before `now`:
    over, or in progress. A schedule is in time order, so they are a prefix of each orbit's list."""
    return [[(j, s) for j, s in seq if s < clock.local(k, now)] for k, seq in enumerate(orbits)]


def known_instance(inst: Instance, outcomes: dict[tuple[int, int], bool], forecast: dict[tuple[int, int], float],
                   name: str | None = None) -> Instance:
    """`inst` with what is known folded into p: a forecast's p for the windows it names, then 1 for
    an observation seen clear and 0 for one seen under cloud; keys are (orbit, window)."""
    p = [o.p.copy() for o in inst.orbits]
    for (k, j), value in forecast.items():
        p[k][j] = value
    for (k, j), clear in outcomes.items():
        p[k][j] = 1.0 if clear else 0.0
    return with_p(inst, p, name)


def with_p(inst: Instance, p: list[np.ndarray], name: str | None = None) -> Instance:
    """`inst` with orbit k's probabilities `p[k]` (and another name, if given)."""
    orbits = tuple(dataclasses.replace(o, p=np.asarray(pk, dtype=np.float64)) for o, pk in zip(inst.orbits, p))
    return dataclasses.replace(inst, orbits=orbits, name=name or inst.name)


def only_windows(inst: Instance, keep: list[np.ndarray], name: str | None = None) -> Instance:
    """`inst` with only the windows `keep[k]` (bool [W_k]) of each orbit, at p = 1: a clairvoyant's
    instance, where the clear windows are known and the clouded ones are worth nothing."""
    orbits = []
    for o, mask in zip(inst.orbits, keep):
        ids = np.flatnonzero(mask)
        orbits.append(dataclasses.replace(
            o, task=o.task[ids], start=o.start[ids], end=o.end[ids], duration=o.duration[ids], latest_start=o.latest_start[ids],
            p=np.ones(ids.size), setup_time=o.setup_time[np.ix_(ids, ids)], slew_energy=o.slew_energy[np.ix_(ids, ids)]))
    return dataclasses.replace(inst, orbits=tuple(orbits), name=name or inst.name)


@dataclass(frozen=True)
class Residual:
    """The instance left to plan at T, and how its windows map back to the day's (orbits are kept,
    with no window where nothing is left, so orbit k is the day's orbit k)."""

    instance: Instance  # the day's M orbits with the windows left, its n tasks at profit w_i f_i
    window_of: tuple[np.ndarray, ...]  # [M] per residual orbit, the day's window id of each of its windows
    fixed: Fixed  # [M] per orbit of the day, its fixed observations
    not_before: tuple[float, ...]  # [M] per orbit, T on its clock: nothing new starts earlier
    remaining_failure: np.ndarray  # [n] f_i, the chance the fixed observations all miss task i

    def windows_of_day(self, windows: list[list[int]]) -> list[list[int]]:
        """Residual window sequences -> the day's window ids, per orbit of the day (new part only)."""
        return [[int(ids[j]) for j in seq] for ids, seq in zip(self.window_of, windows)]

    def windows_of_residual(self, day_windows: list[list[int]]) -> list[list[int]]:
        """The day's window sequences (e.g. the previous plan's) -> residual ids, dropping windows
        the residual does not have (fixed, gone, or of a task already seen)."""
        out = []
        for ids, seq in zip(self.window_of, day_windows):
            index = {int(j): i for i, j in enumerate(ids)}
            out.append([index[j] for j in seq if j in index])
        return out


def residual(known: Instance, fixed: Fixed, clock: DayClock, now: float) -> Residual:
    """The instance left at `now` (module doc). With nothing fixed and nothing past (T at or before
    every window), it is `known` itself: a re-plan at the start of the day is a solve."""
    from ..check import failure_product

    fail = failure_product(known, [[j for j, _ in seq] for seq in fixed])
    not_before = tuple(clock.local(k, now) for k in range(known.num_orbits))
    if not any(fixed) and all(o.num_windows == 0 or float(o.start.min()) >= t for o, t in zip(known.orbits, not_before)):
        ids = tuple(np.arange(o.num_windows) for o in known.orbits)
        return Residual(known, ids, fixed, not_before, fail)
    orbits, window_of = [], []
    for k, (o, prefix) in enumerate(zip(known.orbits, fixed)):
        cut, ids = _residual_orbit(o, prefix, not_before[k], fail)
        orbits.append(cut)
        window_of.append(ids)
    inst = dataclasses.replace(known, profit=known.profit * fail, orbits=tuple(orbits))
    return Residual(inst, tuple(window_of), fixed, not_before, fail)


def _residual_orbit(o: Orbit, prefix: list[tuple[int, float]], now: float, fail: np.ndarray):
    """(the residual Orbit, the day's ids of its windows); an orbit with nothing left keeps no window."""
    origin = o.origin
    seen = {int(o.task[j]) for j, _ in prefix}
    if prefix:
        last, start = prefix[-1]
        ready = start + o.duration[last]
        reach = ready + o.setup_time[last]  # [W] earliest start of each window right after the fixed part
    else:
        last, reach = None, np.full(o.num_windows, -np.inf)
    earliest = np.maximum(np.maximum(o.start, reach), now)
    keep = np.array([
        (earliest[j] - origin <= o.latest_start[j] - origin + TIME_TOL) and int(o.task[j]) not in seen and fail[o.task[j]] > 0
        for j in range(o.num_windows)], dtype=bool)
    ids = np.flatnonzero(keep)
    used = [j for j, _ in prefix]
    seconds = float(sum(o.duration[j] for j in used))
    slews = float(sum(o.slew_energy[a, b] for a, b in zip(used, used[1:])))
    reserve = float(o.slew_energy[last, ids].max(initial=0.0)) if last is not None else 0.0
    start = np.minimum(earliest[ids], o.latest_start[ids])  # within TIME_TOL of the latest start: onto it
    start = np.where(start > o.start[ids], start, o.start[ids])  # unmoved windows keep their exact numbers
    cut = Orbit(
        memory_capacity=max(0.0, o.memory_capacity - o.memory_rate * seconds),
        memory_rate=o.memory_rate,
        energy_capacity=max(0.0, o.energy_capacity - o.energy_rate * seconds - slews - reserve),
        energy_rate=o.energy_rate,
        task=o.task[ids], start=start, end=o.end[ids], duration=o.duration[ids],
        latest_start=np.maximum(o.latest_start[ids], start), p=o.p[ids],
        setup_time=o.setup_time[np.ix_(ids, ids)], slew_energy=o.slew_energy[np.ix_(ids, ids)], label=o.label)
    return cut, ids


def merge(known: Instance, res: Residual, windows: list[list[int]]) -> Plan:
    """The whole day: per orbit its fixed part, then the residual plan's windows (residual ids)
    replayed after it at earliest starts, never before T; what does not fit is dropped (`repaired`)."""
    new = res.windows_of_day(windows)
    orbits, dropped = [], 0
    for k, (o, prefix) in enumerate(zip(known.orbits, res.fixed)):
        kept, lost, _, _ = realize_orbit(o, new[k], prefix, res.not_before[k])
        orbits.append(kept)
        dropped += lost
    return Plan(orbits, dropped)
