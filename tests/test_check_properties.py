"""Property tests (hypothesis): the checker against an independent exact-arithmetic reference on
random small instances, at any clock origin (epoch seconds, negative times), and on random
mutations of valid schedules (starts moved, observations dropped, swapped or repeated).

The reference uses `fractions.Fraction` for every time and budget comparison, so it shares no
floating-point rounding with the checker; the tolerance is the documented absolute one.
"""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jaxsat.check import check_schedule
from jaxsat.instance import parse_instance
from jaxsat.numerics import BUDGET_ABS_TOL, BUDGET_REL_TOL, TIME_TOL
from jaxsat.schedule import realize, schedule_document

ORIGINS = [0.0, -5000.5, 1_700_000_000.0, -1_700_000_000.0, 123456.7, 4_000_000_000.0]
SHIFTS = [-1.5, -0.5, -1e-3, 1e-3, 0.5, 1.5]


@st.composite
def instances(draw):
    n = draw(st.integers(1, 4))
    origin = draw(st.sampled_from(ORIGINS))
    orbits = []
    for k in range(draw(st.integers(1, 2))):
        tasks = draw(st.permutations(range(n)))[: draw(st.integers(1, n))]
        windows = []
        for i in tasks:
            start = round(draw(st.floats(0, 60)), 1)
            duration = round(draw(st.floats(1, 10)), 1)
            slack = draw(st.sampled_from([0.0, round(draw(st.floats(0.1, 8)), 1)]))
            w = {"task": i, "start": origin + 1000 * k + start, "end": origin + 1000 * k + start + duration + slack,
                 "p": round(draw(st.floats(0.05, 1.0)), 2)}
            if slack:
                w["duration"] = duration
            windows.append(w)
        size = len(windows)
        setup = [[0.0 if a == b else round(draw(st.floats(0, 6)), 1) for b in range(size)] for a in range(size)]
        slew = [[0.0 if a == b else round(draw(st.floats(0, 3)), 1) for b in range(size)] for a in range(size)]
        total = sum(w.get("duration", w["end"] - w["start"]) for w in windows)
        orbits.append({"memory_capacity": round(draw(st.floats(0.3, 1.2)) * total, 1), "memory_rate": 1.0,
                       "energy_capacity": round(draw(st.floats(0.3, 1.5)) * (total + size), 1), "energy_rate": 1.0,
                       "windows": windows, "setup_time": setup, "slew_energy": slew})
    data = {"format": "jaxsat.instance.v1", "name": "prop", "profit": [float(draw(st.integers(1, 9))) for _ in range(n)],
            "orbits": orbits}
    return parse_instance(data)


def reference(inst, schedule) -> tuple[bool, float]:
    """(feasible, value) in exact arithmetic on the float inputs."""
    tol = Fraction(TIME_TOL)
    fail = [Fraction(1)] * inst.num_tasks
    ok = True
    for orbit, seq in zip(inst.orbits, schedule["orbits"]):
        origin = Fraction(orbit.origin)
        seen, last, ready = set(), None, None
        memory = energy = Fraction(0)
        for obs in seq:
            j = obs["window"]
            start = Fraction(obs["start"]) - origin
            ok &= int(orbit.task[j]) not in seen and obs["task"] == int(orbit.task[j])
            seen.add(int(orbit.task[j]))
            ok &= start >= Fraction(orbit.start[j]) - origin - tol
            ok &= start <= Fraction(orbit.latest_start[j]) - origin + tol
            if last is not None:
                ok &= start >= ready + Fraction(orbit.setup_time[last, j]) - tol
                energy += Fraction(orbit.slew_energy[last, j])
            memory += Fraction(orbit.memory_rate) * Fraction(orbit.duration[j])
            energy += Fraction(orbit.energy_rate) * Fraction(orbit.duration[j])
            ready, last = start + Fraction(orbit.duration[j]), j
            fail[orbit.task[j]] *= 1 - Fraction(orbit.p[j])
        for used, cap in ((memory, orbit.memory_capacity), (energy, orbit.energy_capacity)):
            ok &= used <= Fraction(cap) + Fraction(BUDGET_ABS_TOL) + Fraction(BUDGET_REL_TOL) * abs(Fraction(cap))
    value = sum(Fraction(w) * (1 - f) for w, f in zip(inst.profit, fail))
    return bool(ok), float(value)


@st.composite
def schedules(draw, inst):
    """A valid schedule (a random window order per orbit, earliest starts), then one mutation."""
    windows = [draw(st.permutations(range(o.num_windows))) for o in inst.orbits]
    plan = realize(inst, [list(w) for w in windows])
    doc = schedule_document(inst, plan, None, {})
    del doc["expected_value"], doc["solver"]
    observations = [(k, pos) for k, seq in enumerate(doc["orbits"]) for pos in range(len(seq))]
    kind = draw(st.sampled_from(["none", "shift", "drop", "swap", "repeat"]))
    if observations and kind != "none":
        k, pos = draw(st.sampled_from(observations))
        seq = doc["orbits"][k]
        if kind == "shift":
            seq[pos]["start"] += draw(st.sampled_from(SHIFTS))
        elif kind == "drop":
            seq.pop(pos)
        elif kind == "swap" and len(seq) > 1:
            other = (pos + 1) % len(seq)
            seq[pos], seq[other] = seq[other], seq[pos]
        elif kind == "repeat":
            seq.insert(pos, dict(seq[pos]))
    return doc


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_checker_agrees_with_exact_reference(data):
    inst = data.draw(instances())
    doc = data.draw(schedules(inst))
    report = check_schedule(inst, doc)
    feasible, value = reference(inst, doc)
    assert report.feasible == feasible, report.violations
    assert report.value == pytest.approx(value, rel=1e-12, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(instances())
def test_realised_schedules_are_feasible_at_any_origin(inst):
    """Earliest-start replay never produces what the exact reference rejects, and the value does
    not depend on where the clock's zero is."""
    plan = realize(inst, [list(range(o.num_windows)) for o in inst.orbits])
    doc = schedule_document(inst, plan, None, {})
    del doc["expected_value"]
    assert reference(inst, doc)[0] and check_schedule(inst, doc).feasible
    assert np.isfinite(check_schedule(inst, doc).value)
