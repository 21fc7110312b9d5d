"""The compiled search of one bucket: jit (and shard_map over devices) around `core.search`.

One executable pair per (search config, kernel, batch and bucket shape, device layout), shared by
every Solver in the process. c, the first and the last simulation are runtime arguments: one
compile serves every c and every budget up to `config.simulations` (the tree's capacity).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec

from ..compile_cache import compile_traced
from ..core.search import SearchConfig, batched_advance, evaluator, new_tree
from ..parallel.layout import Layout, choose_layout, shard, split_lanes


@dataclass(frozen=True)
class CompiledSearch:
    """new_trees(problems) -> [K] empty trees;
    advance(problems, keys, trees, start, stop, c) -> (trees, SearchOutput) after simulations
    start..stop-1 (core.search.batched_advance), laid out over the devices of `layout`."""

    new_trees: Callable
    advance: Callable
    layout: Layout


_EXECUTABLES: dict = {}


def _new_trees(problems, *, config: SearchConfig):
    """[K] empty trees (traced once per signature: tests wrap it in chex.assert_max_traces)."""
    return jax.vmap(partial(new_tree, config=config))(problems)


def _advance(problems, keys, trees, start, stop, c, *, config: SearchConfig, evaluate):
    """The step every solve calls, chunk after chunk (traced once per signature, like `_new_trees`)."""
    return batched_advance(problems, keys, trees, start, stop, c, config=config, evaluate=evaluate)


def compiled_search(config: SearchConfig, problems, keys, layout: Layout | None = None,
                    kernel: str = "fast") -> tuple[CompiledSearch, float]:
    """(the compiled search for these shapes, compile seconds; 0 when reused). With a multi-device
    `layout`, K is already padded to it (parallel/layout.py)."""
    layout = layout or choose_layout(problems.task.shape[0], 1)
    signature = (config, kernel, problems.task.shape, problems.profit.shape, layout)
    if signature in _EXECUTABLES:
        return _EXECUTABLES[signature], 0.0
    t0 = time.perf_counter()
    batch, whole = layout.batch_spec, PartitionSpec()
    evaluate = split_lanes(evaluator(config.rollout_policy, kernel), layout.lane_shards)

    # Module globals looked up at call time, so a test can wrap them (chex.assert_max_traces).
    new_trees = compile_traced("search-trees", shard(layout, partial(_new_trees, config=config), batch, batch), problems,
                               key=signature)
    scalar = jax.ShapeDtypeStruct((), jnp.int32)
    step = shard(layout, partial(_advance, config=config, evaluate=evaluate), (batch, batch, batch, whole, whole, whole), (batch, batch))
    advance_exe = compile_traced("search-advance", step, problems, keys, new_trees.out_info, scalar, scalar,
                                 jax.ShapeDtypeStruct((), jnp.float32), key=signature)
    _EXECUTABLES[signature] = CompiledSearch(new_trees, advance_exe, layout)
    return _EXECUTABLES[signature], time.perf_counter() - t0


def release_compiled() -> None:
    """Drop every compiled search of this process. Each executable holds its own mapped code
    sections; a long sweep over many shapes (jaxsat experiment) releases them per set so the
    process stays under the kernel's map limit (vm.max_map_count)."""
    _EXECUTABLES.clear()
    jax.clear_caches()
    gc.collect()
