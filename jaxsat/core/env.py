"""The environment: a pure, unbatched step over the per-orbit window graph (pgx style).

A state is "where the satellite is": the current orbit, the last window observed in it, when that
observation ended, the memory and energy spent in this orbit, which windows of this orbit are used,
and per task the probability that every observation so far failed. Actions 0..W-1 observe that
window of the current orbit next; action W ("end orbit") moves to the next orbit. The episode ends
after the instance's last real orbit. Batching is done by callers with `vmap`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import chex
import jax
import jax.numpy as jnp

from ..problem import Problem
from .arrays import array_dataclass
from .sums import profit_sum


@array_dataclass
class State:
    """Search state for one instance; W, N = padded windows per orbit and tasks."""

    orbit: chex.Array  # [] int32, current orbit (== num_orbits once done)
    last: chex.Array  # [] int32, last window observed in this orbit, -1 at the orbit's start
    time: chex.Array  # [] float32, when the last observation ended (unused while last == -1)
    memory: chex.Array  # [] float32, memory used in this orbit
    energy: chex.Array  # [] float32, energy used in this orbit (observation + slew)
    used: chex.Array  # [W] bool, windows of this orbit already observed
    fail: chex.Array  # [N] float32, prod over observations so far of (1 - p) per task
    done: chex.Array  # [] bool, past the last orbit

    if TYPE_CHECKING:

        def replace(self, **changes) -> State: ...


def num_actions(problem: Problem) -> int:
    """W windows + "end orbit" (static)."""
    return problem.task.shape[-1] + 1


def max_episode_length(problem: Problem) -> int:
    """Upper bound on actions in an episode: every window once, plus one end per orbit (static)."""
    m, w = problem.task.shape[-2:]
    return m * (w + 1)


def init(problem: Problem) -> State:
    w, n = problem.task.shape[-1], problem.profit.shape[-1]
    return State(
        orbit=jnp.int32(0),
        last=jnp.int32(-1),
        time=jnp.float32(0.0),
        memory=jnp.float32(0.0),
        energy=jnp.float32(0.0),
        used=jnp.zeros(w, bool),
        fail=jnp.ones(n, jnp.float32),
        done=problem.num_orbits <= 0,
    )


def _orbit_rows(problem: Problem, state: State):
    """This orbit's window rows and the setup/slew rows from the last window ([W] each)."""
    k = jnp.minimum(state.orbit, problem.task.shape[0] - 1)
    has_last = state.last >= 0
    last = jnp.maximum(state.last, 0)
    setup = jnp.where(has_last, problem.setup[k, last], 0.0)
    slew = jnp.where(has_last, problem.slew[k, last], 0.0)
    # Earliest start of each window if taken next: no setup before the orbit's first observation.
    ready = jnp.where(has_last, state.time + setup, -jnp.inf)
    begin = jnp.maximum(problem.start[k], ready)
    return k, begin, slew


def legal_actions(problem: Problem, state: State, end_when_stuck: bool = False) -> chex.Array:
    """[W + 1] bool: windows that fit in time, memory and energy, then "end orbit".

    With `end_when_stuck`, "end orbit" is legal only when no window fits. That loses nothing:
    budgets and time do not carry over to the next orbit, so adding a window that fits never
    lowers the value, and every schedule stays reachable from one that ends later.
    """
    return window_fits_and_end(problem, state, end_when_stuck)[0]


def window_fits_and_end(problem: Problem, state: State, end_when_stuck: bool = False):
    """(legal [W + 1] bool, finish [W] float32): legality as above, and when each window would end."""
    k, begin, slew = _orbit_rows(problem, state)
    # rollout.batch_rollout_values repeats these expressions in this order: keep them in step.
    fits = (
        ~state.used
        & (begin <= problem.latest[k])
        & (state.memory + problem.memory_need[k] <= problem.memory_capacity[k])
        & (state.energy + problem.energy_need[k] + slew <= problem.energy_capacity[k])
    )
    end = ~jnp.any(fits) if end_when_stuck else True
    return jnp.append(fits, end) & ~state.done, begin + problem.duration[k]


def step(problem: Problem, state: State, action: chex.Array) -> State:
    """Apply one legal `action`; the caller guarantees legality (see `legal_actions`)."""
    w = problem.task.shape[-1]
    k, begin, slew = _orbit_rows(problem, state)
    j = jnp.minimum(action, w - 1)
    d = problem.duration[k, j]
    onehot = jnp.arange(w) == j
    task_hit = jnp.arange(state.fail.shape[0]) == problem.task[k, j]
    observed = state.replace(
        last=j.astype(jnp.int32),
        time=begin[j] + d,
        memory=state.memory + problem.memory_need[k, j],
        energy=state.energy + problem.energy_need[k, j] + slew[j],
        used=state.used | onehot,
        # Multiply by a one-hot blend rather than scatter: cheaper under vmap on CPU.
        fail=state.fail * jnp.where(task_hit, 1.0 - problem.p[k, j], 1.0),
    )
    next_orbit = state.orbit + 1
    ended = state.replace(
        orbit=next_orbit,
        last=jnp.int32(-1),
        time=jnp.float32(0.0),
        memory=jnp.float32(0.0),
        energy=jnp.float32(0.0),
        used=jnp.zeros_like(state.used),
        done=next_orbit >= problem.num_orbits,
    )
    return jax.tree.map(lambda a, b: jnp.where(action >= w, a, b), ended, observed)


def value(problem: Problem, state: State) -> chex.Array:
    """Expected profit so far: sum_i w_i (1 - fail_i), the same bits in any batch (`profit_sum`):
    the lanes of one expansion run on one device or split over several, and the tree compares them."""
    return profit_sum(problem, problem.profit * (1.0 - state.fail))
