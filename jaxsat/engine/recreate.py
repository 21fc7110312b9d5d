"""The compiled ruin-and-recreate pass of one bucket: jit (and shard_map over devices) around
`core.recreate`, vmapped over the bucket's instances.

One executable per (shapes, lanes, completion, orbits per move, layout, every-orbit acceptance,
reach, the two-orbit steps' interval), shared by every call in the process; the first and last step are runtime arguments, so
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
    """init(problems [Q], schedules [Q], tolerance) -> [Q * G] ImproveState, each start repeated for
    its G chains; steps(problems [Q], states [Q * G], keys [Q * G, 2], first, stop, horizon) ->
    states after steps first..stop-1 of a pass planned for `horizon` steps (the tolerance cools
    over it). Row q * G + g is chain g of problem q: the G chains of one instance read one copy of
    it (its [M, W, W] setup and slew matrices are most of a bucket's memory)."""

    init: Callable
    steps: Callable
    layout: Layout


_EXECUTABLES: dict = {}


def _init(problems, schedules, tolerance, *, chains: int = 1, orbit_walk: bool = False):
    states = jax.vmap(partial(init_improve, orbit_walk=orbit_walk), in_axes=(0, 0, None))(problems, schedules, tolerance)
    return jax.tree.map(lambda x: jnp.repeat(x, chains, axis=0), states)


def _steps(problems, states, keys, first, stop, horizon, *, lanes: int, evaluate, chains: int = 1, every_orbit: bool = False,
           span: int = LONG_SPAN, long_every: int = LONG_EVERY, orbit_walk: bool = False, pair_every: int = 0,
           pair_evaluate=None):
    """The step the improver calls, chunk after chunk (tests wrap it in chex.assert_max_traces):
    vmapped over the Q problems, and within each over its `chains` rows with the problem shared
    (under shard_map, Q and the rows are this device's share; rows stay problem-major)."""
    q = problems.task.shape[0]
    by_problem = jax.tree.map(lambda x: x.reshape(q, chains, *x.shape[1:]), (states, keys))

    def chains_of(p, s, k):
        return jax.vmap(lambda s1, k1: improve_steps(p, s1, k1, first, stop, horizon, lanes, evaluate, every_orbit, span,
                                                     long_every, orbit_walk, pair_every, pair_evaluate))(s, k)

    out = jax.vmap(chains_of)(problems, *by_problem)
    return jax.tree.map(lambda x: x.reshape(q * chains, *x.shape[2:]), out)


def compiled_recreate(problems, schedules, keys, lanes: int, completion: str, orbits_per_move: int,
                      layout: Layout, every_orbit: bool = False, reach: int = EVERY_WINDOW,
                      span: int = LONG_SPAN, long_every: int = LONG_EVERY, orbit_walk: bool = False,
                      chains: int = 1, pair_every: int = 0) -> tuple[CompiledRecreate, float]:
    """(the compiled pass for these shapes, compile seconds; 0 when reused). Q (problems,
    schedules) is already padded to `layout` (parallel/layout.py); `chains` rows per problem;
    every `pair_every`-th step two orbits per move (core.recreate.improve_steps; 0: never)."""
    signature = (problems.task.shape, problems.profit.shape, lanes, completion, orbits_per_move, layout, every_orbit, reach, span,
                 long_every, orbit_walk, chains, pair_every)
    if signature in _EXECUTABLES:
        return _EXECUTABLES[signature], 0.0
    t0 = time.perf_counter()
    batch, whole = layout.batch_spec, PartitionSpec()

    def lanes_of(problem, order, schedule, line, step_span, lane_keys):  # the step's span is traced: see improve_steps
        return candidates(problem, order, schedule, line, lane_keys, completion, orbits_per_move, reach, step_span)

    def pairs_of(problem, order, schedule, line, step_span, lane_keys):
        return candidates(problem, order, schedule, line, lane_keys, completion, 2, reach, step_span)

    evaluate = split_lanes(lanes_of, layout.lane_shards)
    pair_evaluate = split_lanes(pairs_of, layout.lane_shards) if pair_every else None
    tolerance = jax.ShapeDtypeStruct((), jnp.float32)
    init = compile_traced("recreate-init", shard(layout, partial(_init, chains=chains, orbit_walk=orbit_walk), (batch, batch, whole), batch),
                          problems, schedules, tolerance, key=signature)
    step = shard(layout, partial(_steps, lanes=lanes, evaluate=evaluate, chains=chains, every_orbit=every_orbit, span=span,
                         long_every=long_every, orbit_walk=orbit_walk, pair_every=pair_every, pair_evaluate=pair_evaluate),
                 (batch, batch, batch, whole, whole, whole), batch)
    scalar = jax.ShapeDtypeStruct((), jnp.int32)
    steps_exe = compile_traced("recreate-steps", step, problems, init.out_info, keys, scalar, scalar, scalar, key=signature)
    _EXECUTABLES[signature] = CompiledRecreate(init, steps_exe, layout)
    return _EXECUTABLES[signature], time.perf_counter() - t0
