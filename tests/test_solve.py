"""`jaxsat solve` end to end: checked files, reproducibility, batching, one compile per bucket."""

import csv
import dataclasses
import json

import chex
import jax
import numpy as np
import pytest
from jaxsat.check import check_schedule
from jaxsat.cli import main
from jaxsat.core.search import batched_search
from jaxsat.engine import Solver, instance_key
from jaxsat.generate import generate_instance
from jaxsat.instance import load_instance
from jaxsat.problem import bucket_shape, pad_instance, stack_problems

from conftest import FIXTURES, SMALL, write_instance

CLI_BUDGET = ["--simulations", str(SMALL.simulations), "--batch-rollouts", str(SMALL.batch_rollouts)]


@pytest.fixture(scope="module")
def files(tmp_path_factory, tiny_instances):
    folder = tmp_path_factory.mktemp("instances")
    paths = [write_instance(folder / f"{inst.name}.json", inst) for inst in tiny_instances[:4]]
    paths.append(FIXTURES / "hand-2x3.instance.json")
    paths.append(write_instance(folder / "gen.json", generate_instance("9-10", 0, 7)))
    return paths


def _solve(files, out, *extra):
    assert main(["solve", *map(str, files), "--out", str(out), *CLI_BUDGET, *extra]) == 0
    return {p.name: json.loads(p.read_text()) for p in sorted(out.glob("*.schedule.json"))}


def _without_times(doc):
    doc = json.loads(json.dumps(doc))
    doc["solver"].pop("times")
    return doc


def test_every_written_schedule_passes_the_checker(files, tmp_path, capsys):
    docs = _solve(files, tmp_path / "out")
    assert len(docs) == len(files)
    by_name = {load_instance(f).name: f for f in files}
    with open(tmp_path / "out" / "summary.csv") as f:
        rows = {row["instance"]: row for row in csv.DictReader(f)}
    for name, doc in docs.items():
        inst_file = by_name[doc["instance"]]
        report = check_schedule(load_instance(inst_file), doc)
        assert report.feasible, report.violations
        assert doc["expected_value"] == report.value  # the checker's number, not the search's
        assert float(rows[doc["instance"]]["value"]) == pytest.approx(report.value, abs=1e-6)
        assert rows[doc["instance"]]["feasible"] == "True"
        # The same verdict through the command a user would run.
        assert main(["check", str(inst_file), str(tmp_path / "out" / name)]) == 0
        solver = doc["solver"]
        assert solver["seed"] == 0 and solver["variant"] == "max" and solver["config"]["c"] == 10.0
        assert {"jax", "jaxlib", "numpy", "jaxsat"} <= solver["versions"].keys()
    assert "instance" in capsys.readouterr().out  # the table was printed


def test_same_seed_same_output(files, tmp_path):
    a = _solve(files, tmp_path / "a", "--seed", "3")
    b = _solve(files, tmp_path / "b", "--seed", "3")
    assert {k: _without_times(v) for k, v in a.items()} == {k: _without_times(v) for k, v in b.items()}


def test_batch_of_mixed_sizes_equals_one_by_one(files):
    instances = [load_instance(f) for f in files]
    assert len({bucket_shape(i) for i in instances}) >= 2  # the batch really mixes buckets
    together = Solver(SMALL, seed=5).solve(instances)
    for inst, joint in zip(instances, together):
        alone = Solver(SMALL, seed=5).solve([inst])[0]
        assert _without_times(alone.document) == {
            **_without_times(joint.document),
            "solver": {**_without_times(joint.document)["solver"], "bucket": alone.document["solver"]["bucket"]},
        }


def test_one_compile_per_bucket(tiny_instances):
    config = dataclasses.replace(SMALL, simulations=8, batch_rollouts=8)

    def solve_bucket(problems, keys):
        return batched_search(problems, keys, config)

    traced = jax.jit(chex.assert_max_traces(solve_bucket, n=1))
    shape = (8, 8, 8)

    def batch(insts, seed):
        problems = stack_problems([pad_instance(i, shape) for i in insts])
        return problems, jax.numpy.stack([instance_key(seed, i.name) for i in insts])

    chex.clear_trace_counter()
    first = traced(*batch(tiny_instances[0:3], 0))
    second = traced(*batch(tiny_instances[3:6], 1))  # other data, same bucket: no retrace
    assert not np.array_equal(np.asarray(first.incumbent_actions), np.asarray(second.incumbent_actions))
    with pytest.raises(AssertionError):  # and the guard does fire on a new shape
        traced(*batch(tiny_instances[0:2], 0))


def test_config_file_and_flag_precedence(files, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[solve]\nvariant = "avg"\nc = 1.5\nseed = 4\n')
    docs = _solve(files[:1], tmp_path / "out", "--config", str(cfg), "--c", "5", "--proof-sets", "0")
    solver = next(iter(docs.values()))["solver"]
    assert (solver["variant"], solver["c"], solver["seed"]) == ("avg", 5.0, 4)
    assert solver["config_file"] == str(cfg)
    # the stored settings are exactly the typed settings' keys, with the values this run resolved
    from jaxsat.settings import Settings

    assert set(solver["config"]) == set(Settings().as_dict())
    assert (solver["config"]["variant"], solver["config"]["c"], solver["config"]["seed"]) == ("avg", 5.0, 4)


@pytest.mark.parametrize(
    "text, key",
    [('[solve]\nvariant = "best"\n', "solve.variant"), ("[solve]\nsimulations = 0\n", "solve.simulations"),
     ("[solve]\nsims = 3\n", "solve.sims"), ("[solver]\nc = 1\n", "solver"), ("[solve\n", "not valid TOML")],
)
def test_bad_config_exit_2(files, tmp_path, capsys, text, key):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert main(["solve", str(files[0]), "--config", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(cfg) in err and key in err
    assert not (tmp_path / "out").exists()


def test_normalize_reports_fraction_of_total_profit(files, tmp_path):
    docs = _solve(files[-2:-1], tmp_path / "out", "--normalize")
    doc = next(iter(docs.values()))
    assert doc["normalized_value"] == pytest.approx(doc["expected_value"] / 12.0)  # profits 4 + 3 + 5
    with open(tmp_path / "out" / "summary.csv") as f:
        assert float(next(csv.DictReader(f))["value"]) == pytest.approx(doc["normalized_value"], abs=1e-6)


def _plans(results):
    return [r.document["orbits"] for r in results]


def test_anytime_budgets_equal_separate_searches(tiny_instances):
    """One search read out after 4, 8 and 16 simulations gives exactly the schedules of three
    searches with those budgets, and the checked values never decrease for the max variant."""
    insts = tiny_instances[:6]  # one bucket
    config = dataclasses.replace(SMALL, simulations=16, batch_rollouts=16)
    anytime = Solver(config, seed=2).solve_anytime(insts, [4, 8, 16])
    for budget in (4, 8):
        alone = Solver(dataclasses.replace(config, simulations=budget), seed=2).solve(insts)
        assert _plans(anytime[budget]) == _plans(alone)
        assert all(r.document["solver"]["simulations"] == budget for r in anytime[budget])
    assert _plans(anytime[16]) == _plans(Solver(config, seed=2).solve(insts))
    for lo, hi in ((4, 8), (8, 16)):
        assert all(b.report.value >= a.report.value - 1e-9 for a, b in zip(anytime[lo], anytime[hi]))
        assert all(b.seconds >= a.seconds for a, b in zip(anytime[lo], anytime[hi]))
    with pytest.raises(ValueError):
        Solver(config).solve_anytime(insts, [32])


def test_exploration_coefficient_does_not_recompile():
    from jaxsat.engine import compiled as solve_module

    insts = [generate_instance("9-30", i, 0) for i in range(2)]
    Solver(SMALL, seed=0).solve(insts)
    compiled = len(solve_module._EXECUTABLES)
    low, high = (Solver(dataclasses.replace(SMALL, c=c), seed=0).solve(insts) for c in (0.0, 1e6))
    assert len(solve_module._EXECUTABLES) == compiled
    assert all(r.compile_seconds == 0.0 for r in low + high)
    # c is really used: pure exploitation and pure exploration grow different trees
    assert [r.document["solver"]["tree_max_depth"] for r in low] != [r.document["solver"]["tree_max_depth"] for r in high]
