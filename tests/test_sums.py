"""Sums whose bits do not depend on the batch around them (`core.sums`): the values a tree or a
recreate step compares must be the same on one device and on D, whatever the lanes or instances
beside them. With a float32 jnp.sum in their place, the 512-lane case and the profit case fail."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.core.sums import lane_sum, profit_sum
from jaxsat.generate import generate_instance
from jaxsat.problem import pad_instance


@pytest.mark.parametrize("lanes", [1, 2, 45, 512])
def test_lane_sum_is_the_same_alone_and_in_any_batch(lanes):
    """Per-instance sums of B rollout values: a jnp.sum over [16, 512] rows rounded 11 of them
    differently from each row alone."""
    x = jax.random.uniform(jax.random.PRNGKey(lanes), (64, lanes), minval=100.0, maxval=300.0)
    alone = np.array([float(jax.jit(lane_sum)(row)) for row in x])
    batched = jax.jit(jax.vmap(lane_sum))
    for k in (1, 2, 16, 64):
        np.testing.assert_array_equal(np.asarray(batched(x[:k])), alone[:k])
    np.testing.assert_allclose(alone, np.asarray(x, np.float64).sum(axis=1), rtol=1e-6)


def test_profit_sum_is_the_same_alone_and_in_any_batch():
    """Sums over 300 tasks (a 15-300 instance's profits), in batches of 1..64 and alone, within
    the fixed-point grid of the float64 sum."""
    problem = jax.tree.map(jnp.asarray, pad_instance(generate_instance("15-300", 0, 0)))
    terms = problem.profit * jax.random.uniform(jax.random.PRNGKey(0), (64, problem.profit.shape[0]))
    one = jax.jit(lambda t: profit_sum(problem, t))
    alone = np.array([float(one(t)) for t in terms])
    batched = jax.jit(jax.vmap(lambda t: profit_sum(problem, t)))
    for k in (1, 3, 16, 64):
        np.testing.assert_array_equal(np.asarray(batched(terms[:k])), alone[:k])
    profit = np.asarray(problem.profit, np.float64)
    grid = len(profit) * profit.max() / 2**29  # at most twice the grid (half of it rounded per term)
    np.testing.assert_allclose(alone, np.asarray(terms, np.float64).sum(axis=1), rtol=0, atol=len(profit) * grid)
