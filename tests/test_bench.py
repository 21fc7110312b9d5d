"""`jaxsat bench --json`: the documented keys, all positive; and the compilation cache is written."""

import json

from jaxsat.cli import main

from conftest import FIXTURES

KEYS = ("rollouts_per_s", "search_rollouts_per_s", "mctx_rollouts_per_s", "compile_s", "jax_version", "devices", "cpu_count")


def test_bench_json(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("JAXSAT_CACHE_DIR", str(tmp_path / "cache"))
    args = ["bench", str(FIXTURES / "hand-2x3.instance.json"), "--instances", "2", "--batch-rollouts", "16",
            "--simulations", "8", "--repeats", "2", "--json"]
    assert main(args) == 0
    out = capsys.readouterr().out.strip().splitlines()
    result = json.loads(out[-1])
    for key in KEYS:
        assert key in result, key
    for key in ("rollouts_per_s", "search_rollouts_per_s", "mctx_rollouts_per_s", "compile_s", "cpu_count"):
        assert result[key] > 0, key
    assert result["devices"] and isinstance(result["jax_version"], str)
    assert result["bucket"]["batch"] == 2 and len(result["search_runs_s"]) == 2
    assert "kernel rollouts/s" in "\n".join(out[:-1])  # the readable table comes first
    assert any((tmp_path / "cache").iterdir())  # compiled executables were cached


def test_bench_needs_instances(capsys):
    assert main(["bench"]) == 2
    assert "give instance files or --set" in capsys.readouterr().err
