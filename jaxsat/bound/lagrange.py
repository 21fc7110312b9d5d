"""An upper bound on the expected profit of every schedule: Lagrangian decomposition by orbit.

Each window v gets a copy s_v owned by its task, and the copies are tied to the orbit's choice x_v
by a price lambda_v; each orbit's memory and energy budgets get prices mu_k, nu_k >= 0. For any
prices

    L = sum_i max_{S subset of task i's windows} [w_i (1 - prod_{v in S} (1 - p_v)) - sum_{v in S} lambda_v]
      + sum_k [mu_k M_k + nu_k E_k + max over orbit-k paths within its memory labels of
               sum_{v on the path} (lambda_v - mu_k m_v - nu_k e_v) - sum_{u -> v on the path} nu_k rho_uv]
                                                                                 (one DP per orbit)

is >= the value of every feasible schedule (weak duality: s = x satisfies every tie, and a feasible
schedule meets every relaxed budget). A price lambda_v is a window's marginal value given the
other orbits: the prices are worth keeping (e.g. as rollout bias). The task term is exact (every subset enumerated) for tasks
with at most EXACT_WINDOWS windows; for more, it is replaced by its continuous relaxation
max over x in [0,1]^R of w_i (1 - exp(-sum a_v x_v)) - sum lambda_v x_v with a_v = -ln(1 - p_v),
which is larger (the objective is concave in y = sum a x), solved in closed form by taking windows
in increasing lambda_v / a_v. The orbit problem is a longest path over the orbit's windows in start order, with
an edge u -> v where v can follow u (end of u + setup u->v <= start of v, in the checker's
arithmetic) and memory in the labels: each window's memory need is rounded down to a whole number
of L-ths of the orbit's capacity (L labels, 48 to 384 by the batch's size, up to 1536 where a time
limit's share pays for them: memory_labels; so every feasible schedule stays within the rounded
capacity) and the DP keeps the best path per memory used; memory is priced too (mu_k), which recovers part of what the rounding gives away. Where an orbit has agile windows (latest
start > start), or windows with equal starts that may follow each other, the visiting order is
not the start order. In a batch with a sequenced orbit such an orbit's term drops the sequencing
(any subset within the memory labels; still a relaxation, looser). A batch without one takes,
per orbit, the lower of that knapsack and time-indexed paths (timed.py: states are windows at
grid points of `grid_step` seconds, the setups kept, memory priced only, no 2-cycles), where the
grid fits GRID_WORK (15-300, 300 steps from the 10 s schedules: 6.35 -> 3.44 %); else the knapsack
alone (ONERA's 190 s windows). Unsequenced orbits also get time cuts (cuts.py): per stretch of
start times, the windows' durations plus least setups stay within its room, each cut priced (xi)
like memory; they are what keeps the knapsack from filling an orbit past its time (ONERA-500, 300
steps from greedy: 186.5 -> 182.9). Energy is priced (nu_k),
observation and slew energy alike: on a sequenced orbit the DP's edge u -> v costs nu_k rho_uv, the
slew of that very step; an unsequenced orbit drops the slew (slew >= 0, so every feasible schedule
meets the weaker budget). p = 1 is
capped at 1 - EPS and the bound raised by sum_i w_i EPS to stay valid; the budgets include the
checker's tolerance (numerics.py).

The prices start at the windows' marginal values in a given schedule (w_i p_v times the chance
that the task's other observations fail) and are lowered by projected subgradient steps (Polyak's
step toward a known schedule's value, halved when the bound has not fallen by MIN_GAIN of itself for PATIENCE steps); every iterate is a valid
bound, and the lowest is kept. The dual step is JAX in float64: every orbit and task of every
instance in one vmapped call, compiled once per shape.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np

from ..check import failure_product
from ..errors import FlagError
from ..instance import Instance
from ..numerics import TIME_TOL, budget_tolerance
from ..parallel.devices import resolve as resolve_devices
from ..parallel.layout import over_orbits, replicate
from .cuts import CUT_LEVELS, cut_count, time_cuts
from .timed import (
    GRID_STEPS,
    GRID_WORK,
    MAX_GRID_WORK,
    OrbitGrid,
    empty_grid,
    grid_sizes,
    grid_work,
    orbit_gaps,
    orbit_grid,
    overlap_work,
    pad_grids,
    smallest_gap,
    sub_block_size,
    timed_path,
)

EPS = 1e-12  # p is capped at 1 - EPS
PAD = 8
EXACT_WINDOWS = 10  # a task with at most this many windows gets its exact term (2^R subsets)
MEMORY_UNITS = 48  # memory labels per orbit at least: needs rounded down to 1/48 of the capacity
# More labels lose less to the rounding (9-40, 300 steps from the 10 s schedules: mean gap 1.08 %
# at 48 labels, 0.84 % at 192, 0.70 % at 384) and cost in proportion, so a batch gets as many as
# keep a sequenced step near LABEL_WORK cells (orbits x windows^2 x labels per instance: the 9-orbit
# sets get 384, 21-120 64, 42-120 48), up to MAX_MEMORY_UNITS. An unsequenced batch keeps 48: its
# slack is the sequencing it drops, not the rounding (15-300, 300 steps: 6.43 % at 48, 6.62 % at 384).
MAX_MEMORY_UNITS = 384
LABEL_WORK = 8e6
# Under a time limit a sequenced batch takes more labels where its share buys them: the most (a
# multiple of 16, up to MAX_SHARE_LABELS) whose `iterations` steps, estimated at
# ORDERED_CELL_SECONDS per cell (orbits x windows^2 x labels, measured on 2 cores: 9-40, ten files,
# 15 ms a step at 384 labels, 27 ms at 768), fill SHARE_FILL of the share, and never fewer than
# the size rule above gives. Labels beat steps there: 9-40 at 10 s per instance (a 10 s share for
# the ten files, from their 10 s schedules) is 0.485 / 0.457 / 0.415 / 0.408 % above the optima on
# average with 384 / 512 / 768 / 1280 labels (300, 300, 300, 240 steps), and 0.457 % with 600 steps
# at 384; at 2 s (a 2 s share) 384 labels and 120 steps give 0.568 %, 128 labels and 300 steps
# 0.706 %, 512 and 80 steps 0.788 %: hence the size rule as the floor.
MAX_SHARE_LABELS = 1536
ORDERED_CELL_SECONDS = 4.5e-10
SHARE_FILL = 0.7
# An unsequenced batch's knapsack (ONERA's orbit term, an agile batch's warm-up) buys little with
# its labels where memory is not what binds, and each label costs: ONERA-500, 300 steps from
# greedy, 48 / 16 / 8 / 4 / 1 labels bound 182.80 / 182.78 / 182.85 / 182.85 / 182.85 at 14.9 /
# 8.7 / - / 3.8 / 3.1 ms a step (ONERA-1000: 29.4 / 18.4 / - / 7.4 / 6.1 ms). So under a time limit it
# takes the most of KNAPSACK_LABELS whose labels' part of the planned steps, estimated at
# KNAPSACK_LABEL_SECONDS per window and label of the batch (the slope of those costs, 7-9 ns on 2
# cores, 15-300 too), stays within KNAPSACK_LABEL_SHARE of the share; small instances (where memory
# binds hard: the timed term's note in orbit_term) keep all 48. ONERA-500 at `--time-limit 10` (a 1 s
# share): 48 labels, 40 steps, gap 8.16 %; 4 labels, 190 steps, 4.00 %; at 30 s 48 labels, 220 steps,
# 3.58 %, 8 labels 610 steps, 3.56 % (bound 182.86 -> 182.70); docs/RESULTS.md "Fewer labels where
# the share is short".
KNAPSACK_LABELS = (48, 32, 16, 8, 4, 2, 1)
KNAPSACK_LABEL_SECONDS = 8e-9
KNAPSACK_LABEL_SHARE = 0.5
# Steps without a lower bound (by more than MIN_GAIN of it) before the step size halves. Without
# MIN_GAIN a step too large for a big instance kept finding tiny improvements and never halved
# (ONERA-1000, 300 steps from its 30 s schedule: 20.8 % gap). Measured from the 10 s / 30 s
# schedules, mean gap at 100 / 300 steps, (PATIENCE, MIN_GAIN) = (20, 0) -> (10, 1e-4):
# 9-40 0.88 / 0.55 % -> 0.75 / 0.58 %; 21-120 1.15 / 0.36 -> 1.15 / 0.28; 15-300 9.62 / 6.34 ->
# 6.53 / 6.34; ONERA-500 10.30 / 6.39 -> 10.30 / 6.39; ONERA-1000 21.38 / 20.77 -> 16.34 / 14.16.
# (20, 1e-3): faster still at 100 steps, worse at 300 on 21-120 (0.60 %).
PATIENCE = 10
MIN_GAIN = 1e-4
# A timed step costs much more than a knapsack step (15-300, 3 instances: 290 ms against 9 ms),
# so under a time limit an agile batch first takes up to WARM_STEPS knapsack steps (at most
# WARM_SHARE of the limit; they come on top of the `iterations` timed steps) and the timed steps
# go on from their prices in chunks of a TIMED_CHUNK-th of a chunk (one step), each started only
# where its measured cost still fits the share. Every iterate of either is a valid bound. With the
# time cuts the knapsack term converges later than it did: from the 10 s schedules of 15-300, in
# a 3 / 6 / 12 s share (10 / 20 / 40 s per instance), 100 warm-up steps give 5.42 / 4.70 / 4.25 %,
# 200 give 4.90 / 4.33 / 3.97 % (150: 4.93 % in 3 s; 50: 5.63 %); docs/RESULTS.md "Upper bounds".
WARM_STEPS = 200
WARM_SHARE = 0.5
TIMED_CHUNK = 10
# The timed phase runs only where TIMED_ROOM of its steps fit the share after the warm-up: one
# step from barely warmed prices did not pay (15-300 at 2 s per instance, 10 knapsack + 1 timed
# steps: 21 % gap; 20 knapsack steps alone 15.5 %; 30-40 knapsack + 2 timed 9-11 %, over the share).
TIMED_ROOM = 2
# A batch's own orbit term moves along d = g + MOMENTUM * d_before (a heavy ball: the direction
# carried from step to step and chunk to chunk). Timed: 15-300, after 100 knapsack steps, mean gap
# after 50 / 100 timed steps 5.38 / 4.30 % -> 4.43 / 3.96 % (0.7: 4.67 / 3.90; 0.85: 4.70 / 3.84).
# Knapsack (ONERA's), from the 30 s schedules, gap after 100 / 150 / 250-300 steps, 0 -> 0.5:
# ONERA-500 7.36 / 5.98 / 4.18 % -> 5.72 / 4.23 / 4.15 % (0.7: 4.78 / 4.29 / 4.13), ONERA-1000
# (patience 7, its share's) 12.54 / 8.77 / 8.73 -> 9.55 / 8.42 / 8.39, ONERA-250 2.98 / 2.07 (200) /
# 1.85 -> 2.45 / 1.85 / 1.84 (0.7: 2.14 / 2.05 / 2.05, it stalls); docs/RESULTS.md "A heavy ball for
# the knapsack". The sequenced DP keeps plain steps (21-120, 300 steps: 0.68 % either way), and so
# does an agile batch's knapsack warm-up (15-300, a 3 s share from the 10 s schedules: 3.48 % mean
# with plain steps, 3.79-4.12 % with 0.5; 15-500: 10.78 % against 12.10 %).
MOMENTUM = {"timed": 0.5, "knapsack": 0.5}
# After the warm-up the timed steps start from a half step and halve it after fewer stalled steps
# the fewer of them the share buys: the knapsack's prices are near the timed term's optimum, a full
# step from them rose the bound (15-300, from the 10 s schedules after 200 knapsack steps: 4.92 % ->
# 7.7 % after one step) and then gave nothing until the first halving, 10 steps on, and a 10 s
# solve's share buys 5-15 timed steps. Mean gap after 5 / 10 / 15 / 30 / 60 timed steps, 4 s grid:
# (theta 1, patience 10) 4.92 / 4.92 / 4.01 / 3.89 / 3.67 %; (0.5, 3) 4.68 / 4.18 / 4.02 / 3.76 /
# 3.23; after 50 / 100 / 200: (0.5, 3) 3.38 / 3.19 / 3.19 (it stalls), (0.5, 5) 3.68 / 2.91 / 2.87,
# (0.5, 10) 3.82 / 3.32 / 2.75, (1, 10) 3.75 / 3.00 / 2.77. So patience = the steps the share buys
# / PATIENCE_DIVISOR, within [MIN_PATIENCE, PATIENCE]. Without a warm-up (`jaxsat bound`, 300 cold
# timed steps) theta 1 and PATIENCE stay: 2.64 % against 2.75 % (patience 5) and 3.05 % (2).
# The same divisor serves every orbit term, each within its own PATIENCE_RANGE (budget_patience).
TIMED_THETA = 0.5
PATIENCE_DIVISOR = 20
MIN_PATIENCE = 3
# The orbit terms whose steps are split over the devices (over_orbits: the orbits M / D on each,
# the same bits as on one). Only the timed term's work is compute-bound enough to pay: ms per step,
# one device -> two (2 cores, medians): 15-300's three instances, timed 264 -> 142; the knapsack
# 6.6 -> 8.9 (15-300) and 11.1 -> 11.4 (ONERA-500): a scan of tiny steps, each paying the split's
# sync; the ordered DP 25.8 -> 24.1 (9-60's ten: bound by memory, the cores share it).
SPLIT_KERNELS = ("timed",)
# The step scale the descent starts from, by orbit term (1 where not named). The sequenced DP's
# steps start at 1.5: from the 10 s schedules, mean gap in a bound share of S seconds, theta 1 ->
# 1.5 (one run each): 9-40 (S = 2 / 10) 0.670 / 0.602 -> 0.657 / 0.584 %, 9-50 0.854 / 0.561 ->
# 0.848 / 0.524, 9-60 0.739 / 0.399 -> 0.681 / 0.381, 21-120 (0.6 / 3) 3.954 / 0.336 -> 1.778 /
# 0.241, 42-120 0.822 / 0.122 -> 0.751 / 0.080. Theta 2 was mixed (9-60: 0.811 / 0.364); a theta
# that grows by 1.05-1.1 after every improving step (up to 2) is tighter where the share buys
# 150-300 steps (42-120 in 3 s: 0.04 %) and looser where it buys 20-50 (42-120 in 0.6 s: 1.2-1.3
# %). The knapsack keeps 1 (ONERA-500 in 3 s: 3.97 % against 4.04 % at 1.5; 15-300's warm-up:
# 4.05 against 4.09 %).
START_THETA = {"ordered": 1.5}
# budget_patience's range (None: no upper end) by orbit term. The timed term's is MIN_PATIENCE
# to PATIENCE (above). The knapsack's and, under a time limit, the sequenced DP's have no upper
# end: with PATIENCE as the most, a long share shrank the step to nothing and the rest of the
# share changed nothing. ONERA-500's knapsack from greedy, aimed at 175.5: 182.849 at 220, 300,
# 450 and 600 steps; uncapped 182.797 / 182.760 / 182.689 at 300 / 450 / 600 (patience 15 / 22 /
# 30); at 300 steps ONERA-250 92.723 -> 92.717, ONERA-1000 324.242 -> 324.149; within 200 steps
# nothing changes. The sequenced DP keeps PATIENCE as its least (its tuning for shares of <= 200
# steps, _phases); 9-40 from its 10 s schedules in a 10 s share, ~670 steps: mean gap 0.521 %
# (patience 10: the same as after 300 steps) -> 0.474 % (docs/RESULTS.md "The bound uses its whole share").
PATIENCE_RANGE = {"timed": (MIN_PATIENCE, PATIENCE), "knapsack": (MIN_PATIENCE, None), "ordered": (PATIENCE, None)}
# Under a time limit the last phase runs on past its `iterations` while the bound's share lasts,
# up to RUN_ON times them: the share is the bound's whatever it does (the search has already
# stopped), and a bound that stopped at 300 steps left the rest of it idle (9-40 at 10 s per
# instance: 300 steps in 0.46 s of a 1 s share; ONERA-1000 at 120 s: 300 steps of a 12 s share).
RUN_ON = 10


def budget_patience(steps: float, kernel: str = "timed") -> int:
    """The stalled steps after which the step halves, for a phase of `kernel`'s steps that has
    about `steps` of them: a PATIENCE_DIVISOR-th of them, within PATIENCE_RANGE[kernel]."""
    low, high = PATIENCE_RANGE[kernel]
    return int(np.clip(steps // PATIENCE_DIVISOR, low, np.inf if high is None else high))


def share_step_patience(total: int, ran: int, left: float, cost: float, kernel: str = "timed") -> int:
    """budget_patience of a `kernel` phase that has run `ran` of its `total` steps and has `left`
    seconds at `cost` seconds a step."""
    return budget_patience(min(total, ran + max(left, 0.0) / max(cost, 1e-12)), kernel)


@chex.dataclass(frozen=True)
class DualProblem:
    """One instance for the dual. M, W, N: padded orbits, windows per orbit (start order), tasks;
    R: padded windows per task; NE, NR: the padded exact and relaxed task groups (task_groups);
    windows are numbered flat, k * W + j."""

    profit: chex.Array  # [N] float64, 0 for padding
    task_windows: chex.Array  # [N, R] int32, flat window of each of the task's slots (0 for padding)
    task_slots: chex.Array  # [N, R] bool, real slots
    exact_tasks: chex.Array  # [NE] int32, the tasks whose term is enumerated (at most EXACT_WINDOWS windows; 0 pads)
    exact_real: chex.Array  # [NE] bool, a real entry of exact_tasks
    relaxed_tasks: chex.Array  # [NR] int32, the others (their term relaxed, _relaxed_task; 0 pads)
    relaxed_real: chex.Array  # [NR] bool
    subsets: chex.Array  # [2^E, E] float64 0/1, every subset of E = min(R, EXACT_WINDOWS) slots
    a: chex.Array  # [M * W] float64, -ln(1 - p) per flat window
    log_miss: chex.Array  # [M * W] float64, ln(1 - p) (p capped at 1 - EPS)
    units: chex.Array  # [M, W] int32, memory need in labels (rounded down)
    memory: chex.Array  # [M, W] float64, memory need (priced by mu, beside the labels)
    memory_capacity: chex.Array  # [M] float64
    energy: chex.Array  # [M, W] float64, observation energy
    slew: chex.Array  # [M, W, W] float64, slew energy u -> v (start order; 0 on unsequenced orbits; [M, 1, 1]: no pairs)
    valid: chex.Array  # [M, W] bool
    follows: chex.Array  # [M, W, W] bool, follows[k, u, v]: v may be observed right after u (u before v in start
    # order); [M, 1, 1] placeholders where no orbit of the batch is sequenced (dual_problem's pairs)
    sequenced: chex.Array  # [M] bool, the orbit's term keeps the order (no agile window)
    grid: OrbitGrid  # [M, ...] the orbits' time grids (the timed kernel's; placeholders otherwise)
    energy_capacity: chex.Array  # [M] float64
    busy: chex.Array  # [M, Q, W] float64, window v's time in cut q: duration + least setup out of it (time_cuts; 0 outside)
    busy_capacity: chex.Array  # [M, Q] float64, the most time cut q's windows can take (0: no cut)
    slack: chex.Array  # [] float64, sum_i w_i EPS


def _round_up(x: int) -> int:
    return max(PAD, -(-x // PAD) * PAD)


def _windows_per_task(inst: Instance) -> np.ndarray:
    per_task = np.zeros(inst.num_tasks, int)
    for o in inst.orbits:
        np.add.at(per_task, o.task, 1)
    return per_task


def task_groups(instances: Sequence[Instance]) -> tuple[int, int]:
    """(NE, NR) padded: the most tasks of an instance whose term is enumerated (at most
    EXACT_WINDOWS windows) and the most whose term is relaxed. Each group's term runs on its own
    tasks only: ONERA-1000 has 188 of its 1000 tasks exact, and enumerating all 1000 took 40 % of a step."""
    counts = [(int(np.sum(per <= EXACT_WINDOWS)), int(np.sum(per > EXACT_WINDOWS))) for per in map(_windows_per_task, instances)]
    return _round_up(max(c[0] for c in counts)), _round_up(max(c[1] for c in counts))


def dual_shape(inst: Instance) -> tuple[int, int, int, int]:
    """(M, W, N, R) padded: orbits, windows per orbit, tasks, windows per task."""
    per_task = _windows_per_task(inst)
    r = int(per_task.max()) if inst.num_tasks else 1
    # Orbits are not padded beyond the batch's own count: a padding orbit costs a whole DP.
    return max(1, inst.num_orbits), _round_up(inst.max_windows), _round_up(inst.num_tasks), max(1, r)


def batch_shape(instances: Sequence[Instance], devices: int = 1) -> tuple[int, int, int, int]:
    """The dual_shape every instance of a batch fits (the largest of each dimension), its orbits
    padded to a multiple of `devices` (the orbit terms are split over them, over_orbits)."""
    m, w, n, r = (max(d) for d in zip(*(dual_shape(i) for i in instances)))
    return -(-m // devices) * devices, w, n, r


def memory_labels(shape: tuple[int, int, int, int], ordered: bool, batch: int = 1, share: float | None = None,
                  steps: int = 0) -> int:
    """The memory labels for a batch of `batch` instances of this padded shape (see LABEL_WORK), a
    multiple of 16; with the bound's `share` of a time limit (seconds) and its `steps`, as many
    more as those steps can pay for (MAX_SHARE_LABELS). An unsequenced batch keeps MEMORY_UNITS,
    or under a time limit the most of KNAPSACK_LABELS whose part of the steps fits
    KNAPSACK_LABEL_SHARE of the share (KNAPSACK_LABEL_SECONDS)."""
    m, w = shape[0], shape[1]
    if not ordered:
        if share is None or steps <= 0:
            return MEMORY_UNITS
        afford = KNAPSACK_LABEL_SHARE * share / (steps * KNAPSACK_LABEL_SECONDS * batch * m * w)  # labels + 1
        return next((labels for labels in KNAPSACK_LABELS if labels + 1 <= afford), KNAPSACK_LABELS[-1])
    fit = LABEL_WORK / (m * w * w)
    labels = int(min(MAX_MEMORY_UNITS, max(MEMORY_UNITS, fit // 16 * 16)))
    if share is not None and steps > 0:
        afford = SHARE_FILL * share / (steps * ORDERED_CELL_SECONDS * batch * m * w * w)
        labels = max(labels, int(min(MAX_SHARE_LABELS, afford // 16 * 16)))
    return labels


def window_order(inst: Instance) -> list[np.ndarray]:
    """Per orbit, its window indices in start order (the DP's order)."""
    return [np.lexsort((np.arange(o.num_windows), o.start)) for o in inst.orbits]


def _orbit_pairs(o, order: np.ndarray) -> tuple[np.ndarray, bool]:
    """([w, w] fits[u, v]: v may start right after u, in start order; agile: the orbit has no order
    to keep). A feasible sequence of fixed windows never goes back in start order (durations and
    setups >= 0), except among windows with equal starts that may follow each other (zero durations
    and setups): such an orbit, like one with agile windows (latest start > start), has no order
    to keep, and its term drops the sequencing (any subset in index order)."""
    start = o.start[order] - o.origin
    end = start + o.duration[order]
    setup = o.setup_time[np.ix_(order, order)]
    fits = end[:, None] + setup <= start[None, :] + TIME_TOL
    tie = np.isclose(start[:, None], start[None, :], rtol=0.0, atol=TIME_TOL) & ~np.eye(len(order), dtype=bool)
    return fits, bool(np.any(o.latest_start > o.start + TIME_TOL)) or bool(np.any(tie & (fits | fits.T)))


def any_sequenced(instances: Sequence[Instance]) -> bool:
    """Whether some orbit of `instances` keeps its order (the batch needs the full DP)."""
    return any(not _orbit_pairs(o, order)[1] for inst in instances for o, order in zip(inst.orbits, window_order(inst)))


def dual_problem(inst: Instance, shape: tuple[int, int, int, int] | None = None, labels: int = MEMORY_UNITS,
                 pairs: bool = True, grids: list[OrbitGrid] | None = None, grid_pad: tuple[int, ...] = (1, 1, 1, 1, 1),
                 cut_levels: int = CUT_LEVELS, groups: tuple[int, int] | None = None) -> DualProblem:
    """The instance's arrays for the dual (NumPy, float64), windows sorted by start in each orbit;
    memory needs in `labels`-ths of each orbit's capacity, rounded down. `pairs=False`: `follows`
    and `slew` are [M, 1, 1] placeholders, for a batch with no sequenced orbit (the knapsack
    kernel reads neither; on ONERA-1000 the pair arrays would take 450 MB). `grids`: the orbits'
    time grids (orbit_grids), padded to at least `grid_pad` (K, NB, A, S, B: grid_sizes); None: placeholders.
    `cut_levels`: the time cuts of each unsequenced orbit (cuts.time_cuts; sequenced orbits keep
    their order, which holds every such cut already, and get none). `groups`: (NE, NR) the
    exact and relaxed task groups are padded to (task_groups; default this instance's)."""
    m_pad, w_pad, n_pad, r_pad = shape or dual_shape(inst)
    p = np.zeros((m_pad, w_pad))
    units, energy = np.zeros((m_pad, w_pad), np.int32), np.zeros((m_pad, w_pad))
    memory = np.zeros((m_pad, w_pad))
    valid = np.zeros((m_pad, w_pad), bool)
    pair_shape = (m_pad, w_pad, w_pad) if pairs else (m_pad, 1, 1)  # the knapsack kernel reads neither
    follows = np.zeros(pair_shape, bool)
    slew = np.zeros(pair_shape)
    sequenced = np.ones(m_pad, bool)
    capacity = np.zeros((2, m_pad))
    busy, busy_capacity = np.zeros((m_pad, cut_count(cut_levels), w_pad)), np.zeros((m_pad, cut_count(cut_levels)))
    slots: list[list[int]] = [[] for _ in range(n_pad)]
    for k, (o, order) in enumerate(zip(inst.orbits, window_order(inst))):
        w = o.num_windows
        p[k, :w] = np.minimum(o.p[order], 1.0 - EPS)
        need = o.memory_rate * o.duration[order]
        memory[k, :w] = need
        if o.memory_capacity > 0:
            # floor, less a margin for the checker's budget tolerance: never more than the true share
            units[k, :w] = np.maximum(0, np.floor(need / o.memory_capacity * labels - 1e-6))
        else:
            units[k, :w] = np.where(need > 0, labels + 1, 0)  # no memory: only zero-need windows fit
        energy[k, :w] = o.energy_rate * o.duration[order]
        valid[k, :w] = True
        # the checker's tolerance included: a schedule it accepts may use that much more
        capacity[:, k] = (o.memory_capacity + budget_tolerance(o.memory_capacity),
                          o.energy_capacity + budget_tolerance(o.energy_capacity))
        for pos, j in enumerate(order):
            slots[int(o.task[j])].append(k * w_pad + pos)
        fits, agile = _orbit_pairs(o, order)
        sequenced[k] = not agile
        if agile:
            member, room = time_cuts(o, order, cut_levels)
            busy[k, : len(room), :w], busy_capacity[k, : len(room)] = member, room
        if pairs:
            later = np.triu(np.ones((w, w), bool), 1)
            follows[k, :w, :w] = later if agile else later & fits
            if not agile:
                slew[k, :w, :w] = o.slew_energy[np.ix_(order, order)]
    task_windows = np.zeros((n_pad, r_pad), np.int32)
    task_slots = np.zeros((n_pad, r_pad), bool)
    for i, flat in enumerate(slots):
        task_windows[i, : len(flat)] = flat
        task_slots[i, : len(flat)] = True
    exact = task_slots[: inst.num_tasks].sum(axis=1) <= EXACT_WINDOWS
    ne, nr = groups or task_groups([inst])
    exact_tasks, exact_real = np.zeros(ne, np.int32), np.zeros(ne, bool)
    relaxed_tasks, relaxed_real = np.zeros(nr, np.int32), np.zeros(nr, bool)
    for ids, real, chosen in ((exact_tasks, exact_real, exact), (relaxed_tasks, relaxed_real, ~exact)):
        picked = np.flatnonzero(chosen)
        ids[: len(picked)], real[: len(picked)] = picked, True
    e = min(r_pad, EXACT_WINDOWS)
    subsets = np.array(list(itertools.product((0.0, 1.0), repeat=e)))
    profit = np.zeros(n_pad)
    profit[: inst.num_tasks] = inst.profit
    grids = list(grids) if grids is not None else [empty_grid(w_pad)] * inst.num_orbits
    grid = pad_grids(grids + [empty_grid(w_pad)] * (m_pad - len(grids)), *grid_pad)
    flat_p = p.reshape(-1)
    return DualProblem(profit=profit, task_windows=task_windows, task_slots=task_slots, exact_tasks=exact_tasks,
                       exact_real=exact_real, relaxed_tasks=relaxed_tasks, relaxed_real=relaxed_real, subsets=subsets,
                       a=-np.log1p(-flat_p), log_miss=np.log1p(-flat_p), units=units, memory=memory, energy=energy,
                       slew=slew, valid=valid, follows=follows, sequenced=sequenced, grid=grid, memory_capacity=capacity[0], energy_capacity=capacity[1],
                       busy=busy, busy_capacity=busy_capacity,
                       slack=np.float64(float(inst.profit.sum()) * EPS))


def longest_path(prize: chex.Array, units: chex.Array, follows: chex.Array, cost: chex.Array | None = None,
                 ordered: bool = True, labels: int = MEMORY_UNITS) -> tuple[chex.Array, chex.Array, chex.Array]:
    """(value, [W] bool chosen, [W] int32 predecessor on the path or -1) of the best path over
    windows in start order using at most `labels` memory labels (static); a path may be empty.
    prize: [W] (-inf for padding), units: [W], follows: [W, W] (u -> v), cost: [W, W] taken off
    for each edge u -> v on the path (default none). best[v, c]: the best path ending at v using
    at most c labels. `ordered=False` (static) is for an orbit whose every earlier window may
    precede v at no cost (an unsequenced orbit: follows = strictly upper triangle, cost 0): the
    same values from a running max over the earlier rows (`_knapsack`), [C] work per window
    instead of [W, C]."""
    if not ordered:
        return _knapsack(prize, units, labels)
    w, cap = prize.shape[0], labels + 1
    levels = jnp.arange(cap, dtype=jnp.int32)
    # Rows by the later window, so each step reads one contiguous row (v's predecessors).
    # An edge that may not be taken costs +inf (best is never +inf, so best - cost is never NaN).
    cost_v = jnp.where(follows, 0.0 if cost is None else cost, jnp.inf).T

    def step(best, v):
        before = levels - units[v]  # labels left for the path before v
        fits = before >= 0
        # The best predecessor per label count, then shifted by v's labels: the shift is the same
        # for every predecessor, so the [W, C] work is one masked max and the gather is [C]. Only
        # values here: the path is read back afterwards, which costs [W] per window on it.
        top = jnp.max(best - cost_v[v][:, None], axis=0)
        came = jnp.where(fits, top[jnp.maximum(before, 0)], -jnp.inf)
        return best.at[v].set(jnp.where(fits, prize[v] + jnp.maximum(came, 0.0), -jnp.inf)), None

    best, _ = jax.lax.scan(step, jnp.full((w, cap), -jnp.inf, prize.dtype), jnp.arange(w, dtype=jnp.int32))
    end = jnp.argmax(best[:, -1]).astype(jnp.int32)  # at most every label: the last column
    value = jnp.maximum(best[end, -1], 0.0)

    def back(carry):
        # v's predecessor: the u whose path (with v's labels taken off) gave best[v, level], if it
        # was worth anything (a path whose best before v is <= 0 starts at v)
        node, level, chosen, before = carry
        left = level - units[node]
        came = best[:, jnp.maximum(left, 0)] - cost_v[node]
        u = jnp.argmax(came).astype(jnp.int32)
        u = jnp.where(came[u] > 0.0, u, jnp.int32(-1))
        return u, left, chosen.at[node].set(True), before.at[node].set(u)

    first = (jnp.where(best[end, -1] > 0.0, end, jnp.int32(-1)), jnp.int32(cap - 1), jnp.zeros(w, bool),
             jnp.full(w, -1, jnp.int32))
    _, _, chosen, before = jax.lax.while_loop(lambda c: c[0] >= 0, back, first)
    return value, chosen, before


def _knapsack(prize: chex.Array, units: chex.Array, labels: int) -> tuple[chex.Array, chex.Array, chex.Array]:
    """`longest_path(ordered=False)`: the best set of windows within `labels` memory labels, as a
    path in window order. The scan carries only top[c], the best path ending so far with at most
    c labels, and the window it ends at (the first of equals, as argmax); each window's
    predecessor per label count comes out as the scan's [W, C] output, so the read-back is a
    pointer chase. No [W, C] table of values is kept: writing its row per window was half the
    knapsack's time on ONERA-1000 (680 windows per orbit; 38 -> 18 ms for its 107 orbits, the
    dual step 34.8 -> 26.5 ms)."""
    w, cap = prize.shape[0], labels + 1
    levels = jnp.arange(cap, dtype=jnp.int32)

    def step(carry, v):
        top, top_at = carry
        before = levels - units[v]  # labels left for the path before v
        fits = before >= 0
        at = jnp.maximum(before, 0)
        came = jnp.where(fits, top[at], -jnp.inf)
        value = jnp.where(fits, prize[v] + jnp.maximum(came, 0.0), -jnp.inf)
        pred = jnp.where(fits & (came > 0.0), top_at[at], jnp.int32(-1))  # (a path worth <= 0 before v: v starts it)
        better = value > top
        return (jnp.where(better, value, top), jnp.where(better, v, top_at)), pred

    start = (jnp.full(cap, -jnp.inf, prize.dtype), jnp.full(cap, -1, jnp.int32))
    (top, top_at), pred = jax.lax.scan(step, start, jnp.arange(w, dtype=jnp.int32))

    def back(carry):
        node, level, chosen, before = carry
        u = pred[node, level]
        return u, level - units[node], chosen.at[node].set(True), before.at[node].set(u)

    first = (jnp.where(top[-1] > 0.0, top_at[-1], jnp.int32(-1)), jnp.int32(cap - 1), jnp.zeros(w, bool),
             jnp.full(w, -1, jnp.int32))
    _, _, chosen, before = jax.lax.while_loop(lambda c: c[0] >= 0, back, first)
    return jnp.maximum(top[-1], 0.0), chosen, before


def _exact_task(w, lam, log_miss, slots, subsets):
    """(value, [E] 0/1 choice) of max over subsets S of w (1 - prod_S (1 - p)) - sum_S lambda.
    `subsets`: every subset of the E slots in product order (the first slot slowest), so subset
    i * 2^E2 + j is the first E1 slots' subset i beside the last E2 slots' subset j: its chance of
    missing is the product of the halves', and 2^E1 + 2^E2 exponentials replace 2^E (ONERA-1000's
    exact tasks: 1024 -> 64 a task)."""
    e = subsets.shape[1]
    e1 = e - e // 2
    nb = 2 ** (e - e1)
    lam, log_miss, slots = lam[:e], log_miss[:e], slots[:e]
    halves = ((subsets[::nb, :e1], slice(0, e1)), (subsets[:nb, e1:], slice(e1, e)))
    (miss_a, cost_a, ok_a), (miss_b, cost_b, ok_b) = (
        (jnp.exp(h @ log_miss[at]), h @ lam[at], jnp.all((h == 0) | slots[at], axis=1)) for h, at in halves)  # no padded slot
    value = w * (1.0 - miss_a[:, None] * miss_b[None, :]) - (cost_a[:, None] + cost_b[None, :])
    value = jnp.where(ok_a[:, None] & ok_b[None, :], value, -jnp.inf).reshape(-1)
    best = jnp.argmax(value)
    return value[best], subsets[best]


def _relaxed_task(w, lam, a, slots):
    """(value, [R] fraction) of max over x in [0,1]^R of w (1 - exp(-a.x)) - lambda.x (an upper
    bound on the exact term): windows in increasing lambda / a, each taken while its marginal
    w e^-y a exceeds its price, the last one in part."""
    ratio = jnp.where(slots & (a > 0), lam / jnp.where(a > 0, a, 1.0), jnp.where(slots & (lam < 0), -jnp.inf, jnp.inf))
    order = jnp.argsort(ratio)
    r, av, lv = ratio[order], a[order], lam[order]
    before = jnp.concatenate([jnp.zeros(1, a.dtype), jnp.cumsum(av)[:-1]])
    # y where this window's marginal value drops to its price: w e^-y = r
    stop = jnp.where(r > 0, jnp.log(jnp.maximum(w, 1e-300) / jnp.where(r > 0, r, 1.0)), jnp.inf)
    # (a = 0 windows: taken whole where lambda < 0, ratio -inf; padding: ratio +inf, never taken)
    part = jnp.clip((stop - before) / jnp.where(av > 0, av, 1.0), 0.0, 1.0)
    take = jnp.where(jnp.isfinite(r) & (av > 0), part, jnp.where(r == -jnp.inf, 1.0, 0.0))
    y = jnp.sum(take * av)
    value = w * (1.0 - jnp.exp(-y)) - jnp.sum(take * lv)
    return value, jnp.zeros_like(take).at[order].set(take)


def orbit_sum(x: chex.Array) -> chex.Array:
    """The sum of [M] per-orbit terms, added in orbit order: the same bits whatever the orbits'
    padding (a padded orbit adds 0.0) and however the program around it is split over devices (a
    reduction's order is the compiler's, and a descent amplifies its last bit: 15-300, 20 steps,
    bounds 0.2 % apart on 1 and 2 devices)."""
    return jax.lax.scan(lambda total, v: (total + v, None), jnp.zeros((), x.dtype), x)[0]


def orbit_term(prize: chex.Array, units: chex.Array, follows: chex.Array, slew: chex.Array, grid: OrbitGrid, nu: chex.Array,
               kernel: str, labels: int) -> tuple[chex.Array, chex.Array, chex.Array]:
    """(value, [W] visits per window, slew energy paid) of one orbit's term at these prices
    (dual_value's `kernel` and `labels`, static). prize: [W]; units: [W]; follows, slew: [W, W]
    ([1, 1] placeholders for an unsequenced batch); grid: the orbit's time grid; nu: [] its energy
    price."""
    if kernel == "timed":
        value, x, slewed = timed_path(prize, grid, nu)
        # The timed term prices memory only; where memory binds hard (tiny instances: 23 % above
        # the optimum against the knapsack's 4 %) the knapsack's labels bound the orbit lower.
        # Both bound the same orbit at these prices, so the orbit takes the lower (and its path).
        sack, chosen, _ = longest_path(prize, units, follows, None, ordered=False, labels=labels)
        lower = sack < value
        return jnp.where(lower, sack, value), jnp.where(lower, chosen.astype(prize.dtype), x), jnp.where(lower, 0.0, slewed)
    # (an unsequenced orbit's slew is 0: its term drops the sequencing, see dual_problem)
    ordered = kernel == "ordered"
    value, chosen, before = longest_path(prize, units, follows, nu * slew if ordered else None, ordered=ordered, labels=labels)
    if not ordered:
        return value, chosen.astype(prize.dtype), jnp.zeros((), prize.dtype)
    # the slew of each chosen window's step from its predecessor (0 for a path's first window)
    step = slew[jnp.maximum(before, 0), jnp.arange(prize.shape[0])]  # [W]: slew[before[v], v]
    return value, chosen.astype(prize.dtype), jnp.sum(jnp.where(before >= 0, step, 0.0))


def dual_value(problem: DualProblem, lam: chex.Array, mu: chex.Array, nu: chex.Array, xi: chex.Array, kernel: str = "ordered",
               labels: int = MEMORY_UNITS, devices: int = 1):
    """(L, subgradient wrt lambda [M * W], wrt mu [M], wrt nu [M], wrt xi [M, Q]) at these prices
    (one instance; xi: the time cuts' prices, cuts.py).
    `kernel` (static) is the orbit term: "ordered" the start-order DP (some orbit is sequenced),
    "knapsack" the unsequenced one (longest_path ordered=False), "timed" time-indexed paths
    (timed.py, agile orbits on a grid); `labels` (static): the memory labels `problem.units`
    counts in (not the timed kernel's: it prices memory only); `devices` (static): the orbit terms
    are split over that many (over_orbits; M a multiple of it)."""
    m, w = problem.valid.shape
    # the task terms, each group on its own tasks (an exact task has at most E slots)
    e = problem.subsets.shape[1]
    ex, rx = problem.exact_tasks, problem.relaxed_tasks
    ex_windows, ex_slots = problem.task_windows[ex, :e], problem.task_slots[ex, :e] & problem.exact_real[:, None]
    ex_value, ex_pick = jax.vmap(_exact_task, in_axes=(0, 0, 0, 0, None))(
        problem.profit[ex], lam[ex_windows], problem.log_miss[ex_windows], ex_slots, problem.subsets)
    rx_windows, rx_slots = problem.task_windows[rx], problem.task_slots[rx] & problem.relaxed_real[:, None]
    rx_value, rx_pick = jax.vmap(_relaxed_task)(problem.profit[rx], lam[rx_windows], problem.a[rx_windows], rx_slots)
    tasks = jnp.sum(jnp.where(problem.exact_real, ex_value, 0.0)) + jnp.sum(jnp.where(problem.relaxed_real, rx_value, 0.0))
    owned = jnp.zeros_like(lam).at[ex_windows].add(ex_pick * ex_slots).at[rx_windows].add(rx_pick * rx_slots)

    prize = lam.reshape(m, w) - mu[:, None] * problem.memory - nu[:, None] * problem.energy
    prize = prize - jnp.einsum("mq,mqw->mw", xi, problem.busy)
    prize = jnp.where(problem.valid, prize, -jnp.inf)
    term = jax.vmap(partial(orbit_term, kernel=kernel, labels=labels))
    value, x, slewed = over_orbits(term, devices)(prize, problem.units, problem.follows, problem.slew, problem.grid, nu)
    orbits = orbit_sum(value + mu * problem.memory_capacity + nu * problem.energy_capacity + jnp.sum(xi * problem.busy_capacity, axis=1))

    g_lam = x.reshape(-1) - owned
    g_mu = problem.memory_capacity - jnp.sum(x * problem.memory, axis=1)
    g_nu = problem.energy_capacity - jnp.sum(x * problem.energy, axis=1) - slewed
    g_xi = problem.busy_capacity - jnp.einsum("mw,mqw->mq", x, problem.busy)  # 0 where there is no cut
    return tasks + orbits + problem.slack, g_lam, g_mu, g_nu, g_xi


def _descend_steps(problems: DualProblem, lam, mu, nu, xi, target, theta, best, stall, heading, patience, steps: int,
                   kernel: str, labels: int, devices: int = 1, momentum: float = 0.0):
    """`steps` projected subgradient steps on a [K] batch; returns the new prices, theta, the
    lowest bound, the steps since it last fell and the heading (the last direction, for a
    `momentum` > 0, static: d = g + momentum * d_before; all carried from chunk to chunk, so the
    step halves after `patience` [K] stalled steps whatever the chunk size)."""

    def one(problem, lam, mu, nu, xi, target, theta, best, stall, heading, patience):
        def body(_, carry):
            lam, mu, nu, xi, theta, best, stall, heading = carry
            value, g_lam, g_mu, g_nu, g_xi = dual_value(problem, lam, mu, nu, xi, kernel, labels, devices)
            if momentum:
                g_lam, g_mu, g_nu, g_xi = (g + momentum * d for g, d in zip((g_lam, g_mu, g_nu, g_xi), heading))
                heading = (g_lam, g_mu, g_nu, g_xi)
            improved = value < best - max(MIN_GAIN, 1e-9) * jnp.maximum(1.0, jnp.abs(best))
            best = jnp.minimum(best, value)
            stall = jnp.where(improved, 0, stall + 1)
            theta = jnp.where(stall >= patience, theta / 2, theta)
            stall = jnp.where(stall >= patience, 0, stall)
            # Budget prices are scaled per unit of capacity, so every coordinate is of order 1.
            m_scale = jnp.maximum(problem.memory_capacity, 1e-9)
            e_scale = jnp.maximum(problem.energy_capacity, 1e-9)
            t_scale = jnp.maximum(problem.busy_capacity, 1e-9)
            g_mu_s, g_nu_s, g_xi_s = g_mu / m_scale, g_nu / e_scale, g_xi / t_scale
            norm = orbit_sum(jnp.sum(g_lam.reshape(g_mu.shape[0], -1) ** 2, axis=1) + g_mu_s**2 + g_nu_s**2 + jnp.sum(g_xi_s**2, axis=1))
            t = theta * jnp.maximum(value - target, 1e-9 * jnp.maximum(1.0, value)) / jnp.maximum(norm, 1e-18)
            lam = lam - t * g_lam
            mu = jnp.maximum(0.0, mu - t * g_mu_s / m_scale)
            nu = jnp.maximum(0.0, nu - t * g_nu_s / e_scale)
            xi = jnp.maximum(0.0, xi - t * g_xi_s / t_scale)
            return lam, mu, nu, xi, theta, best, stall, heading

        return jax.lax.fori_loop(0, steps, body, (lam, mu, nu, xi, theta, best, stall, heading))

    return jax.vmap(one)(problems, lam, mu, nu, xi, target, theta, best, stall, heading, patience)


# A module global looked up at call time, so a test can wrap it (chex.assert_max_traces).
DESCEND_STATIC = ("steps", "kernel", "labels", "devices", "momentum")  # _descend_steps's compile-time arguments
_descend = jax.jit(_descend_steps, static_argnames=DESCEND_STATIC)


def _run_chunk(batch: DualProblem, spread: tuple | None, state: tuple, steps: int, kernel: str, labels: int,
               momentum: float = 0.0):
    """`steps` dual steps of `kernel` (with `momentum`) from `state` (_descend's arguments after the batch): on the
    batch's copy on every device with the orbit terms split over them where `spread` has one for
    this kernel (_batch), else on one device. The state is placed as the batch is: a chunk's
    results come back so, and a first chunk with its state elsewhere would compile a second
    executable for the next (seconds of a share)."""
    devices, on = spread if spread is not None and kernel in SPLIT_KERNELS else (1, batch)
    return _descend(on, *replicate(state, devices), steps=steps, kernel=kernel, labels=labels, devices=devices,
                    momentum=momentum)


@dataclass
class BoundResult:
    bound: float  # the lowest dual value seen: >= every feasible schedule's expected value
    iterations: int
    seconds: float
    prices: list[np.ndarray]  # per orbit, [W_k] lambda per window (instance's window order), the last iterate
    labels: int = MEMORY_UNITS  # memory labels per orbit in the DP (the batch's, memory_labels)
    orbit_term: str = "ordered"  # the orbit DP of the batch's last steps (dual_value's kernel)
    grid_step: float | None = None  # seconds per grid point of the timed term


def _grid_plan(instances: Sequence[Instance], step: float) -> tuple[int, float] | None:
    """(block, the largest instance's sweep work) of the batch's time grids on a `step` grid, one
    orbit_gaps per orbit; the block is the batch's smallest gap. None where some gap is < 1."""
    gaps = [[orbit_gaps(o, order, step) for o, order in zip(inst.orbits, window_order(inst))] for inst in instances]
    if any(g is None for per in gaps for g in per):
        return None
    block = min((smallest_gap(g) for per in gaps for g in per), default=1)
    return block, max(sum(grid_work(g, block) for g in per) for per in gaps)


def fixed_grid(instances: Sequence[Instance], step: float) -> tuple[float, int]:
    """(step, block) for a grid step the user chose (`jaxsat bound --grid-step`): every gap must be
    >= 1 and the work at most MAX_GRID_WORK per instance, else a FlagError naming the flag."""
    plan = _grid_plan(instances, step)
    if plan is None:
        pairs = [(o, order) for inst in instances for o, order in zip(inst.orbits, window_order(inst))]
        shortest = min(float(np.min(np.where(np.eye(len(order), dtype=bool), np.inf,
                                             o.duration[order][:, None] + o.setup_time[np.ix_(order, order)])))
                       for o, order in pairs if len(order) > 1)
        raise FlagError("jaxsat bound", "--grid-step", f"{step:g} s is longer than the shortest observation plus setup "
                        f"({shortest:g} s): choose a finer step")
    block, work = plan
    if work > MAX_GRID_WORK:
        raise FlagError("jaxsat bound", "--grid-step", f"a {step:g} s grid needs {work:.3g} cells per step of one instance "
                        f"(at most {MAX_GRID_WORK:.3g}): choose a coarser step")
    return step, block


# Under a time limit the grid is chosen from the bound's share: a finer grid gives away less per
# transition but costs more per timed step, and a grid that buys fewer than SHARE_STEPS timed steps
# in the share bounds higher than a coarser one that buys them. From the 10 s schedules of 15-300
# (docs/RESULTS.md, "The grid step against the share"), 2 s against 4 s grid (before NEAR_CAP): in
# a 6 s share 4.65 against 3.97 %, 12 s 4.06 / 3.79, 30 s 3.13 / 2.83, 3 s 4.96 / 5.04, 300
# untimed steps 2.10 / 2.64 %; with NEAR_CAP, from the 10 s schedules, 2 s against 4 s: 12 s share
# 3.29 / 2.99 % (~45 / ~80 timed steps), 30 s 2.38 / 2.78 % (~120 / ~200). So: the finest grid
# that buys SHARE_STEPS, else the coarsest. A timed step's seconds are estimated as
# TIMED_CELL_SECONDS per sweep cell (grid_work, the cells of a sweep without sub-blocks) of the
# batch, the warm-up's as KNAPSACK_CELL_SECONDS per window and label of the batch (its scan's
# cells), both measured on 2 cores (15-300, 3 instances, in sub-blocks: 1 / 2 / 3 s grids 0.26 /
# 0.15 / 0.12 s a step for 6.4M / 3.2M / 2.1M cells each; a knapsack step 14 ms for 3 x 15 x 240
# windows x 49 labels).
SHARE_STEPS = 100
TIMED_CELL_SECONDS = 1.6e-8
KNAPSACK_CELL_SECONDS = 2.6e-8


def grid_step(instances: Sequence[Instance], share: float | None = None, devices: int = 1,
              labels: int = MEMORY_UNITS) -> tuple[float, int] | None:
    """(step, block) of the finest of GRID_STEPS whose time grids stay within GRID_WORK on every
    instance, swept in blocks of the batch's smallest gap; None where some observation plus setup
    is shorter than a step or every grid is too large. `share`: the bound's seconds under a time
    limit; then the finest such grid whose timed steps (estimated) fit SHARE_STEPS in the part the
    warm-up leaves (estimated, its knapsack at `labels` memory labels: memory_labels; the timed
    steps split over `devices`, SPLIT_KERNELS), else the coarsest within GRID_WORK."""
    chosen = None
    if share is not None:  # the seconds the timed steps get: what the warm-up (at most WARM_SHARE of it) leaves
        shape = batch_shape(instances)
        warm = WARM_STEPS * KNAPSACK_CELL_SECONDS * len(instances) * shape[0] * shape[1] * (labels + 1)
        share -= min(WARM_SHARE * share, warm)
    for step in GRID_STEPS:
        # A cheap look first (ONERA's 190 s windows): a window's states times half the windows
        # open beside it, the near steps it surely has, is already past the work; no O(W^2) look.
        if max(sum(overlap_work(o, step) for o in inst.orbits) for inst in instances) > GRID_WORK:
            continue
        plan = _grid_plan(instances, step)
        if plan is None:
            break  # a gap < 1 here is < 1 on every coarser grid too
        if plan[1] > GRID_WORK:
            continue
        chosen = step, plan[0]
        seconds = TIMED_CELL_SECONDS * plan[1] * len(instances) / devices  # (plan[1]: the largest instance's work)
        if share is None or share >= SHARE_STEPS * seconds:
            break  # (no look at coarser grids: their O(W^2) plans are not needed)
    return chosen


def _batch(instances: Sequence[Instance], step: float | None = None, share: float | None = None, steps: int = 0,
           labels: int | None = None, devices: int = 1):
    """(shape, [K] batched DualProblem, kernel, labels, grid step or None, spread) of one padded batch;
    spread: (D, the batch with a copy on each of D = `devices` devices) where its kernel's steps are
    split over them (SPLIT_KERNELS; the orbits then padded to a multiple of D), else None; `kernel`: the orbit
    term (dual_value): "ordered" where some orbit keeps its order, else "timed" where the agile
    orbits fit a time grid (grid_step, from the bound's `share` of a time limit if given; `step`:
    this grid step instead, fixed_grid), else "knapsack"; `labels`: memory labels of a sequenced batch
    (default memory_labels, from the share and its `steps` where given)."""
    ordered = any_sequenced(instances)
    # (labels from the unsplit shape: the same on any device count)
    labels = memory_labels(batch_shape(instances), ordered, len(instances), share, steps) if labels is None or not ordered else labels
    grid = None if ordered else grid_step(instances, share, devices, labels) if step is None else fixed_grid(instances, step)
    kernel = "ordered" if ordered else "timed" if grid is not None else "knapsack"
    split = devices if kernel in SPLIT_KERNELS else 1
    shape = batch_shape(instances, split)
    grids: list[list[OrbitGrid] | None] = [None] * len(instances)
    pad = (1, 1, 1, 1, 1)
    if kernel == "timed":
        gaps = [[orbit_gaps(o, order, grid[0]) for o, order in zip(i.orbits, window_order(i))] for i in instances]
        per = sub_block_size([g for gg in gaps for g in gg], grid[1])
        grids = [[orbit_grid(o, order, grid[0], shape[1], grid[1], per=per, gaps=g) for o, order, g in zip(i.orbits, window_order(i), gg)]
                 for i, gg in zip(instances, gaps)]
        pad = tuple(max(sizes) for sizes in zip(*(grid_sizes(g) for per in grids for g in per)))
    groups = task_groups(instances)
    problems = [dual_problem(i, shape, labels, pairs=ordered, grids=g, grid_pad=pad, groups=groups) for i, g in zip(instances, grids)]
    arrays = jax.tree.map(lambda *xs: np.stack(xs), *problems)
    spread = (split, replicate(arrays, split)) if split > 1 else None
    return shape, replicate(arrays, 1), kernel, labels, grid and grid[0], spread


class Phase(NamedTuple):
    """One stretch of the descent: its orbit term, steps, steps per chunk, the step scale it starts
    from (theta), the stalled steps after which the scale halves (None: budget_patience of the
    steps its share buys) and its heavy ball's weight (MOMENTUM)."""

    kernel: str
    steps: int
    chunk: int
    theta: float = 1.0
    patience: int | None = PATIENCE
    momentum: float = 0.0


def _phases(kernel: str, iterations: int, chunk: int, timed: bool) -> list[Phase]:
    """The phases the descent runs in order; `timed`: under a time limit, where the last phase may
    run RUN_ON times its `iterations` (as long as the share lasts), and where an agile batch
    starts with WARM_STEPS knapsack steps before its `iterations` timed ones (without a limit they
    cost more than they save: 15-300, 300 steps, 3.30 % cold against 3.93 % after 100 knapsack
    steps), which start from TIMED_THETA with a patience from the steps left (budget_patience).
    A knapsack batch (ONERA's) under a time limit takes its patience from the steps its share
    buys too: ONERA-1000, ~150 steps in a 3 s share, gap 12.3 % with PATIENCE against 8.9 % (7);
    without a limit, from its `iterations` (PATIENCE_RANGE). The sequenced DP under a limit takes
    its patience from its share too, at least PATIENCE (42-120, 130 steps in 3 s: 0.080 % against
    0.099 % at 6), and PATIENCE without one."""
    last = RUN_ON * iterations if timed else iterations  # under a limit it runs on while the share lasts
    if kernel != "timed" or not timed:
        patience = None if timed else budget_patience(iterations, kernel) if kernel == "knapsack" else PATIENCE
        return [Phase(kernel, last, chunk, START_THETA.get(kernel, 1.0), patience, MOMENTUM.get(kernel, 0.0))]
    return [Phase("knapsack", WARM_STEPS, chunk, START_THETA.get("knapsack", 1.0)),
            Phase("timed", last, max(1, chunk // TIMED_CHUNK), TIMED_THETA, None, MOMENTUM["timed"])]


def _start_state(lam: np.ndarray, targets: np.ndarray, m_pad: int, cuts: int):
    """(lam, mu, nu, xi, target, theta, best, stall, heading) for a [K, M * W] start with `cuts`
    time cuts per orbit; everything float64 or int32 by name, as a chunk returns them: a weakly
    typed input (a Python scalar) would make the second chunk compile again (seconds of the
    bound's share on large shapes)."""
    k = lam.shape[0]
    return (jnp.asarray(lam, jnp.float64), jnp.zeros((k, m_pad), jnp.float64), jnp.zeros((k, m_pad), jnp.float64),
            jnp.zeros((k, m_pad, cuts), jnp.float64), jnp.asarray(targets, jnp.float64), jnp.full(k, 1.0, jnp.float64),
            jnp.full(k, jnp.inf, jnp.float64), jnp.zeros(k, jnp.int32), _no_heading(lam.shape, m_pad, cuts))


def _no_heading(shape, m_pad: int, cuts: int):
    """A zero heading (lambda, mu, nu, xi directions) for a [K, M * W] batch."""
    return (jnp.zeros(shape, jnp.float64), jnp.zeros((shape[0], m_pad), jnp.float64), jnp.zeros((shape[0], m_pad), jnp.float64),
            jnp.zeros((shape[0], m_pad, cuts), jnp.float64))


def _chunk_fits(elapsed: float, cost: float, limit: float, warm: bool, next_step: float | None) -> bool:
    """Whether a chunk expected to take `cost` seconds may start `elapsed` seconds into a bound
    limited to `limit`: it must end within the limit; a warm-up chunk (`warm`: knapsack steps of
    an agile batch) also within WARM_SHARE of it and before the room TIMED_ROOM steps of the
    timed phase need (`next_step`: its measured seconds, None: not known), except where those
    steps no longer fit anyway, when the warm-up may take the rest. A timed step can cost more
    than half a short limit's share (15-300 at 2 s per instance: 0.33 s a step, a 0.6 s share):
    before this, its chunk of two ran regardless and the bound took 0.35 s per instance of 0.2 s."""
    end, room = elapsed + cost, TIMED_ROOM * (next_step or 0.0)
    if not warm or elapsed + room >= limit:
        return end < limit
    return end < min(WARM_SHARE * limit, limit - room)


def lagrangian_bounds(instances: Sequence[Instance], targets: Sequence[float] | None = None, iterations: int = 300,
                      chunk: int = 50, time_limit: float | None = None, starts: Sequence[list[list[int]]] | None = None,
                      prepared: tuple | None = None, grid_step: float | None = None,
                      labels: int | None = None, devices: int | None = None) -> list[BoundResult]:
    """Upper bounds for `instances` (all in one padded batch). `targets`: a known schedule's value
    per instance (Polyak's step aims at it; default 0). `starts`: schedules whose marginal values
    w_i e^{-y_i} start the prices (default: w_i / 2). Stops after `iterations` steps or `time_limit`
    seconds (checked between chunks; the first chunk always runs; an agile batch's timed steps
    start only while time is left, see WARM_STEPS; a chunk starts only where its last measured
    cost still fits). `prepared`: these instances' batch as compile_in_background built it, with
    its measured step costs (else it is built here). `grid_step`: seconds per grid point of
    an agile batch's timed term (default: the finest within GRID_WORK). `labels`: memory labels per
    orbit of a batch with a sequenced orbit (default memory_labels; an unsequenced batch keeps 48).
    `devices`: an agile batch's timed steps are split over that many devices (SPLIT_KERNELS;
    default every local one; the same bound on any number at fixed iterations)."""
    with jax.enable_x64(True):
        t0 = time.perf_counter()
        shape, batch, kernel, labels, step, spread, *measured = prepared or _batch(
            instances, grid_step, time_limit, iterations, labels, resolve_devices(devices))
        # seconds per dual step by orbit term: the warm-up's (compile_in_background), then each chunk's own
        costs = dict(measured[0]) if measured else {}
        lam = np.stack([initial_prices(inst, shape, None if starts is None else starts[r]) for r, inst in enumerate(instances)])
        targets = np.asarray(targets if targets is not None else [0.0] * len(instances), float)
        cuts = batch.busy_capacity.shape[-1]
        lam, mu, nu, xi, target, theta, best, stall, heading = _start_state(lam, targets, shape[0], cuts)
        done, term = 0, kernel
        for phase, (name, total, size, theta0, patience, momentum) in enumerate(
                _phases(kernel, iterations, chunk, time_limit is not None)):
            theta = jnp.full_like(theta, theta0)  # each relaxation starts from its own step scale
            if phase:  # ... and its own stall count and heading
                stall, heading = jnp.zeros_like(stall), _no_heading(lam.shape, shape[0], cuts)
            # Under a time limit the patience of the last phase comes from the steps the rest of
            # its share buys (budget_patience, by its term) at the cost of this phase's own
            # chunks, set again after each; until one is timed, PATIENCE. Not from the warm-up's
            # cost: measured beside the search on the same cores, it was up to 3x a step's
            # (ONERA-500: a patience of 3 for 240 steps, 184.97 against 182.89 at 10, a 5.1 % gap
            # written for 4.1 %).
            share_patience = patience is None
            halve = jnp.full(theta.shape, PATIENCE if share_patience else patience, jnp.int32)
            ran = 0
            while ran < total:
                steps = min(size, total - ran)
                if time_limit is not None and (phase or ran) and not _chunk_fits(
                        time.perf_counter() - t0, costs.get(name, 0.0) * steps, time_limit, name != kernel, costs.get(kernel)):
                    break
                c0 = time.perf_counter()
                lam, mu, nu, xi, theta, best, stall, heading = jax.block_until_ready(
                    _run_chunk(batch, spread, (lam, mu, nu, xi, target, theta, best, stall, heading, halve), steps, name, labels,
                               momentum))
                timed_chunk = prepared is not None or ran > 0  # (unprepared, a phase's first chunk holds its compile)
                if timed_chunk:
                    costs[name] = (time.perf_counter() - c0) / steps
                ran, done, term = ran + steps, done + steps, name
                if share_patience and timed_chunk:
                    left = time_limit - (time.perf_counter() - t0)
                    halve = jnp.full(theta.shape, share_step_patience(total, ran, left, costs[name], name), jnp.int32)
        seconds = (time.perf_counter() - t0) / len(instances)
        best_np, lam_np = np.asarray(best), np.asarray(lam)
    return [BoundResult(float(best_np[r]), done, seconds, window_prices(inst, shape, lam_np[r]), labels, term,
                        step if term == "timed" else None)
            for r, inst in enumerate(instances)]


def compile_in_background(instances: Sequence[Instance], iterations: int, chunk: int,
                          share: float | None = None, devices: int | None = None) -> Callable[[], tuple | None]:
    """Builds the batch of `lagrangian_bounds(instances, iterations=..., chunk=..., time_limit=share)` (an agile
    batch's grid chosen from the share, grid_step) and compiles
    its dual step (one chunk run at neutral prices) in a thread, so that a bound run later
    in this process spends its time on steps: the solve pipeline starts it before the search,
    whose cores it shares for the compile's ~1-2 s (a cache hit when compiled before). Returns a
    function that waits for the thread and gives the batch for `lagrangian_bounds(prepared=...)`,
    with the seconds per step of a later phase (an agile batch's timed steps), timed once more
    after its compile (the warm-up leaves room for them before the bound has timed one itself);
    None if the warm-up failed: an error is left for the real call to meet."""
    built: list[tuple] = []

    def warm() -> None:
        try:
            with jax.enable_x64(True):
                prepared = _batch(instances, share=share, steps=iterations, devices=resolve_devices(devices))
                shape, batch, kernel, labels, _, spread = prepared
                state = (*_start_state(np.zeros((len(instances), shape[0] * shape[1])), np.zeros(len(instances)), shape[0],
                                       batch.busy_capacity.shape[-1]), jnp.full(len(instances), PATIENCE, jnp.int32))
                costs = {}
                for phase, (name, total, size, *_, momentum) in enumerate(_phases(kernel, iterations, chunk, timed=True)):
                    for steps in sorted({min(size, total), total % size} - {0}):
                        jax.block_until_ready(_run_chunk(batch, spread, state, steps, name, labels, momentum))
                    # once more, timed: the cost of a later phase, for the bound to know before
                    # its first chunk whether the warm-up leaves room for it (measured beside the
                    # search, so high: the bound times each of its chunks again and takes its
                    # patience from those)
                    if total and phase:
                        steps = min(size, total)
                        c0 = time.perf_counter()
                        jax.block_until_ready(_run_chunk(batch, spread, state, steps, name, labels, momentum))
                        costs[name] = (time.perf_counter() - c0) / steps
                built.append((*prepared, costs))
        except Exception:  # noqa: BLE001 - a warm-up only; the bound itself reports any error
            pass

    # Not a daemon: the interpreter is never torn down under a running compile (XLA then
    # crashed the exit: SIGSEGV instead of 130); an interrupted run leaves by cli.run's os._exit.
    thread = threading.Thread(target=warm, name="jaxsat-bound-compile", daemon=False)
    thread.start()

    def ready() -> tuple | None:
        thread.join()
        return built[0] if built else None

    return ready


def initial_prices(inst: Instance, shape, start: list[list[int]] | None) -> np.ndarray:
    """[M * W] lambda_v = w_i p_v times the chance the task's observations outside v's orbit fail in
    `start` (its marginal value there; no schedule: w_i p_v / 2)."""
    w_pad = shape[1]
    lam = np.zeros(shape[0] * w_pad)
    for k, (o, order) in enumerate(zip(inst.orbits, window_order(inst))):
        task = o.task[order]
        outside = failure_product(inst, start, skip_orbit=k)[task] if start is not None else 0.5
        lam[k * w_pad : k * w_pad + o.num_windows] = inst.profit[task] * o.p[order] * outside
    return lam


def window_prices(inst: Instance, shape, lam: np.ndarray) -> list[np.ndarray]:
    """lambda per window of each orbit, in the instance's own window order."""
    w_pad = shape[1]
    out = []
    for k, (o, order) in enumerate(zip(inst.orbits, window_order(inst))):
        prices = np.zeros(o.num_windows)
        prices[order] = lam[k * w_pad : k * w_pad + o.num_windows]
        out.append(prices)
    return out
