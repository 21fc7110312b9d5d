"""Behaviour kept through the restructuring: the pipeline that was the default until issue 16 (greedy
-> MCTS -> orbit ascent, configs/ascent.toml) gives at a fixed budget, window for window, the
schedules recorded before the restructuring (tests/fixtures/default-9-30-9ec8dc7.json, made at
commit 9ec8dc7 with the same settings), like the paper configurations' fixture
(test_paper_regression.py)."""

import json
from pathlib import Path

import pytest
from jaxsat.instance import load_instance
from jaxsat.pipeline import solve_instances
from jaxsat.settings import Settings

from conftest import FIXTURES

ROOT = Path(__file__).parent.parent
RECORD = json.loads((FIXTURES / "default-9-30-9ec8dc7.json").read_text())


def test_default_pipeline_reproduces_recorded_schedules():
    settings = Settings(**RECORD["settings"], improve="orbits", proof_sets=0)  # the default when the fixture was made
    assert settings.warm_start == "greedy" and settings.search_share == 0.1
    instances = [load_instance(ROOT / f) for f in RECORD["instances"]]
    for r in solve_instances(instances, settings):
        want = RECORD["schedules"][r.instance.name]
        assert [[o["window"] for o in seq] for seq in r.document["orbits"]] == want["windows"], r.instance.name
        assert r.report.value == pytest.approx(want["expected_value"], abs=1e-9)
        assert r.winner == want["winner"]
