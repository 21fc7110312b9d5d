import json
import os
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

# Commands run in-process enable JAX's persistent cache: keep it out of the user's home.
os.environ.setdefault("JAXSAT_CACHE_DIR", tempfile.mkdtemp(prefix="jaxsat-test-cache-"))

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
