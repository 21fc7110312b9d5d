"""`simulate` (Monte Carlo cloud draws) and `plot` (Gantt) on fixture schedules."""

import json

import numpy as np
import pytest
from jaxsat.baselines.greedy import solve_greedy
from jaxsat.check import check_schedule, load_schedule
from jaxsat.cli import main
from jaxsat.clouds import DRAW_CHUNK, simulate
from jaxsat.instance import load_instance

from conftest import FIXTURES

HAND = FIXTURES / "hand-2x3.instance.json"
HAND_SCHEDULE = FIXTURES / "hand-2x3.schedule.json"


@pytest.fixture(scope="module")
def agile(tmp_path_factory):
    """The tiny EOSP fixture imported, and its greedy schedule written."""
    folder = tmp_path_factory.mktemp("agile")
    inst_path = folder / "tiny.json"
    assert main(["import-eosp", str(FIXTURES / "eosp" / "tiny-2sat.pb"), "--out", str(inst_path)]) == 0
    inst = load_instance(inst_path)
    doc = solve_greedy(inst).document
    sched = folder / "tiny.schedule.json"
    sched.write_text(json.dumps(doc))
    return inst_path, sched


def test_mean_agrees_with_the_expected_value():
    inst = load_instance(HAND)
    doc = load_schedule(HAND_SCHEDULE)
    r = simulate(inst, doc, 20000, seed=1)
    assert r.expected_value == pytest.approx(check_schedule(inst, doc).value, abs=1e-12) == pytest.approx(9.3)
    assert abs(r.mean - r.expected_value) <= 3 * r.standard_error
    # every task's seen rate within 4 standard errors of its exact probability
    se = np.sqrt(r.seen_probability * (1 - r.seen_probability) / r.draws)
    assert np.all(np.abs(r.seen_rate - r.seen_probability) <= 4 * se + 1e-12)
    # the realised profit is a sum of task profits: never above what the schedule observes
    assert r.profits.min() >= 0 and r.profits.max() <= inst.profit[r.observations > 0].sum() + 1e-9
    assert r.std > 0 and r.quantiles()[0.05] <= r.quantiles()[0.5] <= r.quantiles()[0.95]


def test_same_seed_same_numbers_and_longer_runs_extend_shorter_ones():
    inst = load_instance(HAND)
    doc = load_schedule(HAND_SCHEDULE)
    a, b = simulate(inst, doc, 3000, seed=7), simulate(inst, doc, 3000, seed=7)
    assert np.array_equal(a.profits, b.profits) and np.array_equal(a.seen_rate, b.seen_rate)
    longer = simulate(inst, doc, 3000 + DRAW_CHUNK, seed=7)
    assert np.array_equal(longer.profits[:3000], a.profits)
    assert not np.array_equal(simulate(inst, doc, 3000, seed=8).profits, a.profits)


def test_simulate_command(agile, tmp_path, capsys):
    inst_path, sched = agile
    out, png = tmp_path / "sim.json", tmp_path / "hist.png"
    args = ["simulate", str(sched), "--instance", str(inst_path), "--draws", "5000", "--seed", "3"]
    assert main(args + ["--out", str(out), "--plot", str(png)]) == 0
    first = capsys.readouterr().out
    assert main(args) == 0
    second = capsys.readouterr().out
    assert first.splitlines()[:3] == second.splitlines()[:3]  # same seed, same printed numbers
    assert "mean realised profit" in first and "quantiles 5%" in first and "request 0" in first
    data = json.loads(out.read_text())
    assert data["seed"] == 3 and data["draws"] == 5000 and "versions" in data["runtime"]
    assert abs(data["mean"] - data["expected_value"]) <= 3 * data["standard_error"]
    assert {t["label"] for t in data["tasks"]} == {"request 0", "request 1", "request 3"}
    assert _ink(png) > 0.02


def test_simulate_refuses_an_infeasible_schedule(tmp_path, capsys):
    doc = json.loads(HAND_SCHEDULE.read_text())
    doc["orbits"][0][1]["start"] = 11  # overlaps the first observation
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    assert main(["simulate", str(bad), "--instance", str(HAND), "--draws", "10"]) == 1
    assert "INFEASIBLE" in capsys.readouterr().out
    assert main(["plot", str(bad), "--instance", str(HAND), "--out", str(tmp_path / "g.png")]) == 1
    assert not (tmp_path / "g.png").exists()


def _ink(png) -> float:
    """Fraction of pixels that are neither white nor grey (coloured ink)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    spread = img.max(axis=-1) - img.min(axis=-1)
    return float((spread > 0.15).mean())


def _has_colour(png, rgb, tol=0.05) -> bool:
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    return bool((np.abs(img - np.array(rgb)).max(axis=-1) < tol).sum() > 20)


@pytest.mark.parametrize("which", ["fixed", "agile"])
def test_plot_writes_a_gantt_chart(agile, tmp_path, which):
    from matplotlib import colormaps, colors

    inst_path, sched = (HAND, HAND_SCHEDULE) if which == "fixed" else agile
    out = tmp_path / "gantt.png"
    assert main(["plot", str(sched), "--instance", str(inst_path), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _ink(out) > 0.01  # not blank: coloured observations, budget bars, colour bar
    inst, doc = load_instance(inst_path), load_schedule(sched)
    # the first chosen observation's colour (viridis at its p) is drawn, and the setup colour
    o, first = next((o, seq[0]) for o, seq in zip(inst.orbits, doc["orbits"]) if seq)
    assert _has_colour(out, colormaps["viridis"](float(o.p[first["window"]]))[:3])
    if any(len(seq) > 1 for seq in doc["orbits"]):
        assert _has_colour(out, colors.to_rgb("firebrick"))


def test_plot_orbit_selection(tmp_path, capsys):
    out = tmp_path / "g.png"
    assert main(["plot", str(HAND_SCHEDULE), "--instance", str(HAND), "--out", str(out), "--orbits", "5:9"]) == 2
    assert "--orbits" in capsys.readouterr().err and not out.exists()
    assert main(["plot", str(HAND_SCHEDULE), "--instance", str(HAND), "--out", str(out), "--orbits", "1:"]) == 0
