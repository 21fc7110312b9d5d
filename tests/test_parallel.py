"""Devices and processes: sharded equals unsharded, two processes equal one, bad options exit 2.

JAX fixes its device count when its backend starts, so every multi-device run is a subprocess
(with `jax_num_cpu_devices` forced to 2; this works on any CPU, whatever its core count)."""

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from jaxsat.cli import main

ROOT = Path(__file__).resolve().parent.parent
SET_9_10 = sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))
# The subprocesses' `jaxsat solve` runs keep the default caches (conftest.py points them at this
# run's own folder), the traced programs' too: nothing is monkeypatched there, so a second process
# reads what the first compiled, as a user's second run does (tests/test_compile_cache.py tests the
# caches themselves).
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", "JAXSAT_TRACE_CACHE": "1"}


def _python(code: str, timeout: float = 300) -> str:
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, env=ENV, timeout=timeout)
    assert p.returncode == 0, p.stderr[-3000:]
    return p.stdout


def test_two_devices_equal_one_schedule_for_schedule():
    """Both layouts: 3 instances on 2 devices (split, one padded copy; max variant, uniform
    rollouts) and 1 instance (its B = 45 lanes split 23 + 22, the last lane repeated as padding; avg
    variant, density rollouts). One padded shape for all, so each case compiles once per device count."""
    out = _python("""
        import jax
        jax.config.update("jax_num_cpu_devices", 2)
        from jaxsat.generate import generate_instance
        from jaxsat.core.search import SearchConfig
        from jaxsat.engine import Solver
        from jaxsat.problem import bucket_shape
        insts = [generate_instance("9-10", i, 0) for i in range(3)]
        shape = tuple(max(d) for d in zip(*(bucket_shape(i) for i in insts)))
        for variant, policy, group in (("max", "uniform", insts), ("avg", "density", insts[:1])):
            cfg = SearchConfig(variant=variant, simulations=24, batch_rollouts=45, rollout_policy=policy)
            one = Solver(cfg, seed=3, devices=1, shape=shape).solve(group)
            two = Solver(cfg, seed=3, devices=2, shape=shape).solve(group)
            assert [r.document["solver"]["devices_used"] for r in two] == [2] * len(group)
            for a, b in zip(one, two):
                assert a.document["orbits"] == b.document["orbits"], (variant, len(group), a.instance.name)
                assert a.report.value == b.report.value and a.winner == b.winner
                assert a.document["solver"]["tree_nodes"] == b.document["solver"]["tree_nodes"]
            print(variant, len(group), "equal")
    """)
    assert out.count("equal") == 2


# The recreate pass at a fixed budget on 1 and on `devices` devices, compared result for result
# (prepended to the subprocess code of the tests below; returns the one-device results).
SAME_PASS = """
def same_pass(insts, starts, devices, **kw):
    from jaxsat.improve.recreate import recreate_pass  # here: the device count is set before jaxsat is imported
    one = recreate_pass(insts, starts, devices=1, **kw)
    many = recreate_pass(insts, starts, devices=devices, **kw)
    for a, b in zip(one, many):
        assert a.windows == b.windows and a.value == b.value, a
        assert (a.accepted, a.improved, a.steps) == (b.accepted, b.improved, b.steps)
    print(len(one), "equal")
    return one
"""


def test_recreate_pass_on_two_devices_equals_one():
    """The recreate pass in both layouts: 3 instances (split over the devices, one padded copy), 1
    instance (its 45 lanes split 23 + 22 and gathered), 1 instance in 2 chains (one per device,
    each with its own copy of the instance; on one device the two share one), 3 instances in 2
    chains (the chains of an instance share its copy on both device counts) and 3 instances with
    the walk in every orbit (the default pipeline's): the same schedules, values and move counts as
    on one device at a fixed budget."""
    out = _python(SAME_PASS + textwrap.dedent("""
        import jax
        jax.config.update("jax_num_cpu_devices", 2)
        from jaxsat.generate import generate_instance
        from jaxsat.baselines.greedy import greedy_until
        insts = [generate_instance("9-10", i, 0) for i in range(3)]
        starts = [greedy_until(i, None)[0] for i in insts]
        for group, chains, walk in ((slice(0, 3), 1, False), (slice(0, 1), 1, False), (slice(0, 1), 2, True), (slice(0, 3), 2, True),
                                   (slice(0, 3), 1, True)):
            one = same_pass(insts[group], starts[group], 2, lanes=45, steps=30, seed=4, tolerance=0.02, chains=chains,
                            every_orbit=walk, orbit_walk=walk)
            assert any(a.value > a.start_value for a in one)
        # Layout.place puts a batch where the executables take it, once: split by rows over the
        # two devices ("instances"), or a whole copy on each ("lanes").
        import numpy as np
        from jaxsat.parallel.layout import choose_layout
        for rows, per_device in ((4, 2), (1, 1)):
            placed = choose_layout(rows, 2).place({"x": np.arange(rows * 3.0).reshape(rows, 3)})["x"]
            assert len(placed.sharding.device_set) == 2
            assert [s.data.shape[0] for s in placed.addressable_shards] == [per_device, per_device]
            assert (np.asarray(placed) == np.arange(rows * 3.0).reshape(rows, 3)).all()
        print("placed")
    """))
    assert out.count("equal") == 5 and "placed" in out


def test_two_orbit_steps_on_two_devices_equal_one():
    """`pair_every` (a two-orbit step every third step, the walk in every orbit between) with 1
    instance (its lanes split over the devices and gathered inside the step's branch) and 3
    (split over the devices): the same schedules, values and move counts as on one device. A
    process of its own: its four compiles of the two-orbit step do not fit beside the test above."""
    out = _python(SAME_PASS + textwrap.dedent("""
        import jax
        jax.config.update("jax_num_cpu_devices", 2)
        from jaxsat.generate import generate_instance
        from jaxsat.baselines.greedy import greedy_until
        insts = [generate_instance("9-10", i, 0) for i in range(3)]
        starts = [greedy_until(i, None)[0] for i in insts]
        for group in (slice(0, 1), slice(0, 3)):
            one = same_pass(insts[group], starts[group], 2, lanes=45, steps=30, seed=4, tolerance=0.02, every_orbit=True,
                            orbit_walk=True, pair_every=3)
            assert any(a.value > a.start_value for a in one)
    """), timeout=600)
    assert out.count("equal") == 2


def test_recreate_pass_on_three_devices_equals_one():
    """Fewer instances than devices: 2 instances in 2 chains on 3 devices share a copy per instance
    as on one device ([2, 2] nested, their lanes split over the devices), and a lone instance runs
    a chain per device; both give the one-device schedules and move counts at a fixed budget."""
    out = _python(SAME_PASS + textwrap.dedent("""
        import jax
        jax.config.update("jax_num_cpu_devices", 3)
        from jaxsat.generate import generate_instance
        from jaxsat.baselines.greedy import greedy_until
        from jaxsat.improve.recreate import chains_per_copy
        from jaxsat.problem import bucket_shape
        assert (chains_per_copy(2, 2, 3), chains_per_copy(1, 2, 3), chains_per_copy(1, 2, 1)) == (2, 1, 2)
        insts = [generate_instance("9-10", i, 0) for i in range(2)]
        shape = tuple(max(d) for d in zip(*(bucket_shape(i) for i in insts)))
        starts = [greedy_until(i, None)[0] for i in insts]
        for group in (slice(0, 2), slice(0, 1)):
            one = same_pass(insts[group], starts[group], 3, lanes=45, steps=30, seed=4, tolerance=0.02, chains=2,
                            every_orbit=True, orbit_walk=True, shape=shape)
            assert all(a.value > a.start_value for a in one)
    """))
    assert out.count("equal") == 2


def _schedules(folder: Path) -> dict:
    return {p.name: (d["orbits"], d["expected_value"]) for p in sorted(folder.glob("*.schedule.json"))
            for d in [json.loads(p.read_text())]}


def _solve_cmd(files, out: Path, *extra) -> list[str]:
    return [sys.executable, "-m", "jaxsat", "solve", *map(str, files), "--simulations", "8", "--batch-rollouts", "16",
            "--improve-sweeps", "1", "--improve-simulations", "8", "--improve-batch-rollouts", "16",
            "--out", str(out), "--quiet", "--proof-sets", "0", *extra]  # the search's devices, not a proof


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    """The reference: the default pipeline on three files, one process, one device."""
    out = tmp_path_factory.mktemp("one")
    files = SET_9_10[:3]
    p = subprocess.run(_solve_cmd(files, out, "--devices", "1"), capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 0, p.stderr
    return files, out


def test_bound_on_two_devices_equals_one():
    """The bound's timed steps split over 2 devices (a batch of 3 orbits padded to 4, 2 on each):
    the same bounds to the bit as on one device, untimed and with a time limit's phases (the
    knapsack warm-up on one device, then the timed steps split); a fixed-window batch (the ordered
    DP, not split) too."""
    out = _python(f"""
        import sys
        import jax
        jax.config.update("jax_num_cpu_devices", 2)
        sys.path.insert(0, {str(ROOT / "tests")!r})
        import numpy as np
        from reference import random_tiny_instance
        from jaxsat.bound import lagrange
        rng = np.random.default_rng(7)
        agile = [i for i in (random_tiny_instance(rng, f"a{{r}}", agile=True) for r in range(40)) if not lagrange.any_sequenced([i])][:8]
        fixed = [random_tiny_instance(rng, f"f{{r}}", agile=False) for r in range(8)]
        assert max(i.num_orbits for i in agile) == 3
        with jax.enable_x64(True):
            two = lagrange._batch(agile, devices=2)
        assert two[2] == "timed" and two[0][0] == 4 and two[5][0] == 2
        assert lagrange._batch(fixed, devices=2)[5] is None  # the ordered DP stays on one device
        for batch, kw in ((agile, dict(iterations=60)), (agile, dict(iterations=2, chunk=10, time_limit=1e6)),
                          (fixed, dict(iterations=60))):
            one = [r.bound for r in lagrange.lagrangian_bounds(batch, devices=1, **kw)]
            two = [r.bound for r in lagrange.lagrangian_bounds(batch, devices=2, **kw)]
            assert one == two, (kw, one, two)
            print("equal", len(one))
    """)
    assert out.count("equal") == 3


def test_cli_devices_two_equals_one(one_process, tmp_path):
    files, reference = one_process
    p = subprocess.run(_solve_cmd(files, tmp_path, "--devices", "2"), capture_output=True, text=True, env=ENV, timeout=300)
    assert p.returncode == 0, p.stderr
    assert _schedules(tmp_path) == _schedules(reference) and len(_schedules(tmp_path)) == 3
    doc = json.loads(next(tmp_path.glob("*.schedule.json")).read_text())
    assert doc["solver"]["devices_used"] == 2 and doc["solver"]["config"]["devices"] == 2


def test_two_processes_equal_one(one_process, tmp_path):
    """Two processes on 127.0.0.1 share the three files (0 takes files 0 and 2, 1 takes file 1)
    and write what one process writes; process 0 writes the summary of all three."""
    files, reference = one_process
    port = _free_port()
    procs = [
        subprocess.Popen(_solve_cmd(files, tmp_path, "--devices", "1", "--coordinator", f"127.0.0.1:{port}",
                                    "--num-processes", "2", "--process-id", str(i)),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        for i in range(2)
    ]
    deadline = time.monotonic() + 300
    outputs = []
    for p in procs:
        try:
            outputs.append(p.communicate(timeout=max(1.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            for q in procs:
                q.kill()
            pytest.fail("the two-process run did not finish in 300 s")
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outputs]
    assert _schedules(tmp_path) == _schedules(reference)
    summary = (tmp_path / "summary.csv").read_text().splitlines()
    assert len(summary) == 4  # header + all three instances, written by process 0 after the barrier
    counts = [o[0].count(".json") + o[0].count("_s0_") for o in outputs]
    assert all(c > 0 for c in counts)
    docs = [json.loads(p.read_text()) for p in tmp_path.glob("*.schedule.json")]
    assert sorted(d["solver"]["processes"]["index"] for d in docs) == [0, 0, 1]


@pytest.mark.parametrize(
    "flags, says",
    [
        (["--devices", "0"], "--devices"),
        (["--devices", "4096"], "--devices"),
        (["--coordinator", "nohost", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
        (["--coordinator", "127.0.0.1:99999", "--num-processes", "2", "--process-id", "0"], "HOST:PORT"),
        (["--coordinator", "127.0.0.1:5000", "--num-processes", "2", "--process-id", "2"], "--process-id"),
        (["--coordinator", "127.0.0.1:5000"], "go together"),
    ],
)
def test_bad_device_and_process_options(tmp_path, capsys, flags, says):
    f = SET_9_10[0]
    assert main(["solve", str(f), "--out", str(tmp_path / "o"), "--simulations", "2", *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert not (tmp_path / "o").exists()


def test_unreachable_coordinator_is_one_line(tmp_path):
    """A process whose coordinator never answers gives up after --join-timeout with exit 2."""
    f = SET_9_10[0]
    port = _free_port()  # nothing listens there
    p = subprocess.run(_solve_cmd([f], tmp_path / "o", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                                  "--process-id", "1", "--join-timeout", "3"),
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = [line for line in p.stderr.splitlines() if line.startswith("jaxsat: error")]
    assert len(lines) == 1 and "cannot join" in lines[0]
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


def test_bench_reports_devices_and_cpu_time():
    out = _python(f"""
        import jax, json
        jax.config.update("jax_num_cpu_devices", 2)
        from jaxsat.bench import run_bench
        from jaxsat.instance import load_instance
        from jaxsat.core.search import SearchConfig
        inst = load_instance("{SET_9_10[0]}")
        cfg = SearchConfig(simulations=4, batch_rollouts=64, rollout_policy="uniform")
        for d in (1, 2):
            r = run_bench([inst], cfg, repeats=1, with_mctx=False, devices=d)
            print(json.dumps({{k: r[k] for k in ("devices_used", "layout", "search_rollouts_per_s",
                              "search_rollouts_per_s_per_device", "search_cores_busy")}}))
    """)
    rows = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert [(r["devices_used"], r["layout"]) for r in rows] == [(1, "single"), (2, "lanes")]
    for r in rows:
        assert r["search_rollouts_per_s_per_device"] == pytest.approx(r["search_rollouts_per_s"] / r["devices_used"])
        assert r["search_cores_busy"] > 0


def test_bench_and_experiment_refuse_bad_device_counts(tmp_path, capsys):
    assert main(["bench", str(SET_9_10[0]), "--devices", "0", "--no-mctx"]) == 2
    assert "--devices" in capsys.readouterr().err
    out = tmp_path / "exp"
    assert main(["experiment", str(ROOT / "configs" / "experiments" / "paper.toml"), "--quick", "--out", str(out),
                 "--devices", "4096"]) == 2
    assert "--devices" in capsys.readouterr().err and not out.exists()


def _error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("jaxsat: error")]


def _run_group(cmds, timeout=300):
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV) for c in cmds]
    try:
        outputs = [p.communicate(timeout=timeout) for p in procs]
        return [(p.returncode, *out) for p, out in zip(procs, outputs)]
    finally:
        for p in procs:
            p.kill()


def test_processes_given_other_file_lists_refuse_before_solving(tmp_path):
    """Process 0 and process 1 with different lists would each solve a share of their own list
    (half the files never solved): both exit 2 with one line, and nothing is written."""
    port = _free_port()
    group = ["--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--join-timeout", "60"]
    runs = _run_group([_solve_cmd(SET_9_10[:2], tmp_path, *group, "--process-id", "0"),
                       _solve_cmd(SET_9_10[1:3], tmp_path, *group, "--process-id", "1")])
    for i, (_, _, err) in enumerate(runs):
        lines = _error_lines(err)
        assert len(lines) == 1 and "other instance files or settings" in lines[0], (i, err[-2000:])
    assert [rc for rc, *_ in runs] == [2, 2]
    assert not list(tmp_path.glob("*.json")) and not (tmp_path / "summary.csv").exists()


def test_peer_that_never_starts_is_one_line_and_nothing_is_solved(tmp_path):
    port = _free_port()
    p = subprocess.run(_solve_cmd(SET_9_10[:2], tmp_path / "o", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "3",
                                  "--process-id", "0", "--join-timeout", "3"),
                       capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = _error_lines(p.stderr)
    assert len(lines) == 1 and "1, 2 never joined" in lines[0], p.stderr[-2000:]
    assert "Traceback" not in p.stderr and not (tmp_path / "o").exists()


def test_lost_peer_keeps_what_was_finished_with_its_summary(tmp_path):
    """Peer 1 (played here by the test over the group protocol) joins with the right digest and
    disappears: process 0 still writes its share and the summary of it, then exits 3 naming it."""
    from jaxsat.cli import build_parser
    from jaxsat.instance import load_instance
    from jaxsat.parallel.processes import PROTOCOL, run_digest
    from jaxsat.settings import LAYOUT_ONLY, Settings

    port = _free_port()
    files = SET_9_10[:3]
    cmd = _solve_cmd(files, tmp_path, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", "0")
    args = build_parser().parse_args(cmd[3:])
    agreed = {k: v for k, v in Settings.resolve(args.config, vars(args)).as_dict().items() if k not in LAYOUT_ONLY}
    digest = run_digest([load_instance(f).digest for f in files], agreed)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                peer = socket.create_connection(("127.0.0.1", port), timeout=1)
                break
            except OSError:
                assert time.monotonic() < deadline, "process 0 never listened"
                time.sleep(0.2)
        peer.sendall(f"{PROTOCOL} hello 1 2 {digest}\n".encode())
        assert peer.recv(100).decode().strip() == f"{PROTOCOL} ok"
        peer.close()  # lost before its share is done
        _, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 3, err[-2000:]
    lines = _error_lines(err)
    assert len(lines) == 1 and "process(es) 1 of 2 were lost" in lines[0], err[-2000:]
    written = sorted(p.name for p in tmp_path.glob("*.schedule.json"))
    assert written == sorted(f"{f.stem}.schedule.json" for f in files[0::2])  # process 0's share
    assert len((tmp_path / "summary.csv").read_text().splitlines()) == 1 + len(written)


def _answer_once(reply: bytes) -> tuple[socket.socket, int]:
    """A listener on a free port that reads one message, sends `reply` and closes (a stranger, or
    a process 0 that is lost right after the join): (its socket, to close; its port)."""
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)

    def answer():
        conn, _ = server.accept()
        conn.recv(1000)
        conn.sendall(reply)
        conn.close()

    threading.Thread(target=answer, daemon=True).start()
    return server, server.getsockname()[1]


def _peer_against(reply: bytes, files, out: Path, timeout: float):
    """Run process 1 of two against a process 0 played by `_answer_once(reply)`: (the finished
    process, its error lines)."""
    server, port = _answer_once(reply)
    p = subprocess.run(_solve_cmd(files, out, "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                                  "--process-id", "1", "--join-timeout", "20"),
                       capture_output=True, text=True, env=ENV, timeout=timeout)
    server.close()
    return p, _error_lines(p.stderr)


def test_listener_that_is_not_a_jaxsat_process_0_is_one_line(tmp_path):
    p, lines = _peer_against(b"HTTP/1.0 400 Bad Request\r\n\r\n", SET_9_10[:2], tmp_path / "o", 120)
    assert p.returncode == 2, p.stderr[-2000:]
    assert len(lines) == 1 and "not a jaxsat process 0" in lines[0] and "HTTP/1.0 400" in lines[0], p.stderr[-2000:]
    assert not (tmp_path / "o").exists()


def test_peer_whose_process_0_is_lost_keeps_its_share(tmp_path):
    """Process 0 (played by the test) accepts peer 1 and disappears: the peer solves and writes its
    share, then says in one line that process 0 was lost, exit 3."""
    from jaxsat.parallel.processes import PROTOCOL

    files = SET_9_10[:2]
    p, lines = _peer_against(f"{PROTOCOL} ok\n".encode(), files, tmp_path, 300)
    assert p.returncode == 3, p.stderr[-2000:]
    assert len(lines) == 1 and "process 0" in lines[0] and "was lost" in lines[0], p.stderr[-2000:]
    assert sorted(q.name for q in tmp_path.glob("*.schedule.json")) == [f"{files[1].stem}.schedule.json"]
