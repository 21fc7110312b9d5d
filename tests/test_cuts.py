"""The time cuts of the bound (jaxsat/bound/cuts.py): every feasible sequence keeps them, and they
bind where the knapsack alone would fill an orbit past its time."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from jaxsat.bound import lagrangian_bounds
from jaxsat.bound.cuts import least_setups, time_cuts
from jaxsat.bound.lagrange import window_order
from jaxsat.instance import Instance, Orbit

from reference import orbit_sequence_feasible, random_tiny_instance


def _feasible_orders(o: Orbit):
    """Every feasible sequence of the orbit's windows, time budget only (budgets unlimited)."""
    free = dataclasses.replace(o, memory_capacity=1e9, energy_capacity=1e9)
    for r in range(1, o.num_windows + 1):
        for order in itertools.permutations(range(o.num_windows), r):
            if orbit_sequence_feasible(free, order):
                yield order


def test_every_feasible_sequence_keeps_every_cut():
    rng = np.random.default_rng(11)
    checked = tight = cut_off = 0
    for i in range(60):
        inst = random_tiny_instance(rng, f"c{i}", max_orbits=3, max_tasks=5)
        for o, order in zip(inst.orbits, window_order(inst)):
            if o.num_windows < 2:
                continue
            member, room = time_cuts(o, order, levels=2)
            position = np.empty(o.num_windows, int)
            position[order] = np.arange(o.num_windows)  # window -> its column in the cuts
            feasible = set()
            for seq in _feasible_orders(o):
                use = member[:, position[list(seq)]].sum(axis=1)
                assert np.all(use <= room + 1e-9), (i, seq, use, room)
                tight += bool(np.any(use >= 0.8 * room))
                feasible.add(frozenset(seq))
                checked += 1
            # and the cuts are not vacuous: some subset no order makes feasible breaks one
            for r in range(2, o.num_windows + 1):
                for subset in itertools.combinations(range(o.num_windows), r):
                    if frozenset(subset) not in feasible:
                        cut_off += bool(np.any(member[:, position[list(subset)]].sum(axis=1) > room + 1e-9))
    assert checked > 500 and tight > 50 and cut_off > 20, (checked, tight, cut_off)


def test_least_setup_is_into_a_window_that_can_follow():
    # window 1 cannot follow window 0 (it must start before 0 ends): its cheap setup does not count
    o = Orbit(memory_capacity=100.0, memory_rate=1.0, energy_capacity=100.0, energy_rate=1.0,
              task=np.array([0, 1, 2]), start=np.array([0.0, 1.0, 20.0]), end=np.array([5.0, 3.0, 30.0]),
              duration=np.array([5.0, 2.0, 5.0]), latest_start=np.array([0.0, 1.0, 25.0]), p=np.full(3, 0.5),
              setup_time=np.array([[0.0, 1.0, 4.0], [3.0, 0.0, 6.0], [2.0, 2.0, 0.0]]), slew_energy=np.zeros((3, 3)))
    assert least_setups(o, np.arange(3)).tolist() == [4.0, 6.0, 0.0]  # 2 can only be last


def _crowded(windows: int) -> Instance:
    """One agile orbit whose `windows` observations of 10 s all lie in one 12 s stretch: one fits."""
    w = windows
    setup = np.ones((w, w)) - np.eye(w)
    orbit = Orbit(memory_capacity=1e6, memory_rate=1.0, energy_capacity=1e6, energy_rate=1.0, task=np.arange(w),
                  start=np.zeros(w), end=np.full(w, 11.0), duration=np.full(w, 10.0), latest_start=np.ones(w),
                  p=np.full(w, 0.9), setup_time=setup, slew_energy=np.zeros((w, w)))
    return Instance(name="crowded", profit=np.ones(w), orbits=(orbit,))


def test_the_cut_bounds_an_orbit_by_its_time():
    # Without a time budget the orbit term takes all four windows (bound 3.6); the whole-orbit cut
    # (tau = 11 s, room 12 s) leaves room for 12 / 11 of one: the optimum is 0.9.
    inst = _crowded(4)
    bound = lagrangian_bounds([inst], [0.9], iterations=300)[0].bound
    assert 0.9 - 1e-9 <= bound <= 0.9 * 12 / 11 + 0.02, bound
