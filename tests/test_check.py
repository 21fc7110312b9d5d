"""The NumPy checker against a schedule worked by hand, and one case per violated constraint.

hand-2x3 (tests/fixtures): profits 4, 3, 5.
Orbit 0: w0 task 0 [10,20] p .5; w1 task 1 [24,32] p .6; w2 task 2 [15,40] agile 5 s p .8.
  w0 at 10 (ends 20) -> w1 at 24 = 20 + setup 4 (ends 32) -> w2 at 34 = 32 + setup 2 (ends 39 <= 40).
  memory 10 + 8 + 5 = 23 <= 30; energy 23 + slew 2 + slew 1 = 26 <= 40.
Orbit 1: w1 task 0 [5,15] p .75 (memory 10 <= 12, energy 1.5 * 10 = 15 <= 20).
Value: task 0: 4 (1 - .5 * .25) = 3.5; task 1: 3 * .6 = 1.8; task 2: 5 * .8 = 4.0; total 9.3.
"""

import copy
import dataclasses
import json

import pytest
from jaxsat.check import check_schedule, expected_value
from jaxsat.cli import main

from conftest import FIXTURES


@pytest.fixture
def schedule():
    return json.loads((FIXTURES / "hand-2x3.schedule.json").read_text())


def test_hand_worked_value(hand_instance, schedule):
    report = check_schedule(hand_instance, schedule)
    assert report.feasible, report.violations
    assert report.value == pytest.approx(9.3, abs=1e-12)
    assert report.memory_used == pytest.approx([23.0, 10.0])
    assert report.energy_used == pytest.approx([26.0, 15.0])
    assert expected_value(hand_instance, [[0, 1, 2], [1]]) == pytest.approx(9.3)
    # Redundancy: task 0 seen twice counts 1 - (1-.5)(1-.75), not .5 + .75.
    assert expected_value(hand_instance, [[0], [1]]) == pytest.approx(4 * (1 - 0.5 * 0.25))


def test_check_command_exit_codes(schedule, tmp_path, capsys):
    assert main(["check", str(FIXTURES / "hand-2x3.instance.json"), str(FIXTURES / "hand-2x3.schedule.json")]) == 0
    assert "feasible" in capsys.readouterr().out
    schedule["orbits"][0][0]["start"] = 9
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(schedule))
    assert main(["check", str(FIXTURES / "hand-2x3.instance.json"), str(bad)]) == 1
    assert "before window 0 opens" in capsys.readouterr().out


def _set(schedule, orbit, pos, **fields):
    s = copy.deepcopy(schedule)
    s["orbits"][orbit][pos].update(fields)
    return s


def _with_orbit(inst, k, **changes):
    orbits = list(inst.orbits)
    orbits[k] = dataclasses.replace(orbits[k], **changes)
    return dataclasses.replace(inst, orbits=tuple(orbits))


@pytest.mark.parametrize(
    "mutate, expect",
    [
        (lambda s: _set(s, 0, 0, start=9), "before window 0 opens"),
        (lambda s: _set(s, 0, 2, start=35.5), "ends after window 2 closes"),
        (lambda s: _set(s, 0, 2, start=33.5), "setup_time[1][2]"),
        (lambda s: {**s, "orbits": [[s["orbits"][0][1], s["orbits"][0][0]], s["orbits"][1]]}, "time order"),
        (lambda s: {**s, "orbits": [[s["orbits"][0][0], {"window": 2, "task": 2, "start": 23}, {"window": 2, "task": 2, "start": 30}], []]}, "observed twice"),
        (lambda s: _set(s, 1, 0, task=2), "observes task 0"),
        (lambda s: _set(s, 1, 0, window=7), "is not a window of orbit 1"),
        (lambda s: _set(s, 1, 0, start="soon"), "expected a finite number"),
        (lambda s: {**s, "orbits": s["orbits"][:1]}, "expected a list of 2 orbits"),
        (lambda s: {**s, "instance": "other"}, "schedule is for 'other'"),
        (lambda s: {**s, "expected_value": 9.4}, "recomputed 9.3"),
        (lambda s: {**s, "format": "jaxsat.schedule.v0"}, "$.format"),
    ],
)
def test_each_violation_is_reported(hand_instance, schedule, mutate, expect):
    report = check_schedule(hand_instance, mutate(schedule))
    assert not report.feasible
    assert any(expect in v for v in report.violations), report.violations


def test_memory_budget(hand_instance, schedule):
    tight = _with_orbit(hand_instance, 0, memory_capacity=22.0)  # needs 23
    report = check_schedule(tight, schedule)
    assert [v for v in report.violations] == ["$.orbits[0]: memory 23 exceeds capacity 22"]


def test_energy_budget_counts_slew(hand_instance, schedule):
    # Observation energy is 23 <= 25; only the slews (2 + 1) push it to 26.
    tight = _with_orbit(hand_instance, 0, energy_capacity=25.0)
    report = check_schedule(tight, schedule)
    assert len(report.violations) == 1 and "energy 26 (observation + slew) exceeds capacity 25" in report.violations[0]
    # No setup or slew from the orbit's start: a lone window costs only its observation energy.
    assert check_schedule(_with_orbit(hand_instance, 1, energy_capacity=15.0), schedule).feasible


def test_within_tolerance_is_feasible(hand_instance, schedule):
    # JSON round trips of decimal times may land a few ulps past a bound.
    assert check_schedule(hand_instance, _set(schedule, 0, 1, start=24 - 1e-9)).feasible
