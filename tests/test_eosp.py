"""The ONERA EOSP importer on fixtures written here (tests never read ../shared)."""

import json
import math

import numpy as np
import pytest
from jaxsat.baselines.greedy import solve_greedy
from jaxsat.check import check_schedule
from jaxsat.cli import main
from jaxsat.instance import InstanceError, load_instance, parse_instance
from jaxsat.io import AttitudeModel, altitude_km, eosp_instance, read_eosp, setup_and_energy
from jaxsat.io.eosp import estimate_period, revolution_of

from conftest import FIXTURES
from reference import brute_force_optimum

TINY = FIXTURES / "eosp" / "tiny-2sat.pb"


def _import(tmp_path, *flags, source=TINY):
    out = tmp_path / "tiny.json"
    rc = main(["import-eosp", str(source), "--out", str(out), *flags])
    return rc, out


def test_tiny_file_becomes_the_expected_instance(tmp_path, capsys):
    rc, out = _import(tmp_path)
    printed = capsys.readouterr().out
    assert rc == 0
    inst = load_instance(out)
    # requests 0, 1, 3 are one-shot; 2 (stereo) and 4 (periodic) are skipped and said so
    assert inst.task_labels == ("request 0", "request 1", "request 3")
    assert "skipped 1 ONE_SHOT_STEREO request(s)" in printed and "skipped 1 PERIODIC request(s)" in printed
    assert "merged 1 window(s)" in printed and "dropped 1 window(s) with SCORE 0" in printed
    assert "orbital period 6025 s (estimated" in printed  # median of 6000 (sat 0) and 6050 (sat 1)
    assert [o.label for o in inst.orbits] == ["sat 0 rev 0", "sat 0 rev 1", "sat 1 rev 0", "sat 1 rev 1"]
    by_label = {o.label: o for o in inst.orbits}
    rev0 = by_label["sat 0 rev 0"]
    # request 1 has two windows in this revolution: the better score (0.8, [1500, 1700]) is kept
    assert rev0.task.tolist() == [0, 1] and rev0.start.tolist() == [1000, 1500] and rev0.p.tolist() == [0.6, 0.8]
    assert rev0.duration.tolist() == [30, 20] and rev0.latest_start.tolist() == [1170, 1680]  # agile windows
    assert by_label["sat 1 rev 0"].p.tolist() == [0.55]  # written 5.5E-1
    assert by_label["sat 0 rev 1"].task.tolist() == [2] and by_label["sat 0 rev 1"].p.tolist() == [0.105]  # 1.05E-1; score 0 dropped
    assert inst.profit.tolist() == [1.0, 1.0, 1.0]
    data = json.loads(out.read_text())
    assert data["provenance"]["source"] == TINY.name and len(data["provenance"]["source_sha256"]) == 64
    assert data["provenance"]["attitude"]["slew_rate_deg_s"] == 3.0


def test_setup_time_follows_the_attitude_model(tmp_path):
    rc, out = _import(tmp_path, "--period", "6000", "--slew-rate", "2", "--settle", "4", "--slew-energy", "0.5")
    assert rc == 0
    o = load_instance(out).orbits[0]  # sat 0 rev 0: targets (45.0, 2.0) and (45.5, 2.5)
    # haversine by hand, then the turn seen from the altitude of a 6000 s circular orbit
    lat1, lat2, dlon = math.radians(45.0), math.radians(45.5), math.radians(0.5)
    a = math.sin((lat2 - lat1) / 2) ** 2 + math.cos(lat1) * math.cos(lat2) * math.sin(dlon / 2) ** 2
    d = 2 * 6371.0 * math.asin(math.sqrt(a))
    h = (398600.4418 * (6000 / (2 * math.pi)) ** 2) ** (1 / 3) - 6371.0
    theta = math.degrees(2 * math.atan(d / (2 * h)))
    assert o.setup_time[0, 1] == pytest.approx(4 + theta / 2, abs=0.01) and o.setup_time[0, 1] >= 4 + theta / 2 - 1e-12
    assert o.slew_energy[0, 1] == pytest.approx(0.5 * theta, abs=0.001)
    assert o.setup_time[0, 0] == 0 and o.setup_time[0, 1] == o.setup_time[1, 0]


def test_kepler_altitude():
    period = 2 * math.pi * math.sqrt(7000.0**3 / 398600.4418)  # semi-major axis 7000 km: 5828.5 s
    assert altitude_km(period) == pytest.approx(7000.0 - 6371.0, abs=1e-6)
    assert altitude_km(6000.0) > altitude_km(5900.0)


def test_attitude_setup_satisfies_the_triangle_inequality():
    rng = np.random.default_rng(0)
    lat, lon = rng.uniform(35, 60, 40), rng.uniform(-10, 30, 40)
    st, energy = setup_and_energy(lat, lon, AttitudeModel(altitude_km=700))
    off = ~np.eye(40, dtype=bool)
    assert np.all(st[off] >= 5.0)
    for m in (st, energy):
        via = m[:, :, None] + m[None, :, :]  # i -> j -> k
        direct = m[:, None, :]
        idx = np.arange(40)
        distinct = (idx[:, None, None] != idx[None, :, None]) & (idx[None, :, None] != idx[None, None, :])
        assert np.all((direct <= via + 1e-9) | ~distinct)


def test_revolutions_are_centred_on_the_first_pass():
    assert revolution_of(1000, 1000, 6000) == 0
    assert revolution_of(1000 + 6000 - 400, 1000, 6000) == 1  # a pass starting early stays in its revolution
    assert revolution_of(1000 + 2 * 6000 + 400, 1000, 6000) == 2


def test_period_estimate_needs_gaps(tmp_path):
    eosp = read_eosp(TINY)
    obs = [o for r in eosp.requests if r.kind == "ONE_SHOT_MONO" for o in r.observations]
    assert estimate_period(obs) == 6025.0
    assert estimate_period([obs[0]]) is None


@pytest.mark.parametrize(
    "edit, where, says",
    [
        (lambda lines: lines[:-5], "line 15", "truncated"),  # ends before the last request
        (lambda lines: lines[:-1], "line 19", "truncated"),  # ends inside the download list
        (lambda lines: lines[:6], "line 7", "truncated"),  # ends inside request 1
        (lambda lines: lines[:3] + ["101,0,7100,7300,30,45.0,2.0,0.0,cloudy"] + lines[4:], "line 4", "SCORE"),
        (lambda lines: lines[:3] + ["101,0,7100,7300,30,45.0"] + lines[4:], "line 4", "expected 9 fields"),
        (lambda lines: lines[:2] + ["100,0,1000,1200,300,45.0,2.0,0.0,0.6"] + lines[3:], "line 3", "DURATION"),
        (lambda lines: lines[:2] + ["100,0,1000,1200,30,45.0,2.0,0.0,1.5"] + lines[3:], "line 3", "outside [0, 1]"),
        (lambda lines: ["5", "0,3,SOMETHING"] + lines[2:], "line 2", "unknown 'SOMETHING'"),
        (lambda lines: lines + ["trailing garbage"], "line 20", "unexpected text"),
    ],
)
def test_malformed_files_name_the_line_and_write_nothing(tmp_path, capsys, edit, where, says):
    bad = tmp_path / "bad.pb"
    bad.write_text("\n".join(edit(TINY.read_text().splitlines())) + "\n")
    rc, out = _import(tmp_path, source=bad)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and f"{bad}: {where}:" in err and says in err, err
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


@pytest.mark.parametrize("flag, value", [("--profit", "0"), ("--profit", "lots"), ("--period", "-1"), ("--slew-rate", "nan"),
                                         ("--memory-capacity", "-5")])
def test_bad_options_are_refused(tmp_path, capsys, flag, value):
    rc, out = _import(tmp_path, flag, value)
    assert rc == 2 and flag in capsys.readouterr().err and not out.exists()


def test_profit_by_duration(tmp_path):
    rc, out = _import(tmp_path, "--profit", "duration")
    assert rc == 0 and load_instance(out).profit.tolist() == [30.0, 20.0, 40.0]


def test_zero_scores_kept_on_request(tmp_path):
    rc, out = _import(tmp_path, "--keep-zero-score")
    inst = load_instance(out)
    assert rc == 0 and sum(o.num_windows for o in inst.orbits) == 6  # the SCORE 0 window is back


def test_only_skipped_requests_is_an_error(tmp_path, capsys):
    only_stereo = tmp_path / "stereo.pb"
    lines = TINY.read_text().splitlines()
    only_stereo.write_text("\n".join(["1"] + lines[9:12] + lines[16:]) + "\n")
    rc, out = _import(tmp_path, source=only_stereo)
    assert rc == 2 and "no ONE_SHOT_MONO request" in capsys.readouterr().err


def _agile_instance(rng, n_requests=12, sats=2, revs=2):
    """An EOSP file in memory with many overlapping agile windows per revolution."""
    lines = [str(n_requests)]
    obs_id = 1000
    for r in range(n_requests):
        lat, lon = rng.uniform(40, 50), rng.uniform(0, 10)
        rows = []
        for s in range(sats):
            for k in range(revs):
                if rng.random() < 0.8:
                    start = 1000 + 6000 * k + 500 * s + rng.integers(0, 300)
                    length = rng.integers(40, 120)
                    dur = rng.integers(10, 35)
                    rows.append(f"{obs_id},{s},{start},{start + length},{dur},{lat},{lon},0.0,{rng.uniform(0.05, 0.99):.3e}")
                    obs_id += 1
        lines.append(f"{r},{len(rows)},ONE_SHOT_MONO")
        lines += rows
    lines.append("0")
    return "\n".join(lines) + "\n"


def test_agile_windows_through_greedy_and_solve(tmp_path):
    """Agile windows of an imported file: every chosen start lies in [start, end - duration], setup
    is respected, and each start is the earliest the order allows."""
    src = tmp_path / "agile.pb"
    src.write_text(_agile_instance(np.random.default_rng(3)))
    rc, out = _import(tmp_path, "--period", "6000", "--energy-capacity", "120", "--memory-capacity", "90", source=src)
    assert rc == 0
    inst = load_instance(out)
    assert any((o.latest_start > o.start).any() for o in inst.orbits)
    greedy = solve_greedy(inst).document
    from jaxsat.engine import Solver
    from jaxsat.settings import Settings

    solved = Solver(Settings(simulations=16, batch_rollouts=32).search_config(), seed=0).solve([inst])[0].document
    assert main(["solve", str(out), "--simulations", "8", "--batch-rollouts", "16", "--improve-sweeps", "2",
                 "--bound-iterations", "20", "--out", str(tmp_path / "res"), "--quiet", "--no-cache"]) == 0
    pipeline = json.loads((tmp_path / "res" / f"{inst.name}.schedule.json").read_text())
    for doc in (greedy, solved, pipeline):
        assert check_schedule(inst, doc).feasible
        for o, seq in zip(inst.orbits, doc["orbits"]):
            ready, prev, prev_start = -math.inf, None, -math.inf
            for obs in seq:
                j, s = obs["window"], obs["start"]
                assert o.start[j] - 1e-6 <= s <= o.end[j] - o.duration[j] + 1e-6
                if prev is not None:
                    ready = prev_start + o.duration[prev] + o.setup_time[prev, j]
                assert s == pytest.approx(max(o.start[j], ready), abs=1e-4)  # the earliest start
                prev, prev_start = j, s
        assert sum(len(seq) for seq in doc["orbits"]) > 0


def test_parse_rejects_bad_labels():
    base = json.loads((FIXTURES / "hand-2x3.instance.json").read_text())
    with pytest.raises(InstanceError, match=r"\$\.task_labels: must have one label per task"):
        parse_instance(base | {"task_labels": ["a"]})
    with pytest.raises(InstanceError, match=r"\$\.orbits\[0\]\.label: expected a string"):
        parse_instance(base | {"orbits": [base["orbits"][0] | {"label": 3}] + base["orbits"][1:]})
    with pytest.raises(InstanceError, match=r"\$\.provenance: expected an object"):
        parse_instance(base | {"provenance": "x"})


def test_eosp_instance_function_round_trips(tmp_path):
    data, report = eosp_instance(read_eosp(TINY), "tiny", period=6000.0)
    assert report.orbits == 4 and report.tasks == 3 and report.merged == 1 and not report.period_estimated
    inst = parse_instance(data)
    from jaxsat.instance import instance_to_json

    again = parse_instance(json.loads(json.dumps(instance_to_json(inst))))
    assert again.task_labels == inst.task_labels and [o.label for o in again.orbits] == [o.label for o in inst.orbits]


@pytest.mark.parametrize("model_kind", ["sets", "circuit"])
def test_exact_on_imported_agile_windows_equals_brute_force(tmp_path, model_kind):
    """CP-SAT applies to imported instances where they are small: its optimum on a tiny agile
    import equals the brute-force optimum (every subset, every order, earliest starts)."""
    from jaxsat.baselines.exact import solve_exact

    src = tmp_path / "agile.pb"
    src.write_text(_agile_instance(np.random.default_rng(11), n_requests=5))
    rc, out = _import(tmp_path, "--period", "6000", "--energy-capacity", "90", "--memory-capacity", "70", source=src)
    inst = load_instance(out)
    assert rc == 0 and any((o.latest_start > o.start).any() for o in inst.orbits)
    r = solve_exact(inst, time_limit=20.0, model_kind=model_kind)
    assert r.status == "OPTIMAL" and check_schedule(inst, r.document).feasible
    assert r.value == pytest.approx(brute_force_optimum(inst), abs=1e-6)
