"""The array tree (jaxsat/core/tree.py) unit by unit: the empty tree, writing a child, the backup
along the parent chain (visits, sums, best value and its rollout, solved marks, a committed root),
the path back to the root, and the byte count the memory guard and bench use."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.core import env
from jaxsat.core.tree import NO_NODE, add_child, backup, init_tree, node_state, path_actions, tree_bytes
from jaxsat.problem import pad_instance

BUCKET = (8, 8, 8)
END = BUCKET[1]  # the "end orbit" action


@pytest.fixture(scope="module")
def problem(hand_instance):
    return jax.tree.map(jnp.asarray, pad_instance(hand_instance, BUCKET))


def _key(i: int):
    return jax.random.PRNGKey(i)


def test_empty_tree_holds_only_the_root(problem):
    tree = init_tree(problem, 5)
    assert tree.visits.shape == (5,) and tree.children.shape == (5, END + 1)
    assert np.all(np.asarray(tree.children) == NO_NODE) and int(tree.root) == 0
    assert np.all(np.asarray(tree.value_max) == -np.inf)
    # the root's legal actions are the env's: windows 0-2 of orbit 0 and "end orbit"
    np.testing.assert_array_equal(np.asarray(tree.legal[0]), np.asarray(env.legal_actions(problem, env.init(problem))))
    assert not np.asarray(tree.legal[1:]).any()  # unused slots hold nothing legal


def test_add_child_writes_the_env_step(problem):
    tree = add_child(init_tree(problem, 4), problem, jnp.int32(0), jnp.int32(2), jnp.int32(1))
    assert int(tree.children[0, 2]) == 1 and int(tree.parent[1]) == 0 and int(tree.action[1]) == 2
    assert int(tree.depth[1]) == 1
    want = env.step(problem, env.init(problem), jnp.int32(2))
    for got, exp in zip(jax.tree.leaves(node_state(tree, 1)), jax.tree.leaves(want)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(exp))
    np.testing.assert_array_equal(np.asarray(tree.legal[1]), np.asarray(env.legal_actions(problem, want)))


def _chain(problem):
    """root -0-> 1 -1-> 2 (window 0, then window 1 of orbit 0) and root -END-> 3."""
    tree = init_tree(problem, 6)
    tree = add_child(tree, problem, jnp.int32(0), jnp.int32(0), jnp.int32(1))
    tree = add_child(tree, problem, jnp.int32(1), jnp.int32(1), jnp.int32(2))
    return add_child(tree, problem, jnp.int32(0), jnp.int32(END), jnp.int32(3))


def test_backup_adds_along_the_parent_chain_only(problem):
    tree = _chain(problem)
    tree = backup(tree, jnp.int32(2), 4, jnp.float32(10.0), jnp.float32(3.5), _key(7))
    np.testing.assert_array_equal(np.asarray(tree.visits[:4]), [4, 4, 4, 0])
    np.testing.assert_allclose(np.asarray(tree.value_sum[:4]), [10, 10, 10, 0])
    np.testing.assert_allclose(np.asarray(tree.value_max[:3]), [3.5, 3.5, 3.5])
    assert float(tree.value_max[3]) == -np.inf  # the sibling saw nothing
    assert all(int(tree.best_leaf[n]) == 2 for n in range(3))
    np.testing.assert_array_equal(np.asarray(tree.best_key[0]), np.asarray(_key(7)))
    # a worse rollout adds visits and value but keeps the best and its key
    tree = backup(tree, jnp.int32(3), 2, jnp.float32(1.0), jnp.float32(0.8), _key(8))
    assert int(tree.visits[0]) == 6 and float(tree.value_sum[0]) == pytest.approx(11.0)
    assert float(tree.value_max[0]) == pytest.approx(3.5) and int(tree.best_leaf[0]) == 2
    assert float(tree.value_max[3]) == pytest.approx(0.8) and int(tree.best_leaf[3]) == 3


def _expand_all_below(tree, p, node: int, free: int):
    """Expand every path below `node` to its terminal node, backing up each; (tree, next free slot)."""
    frontier = [node]
    while frontier:
        n = frontier.pop()
        if bool(tree.state.done[n]):
            tree = backup(tree, jnp.int32(n), 1, jnp.float32(1.0), jnp.float32(1.0), _key(n))
            continue
        for a in np.flatnonzero(np.asarray(tree.legal[n])):
            tree = add_child(tree, p, jnp.int32(n), jnp.int32(a), jnp.int32(free), end_when_stuck=True)
            frontier.append(free)
            free += 1
    return tree, free


def test_solved_marks_rise_once_every_legal_child_is_solved(hand_instance):
    from jaxsat.instance import Instance

    one = Instance(name="one", profit=hand_instance.profit, orbits=(hand_instance.orbits[1],), source="test")
    p = jax.tree.map(jnp.asarray, pad_instance(one, BUCKET))
    tree = init_tree(p, 8, end_when_stuck=True)
    np.testing.assert_array_equal(np.flatnonzero(np.asarray(tree.legal[0])), [0, 1])  # "end" pruned while a window fits
    tree = add_child(tree, p, jnp.int32(0), jnp.int32(0), jnp.int32(1), end_when_stuck=True)
    tree, free = _expand_all_below(tree, p, 1, 2)
    assert bool(tree.solved[1]) and not bool(tree.solved[0])  # window 1 of the root is not expanded yet
    tree = add_child(tree, p, jnp.int32(0), jnp.int32(1), jnp.int32(free), end_when_stuck=True)
    tree, _ = _expand_all_below(tree, p, free, free + 1)
    assert bool(tree.solved[0])  # the whole (tiny) tree is enumerated


def test_backup_stops_at_a_committed_root_but_node_0_keeps_the_incumbent(problem):
    tree = _chain(problem).replace(root=jnp.int32(1))
    tree = backup(tree, jnp.int32(2), 3, jnp.float32(6.0), jnp.float32(2.0), _key(3))
    np.testing.assert_array_equal(np.asarray(tree.visits[:3]), [0, 3, 3])  # above the root: untouched
    assert float(tree.value_max[0]) == pytest.approx(2.0) and int(tree.best_leaf[0]) == 2


def test_path_actions_lead_from_the_root(problem):
    tree = _chain(problem)
    np.testing.assert_array_equal(np.asarray(path_actions(tree, jnp.int32(2), 6)), [0, 1, -1, -1, -1, -1])
    np.testing.assert_array_equal(np.asarray(path_actions(tree, jnp.int32(3), 3)), [END, -1, -1])
    np.testing.assert_array_equal(np.asarray(path_actions(tree, jnp.int32(0), 2)), [-1, -1])


@pytest.mark.parametrize("capacity", [1, 17, 257])
def test_tree_bytes_counts_every_field(problem, capacity):
    tree = init_tree(problem, capacity)
    actual = sum(np.asarray(x).nbytes for x in jax.tree.leaves(tree)) - np.asarray(tree.root).nbytes
    assert tree_bytes(BUCKET, capacity) == actual
