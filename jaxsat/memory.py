"""The memory guard: estimate what a solve will allocate before anything is compiled.

The search preallocates its tree (`tree.Tree`: simulations + 1 nodes per instance, each holding its
children, legal mask and env state) and runs B rollout lanes per instance; the orbit ascent does
the same for one-orbit subproblems, every orbit of every instance at once; the recreate pass holds
B candidate lanes per instance (`recreate_bytes`). The estimate counts
those arrays per shape bucket and doubles the trees (a while loop may hold a copy); a run above the
limit (default 75 % of the machine's memory, `--max-memory GIB`) is refused with the amount needed
and the options that lower it, instead of dying in the allocator minutes later.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from .core.tree import tree_bytes
from .errors import FlagError
from .improve.recreate import bucket_lanes
from .instance import Instance
from .problem import group_by_bucket
from .settings import Settings

GIB = 2**30
DEFAULT_SHARE = 0.75


def physical_memory() -> int:
    """Bytes of RAM on this machine."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def problem_bytes(shape: tuple[int, int, int]) -> int:
    """Bytes of one padded `Problem` of bucket `shape` (M, W, N): the [M, W, W] setup and slew
    matrices, eight [M, W] window fields, the [N] profits."""
    m, w, n = shape
    return 4 * m * w * (2 * w + 8) + 4 * n


def search_bytes(shape: tuple[int, int, int], batch: int, simulations: int, batch_rollouts: int) -> int:
    """Estimated bytes of one batched search over `batch` problems of bucket `shape` (M, W, N)."""
    _, w, n = shape
    tree = tree_bytes(shape, simulations + 1)
    lanes = batch_rollouts * 4 * (2 * w + 2 * n + 16)
    return batch * (2 * tree + problem_bytes(shape) + lanes)


def recreate_bytes(shape: tuple[int, int, int], batch: int, lanes: int, orbits_per_move: int) -> int:
    """Estimated bytes of one recreate pass over `batch` problems of bucket `shape`: per lane and
    orbit of a move, the gap's candidates and carry ([W] windows, segment and their fields, [N]
    failure products), and for a second orbit the outside failure products [M, N] (the first
    orbit's are shared by the lanes); per instance the problem, two schedules and the timeline
    with those shared products."""
    m, w, n = shape
    lanes_bytes = lanes * 4 * (orbits_per_move * (12 * w + 2 * n + 16) + (orbits_per_move - 1) * m * n)
    return batch * (problem_bytes(shape) + 4 * m * (8 * w + 2 * n) + lanes_bytes)


def estimate(instances: Sequence[Instance], settings: Settings) -> tuple[int, str]:
    """(bytes, what) of the largest stage of a solve: the main search of a bucket, or the ascent."""
    worst = (0, "nothing")
    for shape, members in group_by_bucket(instances).items():
        main = search_bytes(shape, len(members), settings.simulations, settings.batch_rollouts)
        worst = max(worst, (main, f"the main search of {len(members)} instance(s) in bucket {shape}"))
        if settings.improve == "recreate":
            lanes = bucket_lanes(settings.recreate_lanes, [instances[i] for i in members])
            need = recreate_bytes(shape, len(members) * settings.recreate_chains, lanes, settings.recreate_orbits)
            worst = max(worst, (need, f"the recreate pass of {len(members)} instance(s) in bucket {shape}"))
        if settings.improve == "orbits":
            orbits = sum(instances[i].num_orbits for i in members)
            ascent = search_bytes((8,) + shape[1:], orbits, settings.improve_simulations, settings.improve_batch_rollouts)
            worst = max(worst, (ascent, f"the orbit ascent's {orbits} one-orbit searches in bucket {(8,) + shape[1:]}"))
    return worst


def check_memory(instances: Sequence[Instance], settings: Settings, max_memory_gib: float | None = None) -> None:
    """Raise a one-line FlagError when the estimate exceeds the limit."""
    if max_memory_gib is not None and not max_memory_gib > 0:
        raise FlagError("jaxsat solve", "--max-memory", f"must be > 0 GiB, got {max_memory_gib}")
    limit = max_memory_gib * GIB if max_memory_gib is not None else DEFAULT_SHARE * physical_memory()
    need, what = estimate(instances, settings)
    if need > limit:
        raise FlagError(
            "jaxsat solve", "--simulations",
            f"{what} needs about {need / GIB:.1f} GiB, above the {limit / GIB:.1f} GiB limit (--max-memory); "
            "lower --simulations, --batch-rollouts, --recreate-lanes or --improve-simulations, or solve fewer files per call")


__all__ = ["check_memory", "estimate", "physical_memory", "recreate_bytes", "search_bytes"]
