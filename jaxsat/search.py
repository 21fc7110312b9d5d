"""Batched MCTS over the window graph, average and max variants (Norman & Rivest).

One simulation, top to bottom:
  1. select: from the root, follow UCT (unvisited legal children first, in random order) until an
     unexpanded action or a terminal node;
  2. expand: write the new child into slot `simulation + 1`;
  3. evaluate: B uniformly random rollouts from it, run as one vectorised batch;
  4. back up: every ancestor gains B visits and the B values' sum (average) and keeps the best value
     with the key of the rollout that reached it (max).

UCT score of child j under parent N:  avg: S_j / n_j + c sqrt(ln N / n_j);  max: W_j + c sqrt(ln N / n_j),
with n counted in rollouts, so the leaf of a simulation counts as B visits and c keeps the paper's
meaning for raw-profit values. The final path follows most visits (avg) or highest W (max) while the
tree goes on, and is completed by replaying the best rollout seen below where it stops. The best
rollout of the whole run (the incumbent, the root's best) is returned too; callers keep the better.

`search` is pure and unbatched; `batched_search` vmaps it over instances at one visible edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import chex
import jax
import jax.numpy as jnp

from . import env
from .padding import Problem
from .parallel.layout import AXIS as LANE_AXIS
from .rollout import POLICIES, batch_rollout_values, end_when_stuck, reference_rollout_values, rollout
from .tree import NO_NODE, Tree, add_child, backup, init_tree, node_state, path_actions

VARIANTS = ("avg", "max", "rollout")  # "rollout": no tree, the best of S x B rollouts from the root
ROLLOUT_KERNELS = {"fast": batch_rollout_values, "reference": reference_rollout_values}


@dataclass(frozen=True)
class SearchConfig:
    """Static search settings (part of the compiled function's identity)."""

    variant: str = "max"  # "avg", "max", or the tree-less baseline "rollout"
    c: float = 10.0  # UCT exploration coefficient, in units of raw profit
    simulations: int = 256  # tree expansions per instance
    batch_rollouts: int = 512  # random rollouts per expansion (B)
    kernel: str = "fast"  # rollout implementation: "fast" or the plain "reference" (same results)
    rollout_policy: str = "density"  # "uniform" (the paper's) or "density" (see rollout.py)
    commit_every: int = 0  # progressive commitment: re-root after this many simulations; 0 = one tree (the paper's)
    lane_shards: int = 1  # devices each expansion's B lanes are split over (set by the "lanes" layout, parallel/layout.py)

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {self.variant!r}")
        if self.kernel not in ROLLOUT_KERNELS:
            raise ValueError(f"kernel must be one of {tuple(ROLLOUT_KERNELS)}, got {self.kernel!r}")
        if self.rollout_policy not in POLICIES:
            raise ValueError(f"rollout_policy must be one of {POLICIES}, got {self.rollout_policy!r}")
        if self.simulations < 1 or self.batch_rollouts < 1:
            raise ValueError("simulations and batch_rollouts must be >= 1")
        if self.lane_shards < 1:
            raise ValueError(f"lane_shards must be >= 1, got {self.lane_shards!r}")
        if self.commit_every < 0:
            raise ValueError(f"commit_every must be >= 0, got {self.commit_every!r}")
        if not self.c >= 0:
            raise ValueError(f"c must be >= 0, got {self.c!r}")


@chex.dataclass(frozen=True)
class SearchOutput:
    """L = max episode length. A batch adds a leading [K]."""

    tree_actions: chex.Array  # [L] int32, final tree path + best completion, -1 padded
    tree_value: chex.Array  # [] float32, value of that completion as the search saw it
    incumbent_actions: chex.Array  # [L] int32, best rollout of the whole run, -1 padded
    incumbent_value: chex.Array  # [] float32
    nodes: chex.Array  # [] int32, nodes in the tree (root included)
    max_depth: chex.Array  # [] int32, deepest node
    finished: chex.Array  # [] bool, no further simulation can change the result (committed to the end, or solved)


def _child_scores(tree: Tree, node: chex.Array, config: SearchConfig, c: chex.Array) -> tuple[chex.Array, chex.Array]:
    """UCT scores of `node`'s expanded children ([A], -inf elsewhere) and its unvisited legal mask.
    `c` is the exploration coefficient as a traced scalar (one compile serves every c)."""
    children = tree.children[node]
    expanded = children >= 0
    n_child = jnp.maximum(jnp.where(expanded, tree.visits[children], 0), 1).astype(jnp.float32)
    n_parent = jnp.maximum(tree.visits[node], 1).astype(jnp.float32)
    if config.variant == "avg":
        exploit = tree.value_sum[children] / n_child
    else:
        exploit = tree.value_max[children]
    scores = exploit + c * jnp.sqrt(jnp.log(n_parent) / n_child)
    legal = tree.legal[node]
    open_ = expanded & legal
    if config.variant == "max":
        # A solved subtree's W is exact: visiting it again cannot change the result (avg keeps
        # revisiting, since its final choice is by visit counts).
        open_ &= ~tree.solved[children]
    return jnp.where(open_, scores, -jnp.inf), legal & ~expanded


def select(tree: Tree, key: chex.PRNGKey, config: SearchConfig, c: chex.Array):
    """Descend from the root. Returns (node, action, expand): expand `action` at `node`, or, if
    `expand` is False, `node` is terminal and is evaluated again."""

    def body(carry):
        node, _, _, _ = carry
        scores, unvisited = _child_scores(tree, node, config, c)
        # Unvisited children score +inf; ties among them are broken uniformly at random.
        noise = jax.random.uniform(jax.random.fold_in(key, tree.depth[node]), scores.shape)
        action = jnp.where(
            jnp.any(unvisited), jnp.argmax(jnp.where(unvisited, noise, -1.0)), jnp.argmax(scores)
        ).astype(jnp.int32)
        child = tree.children[node, action]
        expand = child == NO_NODE
        next_node = jnp.where(expand, node, child)
        stop = expand | tree.state.done[next_node]
        return next_node, action, expand, stop

    root = tree.root
    if config.variant == "rollout":  # no tree: every simulation evaluates the root again
        return root, jnp.int32(0), jnp.bool_(False)
    # A solved root (max variant) means the tree holds every schedule: nothing left to expand, and
    # the simulation only adds rollouts from the root.
    finished = tree.state.done[root] | (tree.solved[root] if config.variant == "max" else False)
    start = (root, jnp.int32(0), jnp.bool_(False), finished)
    node, action, expand, _ = jax.lax.while_loop(lambda c: ~c[3], body, start)
    return node, action, expand


def simulate(problem: Problem, key: chex.PRNGKey, config: SearchConfig, c: chex.Array, sim: chex.Array, tree: Tree) -> Tree:
    """One select / expand / B rollouts / backup step, writing node `sim + 1`."""
    select_key, rollout_key = jax.random.split(jax.random.fold_in(key, sim))
    node, action, expand = select(tree, select_key, config, c)
    new = sim + 1
    # Write the child unconditionally (an unexpanded slot is never read) and link it only when
    # expanding: a lax.cond here would, under vmap, copy the whole tree every simulation.
    linked = tree.children[node, action]
    tree = add_child(tree, problem, node, action, new, end_when_stuck(config.rollout_policy))
    tree = tree.replace(children=tree.children.at[node, action].set(jnp.where(expand, new, linked)))
    leaf = jnp.where(expand, new, node)

    lane_keys = jax.random.split(rollout_key, config.batch_rollouts)
    values = _rollout_values(problem, node_state(tree, leaf), lane_keys, config)
    best = jnp.argmax(values)
    tree = backup(tree, leaf, config.batch_rollouts, jnp.sum(values), values[best], lane_keys[best])
    if config.commit_every and config.variant != "rollout":
        tree = commit(tree, config, due=(sim + 1) % config.commit_every == 0)
    return tree


def _rollout_values(problem: Problem, state, lane_keys: chex.Array, config: SearchConfig) -> chex.Array:
    """[B] rollout values from `state`. Split over `config.lane_shards` devices, each runs its
    ceil(B / D) lanes (the last lane repeated as padding) and an all_gather returns all B in lane
    order, so the values, and everything computed from them, equal the one-device ones."""
    kernel = ROLLOUT_KERNELS[config.kernel]
    if config.lane_shards == 1:
        return kernel(problem, state, lane_keys, config.rollout_policy)
    b = lane_keys.shape[0]
    per = -(-b // config.lane_shards)
    lanes = jax.lax.axis_index(LANE_AXIS) * per + jnp.arange(per)
    local = kernel(problem, state, lane_keys[jnp.minimum(lanes, b - 1)], config.rollout_policy)
    return jax.lax.all_gather(local, LANE_AXIS, tiled=True)[:b]


def commit(tree: Tree, config: SearchConfig, due: chex.Array) -> Tree:
    """Progressive commitment: move the root to its best child (max: highest W; avg: most visits),
    keeping that child's subtree, when `due`, when the root is solved (max: its W is exact) or when
    the root's only legal action is expanded (a forced move teaches the search nothing). Repeated
    until the episode ends, the tree decides the whole schedule, not just its first actions; node 0
    keeps the incumbent, so the returned value never drops."""
    root = tree.root
    children = tree.children[root]
    expanded = children >= 0
    stat = tree.visits[children].astype(jnp.float32) if config.variant == "avg" else tree.value_max[children]
    best = children[jnp.argmax(jnp.where(expanded, stat, -jnp.inf))]
    forced = jnp.sum(tree.legal[root]) == 1
    solved = tree.solved[root] if config.variant == "max" else False
    move = (due | forced | solved) & jnp.any(expanded) & ~tree.state.done[root]
    return tree.replace(root=jnp.where(move, best, root))


def final_node(tree: Tree, config: SearchConfig) -> chex.Array:
    """From the root (node 0, or the committed node: the path above it is already decided), follow
    most visits (avg) or highest best-value W (max) while the tree goes on.

    For max the tree "ends" where no child holds the node's own W: that best rollout left the tree
    at this node, so descending further would trade it for a worse one.
    """

    def ranks(node):
        children = tree.children[node]
        expanded = children >= 0
        stat = tree.visits[children].astype(jnp.float32) if config.variant == "avg" else tree.value_max[children]
        return children, jnp.where(expanded, stat, -jnp.inf)

    def goes_on(node):
        children, rank = ranks(node)
        if config.variant == "avg":
            return jnp.any(children >= 0)
        return jnp.max(rank) >= tree.value_max[node]

    def body(node):
        children, rank = ranks(node)
        return children[jnp.argmax(rank)]

    return jax.lax.while_loop(goes_on, body, tree.root)


def complete(problem: Problem, tree: Tree, node: chex.Array, config: SearchConfig) -> chex.Array:
    """[L] actions: root -> node's best leaf through the tree, then that leaf's best rollout replayed."""
    length = env.max_episode_length(problem)
    leaf = tree.best_leaf[node]
    prefix = path_actions(tree, leaf, length)
    _, actions = rollout(
        problem, node_state(tree, leaf), tree.best_key[node], trace=prefix, offset=tree.depth[leaf], policy=config.rollout_policy
    )
    return actions


def new_tree(problem: Problem, config: SearchConfig) -> Tree:
    """An empty tree with room for `config.simulations` simulations."""
    return init_tree(problem, config.simulations + 1, end_when_stuck(config.rollout_policy))


def run_simulations(
    problem: Problem, key: chex.PRNGKey, config: SearchConfig, tree: Tree, start: chex.Array, stop: chex.Array, c: chex.Array
) -> Tree:
    """Simulations start..stop-1 (stop <= config.simulations). Simulation s depends only on the
    tree and fold_in(key, s), so running 0..a then a..b gives exactly the tree of running 0..b:
    one search yields the result of every smaller budget along the way (anytime)."""
    return jax.lax.fori_loop(start, stop, partial(simulate, problem, key, config, c), tree)


def summarize(problem: Problem, tree: Tree, config: SearchConfig) -> SearchOutput:
    """The schedules a search returns from `tree` as it stands."""
    end = final_node(tree, config)
    return SearchOutput(
        tree_actions=complete(problem, tree, end, config),
        tree_value=tree.value_max[end],
        incumbent_actions=complete(problem, tree, jnp.int32(0), config),
        incumbent_value=tree.value_max[0],
        nodes=1 + jnp.sum(tree.children >= 0, dtype=jnp.int32),
        max_depth=jnp.max(jnp.where(tree.visits > 0, tree.depth, 0)),
        finished=tree.state.done[tree.root] | (tree.solved[tree.root] if config.variant == "max" else False),
    )


def search(problem: Problem, key: chex.PRNGKey, config: SearchConfig) -> SearchOutput:
    """Run `config.simulations` simulations on one (unbatched) padded problem."""
    tree = run_simulations(problem, key, config, new_tree(problem, config), 0, config.simulations, jnp.float32(config.c))
    return summarize(problem, tree, config)


def batched_search(problems: Problem, keys: chex.PRNGKey, config: SearchConfig) -> SearchOutput:
    """`search` over a [K] batch of same-shape problems with [K, 2] keys."""
    return jax.vmap(partial(search, config=config))(problems, keys)


def batched_advance(
    problems: Problem, keys: chex.PRNGKey, trees: Tree, start: chex.Array, stop: chex.Array, c: chex.Array, config: SearchConfig
) -> tuple[Tree, SearchOutput]:
    """[K] trees after simulations start..stop-1, and what the search returns at that point.
    start, stop and c are scalars shared by the batch (traced: one compile per config and shape)."""

    def one(problem, key, tree):
        tree = run_simulations(problem, key, config, tree, start, stop, c)
        return tree, summarize(problem, tree, config)

    return jax.vmap(one)(problems, keys, trees)
