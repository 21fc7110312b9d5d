"""The timed orbit term (jaxsat/bound/timed.py): equal to a plain DP over (state, window before)
written from the relaxation's definition, never below any feasible sequence of the orbit (brute
force), and its read-back path worth what the DP says."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.bound.lagrange import window_order
from jaxsat.bound.timed import min_gap, orbit_gaps, orbit_grid, pad_grids, timed_path
from jaxsat.numerics import TIME_TOL

from reference import random_tiny_instance

STEP = 1.0


def _orbits(count: int, seed: int):
    """Random tiny orbits (fixed and agile windows) in the DP's window order, each with its block."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        inst = random_tiny_instance(rng, "t", max_orbits=3, max_tasks=5)
        for o, order in zip(inst.orbits, window_order(inst)):
            if o.num_windows >= 2 and min_gap(o, order, STEP) is not None:
                out.append((o, order))
    return out[:count]


def _plain_dp(o, order, prize, nu, far) -> float:
    """The relaxation by its definition: a path of states (window, grid point g = ceil(s / step));
    a step u -> v is near (g_v - g_u >= gap_uv, costs nu * slew_uv, and the window before u is not
    v) or far (g_v - g_u >= far_v, costs nu * min_u slew_uv; far_v = max_u gap_uv, or less where
    the near predecessors are capped: `far`, checked by the caller); never the same window twice
    in a row. f[state][window before] by plain loops over earlier states."""
    w = len(order)
    start = o.start[order] - o.origin
    latest = o.latest_start[order] - o.origin
    first = np.ceil((start - TIME_TOL) / STEP).astype(int)
    last = np.ceil((latest + TIME_TOL) / STEP).astype(int)
    need = o.duration[order][:, None] + o.setup_time[np.ix_(order, order)]
    gap = np.floor((need - 2 * TIME_TOL) / STEP).astype(int)
    slew = o.slew_energy[np.ix_(order, order)]
    off = ~np.eye(w, dtype=bool)
    low = np.where(off, slew, np.inf).min(axis=0)
    states = sorted((g, v) for v in range(w) for g in range(first[v], last[v] + 1))
    f: dict = {}
    best = 0.0
    for g, v in states:
        here = {-1: prize[v]}
        for (g2, u), paths in f.items():
            if u == v or g2 >= g:
                continue
            for before, value in paths.items():
                if g - g2 >= gap[u, v] and before != v:
                    here[u] = max(here.get(u, -np.inf), value + prize[v] - nu * slew[u, v])
                if g - g2 >= far[v]:
                    here[u] = max(here.get(u, -np.inf), value + prize[v] - nu * low[v])
        f[(g, v)] = here
        best = max(best, max(here.values()))
    return best


def _best_sequence(o, order, prize, nu) -> float:
    """The best feasible sequence of the orbit's windows (checker arithmetic, earliest starts):
    the prize of its windows less nu * its slew energy."""
    w = len(order)
    best = 0.0
    for r in range(1, w + 1):
        for seq in itertools.permutations(range(w), r):
            idx = [order[i] for i in seq]
            t, ok = -np.inf, True
            for a, j in enumerate(idx):
                ready = o.start[j] if a == 0 else max(o.start[j], t + o.duration[idx[a - 1]] + o.setup_time[idx[a - 1], j])
                if ready > o.latest_start[j] + TIME_TOL:
                    ok = False
                    break
                t = ready
            if ok:
                value = sum(prize[i] for i in seq) - nu * sum(o.slew_energy[a, b] for a, b in zip(idx, idx[1:]))
                best = max(best, value)
    return best


@pytest.fixture(scope="module", params=[None, 1], ids=["near-cap-default", "near-cap-1"])
def cases(request):
    """(orbit, order, [W] prizes, nu, the kernel's (value, visits, slew), far_v per window) for 40
    tiny orbits, all in one vmapped call (one padded grid per orbit, each with its own block); with
    the default cap (which these orbits never reach: far_v = max_u gap_uv) and with at most one near
    predecessor per window (the rest through the far summary, at lower far_v)."""
    rng = np.random.default_rng(7)
    orbits = _orbits(40, 3)
    w_pad = 8
    out = []
    grids, prizes, nus, fars, lowered = [], [], [], [], 0
    for o, order in orbits:
        block = min_gap(o, order, STEP)
        _, _, gap, near, far = orbit_gaps(o, order, STEP, request.param)
        max_gap = np.where(np.eye(len(order), dtype=bool), 0, gap).max(axis=0)
        assert np.all(far <= max_gap) and (request.param is not None or np.all(far == max_gap))
        assert request.param is None or np.all(near.sum(axis=0) <= request.param)
        lowered += int(np.sum(far < max_gap))
        fars.append(far)
        grids.append(orbit_grid(o, order, STEP, w_pad, 1, request.param))  # block 1 here: one shape for the batch
        prize = np.full(w_pad, -np.inf)
        prize[: len(order)] = rng.uniform(-2, 6, len(order))
        prizes.append(prize)
        nus.append(rng.uniform(0, 1))
        assert block >= 1
    assert (request.param is None) == (lowered == 0)  # a cap of 1 lowers some far_v here
    grid = pad_grids(grids)
    with jax.enable_x64(True):
        value, visits, slew = jax.jit(jax.vmap(timed_path))(jnp.asarray(np.stack(prizes)), jax.tree.map(jnp.asarray, grid),
                                                            jnp.asarray(nus))
        value, visits, slew = np.asarray(value), np.asarray(visits), np.asarray(slew)
    for r, (o, order) in enumerate(orbits):
        out.append((o, order, prizes[r][: len(order)], nus[r], (value[r], visits[r][: len(order)], slew[r]), fars[r]))
    return out


def test_timed_path_equals_the_plain_dp(cases):
    for o, order, prize, nu, (value, _, _), far in cases:
        assert value == pytest.approx(_plain_dp(o, order, prize, nu, far), abs=1e-9)


def test_timed_path_is_never_below_a_feasible_sequence(cases):
    tighter = 0
    for o, order, prize, nu, (value, _, _), _ in cases:
        best = _best_sequence(o, order, prize, nu)
        assert value >= best - 1e-9
        tighter += value <= best + 1e-9
    assert tighter >= len(cases) // 4  # and often exact on orbits this small


def test_read_back_path_is_worth_the_value(cases):
    for _, _, prize, nu, (value, visits, slew), _ in cases:
        assert float(np.dot(visits, prize) - nu * slew) == pytest.approx(value, abs=1e-9)
        assert np.all(visits >= 0) and np.all(visits == np.round(visits))


@pytest.mark.parametrize("cap", [None, 1])
def test_every_step_a_window_may_take_stays_allowed_under_the_cap(cap):
    """What keeps the relaxation valid with capped near lists: for every pair u -> v that is not
    near, each pair of their states a feasible step may join (g_v - g_u >= gap_uv) is also a far
    step (g_v - g_u >= far_v); and the cap holds."""
    lowered = 0
    for o, order in _orbits(60, 13):
        first, last, gap, near, far = orbit_gaps(o, order, STEP, cap)
        w = len(order)
        assert cap is None or np.all(near.sum(axis=0) <= cap)
        for u, v in itertools.permutations(range(w), 2):
            if near[u, v]:
                continue
            diffs = np.arange(first[v], last[v] + 1)[:, None] - np.arange(first[u], last[u] + 1)[None, :]
            assert not np.any((diffs >= gap[u, v]) & (diffs < far[v])), (u, v)
        lowered += int(np.sum(far < np.where(np.eye(w, dtype=bool), 0, gap).max(axis=0)))
    assert (cap is None) == (lowered == 0)


def test_blocks_and_sub_blocks_give_the_same_values():
    """A sweep in blocks of the smallest gap (the batch's block) equals a sweep point by point, and
    so does one whose blocks' windows are cut into sub-blocks of one (swept one after
    another); the read-back path of a cut sweep is worth its value."""
    rng = np.random.default_rng(11)
    orbits = _orbits(12, 5)
    w_pad = 8
    block = min(min_gap(o, order, STEP) for o, order in orbits)
    assert block >= 2  # (else this compares a sweep with itself)
    prize = np.full((len(orbits), w_pad), -np.inf)
    for r, (_, order) in enumerate(orbits):
        prize[r, : len(order)] = rng.uniform(-2, 6, len(order))
    nu = rng.uniform(0, 1, len(orbits))
    values = []
    with jax.enable_x64(True):
        for b, per in ((1, None), (block, None), (block, 1), (1, 1)):
            grids = [orbit_grid(o, order, STEP, w_pad, b, per=per) for o, order in orbits]
            if per is not None:  # (else this compares a sweep with itself)
                assert any(len(np.unique(g.sub_block)) < len(g.sub_block) for g in grids)
            grid = jax.tree.map(jnp.asarray, pad_grids(grids))
            value, visits, slew = (np.asarray(x) for x in jax.jit(jax.vmap(timed_path))(jnp.asarray(prize), grid, jnp.asarray(nu)))
            values.append(value)
            np.testing.assert_allclose(np.sum(visits * np.where(np.isfinite(prize), prize, 0.0), axis=1) - nu * slew, value, atol=1e-9)
    for other in values[1:]:
        np.testing.assert_allclose(values[0], other, rtol=0, atol=1e-12)


def test_no_grid_where_a_step_is_shorter_than_the_grid():
    """An observation plus its setup shorter than a grid step has no valid gap: no timed term."""
    o, order = _orbits(1, 9)[0]
    d = float(np.min(o.duration[order][:, None] + o.setup_time[np.ix_(order, order)] + np.eye(len(order)) * 1e9))
    assert min_gap(o, order, STEP) == int(np.floor((d - 2 * TIME_TOL) / STEP))
    assert min_gap(o, order, d * 2) is None
