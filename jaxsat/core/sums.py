"""The sums a search compares, with bits that do not depend on the batch around them.

XLA vectorises a float32 row sum by the shape of the whole batch, so the same row can round
differently in a batch of one, of 23 and of 512 lanes (measured: ONERA-250, 19 of 23 rollout values
an ulp or more apart from the same lanes in a batch of 512). Every value a search compares must
come out the same on one device and on D (lanes or instances split), so these sums fix their
order: over tasks in integers (`profit_sum`: integer addition is associative), over an
expansion's lanes in a fixed pairwise fold (`lane_sum`).
"""

from __future__ import annotations

import chex
import jax.numpy as jnp

from ..problem import Problem


def profit_sum(problem: Problem, terms: chex.Array) -> chex.Array:
    """Sum over the last axis ([..., N] -> [...]) of per-task `terms` in [0, w_i], the same bits in
    any batch: each term is rounded to a multiple of 2^-s, s chosen so that N * max w fits in 2^30
    (from the exponent alone, exact), and the multiples are summed as int32, whose addition is
    associative. A float32 jnp.sum rounds by how XLA vectorises it, and that changes with the
    batch around it: one 21-120 instance's `core.recreate.Marginals.base` came out an ulp apart in
    a batch of two and a batch of one, so its schedules differed between 1 and 2 devices (and
    between a nested and a flat batch of chains). The grid, N * max w / 2^30 (1e-6 for 120 tasks
    of profit <= 10), is finer than float32's ulp of such a sum (6e-5 at 585)."""
    n = terms.shape[-1]
    _, exponent = jnp.frexp(jnp.maximum(n * jnp.max(problem.profit), 1.0))  # n * max w < 2^exponent
    scale = jnp.ldexp(jnp.float32(1.0), 30 - exponent)
    grid = jnp.round(terms * scale).astype(jnp.int32)
    return jnp.sum(grid, axis=-1).astype(jnp.float32) / scale


def lane_sum(values: chex.Array) -> chex.Array:
    """Sum over the last axis ([..., B] -> [...]) in one fixed order, the same bits in any batch:
    the axis is zero-padded to a power of two and folded in halves, x[:h] + x[h:], which are
    elementwise adds that XLA does not reorder. For the B rollout values of an expansion, summed
    per instance: a jnp.sum over [K, 512] rows rounded differently for K = 1 and K = 16 instances
    on a device (measured), so the average variant's trees would depend on how many instances
    share a device."""
    b = values.shape[-1]
    size = 1 << max(b - 1, 0).bit_length()
    x = jnp.pad(values, [(0, 0)] * (values.ndim - 1) + [(0, size - b)])
    while x.shape[-1] > 1:
        half = x.shape[-1] // 2
        x = x[..., :half] + x[..., half:]
    return x[..., 0]
