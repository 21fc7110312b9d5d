"""Orbit-local time with an absolute tolerance (jaxsat/numerics.py): a schedule's feasibility and
every solver's answer must not depend on where the clock's zero is.

Each instance is also shifted to epoch-second times (t ~ 1.7e9, as real planning files use). A slack
relative to the timestamp would there be ~1.7 s; these tests fail with any slack above ~1e-6 s.
"""

import copy
import json

import numpy as np
import pytest
from jaxsat.baselines.exact import solve_exact
from jaxsat.baselines.greedy import greedy_windows, solve_greedy
from jaxsat.check import check_schedule
from jaxsat.engine import Solver
from jaxsat.instance import instance_to_json, parse_instance
from jaxsat.numerics import TIME_TOL

from conftest import FIXTURES, SMALL
from reference import brute_force_optimum

EPOCH = 1_700_000_000.0


def shifted(inst, offset: float = EPOCH, orbit_spacing: float = 5400.0):
    """`inst` with every time of orbit k moved by offset + k * orbit_spacing (the same problem)."""
    data = instance_to_json(inst)
    for k, orbit in enumerate(data["orbits"]):
        for w in orbit["windows"]:
            w["start"] += offset + k * orbit_spacing
            w["end"] += offset + k * orbit_spacing
    return parse_instance(data, f"{inst.name}@epoch")


def shifted_schedule(schedule: dict, offset: float = EPOCH, orbit_spacing: float = 5400.0) -> dict:
    out = copy.deepcopy(schedule)
    for k, seq in enumerate(out["orbits"]):
        for obs in seq:
            obs["start"] += offset + k * orbit_spacing
    return out


@pytest.fixture
def epoch_hand(hand_instance):
    schedule = json.loads((FIXTURES / "hand-2x3.schedule.json").read_text())
    return shifted(hand_instance), shifted_schedule(schedule)


def _move(schedule, k, pos, by):
    out = copy.deepcopy(schedule)
    out["orbits"][k][pos]["start"] += by
    return out


def test_checker_at_epoch_seconds(epoch_hand):
    inst, schedule = epoch_hand
    assert check_schedule(inst, schedule).feasible
    # 1.5 s before the window opens (w0 of orbit 0 opens at EPOCH + 10).
    bad = check_schedule(inst, _move(schedule, 0, 0, -1.5))
    assert not bad.feasible and any("before window 0 opens" in v for v in bad.violations)
    # w1 (fixed, ready at 20 + setup 4 = 24): 0.5 s early breaks both its window and the setup.
    bad = check_schedule(inst, _move(schedule, 0, 1, -0.5))
    assert any("setup" in v for v in bad.violations) and any("opens" in v for v in bad.violations)
    # Agile w2 may start in [34, 35]: 1.5 s late ends after it closes.
    bad = check_schedule(inst, _move(schedule, 0, 2, 1.5))
    assert any("ends after window 2 closes" in v for v in bad.violations)
    # The tolerance is absolute: just inside it is feasible, just outside is not.
    assert check_schedule(inst, _move(schedule, 0, 2, 1.0 + TIME_TOL / 2)).feasible
    assert not check_schedule(inst, _move(schedule, 0, 2, 1.0 + 4 * TIME_TOL)).feasible


def test_claimed_value_must_be_finite_and_right(epoch_hand):
    inst, schedule = epoch_hand
    for claim in (float("nan"), float("inf"), 9.31):
        report = check_schedule(inst, {**schedule, "expected_value": claim})
        assert not report.feasible and "$.expected_value" in report.violations[0]


def test_greedy_and_exact_shift_invariant(tiny_instances):
    for inst in tiny_instances[:12]:
        moved = shifted(inst)
        assert greedy_windows(moved) == greedy_windows(inst), inst.name
        greedy = solve_greedy(moved)
        assert check_schedule(moved, greedy.document).feasible
        optimum = brute_force_optimum(inst)
        for model in ("sets", "circuit"):
            r = solve_exact(moved, time_limit=20.0, model_kind=model)
            assert r.status == "OPTIMAL" and r.value == pytest.approx(optimum, abs=1e-9), (inst.name, model)
            assert check_schedule(moved, r.document).feasible and r.document["solver"]["repaired"] == 0


def test_solve_shift_invariant(tiny_instances):
    insts = tiny_instances[:8]
    here = Solver(SMALL, seed=0).solve(insts)
    there = Solver(SMALL, seed=0).solve([shifted(i) for i in insts])
    for a, b in zip(here, there):
        assert b.report.feasible
        assert check_schedule(b.instance, b.document).feasible
        assert b.report.value == pytest.approx(a.report.value, abs=1e-9), a.instance.name
        starts = [o["start"] - b.instance.orbits[k].origin for k, seq in enumerate(b.document["orbits"]) for o in seq]
        ref = [o["start"] - a.instance.orbits[k].origin for k, seq in enumerate(a.document["orbits"]) for o in seq]
        np.testing.assert_allclose(starts, ref, atol=1e-6)
