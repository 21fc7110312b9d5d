"""The JAX env and rollouts against the plain reference: legal actions are exactly the feasible
appends, and every random rollout is a schedule the NumPy checker accepts with the same value."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.check import check_schedule
from jaxsat.core import env
from jaxsat.core.rollout import rollout
from jaxsat.problem import pad_instance
from jaxsat.schedule import decode_actions, realize, schedule_document

from reference import orbit_sequence_feasible

BUCKET = (8, 8, 8)  # every tiny instance fits; one compile for the whole module
legal_fn = jax.jit(env.legal_actions)
step_fn = jax.jit(env.step)


def _problem(inst):
    return jax.tree.map(jnp.asarray, pad_instance(inst, BUCKET))


def test_legal_actions_are_exactly_feasible_appends(tiny_instances):
    rng = np.random.default_rng(0)
    checked = 0
    for inst in tiny_instances[:8]:
        problem = _problem(inst)
        state = env.init(problem)
        seq: list[int] = []
        while not bool(state.done):
            k = int(state.orbit)
            orbit = inst.orbits[k]
            legal = np.asarray(legal_fn(problem, state))
            assert legal[BUCKET[1]]  # "end orbit" is always legal
            for j in range(BUCKET[1]):
                expect = j < orbit.num_windows and j not in seq and orbit_sequence_feasible(orbit, tuple(seq + [j]))
                assert legal[j] == expect, (inst.name, k, seq, j)
                checked += 1
            a = int(rng.choice(np.flatnonzero(legal)))
            if a == BUCKET[1]:
                seq = []
            else:
                seq.append(a)
            state = step_fn(problem, state, jnp.int32(a))
        assert int(state.orbit) == inst.num_orbits  # padded orbits are never entered
    assert checked > 100


def test_rollouts_are_checked_schedules(tiny_instances):
    length = env.max_episode_length(_problem(tiny_instances[0]))

    @jax.jit
    def traced(problem, key):
        return rollout(problem, env.init(problem), key, trace=jnp.full(length, -1, jnp.int32))

    for n, inst in enumerate(tiny_instances):
        problem = _problem(inst)
        for r in range(5):
            value, actions = traced(problem, jax.random.PRNGKey(100 * n + r))
            plan = realize(inst, decode_actions(inst, np.asarray(actions), BUCKET[1]))
            assert plan.repaired == 0
            report = check_schedule(inst, schedule_document(inst, plan, None, {}))
            assert report.feasible, report.violations
            assert report.value == pytest.approx(float(value), rel=1e-5, abs=1e-5)
