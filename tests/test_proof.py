"""Proofs of small instances (bound/proof.py) and the pipeline's use of them: a proof is the
brute-force optimum, a proven instance skips the search and carries its optimum as its bound, and
an instance the proof cannot take is solved as before."""

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pytest
from jaxsat.baselines.exact import MAX_TASK_WINDOWS, instance_window_sets, solve_exact
from jaxsat.baselines.greedy import greedy_windows
from jaxsat.bound.gap import lower_bound, relative_gap
from jaxsat.bound.proof import prove, prove_all
from jaxsat.check import check_schedule, expected_value
from jaxsat.instance import load_instance
from jaxsat.parallel.lanes import run_on_lanes
from jaxsat.pipeline import solve_instances
from jaxsat.schedule import checked_document, realize
from jaxsat.settings import Settings

from reference import brute_force_optimum, random_tiny_instance

DATA = Path(__file__).resolve().parent.parent / "data"
# small budgets for the instances a proof does not close
FAST = Settings(simulations=16, batch_rollouts=32, recreate_lanes=16, recreate_steps=20, bound_iterations=20)


@pytest.mark.parametrize("agile", [True, False])
def test_a_proof_is_the_brute_force_optimum(agile):
    rng = np.random.default_rng(20261224 + agile)
    for n in range(20):
        inst = random_tiny_instance(rng, f"proof-{n:02d}", agile=agile)
        p = prove(inst, greedy_windows(inst) if n % 2 else None, 20_000)
        want = brute_force_optimum(inst)
        assert p is not None, inst.name
        assert p.value == pytest.approx(want, abs=1e-9), inst.name
        assert want - 1e-9 <= p.bound <= p.value + 1e-6 * max(1.0, float(inst.profit.max())), inst.name
        _, report = checked_document(inst, realize(inst, p.windows), {"name": "test"})
        assert report.feasible and report.value == pytest.approx(p.value, abs=1e-12)


def test_a_proof_reaches_the_optimum_the_search_missed():
    """9-10_s0_06: the default search stayed at 99.17 % of its optimum at 10 s (three tasks must
    move over three orbits at once); the proof is that optimum, data/optima.json's."""
    inst = load_instance(DATA / "sets" / "9-10" / "9-10_s0_06.json")
    optimum = json.loads((DATA / "optima.json").read_text())["optima"][inst.name]["value"]
    p = prove(inst, greedy_windows(inst), 20_000)
    assert p is not None and p.value == pytest.approx(optimum, abs=1e-6)
    assert p.window_sets == sum(len(s) for s in instance_window_sets(inst, 20_000))


def test_no_proof_where_the_instance_is_too_dense_or_time_is_short(tiny_instances):
    inst = tiny_instances[0]
    sets = instance_window_sets(inst, 20_000)
    total = sum(len(s) for s in sets)
    assert total >= 2
    assert instance_window_sets(inst, total) is not None and instance_window_sets(inst, total - 1) is None
    assert instance_window_sets(inst, 0) is None and prove(inst, None, 0) is None
    assert prove(inst, None, 20_000, seconds=1e-9) is None  # the deadline passed before CP-SAT could start
    # a task with more windows than the exact objective enumerates the subsets of
    many = dataclasses.replace(inst, orbits=[inst.orbits[0]] * (MAX_TASK_WINDOWS + 1))
    assert instance_window_sets(many, 20_000) is None
    assert instance_window_sets(dataclasses.replace(inst, orbits=[inst.orbits[0]] * MAX_TASK_WINDOWS), 20_000) is not None


def test_prove_all_shares_its_seconds_and_is_reproducible_without_them(tiny_instances):
    some = tiny_instances[:4]
    hints = [greedy_windows(inst) for inst in some]
    a = prove_all(some, hints, 20_000)
    b = prove_all(some, hints, 20_000)
    assert all(p is not None for p in a)
    assert [p.windows for p in a] == [p.windows for p in b]  # deterministic time: the same proofs
    assert prove_all(some, hints, 20_000, seconds=0.0) == [None] * 4
    # two CP-SAT attempts at a time, in threads: each instance still gets its own proof, the same
    c = prove_all(some, hints, 20_000, lanes=2)
    assert [p.windows for p in c] == [p.windows for p in a]
    assert [p.value for p in c] == [expected_value(inst, p.windows) for inst, p in zip(some, c)]
    # with a time limit too (wall clock), every instance in its own place
    d = prove_all(some[::-1], hints[::-1], 20_000, seconds=30.0, lanes=2)
    assert all(p is not None and p.proven for p in d)
    assert [p.value for p in d] == pytest.approx([p.value for p in a[::-1]], abs=1e-9)


def test_solve_skips_the_search_of_a_proven_instance(tiny_instances):
    some = tiny_instances[:6]
    results = solve_instances(some, FAST)
    for inst, r in zip(some, results):
        solver = r.document["solver"]
        assert r.winner == "proof" and solver["winner"] == "proof" and r.rollouts == 0, inst.name
        assert r.report.value == pytest.approx(brute_force_optimum(inst), abs=1e-9), inst.name
        report = check_schedule(inst, r.document)
        assert report.feasible and report.value == pytest.approx(r.report.value, abs=1e-12)
        assert solver["bound"]["method"] == "proof" and solver["bound"]["value"] >= r.report.value
        bound = solver["bound"]["value"]
        assert solver["bound"]["gap"] == pytest.approx(1.0 - r.report.value / bound if bound > 0 else 0.0, abs=1e-15)
        assert solver["proof"]["status"] == "OPTIMAL" and solver["times"]["proof_seconds"] > 0


def test_open_and_proven_instances_come_back_in_input_order(tiny_instances):
    """With `proof_sets` between two instances' set counts, one is proven and the other searched;
    both come back where they were, checked, and the searched one has its Lagrangian bound."""
    counts = [sum(len(s) for s in instance_window_sets(inst, 20_000)) for inst in tiny_instances]
    small, large = int(np.argmin(counts)), int(np.argmax(counts))
    assert counts[small] < counts[large]
    order = [tiny_instances[large], tiny_instances[small]]
    results = solve_instances(order, FAST.replace(proof_sets=counts[small]))
    assert [r.instance.name for r in results] == [inst.name for inst in order]
    searched, proven = results
    assert proven.winner == "proof" and searched.winner != "proof" and searched.rollouts > 0
    assert searched.document["solver"]["bound"]["method"] == "lagrange"
    for inst, r in zip(order, results):
        assert check_schedule(inst, r.document).feasible
        assert r.document["solver"]["bound"]["value"] >= brute_force_optimum(inst) - 1e-9


def test_proof_sets_zero_and_the_gap_limit(tiny_instances):
    inst = tiny_instances[1]
    off = solve_instances([inst], FAST.replace(proof_sets=0))[0]
    assert off.winner != "proof" and off.rollouts > 0 and "proof" not in off.document["solver"]
    limited = solve_instances([inst], FAST.replace(gap_limit=1.0))[0]
    assert limited.winner == "proof" and limited.document["solver"]["bound"]["within_gap_limit"] is True


def test_solve_command_writes_proven_schedules_the_same_twice(tmp_path):
    """`jaxsat solve` on two 9-10 files: both proven (winner "proof", the optimum of
    data/optima.json), summary.csv's bound and gap are the files', and a second run writes the
    same files but for their times."""
    import csv

    from jaxsat.cli import main

    files = sorted((DATA / "sets" / "9-10").glob("*.json"))[:2]
    optima = json.loads((DATA / "optima.json").read_text())["optima"]
    docs = []
    for run in ("a", "b"):
        assert main(["solve", *map(str, files), "--out", str(tmp_path / run), "--quiet", "--seed", "2"]) == 0
        docs.append({p.name: json.loads(p.read_text()) for p in sorted((tmp_path / run).glob("*.schedule.json"))})
    rows = {r["instance"]: r for r in csv.DictReader(open(tmp_path / "a" / "summary.csv"))}
    for f in files:
        inst = load_instance(f)
        doc = docs[0][f"{inst.name}.schedule.json"]
        assert check_schedule(inst, doc).feasible and doc["solver"]["winner"] == rows[inst.name]["winner"] == "proof"
        assert doc["expected_value"] == pytest.approx(optima[inst.name]["value"], abs=1e-6)
        bound = doc["solver"]["bound"]
        assert float(rows[inst.name]["bound"]) == pytest.approx(bound["value"], abs=1e-6)
        assert float(rows[inst.name]["gap"]) == pytest.approx(1 - doc["expected_value"] / bound["value"], abs=2e-6)
        assert rows[inst.name]["bound_method"] == bound["method"] == "proof"
        assert doc["solver"]["config"]["proof_sets"] == Settings().proof_sets
    for a, b in zip(docs[0].values(), docs[1].values()):
        for d in (a, b):
            d["solver"].pop("times")
        assert a == b


def test_an_unproven_attempt_better_than_greedy_is_where_the_search_starts(monkeypatch):
    """An attempt that ends without a proof but with a schedule above greedy's hands it to the
    search: the improvement pass starts there ("cp-sat"), the result is never below it, and the
    solver block records the attempt (status FEASIBLE, no bound)."""
    import jaxsat.pipeline as pipeline

    inst = load_instance(DATA / "sets" / "9-10" / "9-10_s0_06.json")
    greedy = greedy_windows(inst)
    best = prove(inst, greedy, 20_000)
    assert best is not None and best.value > checked_document(inst, realize(inst, greedy), {"name": "greedy"})[1].value + 1e-6
    unproven = dataclasses.replace(best, status="FEASIBLE", solver_bound=float("nan"))
    monkeypatch.setattr(pipeline, "prove_all", lambda instances, *args: [unproven])
    r = solve_instances([inst], FAST)[0]
    solver = r.document["solver"]
    assert r.winner != "proof" and solver["improve"]["start"] == "cp-sat"
    assert r.report.value >= best.value - 1e-12 and check_schedule(inst, r.document).feasible
    assert solver["proof"]["status"] == "FEASIBLE" and "bound" not in solver["proof"]
    assert solver["bound"]["method"] == "lagrange" and solver["times"]["proof_seconds"] == best.seconds


def test_an_unproven_attempt_bounds_the_instance_where_it_stopped():
    """CP-SAT stopped by its effort (the default 2 deterministic seconds) without a proof still
    bounds the instance: on two 9-30 files it ends FEASIBLE, and its bound is at or above the
    proven optimum (data/optima.json) and kept in the attempt's block."""
    optima = json.loads((DATA / "optima.json").read_text())["optima"]
    names = ["9-30_s0_02", "9-30_s0_07"]
    instances = [load_instance(DATA / "sets" / "9-30" / f"{name}.json") for name in names]
    attempts = prove_all(instances, [greedy_windows(inst) for inst in instances], 20_000, effort=2.0, lanes=2)
    for inst, a in zip(instances, attempts):
        assert a is not None and a.status == "FEASIBLE" and np.isnan(a.bound), inst.name
        assert optima[inst.name]["value"] - 1e-9 <= a.solver_bound, inst.name
        assert a.value <= optima[inst.name]["value"] + 1e-9 and a.block()["solver_bound"] == a.solver_bound


def test_cp_sat_stopped_without_a_solution_bounds_only_once_it_has_loaded_the_model():
    """CP-SAT stopped before it loaded the model (a zero limit) reports 0, no bound: none is kept
    (NaN, and the attempt's block has no solver_bound); stopped after (UNKNOWN, no schedule), its
    bound holds: at or above the proven optimum, and kept."""
    optima = json.loads((DATA / "optima.json").read_text())["optima"]
    inst = load_instance(DATA / "sets" / "9-30" / "9-30_s0_05.json")
    sets = instance_window_sets(inst, 20_000)
    unloaded = solve_exact(inst, time_limit=0.0, model_kind="sets", window_sets=sets, max_subset_orbits=MAX_TASK_WINDOWS)
    assert unloaded.status == "UNKNOWN" and np.isnan(unloaded.bound) and unloaded.document["solver"]["best_bound"] is None
    for limit in (0.01, 0.2):
        r = solve_exact(inst, time_limit=limit, deterministic=True, model_kind="sets", window_sets=sets,
                        max_subset_orbits=MAX_TASK_WINDOWS)
        assert r.status == "UNKNOWN" and r.windows is None, limit
        assert optima[inst.name]["value"] - 1e-9 <= r.bound < np.inf and r.document["solver"]["best_bound"] == r.bound
    attempt = prove_all([inst], [None], 20_000, effort=0.01)[0]
    assert attempt.status == "UNKNOWN" and attempt.solver_bound >= optima[inst.name]["value"] - 1e-9
    assert attempt.block()["solver_bound"] == attempt.solver_bound and np.isnan(attempt.bound)


@pytest.mark.parametrize("lower, status", [(True, "FEASIBLE"), (False, "FEASIBLE"), (True, "UNKNOWN")])
def test_the_solve_writes_the_lower_of_cp_sats_and_the_lagrangian_bound(monkeypatch, lower, status):
    """An open instance whose unproven attempt left a bound below the Lagrangian one gets that
    bound (method "cp-sat", the Lagrangian's beside it as lagrange_value) and its gap, whether the
    attempt found a schedule (FEASIBLE) or not (UNKNOWN); one whose attempt's bound is above keeps
    the Lagrangian's."""
    import jaxsat.pipeline as pipeline

    inst = load_instance(DATA / "sets" / "9-10" / "9-10_s0_06.json")
    best = prove(inst, greedy_windows(inst), 20_000)  # a valid bound: the proven optimum
    solver_bound = best.bound if lower else 10.0 * best.bound
    unproven = dataclasses.replace(best, status=status, solver_bound=solver_bound)
    if status == "UNKNOWN":
        unproven = dataclasses.replace(unproven, windows=None, value=0.0)
    monkeypatch.setattr(pipeline, "prove_all", lambda instances, *args: [unproven])
    r = solve_instances([inst], FAST)[0]
    bound = r.document["solver"]["bound"]
    assert r.winner != "proof" and check_schedule(inst, r.document).feasible
    if lower:
        assert bound["method"] == "cp-sat" and bound["value"] == solver_bound < bound["lagrange_value"]
    else:
        assert bound["method"] == "lagrange" and bound["value"] < solver_bound and "lagrange_value" not in bound
    assert bound["gap"] == pytest.approx(1.0 - r.report.value / bound["value"], abs=1e-15)
    assert r.document["solver"]["proof"]["solver_bound"] == solver_bound


def test_the_lower_of_two_bounds_is_written_and_nan_is_none():
    """Both bounds hold, so the lower is written; an attempt that left no bound (NaN) never wins,
    nor does one above the Lagrangian's or equal to it."""
    assert lower_bound(10.0, float("nan")) == (10.0, "lagrange")
    assert lower_bound(10.0, 9.5) == (9.5, "cp-sat")
    assert lower_bound(10.0, 10.0) == (10.0, "lagrange") and lower_bound(10.0, 12.0) == (10.0, "lagrange")
    assert relative_gap(9.0, 10.0) == pytest.approx(0.1) and relative_gap(0.0, 0.0) == 0.0


def test_bound_rows_take_an_unproven_attempts_bound_below_the_lagrangian(monkeypatch):
    """`jaxsat bound --proof-sets`: an instance whose attempt stopped without a proof, but with a
    bound below the Lagrangian's, gets that bound and method "cp-sat"."""
    import jaxsat.bound.rows as rows

    inst = load_instance(DATA / "sets" / "9-10" / "9-10_s0_06.json")
    best = prove(inst, greedy_windows(inst), 20_000)
    unproven = dataclasses.replace(best, status="FEASIBLE", solver_bound=best.bound)
    monkeypatch.setattr(rows, "prove_all", lambda instances, *args, **kw: [unproven])
    row = rows.bound_rows([inst], None, iterations=20, proof_sets=20_000)[0]
    assert row["method"] == "cp-sat" and float(row["bound"]) == pytest.approx(best.bound, abs=1e-6)
    assert float(row["gap"].rstrip("%")) == pytest.approx(100 * (1 - float(row["value"]) / best.bound), abs=1e-3)


def test_lanes_share_the_budget_and_skip_jobs_past_it():
    """Untimed, every job runs with no limit; timed, a job's limit is its share of the lane time
    left (2 lanes, 4 jobs, 1 s: the first two get 0.5 s), never above what is left; a job that
    finds the budget spent is skipped."""
    calls: list = []

    def job(i, limit):
        calls.append((i, limit))
        time.sleep(0.05)

    run_on_lanes([3, 1, 0, 2], 2, None, job)
    assert sorted(calls) == [(0, None), (1, None), (2, None), (3, None)] and calls[0][0] in (3, 1)
    calls.clear()
    run_on_lanes(range(4), 2, 1.0, job)
    limits = dict(calls)
    assert sorted(limits) == [0, 1, 2, 3] and all(0 < v <= 1.0 for v in limits.values())
    assert limits[0] == pytest.approx(0.5, abs=0.05) and limits[1] == pytest.approx(0.5, abs=0.05)
    calls.clear()
    run_on_lanes([0, 1], 1, 0.0, job)
    assert calls == []


def test_a_timed_attempt_keeps_to_its_limit_model_building_included():
    # a 9-40 file: 59,558 window sets, a model that takes about a second to build, and CP-SAT needs
    # several seconds to prove it, so the limit is what stops it
    inst = load_instance(DATA / "sets" / "9-40" / "9-40_s0_09.json")
    sets = instance_window_sets(inst, 150_000)
    assert sets is not None
    hint = greedy_windows(inst)
    runs = [solve_exact(inst, time_limit=2.5, workers=1, model_kind="sets", max_subset_orbits=MAX_TASK_WINDOWS, hint=hint,
                        window_sets=sets, limit_includes_build=flag) for flag in (False, True)]
    assert all(r.status != "OPTIMAL" for r in runs)
    plain, counted = (r.document["solver"]["times"] for r in runs)
    assert plain["solve_seconds"] >= 2.4  # CP-SAT had the whole limit
    assert counted["build_seconds"] > 0.1
    # CP-SAT had what the building left (or nothing), plus its own start-up
    assert counted["solve_seconds"] <= max(0.0, 2.5 - counted["build_seconds"]) + 0.5
