"""Random rollouts: from a state, pick uniformly among legal actions until the episode ends.

One uniform draw per step picks the k-th legal action through a cumulative sum over the legal mask
(cheaper than a Gumbel per action). The draw for step t of a rollout is `uniform(fold_in(key, t))`,
so a rollout is a pure function of (problem, state, key): the search keeps only the key of its best
rollout and replays it with `trace=True` at the end to recover the actions.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from . import env
from .padding import Problem


def choose_uniform(legal: chex.Array, u: chex.Array) -> chex.Array:
    """Index of the floor(u * count)-th True entry of `legal` ([A] bool, at least one True)."""
    count = jnp.sum(legal, dtype=jnp.int32)
    k = jnp.minimum((u * count).astype(jnp.int32), count - 1)
    cumulative = jnp.cumsum(legal, dtype=jnp.int32)
    return jnp.argmax(cumulative > k).astype(jnp.int32)


def rollout(problem: Problem, state: env.State, key: chex.PRNGKey, trace: chex.Array | None = None, offset=0):
    """Play uniformly random legal actions to the end.

    Returns (final value [] float32, trace). If `trace` ([L] int32) is given, the actions are
    written into it from index `offset` on; otherwise the returned trace is None.
    """
    record = trace is not None
    buf = trace if record else jnp.zeros(0, jnp.int32)

    def cond(carry):
        _, s, _ = carry
        return ~s.done

    def body(carry):
        t, s, buf = carry
        a = choose_uniform(env.legal_actions(problem, s), jax.random.uniform(jax.random.fold_in(key, t)))
        if record:
            buf = buf.at[offset + t].set(a, mode="drop")
        return t + 1, env.step(problem, s, a), buf

    _, final, buf = jax.lax.while_loop(cond, body, (jnp.int32(0), state, buf))
    return env.value(problem, final), (buf if record else None)


def batch_rollout_values(problem: Problem, state: env.State, keys: chex.PRNGKey) -> chex.Array:
    """[B] values of B independent rollouts from one state (`keys` is [B, 2])."""
    return jax.vmap(lambda k: rollout(problem, state, k)[0])(keys)
