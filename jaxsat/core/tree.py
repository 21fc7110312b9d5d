"""The search tree: preallocated arrays in one frozen dataclass (mctx style).

Node 0 is the episode's start; simulation s writes node s + 1, so a search of S simulations needs
S + 1 nodes and no dynamic allocation. Selection starts at `root`: node 0, or, with progressive
commitment (search.commit), the node the search has committed to, keeping its subtree in place. Both statistics the two MCTS variants need are kept for every node
(they cost one add and one max per backed-up node), so the variant only changes selection and the
final path. Each node also remembers the best rollout seen below it as (leaf node, rollout key),
which is enough to replay that rollout exactly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import chex
import jax
import jax.numpy as jnp

from ..problem import Problem
from . import env
from .arrays import array_dataclass

NO_NODE = -1


@array_dataclass
class Tree:
    """T = capacity (simulations + 1), A = actions (W + 1). A batch adds a leading [K]."""

    visits: chex.Array  # [T] int32, rollouts backed up through the node (B per simulation)
    value_sum: chex.Array  # [T] float32, sum of those rollouts' values (average variant)
    value_max: chex.Array  # [T] float32, best rollout value seen below the node (max variant)
    parent: chex.Array  # [T] int32, NO_NODE for the root and unused slots
    action: chex.Array  # [T] int32, action that led from the parent here
    depth: chex.Array  # [T] int32, number of actions from the root
    children: chex.Array  # [T, A] int32, child node per action, NO_NODE if not expanded
    legal: chex.Array  # [T, A] bool, legal actions at the node
    solved: chex.Array  # [T] bool, terminal, or every legal child expanded and solved
    best_leaf: chex.Array  # [T] int32, node where the best rollout below this node started
    best_key: chex.Array  # [T, 2] uint32, that rollout's PRNG key
    state: env.State  # every field with a leading [T]: the env state at each node
    root: chex.Array  # [] int32, where selection starts: 0, or the last committed node (search.commit)

    if TYPE_CHECKING:

        def replace(self, **changes) -> Tree: ...


def init_tree(problem: Problem, capacity: int, end_when_stuck: bool = False) -> Tree:
    """An empty tree of `capacity` nodes holding only the root (see `env.legal_actions`)."""
    a = env.num_actions(problem)
    root = env.init(problem)
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (capacity,) + x.shape), root)
    return Tree(
        visits=jnp.zeros(capacity, jnp.int32),
        value_sum=jnp.zeros(capacity, jnp.float32),
        value_max=jnp.full(capacity, -jnp.inf, jnp.float32),
        parent=jnp.full(capacity, NO_NODE, jnp.int32),
        action=jnp.full(capacity, NO_NODE, jnp.int32),
        depth=jnp.zeros(capacity, jnp.int32),
        children=jnp.full((capacity, a), NO_NODE, jnp.int32),
        legal=jnp.zeros((capacity, a), bool).at[0].set(env.legal_actions(problem, root, end_when_stuck)),
        solved=jnp.zeros(capacity, bool).at[0].set(root.done),
        best_leaf=jnp.zeros(capacity, jnp.int32),
        best_key=jnp.zeros((capacity, 2), jnp.uint32),
        state=states,
        root=jnp.int32(0),
    )


def node_state(tree: Tree, node: chex.Array) -> env.State:
    return jax.tree.map(lambda x: x[node], tree.state)


def add_child(
    tree: Tree, problem: Problem, parent: chex.Array, action: chex.Array, node: chex.Array, end_when_stuck: bool = False
) -> Tree:
    """Write the child reached by `action` from `parent` into slot `node`."""
    state = env.step(problem, node_state(tree, parent), action)
    return tree.replace(
        parent=tree.parent.at[node].set(parent),
        action=tree.action.at[node].set(action),
        depth=tree.depth.at[node].set(tree.depth[parent] + 1),
        children=tree.children.at[parent, action].set(node),
        legal=tree.legal.at[node].set(env.legal_actions(problem, state, end_when_stuck)),
        solved=tree.solved.at[node].set(state.done),
        state=jax.tree.map(lambda xs, x: xs.at[node].set(x), tree.state, state),
    )


def backup(tree: Tree, leaf: chex.Array, count: int, total: chex.Array, best: chex.Array, best_key: chex.Array) -> Tree:
    """Add `count` visits and `total` value to `leaf` and its ancestors up to `tree.root`; raise
    their max to `best`; mark ancestors solved once every legal child is. Node 0 keeps the best
    rollout of the whole run (the incumbent) even after the root has moved below it.

    O(depth below the root) in-place updates along the parent chain (stock mctx rewrites the whole
    tree per step); nodes above a committed root are never selected from again, so they are skipped.
    """
    stop = tree.parent[tree.root]  # NO_NODE while the root is node 0

    def body(carry):
        node, t = carry
        better = best > t.value_max[node]
        children = t.children[node]
        all_solved = jnp.all(~t.legal[node] | ((children >= 0) & t.solved[children]))
        t = t.replace(
            solved=t.solved.at[node].set(t.solved[node] | all_solved),
            visits=t.visits.at[node].add(count),
            value_sum=t.value_sum.at[node].add(total),
            value_max=t.value_max.at[node].max(best),
            best_leaf=t.best_leaf.at[node].set(jnp.where(better, leaf, t.best_leaf[node])),
            best_key=t.best_key.at[node].set(jnp.where(better, best_key, t.best_key[node])),
        )
        return t.parent[node], t

    _, tree = jax.lax.while_loop(lambda c: c[0] != stop, body, (leaf, tree))
    better = best > tree.value_max[0]  # a no-op when the loop reached node 0 itself
    return tree.replace(
        value_max=tree.value_max.at[0].max(best),
        best_leaf=tree.best_leaf.at[0].set(jnp.where(better, leaf, tree.best_leaf[0])),
        best_key=tree.best_key.at[0].set(jnp.where(better, best_key, tree.best_key[0])),
    )


def path_actions(tree: Tree, node: chex.Array, length: int) -> chex.Array:
    """[length] int32: the actions from the root to `node`, then -1 padding."""

    def body(carry):
        n, out = carry
        out = out.at[tree.depth[n] - 1].set(tree.action[n])
        return tree.parent[n], out

    out = jnp.full(length, NO_NODE, jnp.int32)
    _, out = jax.lax.while_loop(lambda c: tree.parent[c[0]] != NO_NODE, body, (node, out))
    return out


def tree_bytes(shape: tuple[int, int, int], capacity: int) -> int:
    """Bytes of one instance's tree (every [T, ...] field above) for a bucket shape (M, W, N) and
    `capacity` nodes: what `jaxsat bench` reports and the memory guard (memory.py) counts."""
    _, w, n = shape
    a = w + 1
    per_node = 4 * 7 + 8  # visits, value_sum, value_max, parent, action, depth, best_leaf; best_key
    per_node += 4 * a + a + 1  # children, legal, solved
    per_node += 4 * 5 + 1 + w + 4 * n  # state: orbit, last, time, memory, energy, done, used, fail
    return capacity * per_node
