"""Reference solvers: CP-SAT equals brute force; greedy and rollout-only write checked schedules."""

import dataclasses
import json

import numpy as np
import pytest
from jaxsat.baselines.exact import solve_exact
from jaxsat.baselines.greedy import greedy_until, greedy_windows, solve_greedy
from jaxsat.check import check_schedule
from jaxsat.cli import main
from jaxsat.engine import Solver
from jaxsat.generate import generate_instance
from jaxsat.instance import load_instance

from conftest import FIXTURES, SMALL
from reference import brute_force_optimum, plain_greedy_windows


@pytest.mark.parametrize("model_kind", ["sets", "circuit"])
def test_exact_equals_brute_force(tiny_instances, model_kind):
    for inst in tiny_instances:
        r = solve_exact(inst, time_limit=20.0, model_kind=model_kind)
        assert r.model == model_kind and r.document["solver"]["model"] == model_kind
        assert r.status == "OPTIMAL", inst.name
        assert r.value == pytest.approx(brute_force_optimum(inst), abs=1e-9), inst.name
        assert r.bound == pytest.approx(r.value, abs=1e-5)
        assert check_schedule(inst, r.document).feasible
        assert r.document["solver"]["repaired"] == 0  # the integer model's rounding is conservative


def test_window_sets_are_exactly_the_feasible_maximal_sets(tiny_instances):
    """Every enumerated set replays feasibly; every feasible set lies inside an enumerated one."""
    import itertools

    from jaxsat.baselines.exact import orbit_window_sets
    from jaxsat.schedule import realize_orbit

    for inst in tiny_instances[:12]:
        for o in inst.orbits:
            sets = orbit_window_sets(o, 10_000)
            for seq in sets:
                assert realize_orbit(o, list(seq))[1] == 0
            kept = [set(seq) for seq in sets]
            for r in range(o.num_windows + 1):
                for subset in itertools.combinations(range(o.num_windows), r):
                    if any(realize_orbit(o, list(order))[1] == 0 for order in itertools.permutations(subset)):
                        assert any(set(subset) <= k for k in kept), (inst.name, subset)
            assert orbit_window_sets(o, 0) is None or sets == [()]


def test_auto_model_proves_9_10_optimal():
    inst = load_instance(FIXTURES.parent.parent / "data" / "sets" / "9-10" / "9-10_s0_01.json")
    r = solve_exact(inst, time_limit=20.0)
    assert r.model == "sets" and r.status == "OPTIMAL" and r.bound == pytest.approx(r.value, abs=1e-4)
    circuit = solve_exact(inst, time_limit=2.0, model_kind="circuit")
    assert circuit.value <= r.value + 1e-9 and circuit.bound >= r.value - 1e-4


def test_exact_command(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["exact", str(FIXTURES / "hand-2x3.instance.json"), "--time-limit", "5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "status OPTIMAL" in printed and "value 9.300000" in printed
    doc = json.loads(out.read_text())
    assert doc["expected_value"] == pytest.approx(9.3) and doc["solver"]["name"] == "cp-sat"
    assert main(["check", str(FIXTURES / "hand-2x3.instance.json"), str(out)]) == 0


def test_exact_is_deterministic_and_relaxes_many_orbit_tasks():
    inst = generate_instance("21-20", 0, 0)  # tasks seen in ~10 of 21 orbits: some exceed the subset limit
    a, b = (solve_exact(inst, time_limit=1.0, seed=3, max_subset_orbits=8, deterministic=True, model_kind="circuit") for _ in range(2))
    assert a.document["orbits"] == b.document["orbits"]
    c, d = (solve_exact(inst, time_limit=5.0, seed=3, max_subset_orbits=8, deterministic=True) for _ in range(2))
    assert c.model == "sets" and c.document["orbits"] == d.document["orbits"] and c.value > 0
    assert c.relaxed_tasks and c.status != "OPTIMAL" and c.bound >= c.value - 1e-6
    assert a.relaxed_tasks and a.status != "OPTIMAL"  # a relaxed objective is only a bound
    assert a.bound >= a.value - 1e-6


def test_greedy_and_rollout_only_schedules_pass_the_checker(tiny_instances):
    instances = tiny_instances[:8] + [load_instance(FIXTURES / "hand-2x3.instance.json"), generate_instance("9-30", 0, 0)]
    optima = [brute_force_optimum(i) for i in instances[:9]]
    for inst, opt in zip(instances, optima + [np.inf]):
        r = solve_greedy(inst)
        assert check_schedule(inst, r.document).feasible
        assert r.report.value <= opt + 1e-9
    rollout_only = Solver(dataclasses.replace(SMALL, variant="rollout"), seed=0).solve(instances)
    for inst, r, opt in zip(instances, rollout_only, optima + [np.inf]):
        assert check_schedule(inst, r.document).feasible and r.report.value <= opt + 1e-9
        assert r.document["solver"]["tree_nodes"] == 1  # no tree was built


def test_greedy_command_writes_checked_files(tmp_path):
    out = tmp_path / "g"
    assert main(["greedy", str(FIXTURES / "hand-2x3.instance.json"), "--out", str(out)]) == 0
    doc = json.loads((out / "hand-2x3.schedule.json").read_text())
    inst = load_instance(FIXTURES / "hand-2x3.instance.json")
    report = check_schedule(inst, doc)
    assert report.feasible and doc["expected_value"] == report.value
    assert report.value == pytest.approx(9.3)  # greedy happens to be optimal here
    assert "greedy" in (out / "summary.csv").read_text()


def test_vectorised_greedy_equals_the_plain_one(tiny_instances):
    """Window for window on the tiny instances (agile windows, arbitrary setups) and on generated
    sets with dense orbits, where positions and candidates tie most often."""
    dense = [generate_instance(name, i, 4) for name in ("9-40", "21-60") for i in range(2)]
    for inst in tiny_instances + dense:
        assert greedy_windows(inst) == plain_greedy_windows(inst), inst.name


def test_greedy_stopped_early_is_feasible_and_shorter():
    inst = generate_instance("21-60", 0, 4)
    full, complete = greedy_until(inst, None)
    cut, stopped = greedy_until(inst, 0.0)  # a deadline already past: nothing inserted
    assert complete and not stopped and all(seq == [] for seq in cut)
    assert solve_greedy(inst).report.value > 0 and sum(map(len, full)) > 0


def test_exact_without_a_solution_writes_strict_json(tmp_path, capsys):
    """CP-SAT stopped before its first solution: an empty checked schedule, bound null (no NaN)."""
    inst = generate_instance("9-60", 0, 0)
    r = solve_exact(inst, time_limit=1e-9, deterministic=True, model_kind="circuit")
    assert r.status == "UNKNOWN" and r.value == 0.0
    text = json.dumps(r.document, allow_nan=False)
    assert json.loads(text)["solver"]["best_bound"] is None
    assert check_schedule(inst, r.document).feasible


@pytest.mark.parametrize("model_kind", ["sets", "circuit"])
def test_exact_hint_starts_from_the_hinted_value(model_kind):
    """Hinted with greedy's schedule, CP-SAT stopped early still returns at least greedy's value
    (on this instance the circuit model finds 94.5 without it in the same deterministic time)."""
    inst = generate_instance("9-20", 0, 0)
    greedy = solve_greedy(inst)
    hint = [[obs["window"] for obs in seq] for seq in greedy.document["orbits"]]
    r = solve_exact(inst, time_limit=0.5, deterministic=True, model_kind=model_kind, hint=hint)
    assert r.value >= greedy.report.value - 1e-9 > 0
    assert check_schedule(inst, r.document).feasible
