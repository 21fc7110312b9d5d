"""The rollout kernels: uniform over legal actions, and the fast kernel equal to the reference."""

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.core import env
from jaxsat.core.kernel import batch_rollout_values
from jaxsat.core.rollout import action_scores, choose, reference_rollout_values, rollout, rollout_seed
from jaxsat.engine import Solver
from jaxsat.generate import generate_instance
from jaxsat.instance import load_instance
from jaxsat.problem import pad_instance

from conftest import FIXTURES, SMALL

# Chi-square critical values at p = 0.001 by degrees of freedom (standard tables).
CHI2_CRITICAL = {1: 10.83, 2: 13.82, 3: 16.27, 4: 18.47, 5: 20.52, 6: 22.46, 7: 24.32, 8: 26.12}


def chi_square(counts: np.ndarray) -> float:
    expected = counts.sum() / counts.size
    return float(((counts - expected) ** 2 / expected).sum())


def test_choose_is_uniform_over_legal_actions():
    legal = jnp.array([False, True, False, True, True, False, True, True, False])
    seeds = jax.vmap(rollout_seed)(jax.random.split(jax.random.PRNGKey(1), 30000))
    for t in (0, 7):
        picks = np.asarray(choose(legal, action_scores(seeds, t, legal.size)))
        counts = np.bincount(picks, minlength=legal.size)
        assert counts[~np.asarray(legal)].sum() == 0
        assert chi_square(counts[np.asarray(legal)]) < CHI2_CRITICAL[4]
    # The test has teeth: a chooser biased towards the first legal action 10% of the time fails it.
    biased = np.where(np.arange(picks.size) % 10 == 0, 1, picks)
    assert chi_square(np.bincount(biased, minlength=legal.size)[np.asarray(legal)]) > CHI2_CRITICAL[4]


def test_rollout_first_action_is_uniform(hand_instance):
    problem = jax.tree.map(jnp.asarray, pad_instance(hand_instance))
    root = env.init(problem)
    legal = np.asarray(env.legal_actions(problem, root))
    length = env.max_episode_length(problem)

    def first_action(key):
        return rollout(problem, root, key, trace=jnp.full(length, -1, jnp.int32))[1][0]

    firsts = np.asarray(jax.jit(jax.vmap(first_action))(jax.random.split(jax.random.PRNGKey(2), 12000)))
    counts = np.bincount(firsts, minlength=legal.size)
    assert counts[~legal].sum() == 0 and legal.sum() == 4  # windows 0, 1, 2 and "end orbit"
    assert chi_square(counts[legal]) < CHI2_CRITICAL[3]


@pytest.fixture(scope="module")
def problems(tiny_instances):
    insts = tiny_instances[:8] + [generate_instance("9-30", 0, 0), generate_instance("15-300", 0, 0)]
    return [jax.tree.map(jnp.asarray, pad_instance(i)) for i in insts]


@pytest.mark.parametrize("policy", ["uniform", "density"])
def test_fast_kernel_equals_reference(problems, policy):
    fast = jax.jit(partial(batch_rollout_values, policy=policy))
    reference = jax.jit(partial(reference_rollout_values, policy=policy))
    for n, problem in enumerate(problems):
        keys = jax.random.split(jax.random.PRNGKey(n), 64)
        state = env.init(problem)
        np.testing.assert_array_equal(np.asarray(fast(problem, state, keys)), np.asarray(reference(problem, state, keys)))
        # And from a state inside an orbit, with a window used and budgets spent.
        a = int(np.flatnonzero(np.asarray(env.legal_actions(problem, state)))[0])
        mid = env.step(problem, state, jnp.int32(a))
        np.testing.assert_array_equal(np.asarray(fast(problem, mid, keys)), np.asarray(reference(problem, mid, keys)))


def test_lane_values_are_the_same_bits_in_any_batch(problems):
    """A lane's rollout value does not depend on how many lanes run beside it: the lanes layout
    runs ceil(B / D) of an expansion's B lanes per device, and the tree compares their values. A
    float32 jnp.sum over tasks rounded by the batch: on a 300-task instance most of 23 lanes came
    out an ulp apart from the same lanes among 64 (`core.sums.profit_sum` now)."""
    problem = problems[-1]  # 15-300: sums over 300 tasks
    fast = jax.jit(partial(batch_rollout_values, policy="density"))
    keys = jax.random.split(jax.random.PRNGKey(7), 64)
    state = env.init(problem)
    full = np.asarray(fast(problem, state, keys))
    for lanes in (1, 2, 23, 32):
        np.testing.assert_array_equal(np.asarray(fast(problem, state, keys[:lanes])), full[:lanes])
    # The value itself, of random failure products, in batches of several sizes and alone.
    fail = jax.random.uniform(jax.random.PRNGKey(1), (16, problem.profit.shape[0]))
    value = jax.jit(jax.vmap(env.value, in_axes=(None, 0)))
    states = jax.vmap(lambda f: state.replace(fail=f))(fail)
    alone = np.array([float(jax.jit(env.value)(problem, state.replace(fail=f))) for f in fail])
    for size in (1, 3, 8, 16):
        first = jax.tree.map(lambda x, n=size: x[:n], states)
        np.testing.assert_array_equal(np.asarray(value(problem, first)), alone[:size])
    exact = np.sum(np.asarray(problem.profit, np.float64) * (1 - np.asarray(fail, np.float64)), axis=1)
    np.testing.assert_allclose(alone, exact, rtol=2e-6)


def test_density_rollouts_fill_orbits_better_than_uniform():
    # The reason for the default policy: on a dense 9-60 instance uniform rollouts leave most of
    # each orbit's budget unused.
    problem = jax.tree.map(jnp.asarray, pad_instance(generate_instance("9-60", 0, 0)))
    keys = jax.random.split(jax.random.PRNGKey(0), 256)
    means = {p: float(jnp.mean(batch_rollout_values(problem, env.init(problem), keys, p))) for p in ("uniform", "density")}
    assert means["density"] > 1.3 * means["uniform"], means


@pytest.mark.slow  # test_fast_kernel_equals_reference checks the same equality lane by lane, in a fraction of the time
def test_search_same_schedule_with_either_kernel(tiny_instances):
    instances = tiny_instances[:6] + [load_instance(FIXTURES / "hand-2x3.instance.json")]  # one bucket
    config = dataclasses.replace(SMALL, simulations=64)
    fast = Solver(config, seed=1).solve(instances)
    reference = Solver(config, seed=1, kernel="reference").solve(instances)
    for a, b in zip(fast, reference):
        assert a.document["orbits"] == b.document["orbits"]
        assert a.document["expected_value"] == b.document["expected_value"]
