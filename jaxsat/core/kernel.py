"""The fused rollout kernel: B random rollouts from one state as one loop over [B, ...] arrays.

It computes exactly what `rollout.reference_rollout_values` computes (same random stream, same
policy arithmetic, same order of operations; tested action for action), faster: the carry holds
per lane only what changes, and window data is gathered per lane from flat tables instead of the
one-hot reductions of `env.step`. `env.window_fits_and_end` is repeated here expression for
expression: keep them in step.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from ..problem import Problem
from . import env
from .rollout import action_scores, choose_by_policy, end_when_stuck, rollout_seed, window_priority


def batch_rollout_values(problem: Problem, state: env.State, keys: chex.PRNGKey, policy: str = "uniform") -> chex.Array:
    """[B] values of B rollouts from one state; equal to `reference_rollout_values`, faster.

    The carry holds per lane only what changes (orbit, last window, time, budgets used, used
    windows [B, W], failure products [B, N]); window data is gathered per lane from flat tables.
    """
    b = keys.shape[0]
    m, w = problem.task.shape
    lanes = jnp.arange(b)
    seeds = jax.vmap(rollout_seed)(keys)
    setup_rows = problem.setup.reshape(m * w, w)
    slew_rows = problem.slew.reshape(m * w, w)
    flat = jax.tree.map(lambda x: x.reshape(m * w), (problem.duration, problem.p, problem.task, problem.memory_need, problem.energy_need))

    def lanes_of(x):
        return jnp.broadcast_to(x, (b,) + x.shape)

    start = (jnp.int32(0), jax.tree.map(lanes_of, state))

    def body(carry):
        t, s = carry
        k = jnp.minimum(s.orbit, m - 1)
        has_last = (s.last >= 0)[:, None]
        row = k * w + jnp.maximum(s.last, 0)
        slew = jnp.where(has_last, slew_rows[row], 0.0)
        ready = jnp.where(has_last, s.time[:, None] + setup_rows[row], -jnp.inf)
        begin = jnp.maximum(problem.start[k], ready)
        fits = (
            ~s.used
            & (begin <= problem.latest[k])
            & (s.memory[:, None] + problem.memory_need[k] <= problem.memory_capacity[k][:, None])
            & (s.energy[:, None] + problem.energy_need[k] + slew <= problem.energy_capacity[k][:, None])
        )
        end = ~jnp.any(fits, axis=1, keepdims=True) if end_when_stuck(policy) else jnp.ones((b, 1), bool)
        legal = jnp.concatenate([fits, end], axis=1)
        priority = None
        if policy != "uniform":
            now = jnp.where(s.last >= 0, s.time, 0.0)[:, None]
            fail = jnp.take_along_axis(s.fail, problem.task[k], axis=1)
            priority = window_priority(
                policy, problem, k, fail, begin + problem.duration[k], now, s.memory[:, None], s.energy[:, None], slew
            )
        a = choose_by_policy(policy, legal, action_scores(seeds, t, w + 1), priority)

        live = ~s.done
        ends = live & (a == w)
        observes = live & (a < w)
        j = jnp.minimum(a, w - 1)
        duration, p, task, memory_need, energy_need = (x[k * w + j] for x in flat)
        chosen_begin = begin[lanes, j]
        next_orbit = s.orbit + ends.astype(jnp.int32)
        used = s.used.at[lanes, j].set(s.used[lanes, j] | observes)
        s = env.State(
            orbit=next_orbit,
            last=jnp.where(ends, -1, jnp.where(observes, j, s.last)),
            time=jnp.where(ends, 0.0, jnp.where(observes, chosen_begin + duration, s.time)),
            memory=jnp.where(ends, 0.0, jnp.where(observes, s.memory + memory_need, s.memory)),
            energy=jnp.where(ends, 0.0, jnp.where(observes, s.energy + energy_need + slew[lanes, j], s.energy)),
            used=jnp.where(ends[:, None], False, used),
            fail=s.fail.at[lanes, task].multiply(jnp.where(observes, 1.0 - p, 1.0)),
            done=s.done | (next_orbit >= problem.num_orbits),
        )
        return t + 1, s

    _, final = jax.lax.while_loop(lambda c: ~jnp.all(c[1].done), body, start)
    return jax.vmap(env.value, in_axes=(None, 0))(problem, final)
