"""Batched MCTS over the window graph, average and max variants (Norman & Rivest).

One simulation, top to bottom:
  1. select: from the root, follow UCT (unvisited legal children first, in random order) until an
     unexpanded action or a terminal node;
  2. expand: write the new child into slot `simulation + 1`;
  3. evaluate: B random rollouts from it, run as one vectorised batch (`evaluate`);
  4. back up: every ancestor gains B visits and the B values' sum (average) and keeps the best value
     with the key of the rollout that reached it (max).

UCT score of child j under parent N:  avg: S_j / n_j + c sqrt(ln N / n_j);  max: W_j + c sqrt(ln N / n_j),
with n counted in rollouts, so the leaf of a simulation counts as B visits and c keeps the paper's
meaning for raw-profit values. The final path follows most visits (avg) or highest W (max) while the
tree goes on, and is completed by replaying the best rollout seen below where it stops. The best
rollout of the whole run (the incumbent, the root's best) is returned too; callers keep the better.

What is fixed where:
- `SearchConfig` is the algorithm: variant, c, simulations (the tree's capacity), B, the rollout
  policy, progressive commitment. Everything but c shapes the compiled code; c is always passed as
  a traced scalar, so one compile serves every c (c is left out of the config's equality and hash).
- `evaluate(problem, state, lane_keys) -> [B] values` is the implementation of step 3: the fused
  kernel or the plain reference (`evaluator`), and, for several devices, the lane split of
  `parallel/layout.py` wrapped around it. The search itself knows nothing of devices.

`search` is pure and unbatched; `batched_search` and `batched_advance` vmap it over instances at one
visible edge.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

import chex
import jax
import jax.numpy as jnp

from ..problem import Problem
from . import env
from .arrays import array_dataclass
from .kernel import batch_rollout_values
from .rollout import POLICIES, end_when_stuck, reference_rollout_values, rollout
from .sums import lane_sum
from .tree import NO_NODE, Tree, add_child, backup, init_tree, node_state, path_actions
from .variants import VARIANTS, Variant, variant

# [B] values of B rollouts from `state`, one per lane key ([B, 2]).
Evaluate = Callable[[Problem, env.State, chex.Array], chex.Array]
ROLLOUT_KERNELS = {"fast": batch_rollout_values, "reference": reference_rollout_values}


@dataclass(frozen=True)
class SearchConfig:
    """The search algorithm. Everything but `c` is static (part of the compiled function's identity)."""

    variant: str = "max"  # "avg", "max", or the tree-less baseline "rollout" (variants.py)
    c: float = field(default=10.0, compare=False)  # UCT exploration, in units of raw profit; traced, never compiled in
    simulations: int = 256  # tree expansions per instance (the tree's capacity)
    batch_rollouts: int = 512  # random rollouts per expansion (B)
    rollout_policy: str = "density"  # "uniform" (the paper's) or "density" (see rollout.py)
    commit_every: int = 0  # progressive commitment: re-root after this many simulations; 0 = one tree (the paper's)

    def __post_init__(self):
        variant(self.variant)  # a clear error for an unknown name; settings.py validates the rest
        if self.rollout_policy not in POLICIES:
            raise ValueError(f"rollout_policy must be one of {POLICIES}, got {self.rollout_policy!r}")

    @property
    def rules(self) -> Variant:
        return VARIANTS[self.variant]


@array_dataclass
class SearchOutput:
    """L = max episode length. A batch adds a leading [K]."""

    tree_actions: chex.Array  # [L] int32, final tree path + best completion, -1 padded
    tree_value: chex.Array  # [] float32, value of that completion as the search saw it
    incumbent_actions: chex.Array  # [L] int32, best rollout of the whole run, -1 padded
    incumbent_value: chex.Array  # [] float32
    nodes: chex.Array  # [] int32, nodes in the tree (root included)
    max_depth: chex.Array  # [] int32, deepest node
    finished: chex.Array  # [] bool, no further simulation can change the result (committed to the end, or solved)

    if TYPE_CHECKING:

        def replace(self, **changes) -> SearchOutput: ...


def evaluator(policy: str, kernel: str = "fast") -> Evaluate:
    """Step 3 on one device: `kernel` ("fast" or the plain "reference": the same values) with `policy`."""
    if kernel not in ROLLOUT_KERNELS:
        raise ValueError(f"kernel must be one of {tuple(ROLLOUT_KERNELS)}, got {kernel!r}")
    return partial(ROLLOUT_KERNELS[kernel], policy=policy)


def _child_scores(tree: Tree, node: chex.Array, rules: Variant, c: chex.Array) -> tuple[chex.Array, chex.Array]:
    """UCT scores of `node`'s expanded children ([A], -inf elsewhere) and its unvisited legal mask."""
    children = tree.children[node]
    expanded = children >= 0
    n_child = jnp.maximum(jnp.where(expanded, tree.visits[children], 0), 1).astype(jnp.float32)
    n_parent = jnp.maximum(tree.visits[node], 1).astype(jnp.float32)
    scores = rules.exploit(tree, children, n_child) + c * jnp.sqrt(jnp.log(n_parent) / n_child)
    legal = tree.legal[node]
    open_ = expanded & legal
    if rules.prunes_solved:
        open_ &= ~tree.solved[children]
    return jnp.where(open_, scores, -jnp.inf), legal & ~expanded


def select(tree: Tree, key: chex.PRNGKey, rules: Variant, c: chex.Array):
    """Descend from the root. Returns (node, action, expand): expand `action` at `node`, or, if
    `expand` is False, `node` is terminal (or there is no tree) and is evaluated again."""

    def body(carry):
        node, _, _, _ = carry
        scores, unvisited = _child_scores(tree, node, rules, c)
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
    if not rules.uses_tree:
        return root, jnp.int32(0), jnp.bool_(False)
    # A solved root (max) means the tree holds every schedule: nothing left to expand, and the
    # simulation only adds rollouts from the root.
    finished = tree.state.done[root] | rules.solved(tree, root)
    start = (root, jnp.int32(0), jnp.bool_(False), finished)
    node, action, expand, _ = jax.lax.while_loop(lambda carry: ~carry[3], body, start)
    return node, action, expand


def simulate(problem: Problem, key: chex.PRNGKey, config: SearchConfig, evaluate: Evaluate, c: chex.Array,
             sim: chex.Array, tree: Tree) -> Tree:
    """One select / expand / B rollouts / backup step, writing node `sim + 1`."""
    rules = config.rules
    select_key, rollout_key = jax.random.split(jax.random.fold_in(key, sim))
    node, action, expand = select(tree, select_key, rules, c)
    new = sim + 1
    # Write the child unconditionally (an unexpanded slot is never read) and link it only when
    # expanding: a lax.cond here would, under vmap, copy the whole tree every simulation.
    linked = tree.children[node, action]
    tree = add_child(tree, problem, node, action, new, end_when_stuck(config.rollout_policy))
    tree = tree.replace(children=tree.children.at[node, action].set(jnp.where(expand, new, linked)))
    leaf = jnp.where(expand, new, node)

    lane_keys = jax.random.split(rollout_key, config.batch_rollouts)
    values = evaluate(problem, node_state(tree, leaf), lane_keys)
    best = jnp.argmax(values)
    tree = backup(tree, leaf, config.batch_rollouts, lane_sum(values), values[best], lane_keys[best])
    if config.commit_every and rules.uses_tree:
        tree = commit(tree, rules, due=(sim + 1) % config.commit_every == 0)
    return tree


def _best_child(tree: Tree, node: chex.Array, rules: Variant) -> tuple[chex.Array, chex.Array, chex.Array]:
    """(children [A], rank [A] masked to expanded children, the best child) of `node`."""
    children = tree.children[node]
    rank = jnp.where(children >= 0, rules.rank(tree, children), -jnp.inf)
    return children, rank, children[jnp.argmax(rank)]


def commit(tree: Tree, rules: Variant, due: chex.Array) -> Tree:
    """Progressive commitment: move the root to its best child (max: highest W; avg: most visits),
    keeping that child's subtree, when `due`, when the root is solved (max: its W is exact) or when
    the root's only legal action is expanded (a forced move teaches the search nothing). Repeated
    until the episode ends, the tree decides the whole schedule, not just its first actions; node 0
    keeps the incumbent, so the returned value never drops."""
    root = tree.root
    children, _, best = _best_child(tree, root, rules)
    forced = jnp.sum(tree.legal[root]) == 1
    move = (due | forced | rules.solved(tree, root)) & jnp.any(children >= 0) & ~tree.state.done[root]
    return tree.replace(root=jnp.where(move, best, root))


def final_node(tree: Tree, rules: Variant) -> chex.Array:
    """From the root (node 0, or the committed node: the path above it is already decided), follow
    most visits (avg) or highest W (max) while the tree goes on (`Variant.goes_on`)."""

    def goes_on(node):
        children, rank, _ = _best_child(tree, node, rules)
        return rules.goes_on(tree, node, children, rank)

    return jax.lax.while_loop(goes_on, lambda node: _best_child(tree, node, rules)[2], tree.root)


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


def run_simulations(problem: Problem, key: chex.PRNGKey, config: SearchConfig, evaluate: Evaluate, tree: Tree,
                    start: chex.Array, stop: chex.Array, c: chex.Array) -> Tree:
    """Simulations start..stop-1 (stop <= config.simulations). Simulation s depends only on the
    tree and fold_in(key, s), so running 0..a then a..b gives exactly the tree of running 0..b:
    one search yields the result of every smaller budget along the way (anytime)."""
    return jax.lax.fori_loop(start, stop, partial(simulate, problem, key, config, evaluate, c), tree)


def summarize(problem: Problem, tree: Tree, config: SearchConfig) -> SearchOutput:
    """The schedules a search returns from `tree` as it stands."""
    rules = config.rules
    end = final_node(tree, rules)
    return SearchOutput(
        tree_actions=complete(problem, tree, end, config),
        tree_value=tree.value_max[end],
        incumbent_actions=complete(problem, tree, jnp.int32(0), config),
        incumbent_value=tree.value_max[0],
        nodes=1 + jnp.sum(tree.children >= 0, dtype=jnp.int32),
        max_depth=jnp.max(jnp.where(tree.visits > 0, tree.depth, 0)),
        finished=tree.state.done[tree.root] | rules.solved(tree, tree.root),
    )


def search(problem: Problem, key: chex.PRNGKey, config: SearchConfig, evaluate: Evaluate | None = None) -> SearchOutput:
    """Run `config.simulations` simulations on one (unbatched) padded problem with `config.c`."""
    evaluate = evaluate or evaluator(config.rollout_policy)
    tree = run_simulations(problem, key, config, evaluate, new_tree(problem, config), 0, config.simulations, jnp.float32(config.c))
    return summarize(problem, tree, config)


def batched_search(problems: Problem, keys: chex.PRNGKey, config: SearchConfig, evaluate: Evaluate | None = None) -> SearchOutput:
    """`search` over a [K] batch of same-shape problems with [K, 2] keys."""
    return jax.vmap(partial(search, config=config, evaluate=evaluate))(problems, keys)


def batched_advance(problems: Problem, keys: chex.PRNGKey, trees: Tree, start: chex.Array, stop: chex.Array, c: chex.Array,
                    config: SearchConfig, evaluate: Evaluate) -> tuple[Tree, SearchOutput]:
    """[K] trees after simulations start..stop-1, and what the search returns at that point.
    start, stop and c are scalars shared by the batch (traced: one compile per config and shape)."""

    def one(problem, key, tree):
        tree = run_simulations(problem, key, config, evaluate, tree, start, stop, c)
        return tree, summarize(problem, tree, config)

    return jax.vmap(one)(problems, keys, trees)
