"""The paper's configurations stay the paper's algorithm: configs/paper-avg.toml and paper-max.toml
give, window for window, the schedules they gave before progressive commitment, warm starts and
orbit ascent were added (tests/fixtures/paper/, recorded at commit 14b862e)."""

import json
from pathlib import Path

import pytest
from jaxsat.engine import Solver
from jaxsat.instance import load_instance
from jaxsat.settings import Settings

from conftest import FIXTURES

ROOT = Path(__file__).parent.parent
RECORD = json.loads((FIXTURES / "paper" / "paper-schedules-14b862e.json").read_text())


@pytest.mark.parametrize("variant", ["avg", "max"])
def test_paper_configs_reproduce_recorded_schedules(variant):
    settings = Settings.from_file(ROOT / "configs" / f"paper-{variant}.toml")
    config = settings.search_config()
    assert config.commit_every == 0 and config.rollout_policy == "uniform"
    assert settings.warm_start == "none" and settings.improve == "none"
    instances = [load_instance(ROOT / f) for f in RECORD["instances"]]
    results = Solver(config, seed=settings.seed).solve(instances)
    for r in results:
        want = RECORD["schedules"][variant][r.instance.name]
        got = [[o["window"] for o in seq] for seq in r.document["orbits"]]
        assert got == want["windows"], r.instance.name
        assert r.report.value == pytest.approx(want["expected_value"], abs=1e-9)
        assert r.winner == want["winner"]
