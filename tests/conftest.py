import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))  # tests/reference.py

from jaxsat.core.search import SearchConfig  # noqa: E402
from jaxsat.instance import instance_to_json, load_instance  # noqa: E402

from reference import random_tiny_instance  # noqa: E402

FIXTURES = Path(__file__).parent / "fixtures"

# Commands run in-process enable JAX's persistent cache: keep it out of the user's home, in a
# folder of this run that the run removes at its end (pytest_unconfigure; ~50 MB a run, which
# piled up in /tmp). xdist's workers inherit the variable, so they share the controller's folder.
OWN_CACHE = None if "JAXSAT_CACHE_DIR" in os.environ else tempfile.mkdtemp(prefix="jaxsat-test-cache-")
if OWN_CACHE is not None:
    os.environ["JAXSAT_CACHE_DIR"] = OWN_CACHE
# Tests monkeypatch module constants that shape the traced steps, which no key of the traced-program
# cache can see: they trace every time (tests/test_compile_cache.py turns it on in a folder of its own).
os.environ["JAXSAT_TRACE_CACHE"] = "0"

# Start JAX's backend now, with its one CPU device: in-process CLI calls then keep that device
# count whatever test runs first (multi-device runs are subprocesses: tests/test_parallel.py).
import jax  # noqa: E402

jax.devices()

# One small budget shared by most tests, so compiled searches are reused across tests.
SMALL = SearchConfig(variant="max", c=10.0, simulations=256, batch_rollouts=64)


@pytest.fixture(scope="session")
def hand_instance():
    return load_instance(FIXTURES / "hand-2x3.instance.json")


@pytest.fixture(scope="session")
def tiny_instances():
    rng = np.random.default_rng(20261214)
    return [random_tiny_instance(rng, f"tiny-{i:02d}") for i in range(24)]


def write_instance(path: Path, inst) -> Path:
    path.write_text(json.dumps(instance_to_json(inst)))
    return path


# Seconds each file takes on one worker (README "Tests"): session 50's `pytest --durations=80` on 2
# cores, each file's sum over its slowest tests, rounded up for the tests under that list's 10.8 s.
# `make test` runs two xdist workers with --dist loadfile, which hands out whole files in
# collection order: heaviest first keeps the two workers busy until the end
# (longest-processing-time-first scheduling). test_parallel.py alone is ~1,000 s of the ~3,200.
FILE_SECONDS = {
    "test_parallel.py": 1000, "test_recreate.py": 500, "test_bound.py": 330, "test_improve.py": 300,
    "test_replan.py": 260, "test_solve.py": 200, "test_experiment.py": 180, "test_baselines.py": 160,
    "test_proof.py": 110, "test_paper_regression.py": 65, "test_compile_cache.py": 60, "test_bad_input.py": 60,
    "test_rollout.py": 50, "test_search.py": 40, "test_same_schedules.py": 30, "test_search_bruteforce.py": 30,
    "test_trust.py": 30, "test_timed.py": 30, "test_bench.py": 25, "test_eosp.py": 20, "test_cuts.py": 20,
    "test_tree.py": 10,
}


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(sorted(FILE_SECONDS, key=FILE_SECONDS.get, reverse=True))}
    items.sort(key=lambda item: rank.get(Path(str(item.fspath)).name, len(rank)))  # stable: file order kept


def pytest_unconfigure(config):
    """The compile cache goes with the process that made it (xdist's controller, or a worker
    started without one)."""
    if OWN_CACHE is not None:
        shutil.rmtree(OWN_CACHE, ignore_errors=True)
