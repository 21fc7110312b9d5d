"""The feasibility checker: plain NumPy/Python in float64, sharing no code with the JAX search.

It is the last word on every schedule jaxsat writes: `solve` refuses to write a schedule this module
rejects, and the value in every result file is the one computed here. Because it must catch bugs in
the search, it re-derives every constraint from the instance rather than trusting any number the
schedule carries (only `start` times are taken from the schedule, and they are checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InstanceError
from .instance import Instance, load_instance, read_strict_json, short_repr
from .numerics import TIME_TOL, budget_tolerance

SCHEDULE_FORMAT = "jaxsat.schedule.v1"

@dataclass
class CheckReport:
    """What the checker found: every violation, the recomputed value and per-orbit usage."""

    feasible: bool
    value: float
    violations: list[str] = field(default_factory=list)
    memory_used: list[float] = field(default_factory=list)  # [M]
    energy_used: list[float] = field(default_factory=list)  # [M]
    observations: int = 0


def failure_product(inst: Instance, observed: list[list[int]], skip_orbit: int | None = None) -> np.ndarray:
    """[n] float64: per task, prod over its observations of (1 - p), the chance every one fails;
    `observed[k]` = window ids in orbit k, orbit `skip_orbit` left out. The one place this product
    is formed (the checker's value, greedy, the orbit subproblem and the cloud draws use it), always
    in orbit order, then sequence order, so every caller rounds alike."""
    fail = np.ones(inst.num_tasks)
    for k, (orbit, windows) in enumerate(zip(inst.orbits, observed)):
        if k != skip_orbit:
            for j in windows:
                fail[orbit.task[j]] *= 1.0 - orbit.p[j]
    return fail


def expected_value(inst: Instance, observed: list[list[int]]) -> float:
    """Sum_i w_i (1 - prod_{k: i observed in k} (1 - p_i^k)); `observed[k]` = window ids in orbit k."""
    return float(np.sum(inst.profit * (1.0 - failure_product(inst, observed))))


def check_schedule(inst: Instance, schedule: dict) -> CheckReport:
    """Check a parsed `jaxsat.schedule.v1` dict against `inst`; never raises on bad content."""
    bad: list[str] = []
    if not isinstance(schedule, dict):
        return CheckReport(False, 0.0, ["$: schedule is not a JSON object"])
    if schedule.get("format") != SCHEDULE_FORMAT:
        bad.append(f"$.format: expected {SCHEDULE_FORMAT!r}, got {schedule.get('format')!r}")
    if schedule.get("instance") != inst.name:
        bad.append(f"$.instance: schedule is for {schedule.get('instance')!r}, instance is {inst.name!r}")
    orbits = schedule.get("orbits")
    if not isinstance(orbits, list) or len(orbits) != inst.num_orbits:
        got = len(orbits) if isinstance(orbits, list) else type(orbits).__name__
        bad.append(f"$.orbits: expected a list of {inst.num_orbits} orbits, got {got}")
        return CheckReport(False, 0.0, bad)

    observed: list[list[int]] = []
    memory_used, energy_used = [], []
    for k, (orbit, seq) in enumerate(zip(inst.orbits, orbits)):
        chosen, mem, energy = _check_orbit(inst, k, orbit, seq, bad)
        observed.append(chosen)
        memory_used.append(mem)
        energy_used.append(energy)

    value = expected_value(inst, observed)
    claimed = schedule.get("expected_value")
    if claimed is not None:
        if (
            isinstance(claimed, bool)
            or not isinstance(claimed, (int, float))
            or not np.isfinite(claimed)
            or not abs(claimed - value) <= 1e-6 * max(1.0, abs(value))
        ):
            bad.append(f"$.expected_value: schedule claims {claimed!r}, recomputed {value:.9g}")
    return CheckReport(not bad, value, bad, memory_used, energy_used, sum(len(c) for c in observed))


def _check_orbit(inst: Instance, k: int, orbit, seq, bad: list[str]) -> tuple[list[int], float, float]:
    path = f"$.orbits[{k}]"
    if not isinstance(seq, list):
        bad.append(f"{path}: expected a list of observations")
        return [], 0.0, 0.0
    chosen: list[int] = []
    starts: list[float] = []  # orbit-local
    origin = orbit.origin
    seen_tasks: set[int] = set()
    for pos, obs in enumerate(seq):
        p = f"{path}[{pos}]"
        if not isinstance(obs, dict):
            bad.append(f"{p}: expected an object with window, task, start")
            continue
        j, task, start = obs.get("window"), obs.get("task"), obs.get("start")
        if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j < orbit.num_windows:
            bad.append(f"{p}.window: {j!r} is not a window of orbit {k} (0..{orbit.num_windows - 1})")
            continue
        if isinstance(start, bool) or not isinstance(start, (int, float)) or not np.isfinite(start):
            bad.append(f"{p}.start: expected a finite number, got {start!r}")
            continue
        if task != int(orbit.task[j]):
            bad.append(f"{p}.task: window {j} observes task {int(orbit.task[j])}, schedule says {task!r}")
        if int(orbit.task[j]) in seen_tasks:
            bad.append(f"{p}: task {int(orbit.task[j])} observed twice in orbit {k}")
        seen_tasks.add(int(orbit.task[j]))
        start = float(start)
        # Orbit-local time, absolute tolerance (numerics.py): never a slack that grows with t.
        local = start - origin
        if local < orbit.start[j] - origin - TIME_TOL:
            bad.append(f"{p}.start: {start:.17g} is before window {j} opens at {orbit.start[j]:.17g}")
        if local > orbit.latest_start[j] - origin + TIME_TOL:
            bad.append(
                f"{p}.start: {start:.17g} + duration {orbit.duration[j]:.9g} ends after window {j} closes at {orbit.end[j]:.17g}"
            )
        if chosen:
            a = chosen[-1]
            ready = starts[-1] + orbit.duration[a] + orbit.setup_time[a, j]
            if local < ready - TIME_TOL:
                bad.append(
                    f"{p}.start: {start:.17g} is before {origin + ready:.17g} = start of window {a} + its duration"
                    f" + setup_time[{a}][{j}] (time order / setup)"
                )
        chosen.append(j)
        starts.append(local)

    observed_seconds = float(sum(orbit.duration[j] for j in chosen))
    mem = orbit.memory_rate * observed_seconds
    slew = float(sum(orbit.slew_energy[a, b] for a, b in zip(chosen, chosen[1:])))
    energy = orbit.energy_rate * observed_seconds + slew
    if mem > orbit.memory_capacity + budget_tolerance(orbit.memory_capacity):
        bad.append(f"{path}: memory {mem:.9g} exceeds capacity {orbit.memory_capacity:.9g}")
    if energy > orbit.energy_capacity + budget_tolerance(orbit.energy_capacity):
        bad.append(f"{path}: energy {energy:.9g} (observation + slew) exceeds capacity {orbit.energy_capacity:.9g}")
    return chosen, mem, energy


_SCHEDULE_KEYS = {"format", "instance", "instance_sha256", "expected_value", "normalized_value", "orbits", "solver"}
_OBSERVATION_KEYS = {"window", "task", "start"}


def document_windows(schedule: dict) -> list[list[int]]:
    """Per orbit, the window indices a `jaxsat.schedule.v1` document observes, in its order."""
    return [[obs["window"] for obs in seq] for seq in schedule["orbits"]]


def load_schedule(path) -> dict:
    """Read a schedule file strictly: JSON without NaN / Infinity or duplicate keys, known fields of
    the right types. A bad file raises InstanceError naming the file and the JSON path (exit 2);
    whether the schedule is feasible is `check_schedule`'s question (exit 1)."""
    file = str(path)
    data = read_strict_json(path, "a schedule")

    def number(value, where) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or abs(value) > 1e300 or not math.isfinite(value):
            raise InstanceError(file, where, f"expected a finite number, got {short_repr(value)}")

    if not isinstance(data, dict):
        raise InstanceError(file, "$", "expected an object")
    for key in sorted(data.keys() - _SCHEDULE_KEYS):
        raise InstanceError(file, f"$.{key}", f"unknown field (allowed: {', '.join(sorted(_SCHEDULE_KEYS))})")
    for key in ("format", "instance", "orbits"):
        if key not in data:
            raise InstanceError(file, f"$.{key}", "missing")
    for key in ("format", "instance", "instance_sha256"):
        if key in data and not isinstance(data[key], str):
            raise InstanceError(file, f"$.{key}", "expected a string")
    for key in ("expected_value", "normalized_value"):
        if key in data:
            number(data[key], f"$.{key}")
    if not isinstance(data["orbits"], list):
        raise InstanceError(file, "$.orbits", "expected an array of orbits")
    for k, seq in enumerate(data["orbits"]):
        if not isinstance(seq, list):
            raise InstanceError(file, f"$.orbits[{k}]", "expected an array of observations")
        for pos, obs in enumerate(seq):
            where = f"$.orbits[{k}][{pos}]"
            if not isinstance(obs, dict):
                raise InstanceError(file, where, "expected an object with window, task, start")
            for key in sorted(obs.keys() ^ _OBSERVATION_KEYS):
                raise InstanceError(file, f"{where}.{key}", "unknown field" if key in obs else "missing")
            for key in ("window", "task"):
                if isinstance(obs[key], bool) or not isinstance(obs[key], int) or abs(obs[key]) >= 2**62:
                    raise InstanceError(file, f"{where}.{key}", f"expected an integer index, got {short_repr(obs[key])}")
            number(obs["start"], f"{where}.start")
    return data


def load_checked(instance_path: Path, schedule_path: Path) -> tuple[Instance, dict, CheckReport]:
    """(instance, schedule document, the checker's report) of two files; the caller decides what
    an infeasible schedule means (`report.feasible`)."""
    inst = load_instance(instance_path)
    schedule = load_schedule(schedule_path)
    return inst, schedule, check_schedule(inst, schedule)
