"""How one bucket's batched search is laid out over D devices.

Two layouts, chosen per bucket from K (its instances) and D:
- "instances" (K >= D): the K instances are padded to a multiple of D (the last one repeated; its
  copies are never read) and split over a one-axis `Mesh`; `shard_map` runs the ordinary vmapped
  search on each device's share, with no communication at all;
- "lanes" (K < D, e.g. one instance): every device holds the whole (small) batch and its trees,
  and each expansion's B rollout lanes are split over the devices (`split_lanes`, around the search's `evaluate`);
  an `all_gather` puts the B values back in lane order on every device, so every tree update is
  the one a single device makes.

In both, every number a tree sees is computed exactly as on one device (per-instance keys, per-lane
keys, and sums whose bits do not depend on the batch: `core.sums`, since a float32 sum over a
device's 23 lanes or 8 instances rounds differently from the same rows among 45 or 16), so the same
seed gives the same schedules on 1 and on D devices (tested). D = 1 is the plain path, unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "devices"  # the mesh axis; also the collective axis of the lane split


@dataclass(frozen=True)
class Layout:
    devices: int  # D
    mode: str  # "single", "instances" or "lanes"
    padded: int  # batch size after padding (a multiple of D in "instances" mode)

    @property
    def mesh(self) -> Mesh:
        return device_mesh(self.devices)

    @property
    def batch_spec(self) -> PartitionSpec:
        """Spec of every [K, ...] array: split on K, or replicated."""
        return PartitionSpec(AXIS) if self.mode == "instances" else PartitionSpec()

    @property
    def lane_shards(self) -> int:
        return self.devices if self.mode == "lanes" else 1

    def place(self, tree):
        """`tree`'s [K, ...] arrays put where the layout's executables take them (split on K, or a
        copy on every device), once. An argument placed elsewhere is moved on every call: a
        bucket's setup and slew matrices are [K, M, W, W] (830 MB for one ONERA-1000 instance as two
        chains), which cost ~0.45 s a call where the step itself takes 25 ms."""
        if self.mode != "instances":
            return replicate(tree, self.devices)
        return jax.device_put(tree, NamedSharding(self.mesh, self.batch_spec))


def choose_layout(instances: int, devices: int) -> Layout:
    if devices <= 1:
        return Layout(1, "single", instances)
    if instances >= devices:
        return Layout(devices, "instances", -(-instances // devices) * devices)
    return Layout(devices, "lanes", instances)


def pad_rows(rows: list[int], padded: int) -> list[int]:
    """Member rows padded to `padded` by repeating the last (copies are computed, never read)."""
    return rows + [rows[-1]] * (padded - len(rows))


def shard(layout: Layout, fn, in_specs, out_specs):
    """`fn` under `shard_map` on the layout's mesh (the identity for "single")."""
    if layout.mode == "single":
        return fn
    # check_vma off: after the lane all_gather, values are replicated although the checker cannot
    # tell (they depend on axis_index through the lane slice).
    return jax.shard_map(fn, mesh=layout.mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)


def split_lanes(evaluate, shards: int):
    """A batched lane step (the search's `core.search.Evaluate`, the improver's
    `core.recreate.candidates`: lane keys [B, 2] last, a pytree with a leading [B] out) with the B
    lanes split over `shards` devices of the "lanes" layout: each device runs its ceil(B / D)
    lanes (the last lane repeated as padding) and an all_gather returns all B in lane order, so the
    values, and everything computed from them, equal the one-device ones. Called inside `shard`."""
    if shards == 1:
        return evaluate

    def split(*args):
        *operands, lane_keys = args
        b = lane_keys.shape[0]
        per = -(-b // shards)
        lanes = jax.lax.axis_index(AXIS) * per + jnp.arange(per)
        local = evaluate(*operands, lane_keys[jnp.minimum(lanes, b - 1)])
        return jax.tree.map(lambda x: x[:b], jax.lax.all_gather(local, AXIS, tiled=True))

    return split


def device_mesh(devices: int) -> Mesh:
    """A one-axis mesh of the first `devices` local devices."""
    return Mesh(np.array(jax.local_devices()[:devices]), (AXIS,))


def over_orbits(fn, devices: int):
    """`fn` (every argument and result with a leading [M] orbit axis, M a multiple of `devices`)
    with its M orbits split over the first `devices` devices, M / D on each: the bound's orbit
    terms (bound.lagrange.dual_value), independent per orbit and most of a dual step's work. An
    all_gather puts the M results back in orbit order on every device, so what is computed from
    them is the one-device arithmetic. The identity for one device."""
    if devices <= 1:
        return fn

    def split(*args):
        return jax.tree.map(lambda x: jax.lax.all_gather(x, AXIS, tiled=True), fn(*args))

    # check_vma off: after the all_gather the results are replicated, though the checker cannot
    # tell (the terms' scans start from constants and carry per-orbit values).
    return jax.shard_map(split, mesh=device_mesh(devices), in_specs=PartitionSpec(AXIS), out_specs=PartitionSpec(),
                         check_vma=False)


def replicate(tree, devices: int):
    """`tree`'s arrays with a copy on each of the first `devices` devices, once (an argument of a
    computation over them placed elsewhere would be moved on every call)."""
    if devices <= 1:
        return jax.tree.map(jnp.asarray, tree)
    return jax.device_put(tree, NamedSharding(device_mesh(devices), PartitionSpec()))
