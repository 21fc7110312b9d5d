"""Time-indexed paths: the orbit term for agile windows, a relaxation that keeps the setups.

An agile window v may start anywhere in [start_v, latest_v], so no fixed order of the windows
holds and the start-order DP of `lagrange.longest_path` is not valid. Here a state is a window and
a start time on a grid of `step` seconds (orbit-local): a true start s maps to the grid point
g = ceil(s / step) (g * step in [s, s + step)). Two consecutive observations u -> v of a feasible
schedule (s_v >= s_u + d_u + setup_uv - TIME_TOL) then have

    g_v - g_u >= gap_uv := floor((d_u + setup_uv - 2 TIME_TOL) / step)

so every feasible sequence is a path through states with these gaps, and the best such path
bounds the orbit's best sequence. The relaxation gives away up to `step` seconds per transition and
admits paths that come back to a window, though not at once (v -> u -> v, the usual 2-cycle
elimination: each state keeps its best path and its best whose window before differs); a
window's setups, the orbit's main slack under the unsequenced term, are kept. Memory, energy and
the time cuts (cuts.py) are priced (mu, nu, xi) by the caller, not labelled.

A state (v, g) takes the best of: nothing before it; a *near* predecessor u, one whose states may
lie in (g - far_v, g - gap_uv], at the best state of u with g_u <= g - gap_uv (whose window before
is not v), less nu * slew_uv; or any state of another window with g_u <= g - far_v,
far_v = max_u gap_uv (or less, where it would leave more than NEAR_CAP near predecessors: the
windows beyond then follow v sooner than they can, still a relaxation), which may precede v
whatever its window (so one running summary over the grid covers every far predecessor), less
nu * min_u slew_uv (no more than the true slew: still a relaxation).

The DP sweeps the grid in blocks of B points, B <= every gap_uv, so a block's states depend on
earlier blocks only and are computed at once: [A, B, K] work per block (windows open in it,
points, near predecessors); 15-300 on a 2 s grid has 149 blocks of 3 points, A = 25, K = 24 per
orbit (47 uncapped). A block's windows do not depend on each other either, so a crowded block is
cut into sub-blocks of at most A windows (sub_block_size), swept one after another: the orbits are
swept side by side, and without the cut every iteration pays for the most crowded block of any
orbit (15-300: A at most 25, 10.5 on average). The sweep keeps values; the path is read back by
recomputing each of its steps with the same arithmetic.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import TIME_TOL

# Grid steps tried, finest first: the finest whose sweep work per instance (grid_work: the padded
# [A, B, K] of every block, summed over orbits) stays under GRID_WORK is used (under a time limit,
# lagrange.grid_step); none fitting (e.g. ONERA's 190 s windows), the batch keeps the unsequenced
# term. 3 s rather than 4 s at the coarse end: on 15-300 its smallest gap is 2 points (4 s: 1), so
# it sweeps in 150 blocks of 2 points, not 224 of 1, at 135 against 118 ms a step (before the
# sub-blocks), and bounds lower in every share measured (from 200 knapsack steps, 3 / 6 / 12 s:
# 4.05 / 3.56 / 2.89 % against 4.13 / 3.65 / 2.99 %).
GRID_STEPS = (0.25, 0.5, 1.0, 2.0, 3.0)
GRID_WORK = 8e6
# A grid step the user chooses (`jaxsat bound --grid-step`) may cost more, up to this: a finer
# grid gives away less per transition (15-300, 150 steps: 2 s grid ~3.6 %, 0.5 s 2.98 %; 4.7x the
# time per step).
MAX_GRID_WORK = 2e8


@chex.dataclass(frozen=True)
class OrbitGrid:
    """One orbit's time grid (NumPy, unbatched; windows in the caller's order, W padded windows
    with row W a dummy that is never a state). S: states per window, K: near predecessors per
    window, NB: blocks of B grid points, NS: sub-blocks (a block's open windows, at most A in each:
    a crowded block takes several, swept one after another), A: windows per sub-block."""

    first: np.ndarray  # [W + 1] int32, the window's first grid point (0 for padding)
    last: np.ndarray  # [W + 1] int32, its number of states - 1 (-1: not a window)
    near: np.ndarray  # [W + 1, K] int32, v's near predecessors u (W: padding)
    near_shift: np.ndarray  # [W + 1, K] int32, gap_uv + u's first grid point: v at g may follow u's states <= g - shift
    near_last: np.ndarray  # [W + 1, K] int32, u's last state (-1: padding)
    near_slew: np.ndarray  # [W + 1, K] float64, slew energy u -> v
    far_gap: np.ndarray  # [W + 1] int32, far_v = max_u gap_uv, or less (NEAR_CAP)
    far_slew: np.ndarray  # [W + 1] float64, min_u slew_uv
    active: np.ndarray  # [NS, A] int32, windows with a state in the sub-block's block of B grid points (W: padding)
    sub_block: np.ndarray  # [NS] int32, the block of each sub-block (non-decreasing; padding: 0)
    end: np.ndarray  # [] int32, the orbit's last grid point (its blocks' points - 1; 0 without windows)
    points: np.ndarray  # [NB * B] int32, 0.. (its length carries the grid's length NB * B)
    slots: np.ndarray  # [S] int32, 0..S-1 (its length carries S into a compiled function)
    block: np.ndarray  # [B] int32, 0..B-1 (so does its length: grid points per block)


# At most this many near predecessors per window: where more windows u lie within v's largest
# gap, far_v drops to the largest threshold that leaves NEAR_CAP of them (orbit_gaps), and every
# other window follows v through the far summary at g - far_v, some closer to v than they can be:
# still a relaxation. The sweep's [A, B, K] cells shrink with K (15-300 on the 4 s grid, K mean 24,
# max 48: from 200 knapsack steps, 60 timed steps 180 -> 118 ms a step at 24, the mean gap after
# 5 / 15 / 60 steps 4.68 / 4.02 / 3.23 -> 4.74 / 4.05 / 3.27 %; 32: 147 ms, same gaps; 16: 94 ms,
# 4.89 / 4.14 / 3.38 %).
NEAR_CAP = 24


def orbit_gaps(o, order: np.ndarray, step: float, cap: int | None = None) -> tuple[np.ndarray, ...] | None:
    """(first, last grid point per window, gap [u, v], near [u, v], far [v]) of an orbit (windows
    in `order`) on a `step` grid, at most `cap` (default NEAR_CAP) near predecessors per window, or
    None if some gap u -> v is < 1 (an observation and its setup shorter than a grid step)."""
    cap = NEAR_CAP if cap is None else cap
    w = len(order)
    start = o.start[order] - o.origin
    latest = o.latest_start[order] - o.origin
    first = np.ceil((start - TIME_TOL) / step).astype(np.int64)
    last = np.ceil((latest + TIME_TOL) / step).astype(np.int64)
    need = o.duration[order][:, None] + o.setup_time[np.ix_(order, order)]  # [u, v]
    gap = np.floor((need - 2 * TIME_TOL) / step).astype(np.int64)
    off = ~np.eye(w, dtype=bool)
    if w > 1 and gap[off].min() < 1:
        return None
    far = np.maximum(1, np.where(off, gap, 0).max(axis=0)) if w > 1 else np.ones(w, np.int64)
    # u may step into v at all where first_u <= last_v - gap_uv; then it is near v at a far_v = f
    # where one of its states may lie in (g_v - f, g_v - gap_uv] for one of v's g_v, i.e. where
    # f > t_uv = max(gap_uv, first_v - last_u). Every other step u -> v has g_v - g_u >= f.
    reach = (first[:, None] <= last[None, :] - gap) & off
    t = np.where(reach, np.maximum(gap, first[None, :] - last[:, None]), np.iinfo(np.int64).max)
    if w > cap:  # the largest far_v leaving at most `cap` near: the (cap + 1)-th smallest t_uv
        far = np.maximum(1, np.minimum(far, np.partition(t, cap, axis=0)[cap]))
    near = t < far[None, :]
    return first, last, gap, near, far


MAX_BLOCK = 64  # grid points per block of the sweep, at most


def smallest_gap(gaps: tuple[np.ndarray, ...]) -> int:
    """The smallest gap_uv of an orbit_gaps result, at most MAX_BLOCK (fewer than two windows:
    MAX_BLOCK)."""
    gap = gaps[2]
    w = gap.shape[0]
    return MAX_BLOCK if w < 2 else int(min(MAX_BLOCK, gap[~np.eye(w, dtype=bool)].min()))


def min_gap(o, order: np.ndarray, step: float) -> int | None:
    """The smallest gap_uv of the orbit on a `step` grid (None: < 1; MAX_BLOCK: fewer than two windows)."""
    gaps = orbit_gaps(o, order, step)
    return None if gaps is None else smallest_gap(gaps)


def _opened(first: np.ndarray, last: np.ndarray, block: int) -> list[np.ndarray]:
    """Per block of `block` grid points, the windows with a state in it."""
    starts = np.arange(int(last.max()) // block + 1)[:, None] * block
    meets = (first[None, :] <= starts + block - 1) & (last[None, :] >= starts)  # [blocks, windows]
    return np.split(np.nonzero(meets)[1], np.cumsum(meets.sum(axis=1))[:-1])


def grid_work(gaps: tuple[np.ndarray, ...], block: int) -> float:
    """The sweep's work for an orbit (its orbit_gaps), block x open windows x near predecessors
    summed over its blocks (the padded [A, B, K] arrays of one block, as timed_path sees them)."""
    first, last, _, near, _ = gaps
    if len(first) == 0:
        return 0.0
    opened = _opened(first, last, block)
    return float(len(opened) * block * max(len(x) for x in opened) * max(1, int(near.sum(axis=0).max())))


def overlap_work(o, step: float) -> float:
    """A cheap floor under an orbit's sweep work (O(W log W), no gaps): over windows, (states on a
    `step` grid) x (windows whose start range meets its) / 2."""
    if o.num_windows == 0:
        return 0.0
    first, last = np.sort(o.start), np.sort(o.latest_start)
    meets = np.searchsorted(first, o.latest_start, side="right") - np.searchsorted(last, o.start, side="left")
    return float(np.sum(((o.latest_start - o.start) / step + 1) * meets) / 2)


def sub_blocks(opened: list[np.ndarray], per: int) -> list[tuple[int, np.ndarray]]:
    """(block, windows) of each sub-block: every block's open windows cut into runs of at most
    `per` (a block without windows still gets one: it carries the running summary forward)."""
    return [(bl, vs[i : i + per]) for bl, vs in enumerate(opened) for i in range(0, max(1, len(vs)), per)]


# A sweep iteration's own cost, in cells of one orbit's [A, B, K] (15-300 on the 3 s grid, 45
# orbits: 139 ms for 150 sub-blocks of 25 x 2 x 24 cells, 116 ms for 171 of 16 x 2 x 24 ->
# ~0.24 ms an iteration and 5.8e-4 ms a cell: ~400 cells).
ITERATION_CELLS = 400


def sub_block_size(gaps: list[tuple[np.ndarray, ...]], block: int) -> int:
    """The windows per sub-block that make a batch's sweep cheapest: the most sub-blocks of any
    orbit (the orbits are swept side by side) times a sub-block's cells plus ITERATION_CELLS.
    `gaps`: orbit_gaps of the batch's orbits with windows."""
    sizes = [np.array([len(x) for x in _opened(g[0], g[1], block)]) for g in gaps if len(g[0])]  # open windows per block
    if not sizes:
        return 1
    k = max(1, max(int(g[3].sum(axis=0).max()) for g in gaps if len(g[0])))
    widest = int(max(n.max() for n in sizes))

    def cost(per: int) -> tuple[int, int]:
        rows = max(int(np.maximum(1, -(-n // per)).sum()) for n in sizes)  # len(sub_blocks(...)) of the fullest orbit
        return rows * (per * block * k + ITERATION_CELLS), -per

    return min(range(1, widest + 1), key=cost)


def orbit_grid(o, order: np.ndarray, step: float, w_pad: int, block: int, cap: int | None = None,
               per: int | None = None, gaps: tuple[np.ndarray, ...] | None = None) -> OrbitGrid:
    """The grid arrays of one orbit (windows in `order`) on a `step` grid swept in blocks of
    `block` points (<= every gap_uv), at most `cap` near predecessors per window (orbit_gaps;
    `gaps`: its result, if already at hand), `per` windows per sub-block (default: a block's open
    windows, one sub-block each), unpadded in K, NS, A, S and NB (pad_grids pads)."""
    w = len(order)
    first_all = np.zeros(w_pad + 1, np.int32)
    last_all = np.full(w_pad + 1, -1, np.int32)
    far_gap = np.full(w_pad + 1, np.iinfo(np.int32).max // 2, np.int32)  # no far predecessor
    far_slew = np.zeros(w_pad + 1)
    near_idx = np.full((w_pad + 1, 1), w_pad, np.int32)
    near_shift = np.zeros((w_pad + 1, 1), np.int32)
    near_last = np.full((w_pad + 1, 1), -1, np.int32)
    near_slew = np.zeros((w_pad + 1, 1))
    active, sub_block, end, points = np.full((1, 1), w_pad, np.int32), np.zeros(1, np.int32), 0, np.arange(block, dtype=np.int32)
    slots = np.arange(1, dtype=np.int32)
    if w > 0:
        first, last, gap, near, far = gaps if gaps is not None else orbit_gaps(o, order, step, cap)
        slew = o.slew_energy[np.ix_(order, order)]
        k = max(1, int(near.sum(axis=0).max()))
        near_idx = np.full((w_pad + 1, k), w_pad, np.int32)
        near_shift = np.zeros((w_pad + 1, k), np.int32)
        near_last = np.full((w_pad + 1, k), -1, np.int32)
        near_slew = np.zeros((w_pad + 1, k))
        for v in range(w):
            us = np.flatnonzero(near[:, v])
            near_idx[v, : len(us)] = us
            near_shift[v, : len(us)] = gap[us, v] + first[us]
            near_last[v, : len(us)] = last[us] - first[us]
            near_slew[v, : len(us)] = slew[us, v]
        first_all[:w], last_all[:w] = first, last - first
        if w > 1:  # (a single window has no predecessor at all)
            far_gap[:w] = far
            far_slew[:w] = np.where(~np.eye(w, dtype=bool), slew, np.inf).min(axis=0)
        opened = _opened(first, last, block)
        rows = sub_blocks(opened, per or max(1, max(len(x) for x in opened)))
        active = np.full((len(rows), max(1, max(len(x) for _, x in rows))), w_pad, np.int32)
        for r, (_, vs) in enumerate(rows):
            active[r, : len(vs)] = vs
        sub_block = np.array([bl for bl, _ in rows], np.int32)
        end, points = len(opened) * block - 1, np.arange(len(opened) * block, dtype=np.int32)
        slots = np.arange(int((last - first).max()) + 1, dtype=np.int32)
    return OrbitGrid(first=first_all, last=last_all, near=near_idx, near_shift=near_shift, near_last=near_last, near_slew=near_slew,
                     far_gap=far_gap, far_slew=far_slew, active=active, sub_block=sub_block, end=np.asarray(end, np.int32),
                     points=points, slots=slots, block=np.arange(block, dtype=np.int32))


def empty_grid(w_pad: int) -> OrbitGrid:
    """The grid of an orbit without windows (also the placeholder where no orbit needs one)."""
    return orbit_grid(None, np.zeros(0, int), 1.0, w_pad, 1)


def pad_grids(grids: list[OrbitGrid], k: int = 1, ns: int = 1, a: int = 1, states: int = 1, block: int = 1,
              length: int = 1) -> OrbitGrid:
    """Stack orbit grids into [M, ...] arrays, padding K, NS, A, S and NB * B (at least the given
    sizes) with dummies (a padding sub-block has no window: it changes nothing). Every grid with a
    state has the batch's block length B; one without (empty_grid) takes it too."""
    k = max(k, max(g.near.shape[1] for g in grids))
    ns = max(ns, max(g.active.shape[0] for g in grids))
    length = max(length, max(g.points.shape[0] for g in grids))
    a = max(a, max(g.active.shape[1] for g in grids))
    states = max(states, max(g.slots.shape[0] for g in grids))
    block = max(block, max(g.block.shape[0] for g in grids))
    assert all(g.block.shape[0] == block for g in grids if np.any(g.last >= 0)), "one block length per batch"
    dummy = grids[0].first.shape[0] - 1

    def pad(x, shape, fill):
        out = np.full(shape, fill, x.dtype)
        out[tuple(slice(0, n) for n in x.shape)] = x
        return out

    return OrbitGrid(
        first=np.stack([g.first for g in grids]), last=np.stack([g.last for g in grids]),
        near=np.stack([pad(g.near, (dummy + 1, k), dummy) for g in grids]),
        near_shift=np.stack([pad(g.near_shift, (dummy + 1, k), 0) for g in grids]),
        near_last=np.stack([pad(g.near_last, (dummy + 1, k), -1) for g in grids]),
        near_slew=np.stack([pad(g.near_slew, (dummy + 1, k), 0.0) for g in grids]),
        far_gap=np.stack([g.far_gap for g in grids]), far_slew=np.stack([g.far_slew for g in grids]),
        active=np.stack([pad(g.active, (ns, a), dummy) for g in grids]),
        sub_block=np.stack([pad(g.sub_block, (ns,), 0) for g in grids]), end=np.stack([g.end for g in grids]),
        points=np.stack([np.arange(length, dtype=np.int32)] * len(grids)),
        slots=np.stack([np.arange(states, dtype=np.int32)] * len(grids)),
        block=np.stack([np.arange(block, dtype=np.int32)] * len(grids)))


def grid_sizes(grid: OrbitGrid) -> tuple[int, int, int, int, int, int]:
    """(K, NS, A, S, B, NB * B) of a grid, for padding a batch to one shape."""
    return (grid.near.shape[-1], grid.active.shape[-2], grid.active.shape[-1], grid.slots.shape[-1], grid.block.shape[-1],
            grid.points.shape[-1])


def _top2(x, y):
    """Merge two summaries (best, its key, its id, second, its id), second = the best whose key
    differs from best's: associative, so prefixes come from lax.associative_scan."""
    xb, xk, xa, xs, xsa = x
    yb, yk, ya, ys, ysa = y
    take = yb > xb
    b, k, a = jnp.where(take, yb, xb), jnp.where(take, yk, xk), jnp.where(take, ya, xa)
    x_other, x_at = jnp.where(xk != k, xb, xs), jnp.where(xk != k, xa, xsa)
    y_other, y_at = jnp.where(yk != k, yb, ys), jnp.where(yk != k, ya, ysa)
    take2 = y_other > x_other
    return b, k, a, jnp.where(take2, y_other, x_other), jnp.where(take2, y_at, x_at)


def _running(start, xs, axis: int):
    """The running _top2 summaries of `xs` along `axis`, each merged with `start` (the summary
    before them): unrolled for a short block, else an associative scan."""
    n = xs[0].shape[axis]
    if n <= 8:
        out, acc = [], start
        for i in range(n):
            acc = _top2(acc, tuple(jnp.take(x, i, axis=axis) for x in xs))
            out.append(acc)
        return tuple(jnp.stack(parts, axis=axis) for parts in zip(*out))
    run = jax.lax.associative_scan(_top2, xs, axis=axis)
    return _top2(tuple(jnp.expand_dims(p, axis) for p in start), run)


def _choose(near, near_keys, far, far_key, start, exclude):
    """(value, key, which: 0 near / 1 far / 2 start, k: the near index) of the best step into a
    state among those whose predecessor window is not `exclude` (-3: none); start: 0 or -inf (a
    path may start here). Ties: start, then near. The sweep and the read-back both choose here."""
    near = jnp.where(near_keys != exclude[..., None], near, -jnp.inf)
    k = jnp.argmax(near, axis=-1)
    near_best = jnp.take_along_axis(near, k[..., None], axis=-1)[..., 0]
    near_key = jnp.take_along_axis(near_keys, k[..., None], axis=-1)[..., 0]
    far = jnp.where(far_key != exclude, far, -jnp.inf)
    start = jnp.where(exclude != -1, start, -jnp.inf)
    moved = jnp.maximum(near_best, far)
    which = jnp.where(start >= moved, 2, jnp.where(far > near_best, 1, 0))
    value = jnp.where(which == 2, start, moved)
    key = jnp.where(which == 2, -1, jnp.where(which == 1, far_key, near_key))
    return value, key, which, k


def timed_path(prize: chex.Array, grid: OrbitGrid, nu: chex.Array) -> tuple[chex.Array, chex.Array, chex.Array]:
    """(value, [W] visits per window, slew energy paid) of the best time-indexed path of one orbit
    without 2-cycles (v -> u -> v; module docstring); a path may be empty. prize: [W] (-inf for
    padding); nu: [] the energy price (a near step costs nu * slew_uv, a far one nu * min_u
    slew_uv). The sweep keeps values and the best predecessor windows; the path is read back
    afterwards by recomputing each of its steps (state ids v * S + j, S = the most grid points of
    one window)."""
    w = prize.shape[0]
    s, b = grid.slots.shape[0], grid.block.shape[0]
    t = grid.block  # [B] 0..B-1
    prize = jnp.concatenate([prize, jnp.full(1, -jnp.inf, prize.dtype)])
    length = grid.points.shape[0]
    near_slew = nu * grid.near_slew
    far_slew = nu * grid.far_slew
    neg = jnp.asarray(-jnp.inf, prize.dtype)

    def candidates(tables, by_time, v, g):
        """Near steps [..., B, K] (value, u, u's state index) and the far step [..., B] (value, key,
        state id) into windows v [...] at grid points g [..., B]; a near step from u takes u's
        best path up to the state the gap allows whose window before is not v (2-cycle), a far
        one the best path by g - far_v whose last window is not v. v's rows are read once."""
        values, _ = tables
        shift, last_u, u = grid.near_shift[v][..., None, :], grid.near_last[v][..., None, :], grid.near[v][..., None, :]
        q = g[..., None] - shift
        qc = jnp.clip(q, 0, jnp.maximum(last_u, 0))
        prefix = values[u, qc]  # [..., B, K, 3]: one gather of (best, second, best's window before)
        usable = jnp.where(prefix[..., 2] == v[..., None, None], prefix[..., 1], prefix[..., 0])
        near = jnp.where((q >= 0) & (last_u >= 0), usable - near_slew[v][..., None, :], -jnp.inf)
        t1, tk, t1at, t2, t2at = by_time
        h = g - grid.far_gap[v][..., None]
        hc = jnp.maximum(h, 0)
        self_ = tk[hc] == v[..., None]
        far = jnp.where(h >= 0, jnp.where(self_, t2[hc], t1[hc]) - far_slew[v][..., None], -jnp.inf)
        far_at = jnp.where(self_, t2at[hc], t1at[hc])
        far_key = jnp.where(far_at >= 0, far_at // s, -2)
        return near, jnp.broadcast_to(u, near.shape), qc, far, far_key, far_at

    def sweep(carry, sub):
        # Per state (u, j), the _top2 summary of u's first j + 1 states keyed by the window
        # before each on its best path (-1: it starts there): values[u, j] = (best, second,
        # best's window before, as a float: exact), states[u, j] = (the window before state j
        # itself, best's state, second's state).
        # by_time[h]: the summary of every state at or before grid point h keyed by its window.
        # A block's states depend on earlier blocks only (every gap >= the block length).
        tables, by_time = carry
        values, states = tables
        v = grid.active[sub]  # [A]
        blk = grid.sub_block[sub]
        g = blk * b + t  # [B]
        vb, gb = jnp.broadcast_to(v[:, None], (v.shape[0], b)), jnp.broadcast_to(g[None, :], (v.shape[0], b))
        j = gb - grid.first[vb]  # [A, B]
        real = (j >= 0) & (j <= grid.last[vb])
        near, u, _, far, far_key, _ = candidates(tables, by_time, v, jnp.broadcast_to(g, (v.shape[0], b)))
        # the best near step, its window and the best near step from another window (the near
        # windows of v are distinct), then the best and the best from another window overall
        pick = jnp.argmax(near, axis=-1)
        near_best = jnp.take_along_axis(near, pick[..., None], axis=-1)[..., 0]
        near_key = jnp.take_along_axis(u, pick[..., None], axis=-1)[..., 0]
        near_next = jnp.max(jnp.where(jnp.arange(near.shape[-1]) == pick[..., None], -jnp.inf, near), axis=-1)
        zero = jnp.zeros_like(far)
        c1, k1, which, _ = _choose(near_best[..., None], near_key[..., None], far, far_key, zero, jnp.full(far.shape, -3))
        near_other = jnp.where(near_key == k1, near_next, near_best)  # the best near step whose window is not k1
        c2 = jnp.maximum(near_other, jnp.where(far_key != k1, far, -jnp.inf))
        c2 = jnp.where(which == 2, c2, jnp.maximum(c2, 0.0))  # starting here is another window (-1) unless k1 is it
        v1 = jnp.where(real, prize[vb] + c1, -jnp.inf)
        v2 = jnp.where(real, prize[vb] + c2, -jnp.inf)
        k1 = jnp.where(real, k1, -2)
        # v's running summary: its state before the block, then along the block
        before = jnp.clip(j[:, 0] - 1, 0, s - 1)
        has = (j[:, 0] >= 1) & (j[:, 0] - 1 <= grid.last[v])
        pv, ps = values[v, before], states[v, before]
        prev = (jnp.where(has, pv[:, 0], -jnp.inf), jnp.where(has, pv[:, 2].astype(jnp.int32), -2), ps[:, 1],
                jnp.where(has, pv[:, 1], -jnp.inf), ps[:, 2])
        here = (v1, k1, j, v2, j)
        run = _running(prev, here, axis=1)
        col = jnp.where(real, j, s)  # out of range: the scatter drops it
        values = values.at[vb, col].set(jnp.stack([run[0], run[3], run[1].astype(prize.dtype)], axis=-1), mode="drop")
        states = states.at[vb, col].set(jnp.stack([k1, run[2], run[4]], axis=-1), mode="drop")
        tables = (values, states)
        # the summary of the block's states at each grid point, then running along the grid
        top = jnp.argmax(v1, axis=0)  # [B]
        top_value = v1[top, t]
        rest = jnp.where(jnp.arange(v.shape[0])[:, None] == top[None, :], -jnp.inf, v1)
        nxt = jnp.argmax(rest, axis=0)
        ids = vb * s + jnp.clip(j, 0, s - 1)
        point = (top_value, jnp.where(top_value > -jnp.inf, v[top], -2), ids[top, t], rest[nxt, t], ids[nxt, t])
        at = jnp.maximum(blk * b - 1, 0)
        earlier = tuple(x[at] for x in by_time)
        earlier = (jnp.where(blk > 0, earlier[0], neg), jnp.where(blk > 0, earlier[1], -2), earlier[2],
                   jnp.where(blk > 0, earlier[3], neg), earlier[4])
        run = _running(earlier, point, axis=0)
        # merged with what the block's earlier sub-blocks left there (nothing for its first)
        run = _top2(tuple(jax.lax.dynamic_slice(x, (blk * b,), (b,)) for x in by_time), run)
        by_time = tuple(jax.lax.dynamic_update_slice(x, r, (blk * b,)) for x, r in zip(by_time, run))
        return (tables, by_time), None

    tables = (jnp.broadcast_to(jnp.array([-jnp.inf, -jnp.inf, -2.0], prize.dtype), (w + 1, s, 3)),
              jnp.broadcast_to(jnp.array([-2, 0, 0], jnp.int32), (w + 1, s, 3)))
    by_time = (jnp.full(length, -jnp.inf, prize.dtype), jnp.full(length, -2, jnp.int32), jnp.full(length, -1, jnp.int32),
               jnp.full(length, -jnp.inf, prize.dtype), jnp.full(length, -1, jnp.int32))
    (tables, by_time), _ = jax.lax.scan(sweep, (tables, by_time), jnp.arange(grid.active.shape[0], dtype=jnp.int32))
    values, states = tables

    def back(carry):
        # The step into state (v, j) on label 1 (its best path) or 2 (its best whose window
        # before is not came[v, j]): recomputed by the sweep's own arithmetic and choice.
        node, label, visits, slew = carry
        v, j = node // s, node % s
        g = grid.first[v] + j
        near, u, qc, far, far_key, far_at = (x[0] for x in candidates(tables, by_time, v, g[None]))
        exclude = jnp.where(label == 2, states[v, j, 0], -3)
        value, _, which, k = _choose(near, u, far, far_key, jnp.zeros((), prize.dtype), exclude)
        uk, qk = u[k], qc[k]
        state = jnp.where(values[uk, qk, 2] == v, states[uk, qk, 2], states[uk, qk, 1])
        nxt = jnp.where(which == 0, uk * s + state, jnp.where(which == 1, far_at, -1))
        nxt_label = jnp.where((which == 0) & (states[uk, state, 0] == v), 2, 1).astype(jnp.int32)
        paid = jnp.where(which == 0, grid.near_slew[v, k], jnp.where(which == 1, grid.far_slew[v], 0.0))
        nxt = jnp.where(value > -jnp.inf, nxt, -1)
        return nxt, nxt_label, visits.at[v].add(1.0), slew + paid

    total, end = by_time[0][grid.end], by_time[2][grid.end]
    first = (jnp.where(total > 0.0, end, jnp.int32(-1)), jnp.int32(1), jnp.zeros(w + 1, prize.dtype), jnp.zeros((), prize.dtype))
    _, _, visits, slew = jax.lax.while_loop(lambda c: c[0] >= 0, back, first)
    return jnp.maximum(total, 0.0), visits[:w], slew
