"""From the search's action sequence to a `jaxsat.schedule.v1` document.

The search decides in float32 on padded arrays; here the chosen window sequence is replayed on the
original float64 instance to get exact start times (earliest feasible start, as the env does). If a
float32 rounding let through an observation that float64 rejects, that observation is dropped and
counted in `repaired`; the checker then has the final word.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .check import SCHEDULE_FORMAT, CheckReport, check_schedule
from .instance import Instance, Orbit
from .numerics import TIME_TOL, budget_tolerance


@dataclass
class Plan:
    """Per orbit, the observations as (window, start) in execution order."""

    orbits: list[list[tuple[int, float]]]
    repaired: int = 0  # observations dropped because float64 found them infeasible

    @property
    def windows(self) -> list[list[int]]:
        return [[j for j, _ in seq] for seq in self.orbits]


def decode_actions(inst: Instance, actions, end_action: int) -> list[list[int]]:
    """Split an action sequence (windows 0..W-1, `end_action` = end orbit, -1 = padding) per orbit."""
    out: list[list[int]] = [[] for _ in range(inst.num_orbits)]
    k = 0
    for a in np.asarray(actions).tolist():
        if a < 0 or k >= inst.num_orbits:
            break
        if a == end_action:
            k += 1
        else:
            out[k].append(int(a))
    return out


def realize_orbit(orbit: Orbit, seq: list[int], prefix: list[tuple[int, float]] = (),
                  not_before: float = -np.inf) -> tuple[list[tuple[int, float]], int, float, float]:
    """Replay one orbit's window sequence at earliest starts in float64.

    Returns (kept (window, start) pairs, number dropped, memory used, energy used); an observation
    that does not fit (time window, repeat, memory, energy, with the checker's arithmetic) is
    dropped and the replay goes on from the last kept one. With a `prefix` (observations already
    fixed, as (window, start) pairs: a re-plan's executed part) the replay goes on after it, with its
    usage counted, and no new observation starts before the absolute time `not_before`.
    """
    kept: list[tuple[int, float]] = list(prefix)
    origin = orbit.origin  # times are compared orbit-local, with an absolute tolerance (numerics.py)
    fixed = [j for j, _ in prefix]
    mem = orbit.memory_rate * float(sum(orbit.duration[j] for j in fixed))
    energy = orbit.energy_rate * float(sum(orbit.duration[j] for j in fixed)) + float(
        sum(orbit.slew_energy[a, b] for a, b in zip(fixed, fixed[1:])))
    ready, last = (prefix[-1][1] - origin + orbit.duration[fixed[-1]], fixed[-1]) if prefix else (-np.inf, None)
    floor = not_before - origin
    for j in seq:
        setup = orbit.setup_time[last, j] if last is not None else 0.0
        slew = orbit.slew_energy[last, j] if last is not None else 0.0
        latest = orbit.latest_start[j] - origin
        earliest = max(orbit.start[j] - origin, ready + setup, floor)
        d = orbit.duration[j]
        fits = (
            earliest <= latest + TIME_TOL
            and all(j != i for i, _ in kept)
            and mem + orbit.memory_rate * d <= orbit.memory_capacity + budget_tolerance(orbit.memory_capacity)
            and energy + orbit.energy_rate * d + slew <= orbit.energy_capacity + budget_tolerance(orbit.energy_capacity)
        )
        if not fits:
            continue
        local = float(min(earliest, latest))  # within tolerance of latest: clamp onto it
        kept.append((j, origin + local))
        mem += orbit.memory_rate * d
        energy += orbit.energy_rate * d + slew
        ready, last = local + d, j
    return kept, len(seq) - (len(kept) - len(prefix)), mem, energy


def realize(inst: Instance, windows: list[list[int]]) -> Plan:
    """Earliest start times in float64 for every orbit, dropping any observation that does not fit."""
    orbits = [realize_orbit(orbit, seq) for orbit, seq in zip(inst.orbits, windows)]
    return Plan([kept for kept, *_ in orbits], sum(dropped for _, dropped, *_ in orbits))


def schedule_document(inst: Instance, plan: Plan, value: float, solver: dict) -> dict:
    """The `jaxsat.schedule.v1` dict; `value` must be the checker's."""
    return {
        "format": SCHEDULE_FORMAT,
        "instance": inst.name,
        "instance_sha256": inst.digest,  # the content it was made for (a re-run reuses it only for the same)
        "expected_value": value,
        "orbits": [
            [{"window": j, "task": int(orbit.task[j]), "start": start} for j, start in seq]
            for orbit, seq in zip(inst.orbits, plan.orbits)
        ],
        "solver": solver,
    }


def plan_value(inst: Instance, plan: Plan) -> float:
    """The checker's expected value of a plan."""
    return check_schedule(inst, schedule_document(inst, plan, None, {})).value


def checked_document(inst: Instance, plan: Plan, solver: dict) -> tuple[dict, CheckReport]:
    """The schedule document carrying the checker's value, and the checker's verdict on it.

    Raises RuntimeError if the checker rejects it: a bug upstream, and such a schedule is never written.
    """
    document = schedule_document(inst, plan, plan_value(inst, plan), solver)
    report = check_schedule(inst, document)
    if not report.feasible:
        raise RuntimeError(f"{inst.name}: {solver.get('name', 'solver')} produced an infeasible schedule: {report.violations}")
    return document, report
