"""The pure search (jaxsat/core/search.py, variants.py) unit by unit, and the engine's compiled
steps guarded by chex.assert_max_traces: one trace per signature, whatever c, budget or chunking."""

import dataclasses

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.core import env
from jaxsat.core.search import (
    SearchConfig,
    commit,
    evaluator,
    final_node,
    new_tree,
    run_simulations,
    search,
    select,
    summarize,
)
from jaxsat.core.tree import add_child, backup
from jaxsat.core.variants import VARIANTS, variant
from jaxsat.engine import Solver, compiled, instance_key, release_compiled
from jaxsat.generate import generate_instance
from jaxsat.problem import pad_instance

from conftest import SMALL

BUCKET = (8, 8, 8)
CONFIG = SearchConfig(variant="max", c=10.0, simulations=24, batch_rollouts=16)


@pytest.fixture(scope="module")
def problem(hand_instance):
    return jax.tree.map(jnp.asarray, pad_instance(hand_instance, BUCKET))


def _two_children(problem, config):
    """A root with two expanded children: action 0 (4 visits, mean 1, best 3) and action 2 (1 visit, mean 2.5, best 2.5)."""
    tree = new_tree(problem, config)
    tree = add_child(tree, problem, jnp.int32(0), jnp.int32(0), jnp.int32(1))
    tree = add_child(tree, problem, jnp.int32(0), jnp.int32(2), jnp.int32(2))
    tree = backup(tree, jnp.int32(1), 4, jnp.float32(4.0), jnp.float32(3.0), jax.random.PRNGKey(1))
    return backup(tree, jnp.int32(2), 1, jnp.float32(2.5), jnp.float32(2.5), jax.random.PRNGKey(2))


def test_variants_read_the_statistics_they_name(problem):
    tree = _two_children(problem, CONFIG)
    children = tree.children[0]
    n = jnp.maximum(jnp.where(children >= 0, tree.visits[children], 0), 1).astype(jnp.float32)
    avg, mx = VARIANTS["avg"], VARIANTS["max"]
    assert float(avg.exploit(tree, children, n)[0]) == pytest.approx(1.0)  # S / n
    assert float(mx.exploit(tree, children, n)[0]) == pytest.approx(3.0)  # W
    assert float(avg.rank(tree, children)[0]) == 4.0 and float(mx.rank(tree, children)[2]) == pytest.approx(2.5)
    assert mx.prunes_solved and not avg.prunes_solved and not VARIANTS["rollout"].uses_tree
    with pytest.raises(ValueError, match="variant must be one of"):
        variant("best")


def test_final_path_and_commitment_follow_the_variant(problem):
    for name, best in (("avg", 1), ("max", 1)):  # most visits / highest W: both node 1 here
        config = dataclasses.replace(CONFIG, variant=name)
        tree = _two_children(problem, config)
        assert int(commit(tree, config.rules, due=jnp.bool_(True)).root) == best
        assert int(commit(tree, config.rules, due=jnp.bool_(False)).root) == 0  # not due, not forced, not solved
        assert int(final_node(tree, config.rules)) == best
    # raise child 2's best above child 1's: max follows W, avg still follows visits
    tree = backup(_two_children(problem, CONFIG), jnp.int32(2), 1, jnp.float32(9.0), jnp.float32(9.0), jax.random.PRNGKey(3))
    assert int(final_node(tree, VARIANTS["max"])) == 2 and int(final_node(tree, VARIANTS["avg"])) == 1


def test_select_takes_unvisited_legal_children_first(problem):
    tree = _two_children(problem, CONFIG)
    legal = np.flatnonzero(np.asarray(tree.legal[0]))
    seen = set()
    for i in range(20):
        node, action, expand = select(tree, jax.random.PRNGKey(i), CONFIG.rules, jnp.float32(10.0))
        assert bool(expand) and int(node) == 0
        seen.add(int(action))
    assert seen == set(legal) - {0, 2}  # every unvisited legal action is drawn, never an expanded one
    # the rollout baseline never descends
    node, _, expand = select(tree, jax.random.PRNGKey(0), VARIANTS["rollout"], jnp.float32(10.0))
    assert int(node) == 0 and not bool(expand)


def test_evaluate_is_what_the_tree_backs_up(problem):
    """The search calls the injected evaluator for the B values: a constant one shows in every sum."""
    calls = []

    def constant(problem, state, lane_keys):
        calls.append(lane_keys.shape)
        return jnp.full(lane_keys.shape[0], 2.0)

    tree = run_simulations(problem, jax.random.PRNGKey(0), CONFIG, constant, new_tree(problem, CONFIG), 0, 5, jnp.float32(1.0))
    assert calls == [(CONFIG.batch_rollouts, 2)]  # traced once inside the loop
    assert int(tree.visits[0]) == 5 * CONFIG.batch_rollouts
    assert float(tree.value_sum[0]) == pytest.approx(2.0 * 5 * CONFIG.batch_rollouts)


def test_simulations_resume_exactly_and_c_is_traced(problem):
    key = jax.random.PRNGKey(4)
    evaluate = evaluator(CONFIG.rollout_policy)
    run = jax.jit(run_simulations, static_argnames=("config", "evaluate"))
    whole = run(problem, key, CONFIG, evaluate, new_tree(problem, CONFIG), 0, 24, jnp.float32(10.0))
    half = run(problem, key, CONFIG, evaluate, new_tree(problem, CONFIG), 0, 10, jnp.float32(10.0))
    rest = run(problem, key, CONFIG, evaluate, half, 10, 24, jnp.float32(10.0))
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(rest)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # c is not part of the config's identity: one compile serves every c
    assert dataclasses.replace(CONFIG, c=0.5) == CONFIG and hash(dataclasses.replace(CONFIG, c=0.5)) == hash(CONFIG)
    assert run._cache_size() == 1
    greedy = run(problem, key, CONFIG, evaluate, new_tree(problem, CONFIG), 0, 24, jnp.float32(0.0))
    assert run._cache_size() == 1 and not np.array_equal(np.asarray(greedy.visits), np.asarray(whole.visits))


def test_search_outputs_a_legal_episode(problem, hand_instance):
    out = jax.jit(search, static_argnames=("config", "evaluate"))(problem, jax.random.PRNGKey(0), CONFIG)
    for actions in (out.tree_actions, out.incumbent_actions):
        state = env.init(problem)
        for a in np.asarray(actions):
            if a < 0:
                break
            assert bool(env.legal_actions(problem, state, True)[a])
            state = env.step(problem, state, jnp.int32(a))
        assert bool(state.done)
        assert float(env.value(problem, state)) == pytest.approx(float(out.incumbent_value if actions is out.incumbent_actions
                                                                         else out.tree_value), rel=1e-6)
    summary = summarize(problem, new_tree(problem, CONFIG), CONFIG)
    assert int(summary.nodes) == 1


def test_engine_steps_trace_once_per_signature(monkeypatch, tiny_instances):
    """The steps `Solver` really calls: any number of chunks (a time limit), budgets and c values
    on one bucket shape trace each step once; a new shape traces again (the guard is live)."""
    release_compiled()
    chex.clear_trace_counter()
    monkeypatch.setattr(compiled, "_advance", chex.assert_max_traces(compiled._advance, n=1))
    monkeypatch.setattr(compiled, "_new_trees", chex.assert_max_traces(compiled._new_trees, n=1))
    config = dataclasses.replace(SMALL, simulations=16, batch_rollouts=8)
    insts = tiny_instances[:3]  # one bucket, (8, 8, 8)
    Solver(config, seed=0).solve_anytime(insts, [2, 5, 16])
    Solver(dataclasses.replace(config, c=0.0), seed=1).solve_timed(insts[:2] + insts[2:], 0.3)
    Solver(dataclasses.replace(config, c=1e3), seed=2).solve(insts)
    with pytest.raises(AssertionError, match="traced > 1"):
        Solver(config, seed=0).solve([generate_instance("9-10", 0, 0)])  # another bucket
    release_compiled()


def test_instance_key_depends_on_seed_and_name_only():
    a = np.asarray(instance_key(3, "x"))
    assert np.array_equal(a, np.asarray(instance_key(3, "x")))
    assert not np.array_equal(a, np.asarray(instance_key(4, "x"))) and not np.array_equal(a, np.asarray(instance_key(3, "y")))
