"""Random rollouts: from a state, pick uniformly among legal actions until the episode ends.

The random stream. A rollout has a 32-bit seed (drawn once from its PRNG key). At step t every
action j gets a hash h = fmix32(fmix32(seed ^ t·φ) ^ j·ψ); the rollout takes the legal action with
the largest h. The hashes are i.i.d.-uniform to a very good approximation, so the arg-max is uniform
over the legal actions (the tests check it with a chi-square test). Packing the action index into
the hash's low 12 bits makes that arg-max a single unsigned max-reduction, which vectorises, where
an arg-max or a cumulative sum over the legal mask does not on CPU.

Policies (static):
- "uniform" (the paper's): the arg-max above, "end orbit" always among the legal actions;
- "density" (the default): "end orbit" only when no window fits (see `env.legal_actions`), and
  each legal window is a candidate with probability 1/2 (the top bit of its hash); the candidate
  with the highest marginal expected profit per second of orbit time it uses,
  w_i·fail_i·p / (finish − end of the last observation), is taken; with no candidate, a uniform
  legal action. Uniform rollouts jump to a random future window and skip the ones between, so in
  dense orbits they fill a fraction of the budget (measured in docs/BENCHMARKS.md); the coin keeps
  the rollouts random, so the tree still sees varied completions.

Two implementations share that stream and must agree action for action (tested):
- `rollout` (here): the plain reference, one lane, `env.legal_actions` + `env.step` in a while
  loop; with `trace` it records the actions, which is how the search replays its best rollout.
- `kernel.batch_rollout_values`: the fast kernel for B lanes at once, the same arithmetic fused
  into one loop body with gathers of single entries instead of one-hot reductions.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np

from ..problem import MAX_ACTIONS, Problem
from . import env

_STEP_MIX = np.uint32(0x9E3779B9)  # NumPy scalars: importing jaxsat must not start the JAX backend
_ACTION_MIX = np.uint32(0x27D4EB2F)
_INDEX_BITS = MAX_ACTIONS - 1  # 0xFFF: low bits that carry the action index


def _fmix32(x: chex.Array) -> chex.Array:
    """MurmurHash3's 32-bit finaliser: a cheap bijective mixer."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x85EBCA6B)
    x = x ^ (x >> 13)
    x = x * jnp.uint32(0xC2B2AE35)
    return x ^ (x >> 16)


def rollout_seed(key: chex.PRNGKey) -> chex.Array:
    """[] uint32 seed of the rollout whose PRNG key is `key`."""
    return jax.random.bits(key, dtype=jnp.uint32)


def action_scores(seed: chex.Array, t: chex.Array, num_actions: int) -> chex.Array:
    """[..., A] uint32 random scores of each action at step t, action index in the low bits."""
    return scores_of(seed, t, jnp.arange(num_actions, dtype=jnp.uint32))


def scores_of(seed: chex.Array, t: chex.Array, actions: chex.Array) -> chex.Array:
    """[..., A] uint32 scores at step t of the actions whose ids are `actions` ([A]): each id
    hashed as in `action_scores`, its position in `actions` in the low bits, so an action draws
    the same random number whichever subset it is offered in."""
    step = _fmix32(seed ^ (jnp.asarray(t).astype(jnp.uint32) * _STEP_MIX))
    h = _fmix32(step[..., None] ^ (actions.astype(jnp.uint32) * _ACTION_MIX))
    return (h & ~jnp.uint32(_INDEX_BITS)) | jnp.arange(actions.shape[-1], dtype=jnp.uint32)


POLICIES = ("uniform", "density", "budget")


def choose(legal: chex.Array, scores: chex.Array) -> chex.Array:
    """The legal action with the highest score ([..., A] -> [...] int32; needs one legal action)."""
    best = jnp.max(jnp.where(legal, scores, jnp.uint32(0)), axis=-1)
    return (best & jnp.uint32(_INDEX_BITS)).astype(jnp.int32)


def density(profit: chex.Array, fail: chex.Array, p: chex.Array, finish: chex.Array, now: chex.Array) -> chex.Array:
    """Marginal expected profit per second of orbit time: w·fail·p / (finish − now), per window.

    Both kernels call this with the same operands, so they round the same way."""
    return profit * fail * p / jnp.maximum(finish - now, 1e-3)


def orbit_horizon(problem: Problem) -> chex.Array:
    """[M] float32: when each orbit's last window closes (latest start + duration), orbit-local."""
    valid = problem.latest > -jnp.inf
    return jnp.max(jnp.where(valid, problem.latest + problem.duration, 0.0), axis=-1)


def window_priority(policy: str, problem: Problem, k, fail, finish, now, memory, energy, slew) -> chex.Array:
    """Priority of each window of orbit k ([..., W]) under a greedy policy.

    density: w·fail·p / (finish − now), expected profit per second of orbit time;
    budget: w·fail·p / (share of the orbit's remaining time + of its remaining memory + of its
    remaining energy that the window uses), the greedy's ratio with time as a third budget.
    `fail` is per window ([..., W]); `now`, `memory`, `energy` per lane ([..., 1] or []). Both
    kernels call this with the same operands, so they round the same way."""
    task = problem.task[k]
    gain = problem.profit[task] * fail * problem.p[k]
    if policy == "density":
        return density(problem.profit[task], fail, problem.p[k], finish, now)
    def per_lane(x):  # an orbit's scalar for this lane: [] -> [1], [B] -> [B, 1]
        return jnp.expand_dims(x[k], -1)

    time_share = (finish - now) / jnp.maximum(per_lane(orbit_horizon(problem)) - now, 1e-3)
    memory_share = problem.memory_need[k] / jnp.maximum(per_lane(problem.memory_capacity) - memory, 1e-6)
    energy_share = (problem.energy_need[k] + slew) / jnp.maximum(per_lane(problem.energy_capacity) - energy, 1e-6)
    return gain / jnp.maximum(time_share + memory_share + energy_share, 1e-6)


def choose_by_policy(policy: str, legal: chex.Array, scores: chex.Array, priority: chex.Array | None) -> chex.Array:
    """One rollout step's action ([..., A] legal and scores, [..., W] priority -> [...] int32)."""
    uniform = choose(legal, scores)
    if policy == "uniform" or priority is None:
        return uniform
    candidate = legal[..., :-1] & ((scores[..., :-1] >> 31) == 1)
    # A non-negative float32's bits order like the float: pack the index into the low 12 bits (a
    # relative tie-band of 2^-11, broken by the index) and take one unsigned max, as in `choose`.
    bits = jax.lax.bitcast_convert_type(jnp.maximum(priority, 0.0), jnp.uint32)
    index = jnp.arange(priority.shape[-1], dtype=jnp.uint32)
    packed = jnp.where(candidate, (bits & ~jnp.uint32(_INDEX_BITS)) | index, jnp.uint32(0))
    best = (jnp.max(packed, axis=-1) & jnp.uint32(_INDEX_BITS)).astype(jnp.int32)
    return jnp.where(jnp.any(candidate, axis=-1), best, uniform)


def end_when_stuck(policy: str) -> bool:
    """Whether "end orbit" is pruned while a window fits (every policy but the paper's)."""
    return policy != "uniform"


def rollout(
    problem: Problem, state: env.State, key: chex.PRNGKey, trace: chex.Array | None = None, offset=0, policy: str = "uniform"
):
    """Reference rollout of one lane.

    Returns (final value [] float32, trace). If `trace` ([L] int32) is given, the actions are
    written into it from index `offset` on; otherwise the returned trace is None.
    """
    seed = rollout_seed(key)
    a_count = env.num_actions(problem)
    record = trace is not None
    buf = trace if record else jnp.zeros(0, jnp.int32)

    def body(carry):
        t, s, buf = carry
        legal, finish = env.window_fits_and_end(problem, s, end_when_stuck(policy))
        priority = None
        if policy != "uniform":
            k = jnp.minimum(s.orbit, problem.task.shape[0] - 1)
            now = jnp.where(s.last >= 0, s.time, 0.0)
            slew = jnp.where(s.last >= 0, problem.slew[k, jnp.maximum(s.last, 0)], 0.0)
            fail = s.fail[problem.task[k]]
            priority = window_priority(policy, problem, k, fail, finish, now, s.memory, s.energy, slew)
        a = choose_by_policy(policy, legal, action_scores(seed, t, a_count), priority)
        if record:
            buf = buf.at[offset + t].set(a, mode="drop")
        return t + 1, env.step(problem, s, a), buf

    _, final, buf = jax.lax.while_loop(lambda c: ~c[1].done, body, (jnp.int32(0), state, buf))
    return env.value(problem, final), (buf if record else None)


def reference_rollout_values(problem: Problem, state: env.State, keys: chex.PRNGKey, policy: str = "uniform") -> chex.Array:
    """[B] values of B rollouts from one state: `rollout` vmapped over `keys` ([B, 2])."""
    return jax.vmap(lambda k: rollout(problem, state, k, policy=policy)[0])(keys)
