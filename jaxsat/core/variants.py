"""The three ways a search reads its tree: average, max (Norman & Rivest) and the tree-less baseline.

Both statistics are kept for every node (tree.py), so a variant only decides
- what a child is worth to selection (`exploit`): the mean rollout value S/n (avg) or the best value
  seen below it, W (max);
- how the final path and progressive commitment rank children (`rank`): visits (avg) or W (max);
- whether a solved subtree is final (`prunes_solved`): for max, a solved node's W is exact, so the
  search never re-enters it and a solved root ends the search; avg keeps revisiting, since its final
  choice is by visit counts;
- whether there is a tree at all (`uses_tree`): "rollout" evaluates the root every simulation, the
  best of S x B random rollouts.

A `Variant` is static (a Python object, resolved while tracing), so each compiled search holds
only its own variant's code.
"""

from __future__ import annotations

from dataclasses import dataclass

import chex
import jax.numpy as jnp

from .tree import Tree


@dataclass(frozen=True)
class Variant:
    name: str
    mean_value: bool  # selection exploits S/n (avg) rather than W (max)
    rank_by_visits: bool  # final path and commitment follow visits (avg) rather than W (max)
    prunes_solved: bool  # a solved subtree's W is exact: never re-entered (max)
    uses_tree: bool = True  # False: every simulation evaluates the root again ("rollout")

    def exploit(self, tree: Tree, children: chex.Array, n_child: chex.Array) -> chex.Array:
        """[A] the exploitation term of each child's UCT score."""
        return tree.value_sum[children] / n_child if self.mean_value else tree.value_max[children]

    def rank(self, tree: Tree, children: chex.Array) -> chex.Array:
        """[A] what the final path and commitment maximise over children (unmasked)."""
        return tree.visits[children].astype(jnp.float32) if self.rank_by_visits else tree.value_max[children]

    def solved(self, tree: Tree, node: chex.Array) -> chex.Array:
        """[] bool: `node`'s subtree can teach this variant nothing more."""
        return tree.solved[node] if self.prunes_solved else jnp.bool_(False)

    def goes_on(self, tree: Tree, node: chex.Array, children: chex.Array, rank: chex.Array) -> chex.Array:
        """[] bool: whether the final path descends below `node` (`rank` masked to expanded children).

        avg: while there is an expanded child. max: while some child holds the node's own W; where
        none does, the best rollout left the tree at this node, and descending would trade it for
        a worse one. (Both need an expanded child: an unvisited node's W is -inf, like its
        children's, and must not send the path to NO_NODE.)"""
        expanded = jnp.any(children >= 0)
        if self.rank_by_visits:
            return expanded
        return expanded & (jnp.max(rank) >= tree.value_max[node])


VARIANTS: dict[str, Variant] = {
    "avg": Variant("avg", mean_value=True, rank_by_visits=True, prunes_solved=False),
    "max": Variant("max", mean_value=False, rank_by_visits=False, prunes_solved=True),
    "rollout": Variant("rollout", mean_value=False, rank_by_visits=False, prunes_solved=False, uses_tree=False),
}


def variant(name: str) -> Variant:
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"variant must be one of {tuple(VARIANTS)}, got {name!r}") from None
