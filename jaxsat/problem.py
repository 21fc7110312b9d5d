"""Padded arrays: an `Instance` becomes fixed-shape float32 JAX arrays (a `Problem`).

Instances of different sizes are padded up to a shape *bucket* so that one compiled search serves
many files, and a batch of K problems of one bucket is stacked along a leading axis for `vmap`.
Padding never changes the search: padded windows are never legal (latest start -inf), padded tasks have zero profit,
and the episode ends after the instance's own last orbit (`num_orbits`), so padded orbits are
never entered. Times are shifted to start at each orbit's first window so float32 keeps ~1 ms
resolution even when the file counts seconds from midnight.
"""

from __future__ import annotations

from collections.abc import Sequence

import chex
import jax.numpy as jnp
import numpy as np

from .instance import Instance

BUCKET_STEP = 8  # round every padded dimension up to a multiple of this
MAX_ACTIONS = 4096  # the rollout packs the action index into 12 bits (see core/rollout.py)


@chex.dataclass(frozen=True)
class Problem:
    """One padded instance. M, W, N = padded orbits, windows per orbit, tasks. A batch adds [K]."""

    profit: chex.Array  # [N] float32, 0 for padded tasks
    num_orbits: chex.Array  # [] int32, real number of orbits; the episode ends after orbit num_orbits-1
    task: chex.Array  # [M, W] int32, task of each window (0 for padding; masked by `valid`)
    start: chex.Array  # [M, W] float32, earliest start, relative to the orbit's first window
    latest: chex.Array  # [M, W] float32, latest start (= start for fixed windows); -inf for padding
    duration: chex.Array  # [M, W] float32, observation seconds
    p: chex.Array  # [M, W] float32, success probability
    memory_need: chex.Array  # [M, W] float32, memory_rate * duration (rounded once, from float64)
    energy_need: chex.Array  # [M, W] float32, energy_rate * duration, slew excluded
    setup: chex.Array  # [M, W, W] float32, setup_time[a][b]
    slew: chex.Array  # [M, W, W] float32, slew_energy[a][b]
    memory_capacity: chex.Array  # [M] float32
    energy_capacity: chex.Array  # [M] float32


def _round_up(x: int) -> int:
    return max(BUCKET_STEP, -(-x // BUCKET_STEP) * BUCKET_STEP)


def bucket_shape(inst: Instance) -> tuple[int, int, int]:
    """(M, W, N) padded sizes for `inst`: orbits, windows per orbit, tasks."""
    return _round_up(inst.num_orbits), _round_up(inst.max_windows), _round_up(inst.num_tasks)


def pad_instance(inst: Instance, shape: tuple[int, int, int] | None = None) -> Problem:
    """Pad `inst` to `shape` (default: its own bucket) as NumPy-backed `Problem` fields."""
    m_pad, w_pad, n_pad = shape or bucket_shape(inst)
    if inst.num_orbits > m_pad or inst.max_windows > w_pad or inst.num_tasks > n_pad:
        raise ValueError(f"{inst.name} does not fit shape {(m_pad, w_pad, n_pad)}")
    f32 = np.float32
    profit = np.zeros(n_pad, f32)
    profit[: inst.num_tasks] = inst.profit
    if w_pad + 1 > MAX_ACTIONS:
        raise ValueError(f"{inst.name}: {inst.max_windows} windows in one orbit (padded to {w_pad}); "
                         f"at most {MAX_ACTIONS - BUCKET_STEP} per orbit are supported")
    task = np.zeros((m_pad, w_pad), np.int32)
    start = np.zeros((m_pad, w_pad), f32)
    latest = np.full((m_pad, w_pad), -np.inf, f32)  # a padded window is never legal
    duration, p = np.zeros((m_pad, w_pad), f32), np.zeros((m_pad, w_pad), f32)
    memory_need, energy_need = np.zeros((m_pad, w_pad), f32), np.zeros((m_pad, w_pad), f32)
    setup, slew = np.zeros((m_pad, w_pad, w_pad), f32), np.zeros((m_pad, w_pad, w_pad), f32)
    capacity = np.zeros((2, m_pad), f32)
    for k, o in enumerate(inst.orbits):
        w = o.num_windows
        origin = o.start.min() if w else 0.0
        task[k, :w] = o.task
        start[k, :w] = o.start - origin
        latest[k, :w] = o.latest_start - origin
        duration[k, :w] = o.duration
        p[k, :w] = o.p
        memory_need[k, :w] = o.memory_rate * o.duration
        energy_need[k, :w] = o.energy_rate * o.duration
        setup[k, :w, :w] = o.setup_time
        slew[k, :w, :w] = o.slew_energy
        capacity[:, k] = (o.memory_capacity, o.energy_capacity)
    return Problem(
        profit=profit,
        num_orbits=np.int32(inst.num_orbits),
        task=task,
        start=start,
        latest=latest,
        duration=duration,
        p=p,
        memory_need=memory_need,
        energy_need=energy_need,
        setup=setup,
        slew=slew,
        memory_capacity=capacity[0],
        energy_capacity=capacity[1],
    )


def stack_problems(problems: Sequence[Problem]) -> Problem:
    """Stack K problems of one shape into a batched `Problem` with a leading [K] axis (JAX arrays)."""
    fields = problems[0].keys()
    return Problem(**{f: jnp.asarray(np.stack([np.asarray(pr[f]) for pr in problems])) for f in fields})


def group_by_bucket(instances: Sequence[Instance], shape: tuple[int, int, int] | None = None) -> dict[tuple[int, int, int], list[int]]:
    """Indices of `instances` grouped by bucket shape, in first-seen order; with `shape`, all of
    them in that one bucket (callers that solve changing sets of smaller instances compile once)."""
    if shape is not None:
        return {shape: list(range(len(instances)))}
    groups: dict[tuple[int, int, int], list[int]] = {}
    for i, inst in enumerate(instances):
        groups.setdefault(bucket_shape(inst), []).append(i)
    return groups
