"""The compiled ruin-and-recreate pass of one bucket: jit (and shard_map over devices) around
`core.recreate`, vmapped over the bucket's instances.

One executable per (shapes, lanes, completion, orbits per move, layout, every-orbit acceptance,
reach), shared by every call in the process; the first and last step are runtime arguments, so
one compile serves every chunk size, and a pass cut into chunks equals one long run (step i always
uses fold_in(key, i)).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
from jax.sharding import PartitionSpec

from ..compile_cache import compile_traced
from ..core.recreate import EVERY_WINDOW, LONG_EVERY, LONG_SPAN, candidates, improve_steps, init_improve
from ..parallel.layout import Layout, shard, split_lanes


@dataclass(frozen=True)
class CompiledRecreate:
    """init(problems, schedules) -> [K] ImproveState;
    steps(problems, states, keys, first, stop, horizon) -> states after steps first..stop-1 of a
    pass planned for `horizon` steps (the tolerance cools over it)."""

    init: Callable
    steps: Callable
    layout: Layout


_EXECUTABLES: dict = {}


def _init(problems, schedules, tolerance, *, orbit_walk: bool = False):
    return jax.vmap(partial(init_improve, orbit_walk=orbit_walk), in_axes=(0, 0, None))(problems, schedules, tolerance)


def _steps(problems, states, keys, first, stop, horizon, *, lanes: int, evaluate, every_orbit: bool = False,
           span: int = LONG_SPAN, long_every: int = LONG_EVERY, orbit_walk: bool = False):
    """The step the improver calls, chunk after chunk (tests wrap it in chex.assert_max_traces)."""
    return jax.vmap(lambda p, s, k: improve_steps(p, s, k, first, stop, horizon, lanes, evaluate, every_orbit, span, long_every,
                                                  orbit_walk))(problems, states, keys)


def compiled_recreate(problems, schedules, keys, lanes: int, completion: str, orbits_per_move: int,
                      layout: Layout, every_orbit: bool = False, reach: int = EVERY_WINDOW,
                      span: int = LONG_SPAN, long_every: int = LONG_EVERY, orbit_walk: bool = False) -> tuple[CompiledRecreate, float]:
    """(the compiled pass for these shapes, compile seconds; 0 when reused). K is already padded
    to `layout` (parallel/layout.py)."""
    signature = (problems.task.shape, problems.profit.shape, lanes, completion, orbits_per_move, layout, every_orbit, reach, span,
                 long_every, orbit_walk)
    if signature in _EXECUTABLES:
        return _EXECUTABLES[signature], 0.0
    t0 = time.perf_counter()
    batch, whole = layout.batch_spec, PartitionSpec()

    def lanes_of(problem, order, schedule, line, step_span, lane_keys):  # the step's span is traced: see improve_steps
        return candidates(problem, order, schedule, line, lane_keys, completion, orbits_per_move, reach, step_span)

    evaluate = split_lanes(lanes_of, layout.lane_shards)
    tolerance = jax.ShapeDtypeStruct((), jnp.float32)
    init = compile_traced("recreate-init", shard(layout, partial(_init, orbit_walk=orbit_walk), (batch, batch, whole), batch),
                          problems, schedules, tolerance, key=signature)
    step = shard(layout, partial(_steps, lanes=lanes, evaluate=evaluate, every_orbit=every_orbit, span=span,
                         long_every=long_every, orbit_walk=orbit_walk),
                 (batch, batch, batch, whole, whole, whole), batch)
    scalar = jax.ShapeDtypeStruct((), jnp.int32)
    steps_exe = compile_traced("recreate-steps", step, problems, init.out_info, keys, scalar, scalar, scalar, key=signature)
    _EXECUTABLES[signature] = CompiledRecreate(init, steps_exe, layout)
    return _EXECUTABLES[signature], time.perf_counter() - t0
