"""The default pipeline (greedy warm start -> batched MCTS -> recreate pass, or the orbit ascent of
configs/ascent.toml) and its parts.

- the one-orbit subproblem is exactly that orbit's share of the objective (any change of the orbit
  changes the whole value by the change of its share);
- progressive commitment and the pipeline reach the brute-force optimum on the tiny instances;
- the pipeline never returns less than the greedy schedule or the main search alone, and its value
  never drops as the budget grows (same seed);
- a time limit is kept, and a bad one is refused before anything is written.
"""

import dataclasses
import json
import time

import numpy as np
import pytest
from jaxsat.baselines.greedy import solve_greedy
from jaxsat.check import check_schedule, expected_value
from jaxsat.cli import main
from jaxsat.engine import Solver
from jaxsat.generate import generate_instance
from jaxsat.improve import orbit_ascent, orbit_share, orbit_subproblem
from jaxsat.pipeline import solve_instances
from jaxsat.settings import Settings

from conftest import SMALL, write_instance
from reference import brute_force_optimum

# Small budgets shared by these tests (compiled searches are reused across them).
FAST = Settings(simulations=64, batch_rollouts=64, improve_simulations=64, improve_batch_rollouts=32, improve_sweeps=6,
                recreate_lanes=32, recreate_steps=60, proof_sets=0)
IMPROVERS = ("recreate", "orbits")


@pytest.fixture(scope="module")
def optima(tiny_instances):
    return np.array([brute_force_optimum(inst) for inst in tiny_instances])


@pytest.fixture(scope="module")
def nine_orbit():
    """Three generated 9-orbit instances whose orbits are too dense to enumerate in part, so the
    ascent runs its one-orbit MCTS as well as the exact responses."""
    return [generate_instance("9-40", i, 3) for i in range(2)]


def test_subproblem_is_the_orbits_exact_share(tiny_instances):
    rng = np.random.default_rng(5)
    for inst in tiny_instances[:10]:
        base = [list(range(o.num_windows))[: int(rng.integers(0, 3))] for o in inst.orbits]
        for k, orbit in enumerate(inst.orbits):
            sub = orbit_subproblem(inst, base, k, "sub")
            for _ in range(4):  # any other window set in orbit k (feasibility is not needed here)
                seq = [j for j in range(orbit.num_windows) if rng.random() < 0.5]
                trial = list(base)
                trial[k] = seq
                delta = expected_value(inst, trial) - expected_value(inst, base)
                assert delta == pytest.approx(orbit_share(sub, seq) - orbit_share(sub, base[k]), abs=1e-9)


def test_progressive_commitment_finds_every_optimum(tiny_instances, optima):
    for variant, every in (("max", 8), ("avg", 16)):
        config = dataclasses.replace(SMALL, variant=variant, commit_every=every)
        results = Solver(config, seed=0).solve(tiny_instances)
        values = np.array([r.report.value for r in results])
        assert all(r.report.feasible for r in results)
        if variant == "max":
            np.testing.assert_allclose(values, optima, rtol=1e-9)
        else:  # avg commits by visits; its incumbent still holds the best rollout
            assert np.all(values >= 0.97 * optima) and values.sum() >= 0.995 * optima.sum()
        # The committed tree decided whole episodes: its root moved below node 0.
        assert np.mean([r.document["solver"]["tree_max_depth"] for r in results]) > 3


@pytest.mark.parametrize("improve", IMPROVERS)
def test_pipeline_finds_every_optimum(tiny_instances, optima, improve):
    results = solve_instances(tiny_instances, FAST.replace(variant="max", improve=improve))
    values = np.array([r.report.value for r in results])
    assert all(check_schedule(r.instance, r.document).feasible for r in results)
    np.testing.assert_allclose(values, optima, rtol=1e-9)


@pytest.mark.parametrize("improve", IMPROVERS)
def test_pipeline_never_below_its_stages(nine_orbit, tiny_instances, improve):
    instances = nine_orbit + tiny_instances[:4]
    results = solve_instances(instances, FAST.replace(improve=improve))
    main_only = Solver(dataclasses.replace(SMALL, simulations=64, batch_rollouts=64), seed=0).solve(instances)
    for r, m in zip(results, main_only):
        greedy = solve_greedy(r.instance).report.value
        assert check_schedule(r.instance, r.document).feasible
        assert r.report.value >= greedy - 1e-9 and r.report.value >= m.report.value - 1e-9, r.instance.name
        block = r.document["solver"]
        assert block["warm_start"]["value"] == pytest.approx(greedy)
        assert block["search_value"] == pytest.approx(m.report.value)
        assert block["improve"]["start_value"] == pytest.approx(max(greedy, m.report.value))
        assert block["improve"]["name"] == improve
    for r in results[: len(nine_orbit)]:
        block = r.document["solver"]["improve"]
        if improve == "orbits":  # the ascent both searched dense orbits and answered sparse ones exactly
            assert block["simulations"] > 0 and block["exact_orbits"] < r.instance.num_orbits
        else:  # every step ran, and some moves raised the value
            assert block["steps"] == 60 and block["lanes"] == 32 * FAST.recreate_chains and block["improved"] > 0
            # the tolerance the walk used, as given up to 16 orbits (core.recreate.orbit_tolerance)
            assert block["tolerance"] == pytest.approx(FAST.recreate_tolerance, rel=1e-6)
            assert r.winner == "recreate" and r.rollouts >= 60 * 32
        assert r.report.value > r.document["solver"]["warm_start"]["value"]


def test_value_never_drops_as_the_budget_grows(nine_orbit):
    """(The ascent's sweeps; the recreate pass cools its tolerance over its planned steps, so runs
    of different lengths walk differently: its guarantee is never below the start.)"""
    inst = nine_orbit[:1]
    values = [solve_instances(inst, FAST.replace(improve="orbits", improve_sweeps=sweeps))[0].report.value for sweeps in (1, 2, 4)]
    assert all(b >= a - 1e-9 for a, b in zip(values, values[1:])), values
    runs = Solver(dataclasses.replace(SMALL, commit_every=8), seed=0).solve_anytime(inst, [16, 64, 256])
    anytime = [runs[b][0].report.value for b in (16, 64, 256)]
    assert all(b >= a - 1e-9 for a, b in zip(anytime, anytime[1:])), anytime


def test_ascent_same_alone_and_batched(nine_orbit, tiny_instances):
    config = dataclasses.replace(SMALL, simulations=64, batch_rollouts=32)
    starts = [[[] for _ in inst.orbits] for inst in nine_orbit + tiny_instances[:3]]
    together = orbit_ascent(nine_orbit + tiny_instances[:3], starts, config, max_sweeps=3)
    alone = orbit_ascent(nine_orbit[1:2], starts[1:2], config, max_sweeps=3)
    assert alone[0].windows == together[1].windows and alone[0].value == together[1].value
    assert together[1].value > 0


def test_time_limit_is_kept(tmp_path):
    """A 9-30 file with a 3 s limit: search seconds within 20 % of the limit (the recreate pass
    runs until the time is spent), the call within the limit + compiles + the bound + 2 s.
    (Small rollout batches: the limit, not the budget, must bind.)"""
    path = write_instance(tmp_path / "i.json", generate_instance("9-30", 0, 11))
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main(["solve", str(path), "--out", str(out), "--time-limit", "3", "--simulations", "2048",
                 "--batch-rollouts", "64", "--improve-batch-rollouts", "32", "--quiet"]) == 0
    wall = time.perf_counter() - t0
    doc = json.loads((out / "9-30_s11_00.schedule.json").read_text())
    times = doc["solver"]["times"]
    assert 0.8 * 3 <= times["seconds"] <= 1.2 * 3, times
    # compile: the main search's and the recreate pass's; the bound's 10 % share and its own compile
    # (jaxsat/bound: float64 JAX, timed with its compile) come after the search.
    assert times["bound_seconds"] > 0 and doc["solver"]["search_time_limit"] <= 0.9 * 3 + 1e-9
    assert wall <= 1.2 * 3 + times["compile_seconds"] + times["bound_seconds"] + 2.0
    assert doc["solver"]["time_limit"] == 3.0 and doc["solver"]["simulations"] >= 1
    assert (out / "summary.csv").read_text().splitlines()[0].split(",")[4] == "simulations"


@pytest.mark.parametrize("flag, value", [("--time-limit", "0"), ("--time-limit", "-1"), ("--time-limit", "nan"),
                                         ("--time-limit", "inf"), ("--commit-every", "-2"), ("--improve-sweeps", "-1"),
                                         ("--c", "-1"), ("--c", "nan"), ("--seed", str(2**63)), ("--simulations", "0")])
def test_bad_flag_exit_2_names_it_writes_nothing(tmp_path, capsys, hand_instance, flag, value):
    path = write_instance(tmp_path / "i.json", hand_instance)
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out), flag, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not out.exists()
