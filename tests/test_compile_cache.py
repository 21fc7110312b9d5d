"""The traced-program cache (`compile_cache.compile_traced`): a later process reads a step's
program instead of tracing it, gets the same answers, and never reads a program made for other
inputs."""

from __future__ import annotations

import dataclasses
import os
import pickle
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat import compile_cache
from jaxsat.compile_cache import TRACED_FOLDER, compile_traced, enable_compilation_cache
from jaxsat.engine import compiled as engine_compiled
from jaxsat.engine import recreate as engine_recreate
from jaxsat.engine.solver import Solver
from jaxsat.improve.recreate import recreate_pass
from jaxsat.problem import pad_instance

from conftest import SMALL
from reference import plain_greedy_windows


@pytest.fixture
def traced_cache(tmp_path):
    """The cache on, in a folder of this test; afterwards back to the run's folder, traced cache off
    (conftest: tests monkeypatch module constants, which no cache key can see)."""
    enable_compilation_cache(tmp_path, traced=True)
    yield tmp_path / TRACED_FOLDER
    enable_compilation_cache(Path(os.environ["JAXSAT_CACHE_DIR"]), traced=False)


def _counted(fn):
    """`fn` with a count of its traces (a call of the Python function is a trace under jit)."""
    calls = []

    def wrapped(*args, **kwargs):
        calls.append(1)
        return fn(*args, **kwargs)

    return wrapped, calls


def _scaled(problem, x):
    """A pytree in (a jaxsat dataclass), another out: the structures must survive the file."""
    return {"problem": problem.replace(profit=problem.profit * x), "total": jnp.sum(problem.profit) * x}


def test_a_traced_program_is_read_back_and_answers_as_the_function(traced_cache, tiny_instances):
    problem = jax.tree.map(jnp.asarray, pad_instance(tiny_instances[0], (8, 8, 8)))
    x = jnp.float32(1.5)
    fn, traces = _counted(_scaled)
    first = compile_traced("scaled", fn, problem, x, key=("a",))
    assert not first.from_cache and len(traces) == 1
    files = sorted(traced_cache.glob("scaled-*.jaxtrace"))
    assert len(files) == 1
    again = compile_traced("scaled", fn, problem, x, key=("a",))
    assert again.from_cache and len(traces) == 1  # read, not traced
    expected = jax.jit(_scaled)(problem, x)
    for exe in (first, again):
        jax.tree.map(np.testing.assert_array_equal, exe(problem, jnp.float32(1.5)), expected)
        assert jax.tree.structure(exe.out_info) == jax.tree.structure(expected)
    # Another key, or inputs of another shape: another program, traced and written beside it.
    assert not compile_traced("scaled", fn, problem, x, key=("b",)).from_cache and len(traces) == 2
    wider = jax.tree.map(jnp.asarray, pad_instance(tiny_instances[0], (8, 8, 9)))
    assert not compile_traced("scaled", fn, wider, x, key=("a",)).from_cache and len(traces) == 3
    assert len(list(traced_cache.glob("scaled-*.jaxtrace"))) == 3
    # A damaged file is traced again and written over, then read: bytes that are no pickle, and a
    # pickle whose program is cut short.
    files[0].write_bytes(b"not a program")
    assert not compile_traced("scaled", fn, problem, x, key=("a",)).from_cache and len(traces) == 4
    assert compile_traced("scaled", fn, problem, x, key=("a",)).from_cache and len(traces) == 4
    blob = pickle.loads(files[0].read_bytes())
    files[0].write_bytes(pickle.dumps({**blob, "program": blob["program"][: len(blob["program"]) // 2]}))
    assert not compile_traced("scaled", fn, problem, x, key=("a",)).from_cache and len(traces) == 5
    assert compile_traced("scaled", fn, problem, x, key=("a",)).from_cache and len(traces) == 5


def test_the_key_holds_the_sources_and_the_tracing_options(traced_cache, tiny_instances, monkeypatch):
    """An edited checkout (another digest of the jaxsat sources), or another setting of a JAX option
    that changes traces, never reads the old program."""
    problem = jax.tree.map(jnp.asarray, pad_instance(tiny_instances[0], (8, 8, 8)))
    fn, traces = _counted(_scaled)
    compile_traced("scaled", fn, problem, jnp.float32(2.0))
    monkeypatch.setattr(compile_cache, "_source_digest", "another checkout")
    assert not compile_traced("scaled", fn, problem, jnp.float32(2.0)).from_cache and len(traces) == 2
    # So do JAX's options that change a trace's random bits.
    with jax.threefry_partitionable(not jax.config.jax_threefry_partitionable):
        assert not compile_traced("scaled", fn, problem, jnp.float32(2.0)).from_cache and len(traces) == 3
    assert compile_traced("scaled", fn, problem, jnp.float32(2.0)).from_cache and len(traces) == 3


def test_off_it_traces_every_time_and_writes_nothing(tmp_path, tiny_instances):
    enable_compilation_cache(tmp_path, traced=False)
    try:
        problem = jax.tree.map(jnp.asarray, pad_instance(tiny_instances[0], (8, 8, 8)))
        fn, traces = _counted(_scaled)
        for _ in range(2):
            assert not compile_traced("scaled", fn, problem, jnp.float32(2.0)).from_cache
        assert len(traces) == 2 and not (tmp_path / TRACED_FOLDER).exists()
    finally:
        enable_compilation_cache(Path(os.environ["JAXSAT_CACHE_DIR"]), traced=False)


def test_the_solver_steps_read_back_give_the_same_schedules(traced_cache, tiny_instances, monkeypatch):
    """The recreate pass and the tree search at fixed budgets: traced here (cache off), traced and
    written (cold), and read back with no trace of either step (warm) give the same schedules."""
    instances = tiny_instances[:3]
    starts = [plain_greedy_windows(i) for i in instances]
    config = dataclasses.replace(SMALL, simulations=16, batch_rollouts=8)
    steps, steps_traces = _counted(engine_recreate._steps)
    advance, advance_traces = _counted(engine_compiled._advance)
    monkeypatch.setattr(engine_recreate, "_steps", steps)
    monkeypatch.setattr(engine_compiled, "_advance", advance)

    def run():
        engine_recreate._EXECUTABLES.clear()
        engine_compiled._EXECUTABLES.clear()
        passed = recreate_pass(instances, starts, lanes=8, steps=6, seed=3)
        searched = Solver(config, seed=4).solve(instances)
        return [r.windows for r in passed], [s.document["orbits"] for s in searched]

    enable_compilation_cache(traced_cache.parent, traced=False)
    plain = run()
    assert len(steps_traces) == 1 and len(advance_traces) == 1
    enable_compilation_cache(traced_cache.parent, traced=True)
    assert run() == plain and len(steps_traces) == 2 and len(advance_traces) == 2  # cold: traced, written
    assert run() == plain and len(steps_traces) == 2 and len(advance_traces) == 2  # warm: read back
    names = {p.name.rsplit("-", 1)[0] for p in traced_cache.glob("*.jaxtrace")}
    assert names == {"recreate-init", "recreate-steps", "search-trees", "search-advance"}
    engine_recreate._EXECUTABLES.clear()
    engine_compiled._EXECUTABLES.clear()
