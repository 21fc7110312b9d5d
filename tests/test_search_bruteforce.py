"""The JAX search against brute force on 24 random tiny instances (<= 3 orbits x 5 tasks).

All 24 share one shape bucket, so each variant is one compiled call over the whole batch.
"""

import dataclasses

import numpy as np
import pytest
from jaxsat.engine import Solver

from conftest import SMALL
from reference import brute_force_optimum

# Average-UCT follows visits, not the best value, so its own path may fall short of the optimum.
# Measured at this budget over seeds 0-2: returned >= 0.937 x optimum per instance and >= 0.995 in
# total; the tree path alone >= 0.775 per instance and >= 0.937 in total.
AVG_RETURNED_PER_INSTANCE = 0.90
AVG_RETURNED_TOTAL = 0.99
AVG_TREE_TOTAL = 0.90


@pytest.fixture(scope="module")
def optima(tiny_instances):
    return np.array([brute_force_optimum(inst) for inst in tiny_instances])


def test_max_variant_finds_every_optimum(tiny_instances, optima):
    results = Solver(SMALL, seed=0).solve(tiny_instances)
    values = np.array([r.report.value for r in results])
    assert all(r.report.feasible for r in results)
    np.testing.assert_allclose(values, optima, rtol=1e-9)
    # For max the final tree path ends where its best rollout left the tree: it is the incumbent.
    assert all(r.document["solver"]["tree_value"] == pytest.approx(r.report.value) for r in results)


def test_avg_variant_within_tolerance(tiny_instances, optima):
    results = Solver(dataclasses.replace(SMALL, variant="avg"), seed=0).solve(tiny_instances)
    values = np.array([r.report.value for r in results])
    tree_values = np.array([r.document["solver"]["tree_value"] for r in results])
    assert np.all(values <= optima + 1e-9)  # nothing beats the optimum: the checker would be wrong
    assert np.all(values >= AVG_RETURNED_PER_INSTANCE * optima)
    assert values.sum() >= AVG_RETURNED_TOTAL * optima.sum()
    assert tree_values.sum() >= AVG_TREE_TOTAL * optima.sum()


def test_brute_force_on_hand_instance(hand_instance):
    assert brute_force_optimum(hand_instance) == pytest.approx(9.3)
