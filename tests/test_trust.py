"""Trust II (issue 18): every output path checked before work, exact's OPTIMAL only as a proof,
re-runs keyed on content and scale, inputs read once, the importer's every field validated, and
no traceback from any flag of any command (a hypothesis fuzz test). Processes: test_parallel.py."""

import dataclasses
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jaxsat.baselines.exact import solve_exact
from jaxsat.check import check_schedule
from jaxsat.cli import INPUTS, OUTPUTS, build_parser, main
from jaxsat.instance import Instance, Orbit, load_instance

from conftest import FIXTURES, write_instance
from reference import brute_force_optimum, random_tiny_instance

ROOT = Path(__file__).resolve().parent.parent
BUDGET = ["--simulations", "8", "--batch-rollouts", "8", "--improve-simulations", "8", "--improve-batch-rollouts", "8",
          "--improve-sweeps", "1"]
HAND = FIXTURES / "hand-2x3.instance.json"
HAND_SCHEDULE = FIXTURES / "hand-2x3.schedule.json"
EOSP = FIXTURES / "eosp" / "tiny-2sat.pb"


def _one_line(capsys, *needles) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for needle in needles:
        assert needle in err[0], (needle, err[0])
    return err[0]


def _tree(folder: Path) -> dict:
    """Every file under `folder` with its content hash (symlinks by their target)."""
    out = {}
    for p in sorted(folder.rglob("*")):
        key = str(p.relative_to(folder))
        out[key] = ("link", os.readlink(p)) if p.is_symlink() else "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture
def inputs(tmp_path):
    """The inputs every command may read, in tmp_path/in."""
    d = tmp_path / "in"
    d.mkdir()
    for src in (HAND, HAND_SCHEDULE, EOSP, ROOT / "configs" / "experiments" / "paper.toml"):
        shutil.copy(src, d / src.name)
    return d


def _argv(command: str, inputs: Path, out: str | None = None, plot: str | None = None) -> list[str]:
    """A valid command line for `command` reading `inputs`, writing `out` (and simulate's `plot`)."""
    inst, sched = str(inputs / HAND.name), str(inputs / HAND_SCHEDULE.name)
    argv = {
        "solve": ["solve", inst, *BUDGET, "--quiet"], "greedy": ["greedy", inst],
        "exact": ["exact", inst, "--time-limit", "5", "--bound-iterations", "5"],
        "import-eosp": ["import-eosp", str(inputs / EOSP.name)],
        "simulate": ["simulate", sched, "--instance", inst, "--draws", "100"],
        "plot": ["plot", sched, "--instance", inst], "generate": ["generate", "--set", "9-10", "--count", "1"],
        "experiment": ["experiment", str(inputs / "paper.toml"), "--quick"],
        "replan": ["replan", inst, sched, "--now", "21", *BUDGET],
        "day": ["day", inst, "--days", "4", "--every", "0.005", *BUDGET, "--recreate-steps", "20", "--bound-iterations", "0",
                "--quiet"],
    }[command]
    if out is not None:
        argv += ["--out", out]
    if plot is not None:
        argv += ["--plot", plot]
    return argv


# ----------------------------------------------------------------------------- goal 1: outputs

BAD_OUTPUTS = ["dangling", "under_a_file", "folder_for_a_file", "file_for_a_folder", "an_input", "bad_suffix", "too_long"]


@pytest.mark.parametrize("command, flag", [(c, flag) for c, specs in OUTPUTS.items() for _, flag, _ in specs])
@pytest.mark.parametrize("bad", BAD_OUTPUTS)
def test_every_bad_output_path_is_one_line_and_nothing_is_written(tmp_path, capsys, inputs, command, flag, bad):
    kind = next(k for _, f, k in OUTPUTS[command] if f == flag)
    work = tmp_path / "work"
    work.mkdir()
    (work / "afile").write_text("x")
    (work / "afolder").mkdir()
    os.symlink(tmp_path / "nowhere" / "x", work / "dangling")
    suffix = ".png" if kind == "figure" else ".json"
    target = {
        "dangling": work / "dangling",
        "under_a_file": work / "afile" / f"x{suffix}",
        "folder_for_a_file": work / "afolder",
        "file_for_a_folder": work / "afile",
        "an_input": inputs / {"simulate": HAND_SCHEDULE.name, "plot": HAND_SCHEDULE.name, "import-eosp": EOSP.name,
                               "experiment": "paper.toml", "replan": HAND_SCHEDULE.name}.get(command, HAND.name),
        "bad_suffix": work / "x.gif",
        "too_long": work / ("n" * 256 + suffix),
    }[bad]
    if (bad == "folder_for_a_file" and kind == "folder") or (bad == "file_for_a_folder" and kind != "folder") \
            or (bad == "bad_suffix" and kind != "figure") or (bad == "too_long" and kind == "folder"):
        pytest.skip("not a bad path for this kind of output")
    before = (_tree(work), _tree(inputs))
    main_out = str(target) if flag == "--out" else str(work / "o.json")
    plot = str(target) if flag == "--plot" else None
    if command == "simulate" and flag == "--plot":
        main_out = None
    assert main(_argv(command, inputs, main_out, plot)) == 2
    _one_line(capsys, flag)
    assert (_tree(work), _tree(inputs)) == before


def test_simulate_out_and_plot_must_differ(tmp_path, capsys, inputs):
    assert main(_argv("simulate", inputs, str(tmp_path / "x.png"), str(tmp_path / "x.png"))) == 2
    _one_line(capsys, "--plot", "it would be overwritten")
    assert not list(tmp_path.glob("x*"))


def test_plot_writes_the_format_its_suffix_names(tmp_path, inputs):
    for suffix, magic in ((".png", b"\x89PNG"), (".svg", b"<?xml"), (".pdf", b"%PDF")):
        out = tmp_path / f"g{suffix}"
        assert main(_argv("plot", inputs, str(out))) == 0
        assert out.read_bytes().startswith(magic), suffix


def test_every_command_with_an_output_is_in_the_table():
    """OUTPUTS and INPUTS cover every flag named --out/--plot of every subcommand."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        writes = {flag for a in p._actions for flag in a.option_strings if flag in ("--out", "--plot")}
        assert writes == {flag for _, flag, _ in OUTPUTS.get(name, ())}, name
        if writes:
            assert name in INPUTS


def test_long_names_that_the_format_allows_are_written(tmp_path, capsys):
    """Names up to the format's 226 bytes: the temporary file no longer embeds the name."""
    data = json.loads(HAND.read_text()) | {"name": "n" * 226}
    f = tmp_path / "long.json"
    f.write_text(json.dumps(data))
    assert main(["greedy", str(f), "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / f"{'n' * 226}.schedule.json").is_file()


@pytest.mark.parametrize("name, where", [("a\ud800b", "lone surrogate")])
def test_unencodable_names_are_refused(tmp_path, capsys, name, where):
    f = tmp_path / "x.json"
    f.write_text(json.dumps(json.loads(HAND.read_text()) | {"name": name}))  # json escapes it as \ud800
    assert main(["greedy", str(f), "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys, "$.name", where)
    assert not (tmp_path / "o").exists()


def test_dollar_signs_in_names_are_drawn_as_text(tmp_path, capsys):
    data = json.loads(HAND.read_text()) | {"name": "$x^{2$"}
    data["orbits"][0]["label"] = "$x^"
    f = tmp_path / "d.json"
    f.write_text(json.dumps(data))
    assert main(["greedy", str(f), "--out", str(tmp_path / "o")]) == 0
    sched = tmp_path / "o" / "$x^{2$.schedule.json"
    assert main(["plot", str(sched), "--instance", str(f), "--out", str(tmp_path / "g.png")]) == 0
    assert main(["simulate", str(sched), "--instance", str(f), "--draws", "50", "--plot", str(tmp_path / "h.png")]) == 0
    assert (tmp_path / "g.png").stat().st_size > 0 and (tmp_path / "h.png").stat().st_size > 0


def test_histogram_of_huge_integer_profits_is_drawn(tmp_path):
    """Integer profits of 1e12: one bar per value would be 1e12 bins; 60 bins instead."""
    data = json.loads(HAND.read_text())
    data["profit"] = [4e12, 3e12, 5e12]
    f = tmp_path / "big.json"
    f.write_text(json.dumps(data))
    assert main(["greedy", str(f), "--out", str(tmp_path / "o")]) == 0
    assert main(["simulate", str(tmp_path / "o" / "hand-2x3.schedule.json"), "--instance", str(f), "--draws", "200",
                 "--plot", str(tmp_path / "h.png")]) == 0
    assert (tmp_path / "h.png").read_bytes().startswith(b"\x89PNG")


def test_a_full_disk_is_one_line_and_leaves_no_temporary(tmp_path, capsys, monkeypatch):
    import jaxsat.results.files as files

    def full(fd, *a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.os, "fdopen", full)
    assert main(["greedy", str(HAND), "--out", str(tmp_path / "o")]) == 2
    _one_line(capsys, "No space left on device")
    assert not [p for p in (tmp_path / "o").iterdir()] if (tmp_path / "o").exists() else True


def test_closed_pipe_and_full_stdout_are_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    cmd = [sys.executable, "-m", "jaxsat", "check", str(HAND), str(HAND_SCHEDULE)]
    with open("/dev/full", "w") as full:
        p = subprocess.run(cmd, stdout=full, stderr=subprocess.PIPE, text=True, env=env, timeout=120)
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0 and "No space left" in p.stderr, p.stderr
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    p.stdout.close()  # the reader is gone before jaxsat writes (`| head -0`)
    err = p.stderr.read()
    assert p.wait(timeout=120) == 2 and err.strip().count("\n") == 0 and "closed the pipe" in err, err


def test_a_refused_run_deletes_no_temporary(tmp_path, capsys, tiny_instances):
    f = write_instance(tmp_path / "t.json", tiny_instances[0])
    out = tmp_path / "o"
    assert main(["solve", str(f), "--out", str(out), *BUDGET, "--quiet"]) == 0
    stale = out / ".jaxsat-abcdefgh.jaxsat-tmp"
    stale.write_text("left by a killed run")
    capsys.readouterr()
    assert main(["solve", str(f), "--out", str(out), *BUDGET, "--quiet", "--seed", "3"]) == 2  # refused: other seed
    _one_line(capsys, "solver.config.seed")
    assert stale.exists()


# ----------------------------------------------------------------------------- goal 2: exact


def _orbit(windows: list[tuple[int, float, float, float]], setup: float = 0.0) -> Orbit:
    w = len(windows)
    start = np.array([s for _, s, _, _ in windows])
    end = np.array([e for _, _, e, _ in windows])
    st_m = np.full((w, w), setup)
    np.fill_diagonal(st_m, 0.0)
    return Orbit(memory_capacity=1e9, memory_rate=1.0, energy_capacity=1e9, energy_rate=1.0,
                 task=np.array([t for t, *_ in windows]), start=start, end=end, duration=end - start,
                 latest_start=start.copy(), p=np.array([p for *_, p in windows]), setup_time=st_m,
                 slew_energy=np.zeros((w, w)))


CASES = {
    # profits around 1e-8 (was: "OPTIMAL 0.000000")
    "tiny-profits": Instance("tiny-profits", np.array([1e-8, 9.3e-8]), (_orbit([(0, 0, 1, 0.5), (1, 2, 3, 0.9)]),)),
    # two back-to-back 0.4 ms windows (was: starts rounded to 1 ms, "OPTIMAL 0.5")
    "ms-windows": Instance("ms-windows", np.array([0.5, 0.5]), (_orbit([(0, 0, 0.0004, 1.0), (1, 0.0004, 0.0008, 1.0)]),)),
    # four zero-length windows at one time, no setup
    "zero-length": Instance("zero-length", np.array([1.9, 2, 1.95, 1.95]), (_orbit([(i, 5, 5, 1.0) for i in range(4)]),)),
    # profits 4e12 (was: MODEL_INVALID, an empty schedule, exit 0)
    "huge-profits": Instance("huge-profits", np.array([4e12, 3e12]), (_orbit([(0, 0, 1, 0.5), (1, 2, 3, 0.9)]),)),
}


@pytest.mark.parametrize("model_kind", ["circuit", "sets", "auto"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_exact_optimal_is_the_true_optimum_at_any_scale(case, model_kind):
    inst = CASES[case]
    want = brute_force_optimum(inst)
    for seed in (0, 1, 2):
        r = solve_exact(inst, time_limit=10.0, model_kind=model_kind, seed=seed)
        assert r.status == "OPTIMAL", (case, seed, r.not_optimal_because)
        assert r.value == pytest.approx(want, rel=1e-9, abs=0.0) and r.bound >= want * (1 - 1e-9), (case, seed, r.value)


def test_exact_with_times_no_scale_makes_integers_is_never_called_optimal():
    """0.12345678912 s is an integer at no power of ten up to 1e9: the circuit model rounds it,
    and a rounded model is a restriction (here it loses the second window): FEASIBLE, no bound."""
    t = 0.12345678912
    inst = Instance("odd", np.array([0.5, 0.5]), (_orbit([(0, 0, t, 1.0), (1, t, 0.3, 1.0)]),))
    r = solve_exact(inst, time_limit=10.0, model_kind="circuit")
    assert r.status == "FEASIBLE" and "rounded" in r.not_optimal_because and not r.bound == r.bound  # NaN
    assert r.document["solver"]["rounded_orbits"] == [0]
    assert r.value <= brute_force_optimum(inst)


@pytest.mark.parametrize("scale", [1e-4, 1e-8, 1e12])
def test_exact_circuit_optimal_equals_brute_force_on_rescaled_random_instances(scale):
    """Random tiny instances (fixed and agile windows, binding budgets) with times or profits
    rescaled: whenever the circuit model says OPTIMAL its value is the brute-force optimum."""
    rng = np.random.default_rng(int(scale * 1e9) % 2**32)
    proved = 0
    for n in range(12):
        inst = random_tiny_instance(rng, f"r{n}")
        if scale < 1e-6:
            inst = dataclasses.replace(inst, profit=inst.profit * scale)
        elif scale < 1:
            inst = dataclasses.replace(inst, orbits=tuple(dataclasses.replace(
                o, start=o.start * scale, end=o.end * scale, duration=o.duration * scale, latest_start=o.latest_start * scale,
                setup_time=o.setup_time * scale, memory_rate=o.memory_rate, memory_capacity=o.memory_capacity * scale,
                energy_capacity=o.energy_capacity * scale + 0 * o.slew_energy.sum(), slew_energy=o.slew_energy * scale)
                for o in inst.orbits))
        else:
            inst = dataclasses.replace(inst, profit=inst.profit * scale)
        r = solve_exact(inst, time_limit=20.0, model_kind="circuit")
        want = brute_force_optimum(inst)
        assert check_schedule(inst, r.document).feasible
        assert r.value <= want * (1 + 1e-9) + 1e-300
        if r.status == "OPTIMAL":
            proved += 1
            assert r.value == pytest.approx(want, rel=1e-9, abs=0.0), (scale, n)
    assert proved >= 10  # the scales come from the data: decimal inputs stay exact


def test_model_invalid_is_an_error_and_nothing_is_written(tmp_path, capsys, monkeypatch):
    from ortools.sat.python import cp_model

    monkeypatch.setattr(cp_model.CpModel, "validate", lambda self: "a coefficient is out of range")
    out = tmp_path / "e.json"
    assert main(["exact", str(HAND), "--model", "circuit", "--out", str(out), "--bound-iterations", "0"]) == 2
    _one_line(capsys, "MODEL_INVALID")
    assert not out.exists()


def test_exact_takes_every_seed_the_flag_allows(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["exact", str(HAND), "--seed", str(2**32 - 1), "--out", str(out), "--bound-iterations", "0",
                 "--model", "circuit"]) == 0
    assert json.loads(out.read_text())["solver"]["solver_seed"] == (2**32 - 1) % 2**31
    assert main(["exact", str(HAND), "--seed", "-1", "--out", str(out)]) == 2
    _one_line(capsys, "--seed")


# ----------------------------------------------------------------------------- goal 3: re-runs


def test_an_edited_instance_with_the_same_name_is_solved_again(tmp_path, capsys):
    f = tmp_path / "h.json"
    data = json.loads(HAND.read_text())
    f.write_text(json.dumps(data))
    out = tmp_path / "o"
    assert main(["solve", str(f), "--out", str(out), *BUDGET, "--quiet"]) == 0
    doc = json.loads((out / "hand-2x3.schedule.json").read_text())
    assert doc["instance_sha256"] == load_instance(f).digest
    data["profit"][0] = 40
    f.write_text(json.dumps(data, indent=2))  # other content, other formatting
    capsys.readouterr()
    assert main(["solve", str(f), "--out", str(out), *BUDGET, "--quiet"]) == 0
    assert "1 re-solved: their instance changed" in capsys.readouterr().out
    again = json.loads((out / "hand-2x3.schedule.json").read_text())
    assert again["instance_sha256"] == load_instance(f).digest != doc["instance_sha256"]
    assert check_schedule(load_instance(f), again).value == pytest.approx(again["expected_value"])
    f.write_text(json.dumps(data))  # the same content, formatted otherwise: reused
    assert main(["solve", str(f), "--out", str(out), *BUDGET, "--quiet"]) == 0
    assert "1 already solved" in capsys.readouterr().out


def test_normalized_and_raw_values_never_share_a_folder(tmp_path, capsys, tiny_instances):
    a, b = (write_instance(tmp_path / f"{i.name}.json", i) for i in tiny_instances[:2])
    out = tmp_path / "o"
    assert main(["solve", str(a), "--out", str(out), *BUDGET, "--quiet", "--normalize"]) == 0
    before = _tree(out)
    capsys.readouterr()
    for argv in (["solve", str(b), "--out", str(out), *BUDGET, "--quiet"], ["greedy", str(b), "--out", str(out)]):
        assert main(argv) == 2
        _one_line(capsys, "normalized", "summary.csv would mix them")
        assert _tree(out) == before
    assert main(["solve", str(a), "--out", str(out), *BUDGET, "--quiet"]) == 2  # the same instance, raw now
    _one_line(capsys)
    assert main(["solve", str(a), "--out", str(out), *BUDGET, "--quiet", "--force"]) == 0  # replaced as a whole
    assert "normalized_value" not in json.loads(next(out.glob("*.schedule.json")).read_text())


@pytest.mark.parametrize("text", ["{not json", '{"format": "someone.else"}', json.dumps({"format": "jaxsat.schedule.v1"})])
def test_a_foreign_schedule_file_is_refused_before_solving(tmp_path, capsys, text):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.schedule.json").write_text(text)
    assert main(["solve", str(HAND), "--out", str(out), *BUDGET, "--quiet"]) == 2
    _one_line(capsys, "notes.schedule.json", "move it away")
    assert sorted(p.name for p in out.iterdir()) == ["notes.schedule.json"]


# ----------------------------------------------------------------------------- goal 5: inputs


def test_import_from_a_pipe_and_a_fifo_hashes_what_was_read(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu"}
    data = EOSP.read_bytes()
    out = tmp_path / "piped.json"
    p = subprocess.run([sys.executable, "-m", "jaxsat", "import-eosp", "/dev/stdin", "--out", str(out)], input=data,
                       capture_output=True, env=env, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text())["provenance"]["source_sha256"] == hashlib.sha256(data).hexdigest()
    fifo = tmp_path / "f.pb"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_bytes(data), daemon=True)
    writer.start()
    assert main(["import-eosp", str(fifo), "--out", str(tmp_path / "fifo.json")]) == 0
    writer.join(timeout=10)
    assert json.loads((tmp_path / "fifo.json").read_text())["provenance"]["source_sha256"] == hashlib.sha256(data).hexdigest()


def _edit_pb(edit) -> str:
    lines = EOSP.read_text().splitlines()
    edit(lines)
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("edit, needle", [
    (lambda ls: ls.__setitem__(ls.index("2"), "-2"), "NUMBER_OF_DOWNLOAD_OPPORTUNITIES: must be >= 0"),
    (lambda ls: ls.__setitem__(-1, "901,1,11000,11600,north,1.44,0.0"), "LATITUDE: expected a number"),
    (lambda ls: ls.__setitem__(-1, "x,1,11000,11600,43.6,1.44,0.0"), "DOWNLOAD_ID: expected an integer"),
    (lambda ls: ls.__setitem__(-1, "900,1,11000,11600,43.6,1.44,0.0"), "DOWNLOAD_ID 900 appears twice"),
    (lambda ls: ls.__setitem__(-1, "901,1,11600,11000,43.6,1.44,0.0"), "WINDOW_END 11000 is before"),
    (lambda ls: ls.__setitem__(3, ls[2]), "OBSERVATION_ID 100 appears twice"),
    (lambda ls: ls.__setitem__(0, "-1"), "NUMBER_OF_REQUESTS: must be >= 0"),
])
def test_importer_validates_every_field(tmp_path, capsys, edit, needle):
    f = tmp_path / "bad.pb"
    f.write_text(_edit_pb(edit))
    assert main(["import-eosp", str(f), "--out", str(tmp_path / "o.json")]) == 2
    _one_line(capsys, "bad.pb", "line", needle)
    assert not (tmp_path / "o.json").exists()


# ----------------------------------------------------------------------------- goal 6: the fuzz test

BAD_TEXT = ["nan", "inf", "-inf", "1e400", "-1e400", str(2**64), str(-2**64), "2147483648", "", " ", "abc", "0x10",
            "1O", "\x00", "-1", "-5", "0", "1e-320", "$", "\ud800", "../../x", "9" * 400]
NON_FINITE = BAD_TEXT[:7]  # nan, inf, -inf, 1e400, -1e400, 2^64, -2^64
# Values the command would accept and then run for long (a time limit of 68 years): not bad input.
SLOW_WHEN_VALID = {("solve", "--time-limit"), ("exact", "--time-limit"), ("solve", "--gap-limit"), ("bound", "--iterations"),
                   ("exact", "--bound-iterations"), ("solve", "--recreate-steps"), ("solve", "--bound-iterations"),
                   ("solve", "--join-timeout"), ("solve", "--improve-sweeps"), ("bench", "--repeats"),
                   *((c, f) for c in ("replan", "day") for f in ("--time-limit", "--gap-limit", "--recreate-steps",
                                                                  "--bound-iterations", "--improve-sweeps")),
}


def _fuzz_targets() -> list[tuple[str, str]]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    out = []
    for name, p in sub.choices.items():
        for a in p._actions:
            if a.option_strings and a.nargs != 0 and a.option_strings[0] not in ("-h", "--help"):
                out.append((name, max(a.option_strings, key=len)))
    return out


FUZZ = _fuzz_targets()


def _numeric(text: str) -> bool:
    """Random text that parses as a number ("7", "٣") may be a valid count, and a valid count of
    millions runs for long: those are BAD_TEXT's job, with values chosen to be bad or quick."""
    try:
        float(text)
        return True
    except ValueError:
        return False


def _fuzz_argv(command: str, flag: str, value: str, work: Path, inputs: Path) -> list[str]:
    base = {
        # a time limit bounds every accepted solve, whatever the other flags ask for
        "solve": ["solve", str(inputs / HAND.name), *BUDGET, "--time-limit", "2", "--quiet", "--out", str(work / "o")],
        "greedy": ["greedy", str(inputs / HAND.name), "--out", str(work / "o")],
        "exact": ["exact", str(inputs / HAND.name), "--time-limit", "5", "--bound-iterations", "5", "--out", str(work / "e.json")],
        "bound": ["bound", str(inputs / HAND.name), "--iterations", "5"],
        "check": ["check", str(inputs / HAND.name), str(inputs / HAND_SCHEDULE.name)],
        "import-eosp": ["import-eosp", str(inputs / EOSP.name), "--out", str(work / "i.json")],
        "simulate": ["simulate", str(inputs / HAND_SCHEDULE.name), "--instance", str(inputs / HAND.name), "--draws", "50"],
        "plot": ["plot", str(inputs / HAND_SCHEDULE.name), "--instance", str(inputs / HAND.name), "--out", str(work / "g.png")],
        "generate": ["generate", "--set", "9-10", "--count", "1", "--out", str(work / "gen")],
        "bench": ["bench", "--set", "9-10", "--simulations", "2", "--batch-rollouts", "8", "--repeats", "1", "--no-mctx"],
        "experiment": ["experiment", str(ROOT / "configs" / "experiments" / "paper.toml"), "--quick", "--out", str(work / "x")],
        "report": ["report", str(work / "none")],
        "replan": ["replan", str(inputs / HAND.name), str(inputs / HAND_SCHEDULE.name), "--now", "21", *BUDGET, "--time-limit", "2",
                   "--out", str(work / "r")],
        "day": ["day", str(inputs / HAND.name), "--days", "3", "--every", "0.005", *BUDGET, "--bound-iterations", "0",
                "--recreate-steps", "20", "--quiet", "--out", str(work / "d.json")],
    }[command]
    argv = list(base)
    if flag in argv:  # replace the base's value
        i = argv.index(flag)
        argv[i + 1] = value
    else:
        argv += [flag, value]
    return argv


@pytest.fixture(scope="module")
def fuzz_inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz-in")
    for src in (HAND, HAND_SCHEDULE, EOSP, ROOT / "configs" / "experiments" / "paper.toml"):
        shutil.copy(src, d / src.name)
    return d


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
@given(target=st.sampled_from(FUZZ), value=st.sampled_from(BAD_TEXT) | st.text(max_size=12).filter(lambda t: not _numeric(t)))
def test_fuzz_every_flag_of_every_command(fuzz_inputs, monkeypatch_module, target, value):
    """A random bad value for one flag of one subcommand: no traceback, and either the command
    accepts it (exit 0 or 1) or refuses it with one line on stderr, exit 2, and nothing written."""
    command, flag = target
    if (command, flag) in SLOW_WHEN_VALID and value not in NON_FINITE:
        value = "nan"  # the non-finite and overflowing ones are the bad values of these flags
    before = _tree(fuzz_inputs)
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        argv = _fuzz_argv(command, flag, value, work, fuzz_inputs)
        os.chdir(work)  # a relative output path lands here, where "nothing written" is checked
        try:
            err_lines, code = _run_main(argv)
        finally:
            os.chdir(here)
        if code == 2:
            assert len(err_lines) == 1 and err_lines[0].startswith("jaxsat: error: "), (argv, err_lines)
            assert not any(work.iterdir()), (argv, list(work.iterdir()))
        else:
            assert code in (0, 1), (argv, code, err_lines)
    assert _tree(fuzz_inputs) == before


def _run_main(argv: list[str]) -> tuple[list[str], int]:
    import contextlib
    import io

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse: its one-line error, or --help
            code = e.code
    return err.getvalue().strip().splitlines(), code


@pytest.fixture(scope="module")
def monkeypatch_module():
    """The slow work behind an accepted bench or experiment (every flag is checked before it) is
    replaced by a stub: the fuzz test is about input handling, and each would compile for minutes."""
    mp = pytest.MonkeyPatch()
    import jaxsat.bench
    import jaxsat.experiments

    mp.setattr(jaxsat.bench, "run_bench", lambda *a, **k: {"rows": []})
    mp.setattr(jaxsat.bench, "format_table", lambda r: "")
    mp.setattr(jaxsat.experiments, "run_experiment", lambda *a, **k: 0)
    yield mp
    mp.undo()
