"""A catalogue of bad inputs (files, flags, output folders): each gets exit 2, one line naming the
file, flag or JSON path, and nothing written. Then re-runs into a folder: skipped when the settings
match, refused when they changed (--force re-solves), stale temporaries removed, summary.csv
rebuilt from the files, files following the umask."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from jaxsat.cli import main

from conftest import FIXTURES, write_instance

BUDGET = ["--simulations", "8", "--batch-rollouts", "8", "--improve-simulations", "8", "--improve-batch-rollouts", "8",
          "--improve-sweeps", "1"]
HAND = json.loads((FIXTURES / "hand-2x3.instance.json").read_text())
SCHEDULE = json.loads((FIXTURES / "hand-2x3.schedule.json").read_text())


def _one_line(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    for needle in needles:
        assert needle in err[0], (needle, err[0])
    return err[0]


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


@pytest.fixture
def hand_file(tmp_path):
    path = tmp_path / "hand.json"
    path.write_text(json.dumps(HAND))
    return path


def test_out_below_a_file(tmp_path, capsys, hand_file):
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert main(["solve", str(hand_file), "--out", str(blocker / "sub"), *BUDGET]) == 2
    _one_line(capsys, "--out", "is not a folder")
    assert blocker.read_text() == "x"


def test_output_name_taken_by_a_folder(tmp_path, capsys, hand_file):
    out = tmp_path / "out"
    (out / "hand-2x3.schedule.json").mkdir(parents=True)
    assert main(["solve", str(hand_file), "--out", str(out), *BUDGET]) == 2
    _one_line(capsys, "hand-2x3.schedule.json", "is a folder")
    assert _files(out) == ["hand-2x3.schedule.json"]


@pytest.mark.parametrize("text, where", [
    (json.dumps({**HAND, "name": "n" * 300}), "$.name"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
])
def test_bad_instance_text(tmp_path, capsys, text, where):
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    out = tmp_path / "out"
    assert main(["solve", str(bad), "--out", str(out), *BUDGET]) == 2
    _one_line(capsys, str(bad), where)
    assert not out.exists()


def test_memory_guard_refuses_before_compiling(tmp_path, capsys, hand_file):
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main(["solve", str(hand_file), "--out", str(out), "--simulations", "1000000000"]) == 2
    line = _one_line(capsys, "--simulations", "GiB", "--max-memory")
    assert time.perf_counter() - t0 < 5.0, "refused only after compiling"
    assert not out.exists()
    # The same run fits when allowed enough memory? No: 1e9 nodes need far more than any machine.
    assert "needs about" in line
    assert main(["solve", str(hand_file), "--out", str(out), *BUDGET, "--max-memory", "0.000001"]) == 2
    _one_line(capsys, "--max-memory")
    assert main(["solve", str(hand_file), "--out", str(out), *BUDGET, "--max-memory", "-1"]) == 2
    _one_line(capsys, "--max-memory", "> 0")


def test_config_not_utf8(tmp_path, capsys, hand_file):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(b"[solve]\nc = 1.0 # \xff\xfe\n")
    assert main(["solve", str(hand_file), "--out", str(tmp_path / "out"), "--config", str(cfg)]) == 2
    _one_line(capsys, str(cfg), "not UTF-8")


@pytest.mark.parametrize("argv, needle", [
    (["generate", "--set", "9-10", "--count", "1", "--seed", "-1"], "--seed"),
    (["exact", "{hand}", "--time-limit", "-1", "--out", "{out}/x.json"], "--time-limit"),
    (["exact", "{hand}", "--time-limit", "nan", "--out", "{out}/x.json"], "--time-limit"),
    (["exact", "{hand}", "--time-limit", "0", "--out", "{out}/x.json"], "--time-limit"),
    (["solve", "{hand}", "--seed", "-1"], "--seed"),
    (["solve", "{hand}", "--seed", "4294967296"], "--seed"),
])
def test_bad_flags(tmp_path, capsys, hand_file, argv, needle):
    out = tmp_path / "out"
    argv = [a.format(hand=hand_file, out=out) for a in argv]
    if argv[0] in ("generate", "solve"):
        argv += ["--out", str(out)]
    assert main(argv) == 2
    _one_line(capsys, needle)
    assert not out.exists()


def test_report_bad_value(tmp_path, capsys):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "summary.csv").write_text("instance,variant,value,rollouts,seconds,feasible,winner\na,max,oops,1,0.1,True,tree\n")
    assert main(["report", str(folder)]) == 2
    _one_line(capsys, "summary.csv", "line 2")


def test_experiment_data_folder_must_exist(tmp_path, capsys):
    cfg = tmp_path / "e.toml"
    text = (Path(__file__).parent.parent / "configs" / "experiments" / "paper.toml").read_text()
    cfg.write_text(text.replace('data = "../../data/sets"', 'data = "no/such/folder"'))
    assert 'data = "no/such/folder"' in cfg.read_text()
    assert main(["experiment", str(cfg), "--out", str(tmp_path / "out"), "--quick"]) == 2
    _one_line(capsys, "experiment.data", "does not exist")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("edit, where", [
    (lambda d: d.update(extra=1), "$.extra"),
    (lambda d: d["orbits"][0][0].update(begin=3), "$.orbits[0][0].begin"),
    (lambda d: d["orbits"][0][0].pop("task"), "$.orbits[0][0].task"),
    (lambda d: d["orbits"][0][1].update(window="1"), "$.orbits[0][1].window"),
    (lambda d: d["orbits"][0][1].update(start="24"), "$.orbits[0][1].start"),
    (lambda d: d.update(orbits={"0": []}), "$.orbits"),
])
def test_check_strict_schedule(tmp_path, capsys, hand_file, edit, where):
    data = json.loads(json.dumps(SCHEDULE))
    edit(data)
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data))
    assert main(["check", str(hand_file), str(path)]) == 2
    _one_line(capsys, str(path), where)


@pytest.mark.parametrize("text, needle", [
    ('{"format": "jaxsat.schedule.v1", "format": "x", "instance": "hand-2x3", "orbits": [[], []]}', "duplicate key 'format'"),
    ('{"format": "jaxsat.schedule.v1", "instance": "hand-2x3", "expected_value": NaN, "orbits": [[], []]}', "NaN"),
])
def test_check_rejects_duplicate_keys_and_nan(tmp_path, capsys, hand_file, text, needle):
    path = tmp_path / "s.json"
    path.write_text(text)
    assert main(["check", str(hand_file), str(path)]) == 2
    _one_line(capsys, str(path), needle)


# ----------------------------------------------------------------------------- re-runs


def test_rerun_skips_refuses_forces_and_rebuilds_summary(tmp_path, capsys, tiny_instances):
    files = [write_instance(tmp_path / f"{inst.name}.json", inst) for inst in tiny_instances[:3]]
    out = tmp_path / "out"
    old = os.umask(0o027)
    try:
        assert main(["solve", *map(str, files[:2]), "--out", str(out), *BUDGET]) == 0
    finally:
        os.umask(old)
    assert (out / "tiny-00.schedule.json").stat().st_mode & 0o777 == 0o640  # the umask, not mkstemp's 0600
    first = (out / "tiny-00.schedule.json").read_text()
    (out / ".tiny-00.schedule.json.abcdefgh.jaxsat-tmp").write_text("left by a killed run")
    capsys.readouterr()
    # Same settings: the two solved instances are skipped, the third solved; summary covers all three.
    assert main(["solve", *map(str, files), "--out", str(out), *BUDGET]) == 0
    said = capsys.readouterr().out
    assert "2 already solved with these settings, skipped" in said and "1 stale temporary file(s) removed" in said
    assert (out / "tiny-00.schedule.json").read_text() == first
    assert not list(out.glob(".*jaxsat-tmp"))
    with open(out / "summary.csv", newline="") as f:
        rows = {r["instance"]: r for r in csv.DictReader(f)}
    assert sorted(rows) == ["tiny-00", "tiny-01", "tiny-02"]
    for name, row in rows.items():
        doc = json.loads((out / f"{name}.schedule.json").read_text())
        assert float(row["value"]) == pytest.approx(doc["expected_value"], abs=1e-6)
    # Another seed: refused, naming the setting; --force re-solves.
    assert main(["solve", *map(str, files), "--out", str(out), *BUDGET, "--seed", "1"]) == 2
    _one_line(capsys, "solver.config.seed", "--force")
    assert (out / "tiny-00.schedule.json").read_text() == first
    assert main(["solve", *map(str, files), "--out", str(out), *BUDGET, "--seed", "1", "--force"]) == 0
    assert json.loads((out / "tiny-00.schedule.json").read_text())["solver"]["seed"] == 1


def test_killed_batch_rerun_completes(tmp_path, tiny_instances):
    """A 20-instance batch killed with SIGKILL at random points, then re-run: every instance solved
    once, the summary equal to the files, no temporary files left."""
    files = [write_instance(tmp_path / f"{inst.name}.json", inst) for inst in tiny_instances[:20]]
    out = tmp_path / "out"
    command = [sys.executable, "-m", "jaxsat", "solve", *map(str, files), "--out", str(out), *BUDGET, "--quiet"]
    env = {**os.environ, "JAXSAT_CACHE_DIR": os.environ["JAXSAT_CACHE_DIR"]}
    rng = np.random.default_rng(3)
    for delay in rng.uniform(1.0, 5.0, size=3):
        proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    schedules = sorted(p.name for p in out.glob("*.schedule.json"))
    assert schedules == sorted(f"{inst.name}.schedule.json" for inst in tiny_instances[:20])
    assert not list(out.glob(".*"))
    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert sorted(r["instance"] for r in rows) == sorted(inst.name for inst in tiny_instances[:20])
    check = [sys.executable, "-m", "jaxsat", "check"]
    for f in files[:3]:
        name = json.loads(f.read_text())["name"]
        assert subprocess.run(check + [str(f), str(out / f"{name}.schedule.json")], capture_output=True).returncode == 0


# Runs argv[2:] with SIGINT set to signal.<argv[1]> first (exec keeps SIG_DFL and SIG_IGN, the
# pid stays). A test run started in the background of a script (a shell without job control) hands
# its children SIGINT ignored, which Python and jaxsat then keep ignoring; a foreground command
# starts with SIG_DFL. (Not preexec_fn: a fork of this multithreaded process, JAX warns, may deadlock.)
_WITH_SIGINT = "import os, signal, sys; signal.signal(signal.SIGINT, getattr(signal, sys.argv[1])); os.execv(sys.argv[2], sys.argv[2:])"


def _with_sigint(disposition: str, argv: list[str]) -> list[str]:
    """argv, started with SIGINT at `disposition` ("SIG_DFL": as in a terminal, or "SIG_IGN")."""
    return [sys.executable, "-c", _WITH_SIGINT, disposition, *argv]


def test_ctrl_c_is_one_line_and_exit_130(tmp_path, tiny_instances):
    files = [write_instance(tmp_path / f"{inst.name}.json", inst) for inst in tiny_instances[:4]]
    out = tmp_path / "out"
    proc = subprocess.Popen(_with_sigint("SIG_DFL", [sys.executable, "-m", "jaxsat", "solve", *map(str, files), "--out", str(out),
                                                     "--time-limit", "60", "--quiet", "--proof-sets", "0"]),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONFAULTHANDLER": "1"})  # a crash prints every thread's stack
    time.sleep(6.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (proc.returncode, err)  # (-11, SIGSEGV, in ~1 run of 5 beside a load before cli._leave_now)
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("jaxsat: interrupted;"), err
    assert not list(out.glob("*.schedule.json")) and not list(out.glob(".*"))


def test_too_many_windows_refused_before_solving(tmp_path, capsys, monkeypatch):
    """The action-index limit, lowered so that a small file reaches it (a real 4089-window orbit
    is tens of MB of JSON): one line naming the file, the limit stated correctly, nothing written."""
    from jaxsat.generate import generate_instance

    inst = generate_instance("9-20", 0, 0)
    path = write_instance(tmp_path / "i.json", inst)
    monkeypatch.setattr("jaxsat.results.folder.MAX_ACTIONS", 16)
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out), *BUDGET]) == 2
    line = _one_line(capsys, str(path), "$.orbits", "at most 8 per orbit")
    assert f"an orbit has {inst.max_windows} windows" in line
    assert not out.exists()


# A Ctrl-C that lands inside a garbage-collector callback (JAX runs one on every collection): the
# callback sends SIGINT to its own process and keeps running Python, so the handler runs inside it.
_INTERRUPT_IN_A_GC_CALLBACK = """
import gc, signal, sys, time
from jaxsat import interrupt
if sys.argv[1] == "jaxsat":
    interrupt.install()
fired = []
def callback(phase, info):
    if phase == "start" and not fired:
        fired.append(1)
        signal.raise_signal(signal.SIGINT)  # (to this thread: its C handler has run when this returns)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:  # the pending signal's Python handler runs in here
            pass
gc.callbacks.append(callback)
try:
    gc.collect()
    time.sleep(2.0)
    print("lost" if fired else "never fired")
except KeyboardInterrupt:
    print("interrupted")
"""


def test_ctrl_c_inside_a_gc_callback_is_not_lost():
    """Python's own handler raises inside the callback, where the exception is printed and dropped
    (the solve then ran on to its time limit: test_ctrl_c_is_one_line_and_exit_130 timed out so);
    jaxsat's handler delivers it once the callback has returned."""
    def run(which):
        return subprocess.run(_with_sigint("SIG_DFL", [sys.executable, "-c", _INTERRUPT_IN_A_GC_CALLBACK, which]),
                              capture_output=True, text=True, timeout=60)

    python, ours = run("python"), run("jaxsat")
    assert python.stdout.strip() == "lost" and "Exception ignored" in python.stderr, (python.stdout, python.stderr)
    assert ours.stdout.strip() == "interrupted" and "Exception ignored" not in ours.stderr, (ours.stdout, ours.stderr)


def test_an_ignored_ctrl_c_stays_ignored():
    """A process started with SIGINT ignored (a script's background command) keeps ignoring it
    under jaxsat's handler, as Python does; one started with the default gets the handler.
    (CI at 76816dd and c135a35, started so, failed the test above: Python's own handler was never
    installed in its child.)"""
    code = ("import signal; from jaxsat import interrupt; interrupt.install(); h = signal.getsignal(signal.SIGINT); "
            "print('ignored' if h is signal.SIG_IGN else h.__name__)")

    def started_with(disposition):
        done = subprocess.run(_with_sigint(disposition, [sys.executable, "-c", code]), capture_output=True, text=True, timeout=60)
        return done.stdout.strip()

    assert started_with("SIG_IGN") == "ignored"
    assert started_with("SIG_DFL") == "handler"


def test_in_finalizer_sees_gc_callbacks_and_del_frames():
    from jaxsat.interrupt import in_finalizer

    frames = {}

    class Finalized:
        def __del__(self):
            frames["del"] = in_finalizer(sys._getframe())

    def callback(phase, info):
        if phase == "start" and "gc" not in frames:
            frames["gc"] = in_finalizer(sys._getframe())

    import gc

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    Finalized()
    assert frames == {"gc": True, "del": True}
    assert not in_finalizer(sys._getframe())
