"""Re-planning (jaxsat/replan): the fixed prefix, the day as known, the residual instance, the
command and its files, the weather model and the closed-loop day."""

import dataclasses
import json
import time

import numpy as np
import pytest
from jaxsat.baselines.greedy import greedy_windows
from jaxsat.check import check_schedule, failure_product
from jaxsat.cli import main
from jaxsat.generate import generate_instance
from jaxsat.numerics import TIME_TOL
from jaxsat.pipeline import solve_instances
from jaxsat.replan import Day, DayClock, fixed_prefix, known_instance, merge, replan_many, residual
from jaxsat.replan.day import DayConfig, closed_loop
from jaxsat.replan.weather import Weather
from jaxsat.schedule import plan_value, realize
from jaxsat.settings import Settings

from conftest import FIXTURES, write_instance
from reference import random_tiny_instance

BUDGET = Settings().replace(simulations=8, batch_rollouts=8, recreate_steps=20, recreate_lanes=16, recreate_chains=1,
                            bound_iterations=0, proof_sets=0)
FLAGS = ["--simulations", "8", "--batch-rollouts", "8", "--recreate-steps", "20", "--recreate-lanes", "16",
         "--recreate-chains", "1", "--bound-iterations", "0", "--proof-sets", "0"]
HAND = FIXTURES / "hand-2x3.instance.json"
HAND_SCHEDULE = FIXTURES / "hand-2x3.schedule.json"  # orbit 0: w0 at 10, w1 at 24, w2 at 34; orbit 1: w1 at 5


def _pairs(document: dict) -> list[list[tuple[int, float]]]:
    return [[(o["window"], o["start"]) for o in seq] for seq in document["orbits"]]


def _greedy_plan(inst) -> list[list[tuple[int, float]]]:
    return realize(inst, greedy_windows(inst)).orbits


def _outcomes_file(path, observations, instance="hand-2x3"):
    path.write_text(json.dumps({"format": "jaxsat.outcomes.v1", "instance": instance, "observations": [
        {"orbit": k, "window": j, "clear": c} for k, j, c in observations]}))
    return path


def _forecast_file(path, windows, instance="hand-2x3"):
    path.write_text(json.dumps({"format": "jaxsat.forecast.v1", "instance": instance, "windows": [
        {"orbit": k, "window": j, "p": p} for k, j, p in windows]}))
    return path


# ----------------------------------------------------------------------------- the re-plan


def test_replan_at_the_start_of_the_day_equals_solve():
    """Nothing executed, nothing new known, a previous plan no better than greedy's: the re-plan is
    the solve, schedule for schedule (same seed, fixed budgets), on both clocks."""
    inst = generate_instance("9-10", 0, 3)
    solved = solve_instances([inst], BUDGET)[0]
    for period in (None, 5400.0):
        clock = DayClock.of(inst, period)
        r = replan_many([Day(inst, _greedy_plan(inst), clock, clock.horizon(inst)[0])], BUDGET)[0]
        assert r.kept == "replanned" and r.residual.instance is inst
        assert _pairs(r.document) == _pairs(solved.document)
        assert r.report.value == solved.report.value


def test_replan_command_at_the_start_of_the_day_equals_solve(tmp_path, capsys):
    inst_file = write_instance(tmp_path / "i.json", generate_instance("9-10", 0, 4))
    assert main(["solve", str(inst_file), *FLAGS, "--quiet", "--out", str(tmp_path / "solve")]) == 0
    assert main(["greedy", str(inst_file), "--out", str(tmp_path / "greedy")]) == 0
    name = "9-10_s4_00"
    greedy = tmp_path / "greedy" / f"{name}.schedule.json"
    first = min(w["start"] for o in json.loads(inst_file.read_text())["orbits"] for w in o["windows"])
    assert main(["replan", str(inst_file), str(greedy), "--now", str(first), *FLAGS, "--out", str(tmp_path / "re")]) == 0
    solved = json.loads((tmp_path / "solve" / f"{name}.schedule.json").read_text())
    replanned = json.loads((tmp_path / "re" / f"{name}.schedule.json").read_text())
    assert replanned["orbits"] == solved["orbits"] and replanned["expected_value"] == solved["expected_value"]
    assert replanned["solver"]["name"] == "jaxsat-replan" and replanned["solver"]["config"]["seed"] == 0


def _random_day(rng, inst, clock):
    """A plan (greedy's), a time inside the day, random outcomes for what is over and a random
    forecast for a third of the windows still ahead."""
    plan = _greedy_plan(inst)
    first, last = clock.horizon(inst)
    now = float(rng.uniform(first, last))
    fixed = fixed_prefix(inst, plan, clock, now)
    outcomes = {(k, j): bool(rng.random() < 0.5) for k, seq in enumerate(fixed) for j, s in seq
                if s + inst.orbits[k].duration[j] <= clock.local(k, now) and rng.random() < 0.8}
    forecast = {(k, j): float(rng.random()) for k, o in enumerate(inst.orbits) for j in range(o.num_windows)
                if o.latest_start[j] >= clock.local(k, now) and rng.random() < 0.33}
    return plan, now, fixed, outcomes, forecast


@pytest.mark.parametrize("agile", [False, True])
def test_prefix_kept_clear_tasks_left_and_the_day_checked(agile):
    """On 40 random tiny days (both clocks), re-planned in one batch: the observations started
    before T are returned unchanged, nothing new starts before T, no task seen clear is observed
    again, the whole day passes the checker on the file's instance and on the known one (with the
    value given what is known), and the re-plan never expects less than the previous plan."""
    rng = np.random.default_rng(20261217 + agile)
    days, cases = [], []
    for i in range(40):
        inst = random_tiny_instance(rng, f"day-{i}", agile=agile)
        clock = DayClock.of(inst, None if i % 2 else 100.0)
        plan, now, fixed, outcomes, forecast = _random_day(rng, inst, clock)
        known = known_instance(inst, outcomes, forecast)
        days.append(Day(known, plan, clock, now))
        cases.append((inst, known, clock, now, fixed, outcomes))
    for r, (inst, known, clock, now, fixed, outcomes) in zip(replan_many(days, BUDGET), cases):
        out = _pairs(r.document)
        done = {inst.orbits[k].task[j] for (k, j), clear in outcomes.items() if clear}
        for k, (seq, prefix) in enumerate(zip(out, fixed)):
            assert seq[:len(prefix)] == prefix
            for j, start in seq[len(prefix):]:
                assert start >= clock.local(k, now) - TIME_TOL
                assert inst.orbits[k].task[j] not in done
        assert check_schedule(inst, {k: v for k, v in r.document.items() if k != "expected_value"}).feasible
        report = check_schedule(known, r.document)
        assert report.feasible and report.value == r.report.value
        assert r.report.value >= r.document["solver"]["previous_value"] - 1e-12


def test_days_padded_to_the_days_bucket_compile_once():
    """The closed loop's re-plans: every residual of every re-plan time in the day's bucket, so the
    second re-plan time reuses the first one's compiled searches (compile seconds 0)."""
    from jaxsat.problem import bucket_shape

    inst = generate_instance("9-20", 0, 1)
    clock = DayClock.of(inst, 1000.0)
    shape = bucket_shape(inst)
    plan = _greedy_plan(inst)
    docs = []
    for now in (2000.0, 5000.0):
        out = replan_many([Day(dataclasses.replace(inst, name=f"d{d}"), plan, clock, now) for d in range(3)], BUDGET, shape=shape)
        docs.append([r.document["solver"]["resolve"] for r in out])
    assert all(b["bucket"] == {"orbits": shape[0], "windows": shape[1], "tasks": shape[2], "batch": 3} for d in docs for b in d)
    assert all(b["times"]["compile_seconds"] == 0 for b in docs[1])


def test_the_residual_is_the_rest_of_the_day():
    """The day's value of (fixed part + a residual plan) = what the fixed part gives,
    Sum w_i (1 - f_i), + the residual plan's value on the residual instance; and a plan feasible
    for the residual is feasible after the fixed part (nothing dropped by the merge)."""
    rng = np.random.default_rng(7)
    checked = 0
    for i in range(60):
        inst = random_tiny_instance(rng, f"res-{i}", agile=bool(i % 2))
        clock = DayClock.of(inst, None if i % 3 else 80.0)
        plan, now, fixed, outcomes, forecast = _random_day(rng, inst, clock)
        known = known_instance(inst, outcomes, forecast)
        res = residual(known, fixed, clock, now)
        windows = greedy_windows(res.instance)
        inner = realize(res.instance, windows)
        merged = merge(known, res, inner.windows)
        assert merged.repaired == 0
        fixed_part = float(np.sum(known.profit * (1 - failure_product(known, [[j for j, _ in s] for s in fixed]))))
        assert plan_value(known, merged) == pytest.approx(fixed_part + plan_value(res.instance, inner), abs=1e-9)
        checked += sum(map(len, inner.windows)) > 0
    assert checked >= 20  # most random days leave something to plan


def test_expected_value_given_outcomes_by_hand(tmp_path, capsys):
    """hand-2x3 at T = 21: orbit 0's window 0 (task 0, p 0.5) is over, orbit 1's window 1 (task 0,
    p 0.75) is over without an outcome; left: tasks 1 and 2 in orbit 0 (p 0.6 and 0.8).
    Clouded, with window 2 re-forecast at 0.1: 4 * 0.75 + 3 * 0.6 + 5 * 0.1 = 5.3.
    Clear: task 0 is done, 4 + 3 * 0.6 + 5 * 0.8 = 9.8, and `jaxsat check` on the written pair agrees."""
    for clear, forecast, want in ((False, [(0, 2, 0.1)], 5.3), (True, [], 9.8)):
        out = tmp_path / f"o-{clear}"
        argv = ["replan", str(HAND), str(HAND_SCHEDULE), "--now", "21", *FLAGS, "--out", str(out),
                "--outcomes", str(_outcomes_file(tmp_path / "outcomes.json", [(0, 0, clear)]))]
        if forecast:
            argv += ["--forecast", str(_forecast_file(tmp_path / "forecast.json", forecast))]
        assert main(argv) == 0
        doc = json.loads((out / "hand-2x3.schedule.json").read_text())
        assert doc["expected_value"] == pytest.approx(want, abs=1e-12)
        assert doc["orbits"][0][:1] == [{"window": 0, "task": 0, "start": 10}]
        capsys.readouterr()
        assert main(["check", str(out / "hand-2x3.known.json"), str(out / "hand-2x3.schedule.json")]) == 0
        assert f"expected value {want:.6f}" in capsys.readouterr().out


def test_a_replans_output_is_the_next_replans_input(tmp_path, capsys):
    """Chained: the day's file, the last re-plan's schedule and all outcomes so far."""
    o1, o2 = tmp_path / "a", tmp_path / "b"
    outcomes = _outcomes_file(tmp_path / "x.json", [(0, 0, False), (1, 1, True)])
    assert main(["replan", str(HAND), str(HAND_SCHEDULE), "--now", "21", *FLAGS, "--out", str(o1)]) == 0
    assert main(["replan", str(HAND), str(o1 / "hand-2x3.schedule.json"), "--now", "30", "--outcomes", str(outcomes),
                 *FLAGS, "--out", str(o2)]) == 0
    doc = json.loads((o2 / "hand-2x3.schedule.json").read_text())
    assert doc["expected_value"] == pytest.approx(4 + 3 * 0.6 + 5 * 0.8)  # task 0 seen clear in orbit 1


def test_time_limit_is_kept(tmp_path):
    """A re-plan of a 9-30 file mid-day with a 2 s limit: the re-solve's search seconds within 20 %
    of it, the command within the limit + compiles + 3 s."""
    inst = generate_instance("9-30", 0, 2)
    path = write_instance(tmp_path / "i.json", inst)
    assert main(["greedy", str(path), "--out", str(tmp_path / "g")]) == 0
    t0 = time.perf_counter()
    assert main(["replan", str(path), str(tmp_path / "g" / f"{inst.name}.schedule.json"), "--now", "400", "--time-limit", "2",
                 "--batch-rollouts", "64", "--proof-sets", "0", "--out", str(tmp_path / "r")]) == 0
    wall = time.perf_counter() - t0
    times = json.loads((tmp_path / "r" / f"{inst.name}.schedule.json").read_text())["solver"]["resolve"]["times"]
    assert 0.8 * 2 <= times["seconds"] <= 1.2 * 2, times
    assert wall <= 1.2 * 2 + times["compile_seconds"] + times.get("bound_seconds", 0.0) + 3.0


# ----------------------------------------------------------------------------- bad input

BAD = [
    # (argv additions, files to write {name: (kind, entries)}, needles)
    (["--now", "21", "--outcomes", "@o"], {"o": ("outcomes", [(0, 2, True)])}, ["o.json", "observations[0]", "was not executed"]),
    (["--now", "12", "--outcomes", "@o"], {"o": ("outcomes", [(0, 0, True)])}, ["observations[0]", "still in progress"]),
    (["--now", "21", "--outcomes", "@o"], {"o": ("outcomes", [(0, 0, 1)])}, ["observations[0].clear", "true"]),
    (["--now", "21", "--outcomes", "@o"], {"o": ("outcomes", [(0, 0, True), (0, 0, False)])}, ["observations[1]", "already given"]),
    (["--now", "21", "--outcomes", "@o"], {"o": ("outcomes-other", [(0, 0, True)])}, ["$.instance", "other"]),
    (["--now", "21", "--forecast", "@f"], {"f": ("forecast", [(1, 5, 0.5)])}, ["f.json", "windows[0].window", "no window 5"]),
    (["--now", "21", "--forecast", "@f"], {"f": ("forecast", [(7, 0, 0.5)])}, ["windows[0].orbit", "no orbit 7"]),
    (["--now", "30", "--forecast", "@f"], {"f": ("forecast", [(0, 0, 0.5)])}, ["windows[0]", "can no longer start"]),
    (["--now", "21", "--forecast", "@f"], {"f": ("forecast", [(0, 2, 1.5)])}, ["windows[0].p", "<= 1"]),
    (["--now", "21", "--forecast", "@f"], {"f": ("bad-format", [])}, ["$.format", "jaxsat.forecast.v1"]),
    (["--now", "-5"], {}, ["--now", "outside the day's horizon [0, 40]"]),
    (["--now", "41"], {}, ["--now", "horizon"]),
    (["--now", "nan"], {}, ["--now", "finite"]),
]


@pytest.mark.parametrize("extra, files, needles", BAD)
def test_bad_replan_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, extra, files, needles):
    paths = {}
    for key, (kind, entries) in files.items():
        path = tmp_path / f"{key}.json"
        if kind.startswith("outcomes"):
            _outcomes_file(path, entries, "other" if kind.endswith("other") else "hand-2x3")
        elif kind == "forecast":
            _forecast_file(path, entries)
        else:
            path.write_text(json.dumps({"format": "jaxsat.forecast.v2", "instance": "hand-2x3", "windows": []}))
        paths[f"@{key}"] = str(path)
    out = tmp_path / "out"
    argv = ["replan", str(HAND), str(HAND_SCHEDULE), *[paths.get(a, a) for a in extra], *FLAGS, "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for needle in needles:
        assert needle in err[0], (needle, err[0])
    assert not out.exists()


def test_the_input_schedule_is_never_overwritten(tmp_path, capsys):
    plan = tmp_path / "hand-2x3.schedule.json"
    plan.write_text(HAND_SCHEDULE.read_text())
    before = plan.read_text()
    assert main(["replan", str(HAND), str(plan), "--now", "21", *FLAGS, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hand-2x3.schedule.json" in err[0] and "--out" in err[0], err
    assert plan.read_text() == before and not (tmp_path / "hand-2x3.known.json").exists()


def test_an_infeasible_plan_is_refused(tmp_path, capsys):
    doc = json.loads(HAND_SCHEDULE.read_text())
    doc["orbits"][0][1]["start"] = 12  # before window 1 opens
    bad = tmp_path / "bad.schedule.json"
    bad.write_text(json.dumps(doc))
    assert main(["replan", str(HAND), str(bad), "--now", "21", *FLAGS, "--out", str(tmp_path / "o")]) == 1
    assert "INFEASIBLE" in capsys.readouterr().out and not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- weather and the closed loop


def test_forecasts_are_calibrated_and_sharpen_as_the_window_nears():
    """Over 20,000 days: the truth is clear with the instance's p; at every forecast time the mean
    forecast is p and the truth agrees with the forecast within 3 standard errors (overall and on
    forecasts above 0.5); a later forecast has a lower Brier score."""
    inst = json.loads(HAND.read_text())
    from jaxsat.instance import parse_instance

    inst = parse_instance(inst)
    w = Weather.draw(inst, DayClock.of(inst), 20000, [0.0, 9.0], lead_scale=20.0, seed=1, floor=0.3)
    p = np.concatenate([o.p for o in inst.orbits])
    opens = np.concatenate([o.start for o in inst.orbits])
    clear = w.clear.astype(float)
    se = np.sqrt(p * (1 - p) / clear.shape[0])
    assert np.all(np.abs(clear.mean(0) - p) <= 3 * se)
    brier = []
    for r, t in enumerate(w.times):
        ahead = opens > t
        f = w.forecast[:, r, ahead]
        assert np.all(np.isnan(w.forecast[:, r, ~ahead]))
        diff = clear[:, ahead] - f
        assert np.all(np.abs(diff.mean(0)) <= 3 * diff.std(0) / np.sqrt(diff.shape[0]))
        high = f > 0.5
        d_high = np.where(high, diff, 0).sum(0) / high.sum(0)
        assert np.all(np.abs(d_high) <= 3 * np.sqrt(0.25 / high.sum(0)))
        brier.append(((clear[:, opens > 9.0] - w.forecast[:, r, opens > 9.0]) ** 2).mean())
    assert brier[1] < brier[0]


def test_closed_loop_mean_agrees_with_the_exact_expectation():
    """hand-2x3 over 800 days: the static plan's mean realised profit is its expected value, and
    the re-planned plans' mean realised profit is the mean of their expected values given what was
    known (forecasts are calibrated), each within 3 standard errors; same seed, same days."""
    from jaxsat.instance import load_instance

    inst = load_instance(HAND)
    days = 800
    config = DayConfig(days=days, every_hours=(0.004,), lead_scale_hours=0.01, error_floor=0.3, seed=5)
    r = closed_loop(inst, BUDGET, config)
    static = r.policies["static"]
    assert abs(static.realised.mean() - r.static_expected) <= 3 * static.realised.std() / np.sqrt(days)
    replan = r.policies["replan-0.004h"]
    assert replan.replans == 3  # at 0, 14.4 and 28.8 s of the 40 s day
    diff = replan.realised - replan.expected
    assert abs(diff.mean()) <= 3 * diff.std() / np.sqrt(days)
    assert replan.realised.mean() >= static.realised.mean()
    assert r.policies["clairvoyant"].realised.mean() >= replan.realised.mean() - 3 * replan.realised.std() / np.sqrt(days)
    short = DayConfig(days=40, every_hours=(0.004,), lead_scale_hours=0.01, error_floor=0.3, seed=5)
    once, again = closed_loop(inst, BUDGET, short), closed_loop(inst, BUDGET, short)
    assert all(np.array_equal(a.realised, b.realised) for a, b in zip(once.policies.values(), again.policies.values()))


def test_day_command_writes_its_record(tmp_path, capsys):
    out = tmp_path / "day.json"
    assert main(["day", str(HAND), "--days", "20", "--every", "0.005", "--lead-scale", "0.01", *FLAGS, "--quiet",
                 "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "jaxsat.day.v1" and doc["days"] == 20 and doc["config"]["seed"] == 0
    assert set(doc["policies"]) == {"static", "replan-0.005h", "clairvoyant"}
    replan = doc["policies"]["replan-0.005h"]
    assert replan["gain"]["mean"] == pytest.approx(np.mean(np.array(replan["realised"]) - doc["policies"]["static"]["realised"]))
    assert "versions" in doc and "replan-0.005h" in capsys.readouterr().out
