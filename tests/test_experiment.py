"""`jaxsat experiment`: every table and figure from two tiny sets; CSV values are the checker's."""

import csv
import json

import numpy as np
import pytest
from jaxsat.check import check_schedule
from jaxsat.cli import main
from jaxsat.experiments import load_experiment, load_sets, plan_cells, run_experiment
from jaxsat.instance import load_instance

from conftest import write_instance
from reference import brute_force_optimum, random_tiny_instance

TABLES = ("table2_exploration", "table3_budgets_9_orbit", "table4_budgets_all_sets", "table5_comparison_value",
          "table6_comparison_seconds", "gap_to_optimum")

CONFIG = """
[experiment]
seeds = [0, 1, 2]
batch_rollouts = 16
data = "sets"
instances = 3

[exploration]
sets = ["tiny-a", "tiny-b"]
c = [1.5, 10.0]
simulations = 16

[budgets]
sets = ["tiny-a", "tiny-b"]
nine_orbit_sets = ["tiny-a"]
simulations = [4, 16, 32]

[comparison]
sets = ["tiny-a", "tiny-b"]
mcts = [
  {name = "max density", variant = "max", c = 10.0, simulations = 32, rollout_policy = "density"},
  {name = "avg uniform", variant = "avg", c = 10.0, simulations = 32, rollout_policy = "uniform"},
]
optimum_sets = ["tiny-a", "tiny-b"]
optimum_time_limit = 10.0
figure4_sets = ["tiny-a"]
figure5_sets = ["tiny-b"]

[quick.experiment]
seeds = [0, 1]
"""


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    root = tmp_path_factory.mktemp("experiment")
    rng = np.random.default_rng(7)
    for set_name in ("tiny-a", "tiny-b"):
        (root / "sets" / set_name).mkdir(parents=True)
        for i in range(3):
            write_instance(root / "sets" / set_name / f"{set_name}-{i}.json", random_tiny_instance(rng, f"{set_name}-{i}"))
    (root / "exp.toml").write_text(CONFIG)
    return root / "exp.toml"


@pytest.fixture(scope="module")
def quick_run(config_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("quick") / "out"
    assert main(["experiment", str(config_file), "--out", str(out), "--quick"]) == 0
    return out


def _rows(out):
    with open(out / "cells.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_quick_writes_every_table_and_figure(quick_run):
    for name in TABLES:
        assert (quick_run / f"{name}.csv").stat().st_size > 0
        md = (quick_run / f"{name}.md").read_text()
        assert "| tiny-a" in md  # table 3 holds tiny-a only (its nine_orbit_sets)
    for fig in ("figure4_best_known.png", "figure5_best_known.png"):
        assert (quick_run / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    results = (quick_run / "results.md").read_text()
    assert all(f"### Table {n}" in results for n in (2, 3, 4, 5, 6)) and "figure5_best_known.png" in results
    meta = json.loads((quick_run / "experiment.json").read_text())
    assert meta["failed_cells"] == [] and meta["config"]["experiment"]["seeds"] == [0, 1]  # --quick applied
    assert "jax" in meta["versions"]


def test_csv_values_are_the_checker_values(quick_run, config_file):
    rows = _rows(quick_run)
    instances = {p.stem: load_instance(p) for p in (config_file.parent / "sets").glob("*/*.json")}
    kinds = {(r["solver"], r["variant"]) for r in rows}
    assert {("mcts", "avg"), ("mcts", "max"), ("rollout", "rollout"), ("greedy", "greedy"), ("cpsat-time", "cp-sat"),
            ("cpsat-optimum", "cp-sat")} <= kinds
    for r in rows:
        doc = json.loads((quick_run / r["schedule"]).read_text())
        report = check_schedule(instances[r["instance"]], doc)
        assert report.feasible, r
        assert float(r["value"]) == pytest.approx(report.value, abs=1e-8), r
    # the reference optimum is the true one, and nothing beats it
    for r in rows:
        if r["solver"] == "cpsat-optimum":
            assert r["status"] == "OPTIMAL"
            assert float(r["value"]) == pytest.approx(brute_force_optimum(instances[r["instance"]]), abs=1e-9)
    optimum = {r["instance"]: float(r["value"]) for r in rows if r["solver"] == "cpsat-optimum"}
    assert all(float(r["value"]) <= optimum[r["instance"]] + 1e-9 for r in rows)
    # 3 budgets x 2 variants x 2 seeds x 3 instances x 2 sets from the budget table alone
    assert len({(r["instance"], r["variant"], r["simulations"], r["seed"]) for r in rows
                if r["solver"] == "mcts" and r["rollout_policy"] == "uniform" and r["c"] == "10"}) >= 72


def test_tables_agree_with_cells(quick_run):
    rows = _rows(quick_run)
    with open(quick_run / "table2_exploration.csv", newline="") as f:
        table2 = {r["set"]: r for r in csv.DictReader(f)}
    for set_name in ("tiny-a", "tiny-b"):
        per_seed = []
        for seed in ("0", "1"):
            vals = [float(r["value"]) for r in rows if r["set"] == set_name and r["solver"] == "mcts" and r["variant"] == "max"
                    and r["c"] == "1.5" and r["simulations"] == "16" and r["rollout_policy"] == "uniform" and r["seed"] == seed]
            assert len(vals) == 3
            per_seed.append(np.mean(vals))
        assert float(table2[set_name]["max c=1.5 mean"]) == pytest.approx(np.mean(per_seed), abs=1e-6)
        assert float(table2[set_name]["max c=1.5 sd"]) == pytest.approx(np.std(per_seed, ddof=1), abs=1e-6)


def test_a_crashing_cell_is_reported_and_the_rest_run(config_file, tmp_path):
    cfg = load_experiment(config_file, quick=True)
    cfg["experiment"]["seeds"] = [0]
    cfg["comparison"]["optimum_sets"] = []
    lines = []

    def crash(cell):
        if cell.kind == "greedy" and cell.set_name == "tiny-b":
            raise RuntimeError("injected")

    failed = run_experiment(cfg, tmp_path, log=lines.append, fail_cell=crash)
    assert failed == 1
    assert sum("FAILED (RuntimeError: injected)" in line for line in lines) == 1
    assert len(lines) == len(plan_cells(cfg)) + 1  # one progress line per cell, then the summary
    errors = list(csv.DictReader(open(tmp_path / "errors.csv")))
    assert [(e["kind"], e["set"]) for e in errors] == [("greedy", "tiny-b")]
    table5 = {r["set"]: r for r in csv.DictReader(open(tmp_path / "table5_comparison_value.csv"))}
    assert table5["tiny-b"]["greedy mean"] == "" and table5["tiny-a"]["greedy mean"] != ""
    assert "injected" in (tmp_path / "results.md").read_text()


@pytest.mark.parametrize(
    "edit, key",
    [
        (("batch_rollouts = 16", "batch_rollouts = 0"), "experiment.batch_rollouts"),
        (("c = [1.5, 10.0]", "c = [1.5, -1.0]"), "exploration.c"),
        (("simulations = [4, 16, 32]", "simulations = [4, 16]\ncolour = 1"), "budgets.colour"),
        (('variant = "avg"', 'variant = "rollout"'), "comparison.mcts[1].variant"),
        (('figure5_sets = ["tiny-b"]', 'figure5_sets = ["9-99"]'), "comparison.figure5_sets"),
    ],
)
def test_bad_config_exits_2_naming_file_and_key(config_file, tmp_path, capsys, edit, key):
    bad = config_file.parent / "bad.toml"
    bad.write_text(CONFIG.replace(*edit))
    out = tmp_path / "never"
    assert main(["experiment", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and key in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_unknown_set_is_bad_input(config_file, tmp_path, capsys):
    bad = config_file.parent / "unknown-set.toml"
    bad.write_text(CONFIG.replace('sets = ["tiny-a", "tiny-b"]\nc =', 'sets = ["tiny-a", "nowhere"]\nc ='))
    assert main(["experiment", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "nowhere" in capsys.readouterr().err


def test_sets_resolve_to_files_or_generated_shapes(config_file):
    cfg = load_experiment(config_file)
    cfg["budgets"]["sets"].append("21-20")
    sets = load_sets(cfg)
    assert [i.name for i in sets["tiny-a"]] == ["tiny-a-0", "tiny-a-1", "tiny-a-2"]
    assert len(sets["21-20"]) == cfg["experiment"]["generated_instances"] and sets["21-20"][0].num_orbits == 21


@pytest.mark.parametrize("name", ["paper", "large-60s"])
def test_shipped_configs_load_and_plan(name):
    from pathlib import Path

    path = Path(__file__).parent.parent / "configs" / "experiments" / f"{name}.toml"
    full = plan_cells(load_experiment(path))
    quick = plan_cells(load_experiment(path, quick=True))
    assert full and len(quick) <= len(full)
    cfg = load_experiment(path)
    sets = set(cfg["exploration"]["sets"]) | set(cfg["budgets"]["sets"]) | set(cfg["comparison"]["sets"])
    assert {c.set_name for c in full} == sets
    # every MCTS cell of one set, variant and policy shares one capacity, hence one compiled search
    capacities = {}
    for c in full:
        if c.mcts is not None:
            key = (c.set_name, c.mcts.variant, c.mcts.rollout_policy)
            assert capacities.setdefault(key, c.mcts.capacity) == c.mcts.capacity
            assert max(c.mcts.budgets) <= c.mcts.capacity


def test_resume_keeps_finished_cells_and_reruns_the_rest(config_file, tmp_path):
    from jaxsat.experiments.plan import ROW_COLUMNS
    from jaxsat.results.files import csv_text

    cfg = load_experiment(config_file, quick=True)
    cfg["experiment"]["seeds"] = [0]
    cfg["comparison"]["optimum_sets"] = []
    assert run_experiment(cfg, tmp_path, log=lambda line: None) == 0
    rows = _rows(tmp_path)
    # an interrupted run: one MCTS cell missing entirely, one greedy cell missing one instance
    kept = [r for r in rows if not (r["set"] == "tiny-b" and r["rollout_policy"] == "density" and r["variant"] == "max")]
    kept = [r for r in kept if not (r["solver"] == "greedy" and r["instance"] == "tiny-a-0")]
    (tmp_path / "cells.csv").write_text(csv_text(kept, ROW_COLUMNS))
    lines = []
    assert run_experiment(cfg, tmp_path, log=lines.append, resume=True) == 0
    ran = [line for line in lines if line.startswith("[") and "kept from" not in line]
    assert len(ran) == 2 and any("tiny-b max/density" in line for line in ran) and any("tiny-a greedy" in line for line in ran)
    assert sum("kept from" in line for line in lines) == len(plan_cells(cfg)) - 2

    def values(rs):
        return sorted((r["set"], r["instance"], r["solver"], r["variant"], r["rollout_policy"], r["c"], r["simulations"], r["value"])
                      for r in rs if r["solver"] != "cpsat-time")  # CP-SAT runs under a wall-clock limit

    assert values(_rows(tmp_path)) == values(rows)  # the rerun cells give the same values, nothing doubled
    assert json.loads((tmp_path / "experiment.json").read_text())["cells_kept_from_an_earlier_run"] == len(plan_cells(cfg)) - 2
