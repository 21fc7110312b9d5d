"""Ruin and recreate on one orbit: the improvement move of the default pipeline, pure and unbatched.

A schedule holds, per orbit, the observed windows in execution order. One move of one lane:
  1. pick an orbit k of the instance and a slice [cut, resume) of its sequence (`sample_move`:
     half the lanes at most SMALL_SPAN observations, half at most LONG_SPAN, any slice on every
     LONG_EVERY-th step);
  2. ruin: drop the slice; the head (before `cut`) and the tail (from `resume`) stay as they are;
  3. recreate: from the end of the head, a randomised density completion (the rollout policy of
     `rollout.py`, same random stream) fills the gap with windows that still connect to the tail:
     a window is legal when it fits the orbit's memory and energy with the tail's usage reserved,
     and ends, plus the setup to the tail's first window, by that window's slack (the latest start
     that keeps the rest of the tail feasible: an agile tail is pushed later);
  4. the lane's value is the whole schedule's expected profit with orbit k so rebuilt (the other
     orbits' failure products enter the density priority, so a task already seen elsewhere is
     worth less here: redundancy is placed where it pays).
B lanes are one vectorised batch (`candidates`; with `orbits_per_move` 2 a second orbit is rebuilt
after the first); one-orbit lanes refill in LANE_GROUPS batches sorted by ruin length, since a
batch's loop runs to its longest refill. What every lane reads of the other orbits is gathered once
per step (`Marginals`), so a lane's work is [W]-vectors, no [N] scatter. With `reach` R < W a gap is refilled from the R windows of the orbit that can
open first after the head (`window_order`, `reach_from`), and the slice ends before the first
observation outside them (`within_reach`), so a lane costs R, not W, per window put in; the
pipeline's default picks R from the most windows an orbit has open at once (improve.recreate.auto_reach:
32 on 15-300, at 2 s per instance +0.23 % over every window; every window on ONERA and 9-60).
`improve_step` applies the best lane if it raises the value, else a random lane that stays within
a tolerance of the best value (record-to-record travel; `improve_steps` cools the tolerance
linearly to 0 over the planned steps), and keeps the best schedule seen apart; with `every_orbit`
and `orbit_walk` (the pipeline's default) every orbit takes its own step at once (`combine`,
`walk_choice`), re-valued together.

Why this move: the search builds a schedule in time order and cannot revisit an early orbit once
later ones are seen; greedy insertion never revisits a choice. A slice rebuilt with the rest of the
schedule fixed does both, and B randomised completions per step are one batched rollout, the work
the kernel is fast at. Times are float32 and orbit-local like `env`; the caller re-checks the final
schedule in float64 (`improve/recreate.py`).
"""

from __future__ import annotations

from functools import partial
from typing import TYPE_CHECKING

import chex
import jax
import jax.numpy as jnp

from ..problem import MAX_ACTIONS, Problem
from .arrays import array_dataclass
from .rollout import choose_by_policy, density, rollout_seed, scores_of
from .sums import profit_sum

SMALL_SPAN = 3  # half the moves ruin at most this many observations (fine moves)
# ... and the other half at most this many (0: any slice of the orbit). A step's lanes run as one
# vectorised loop to the longest refill, so one long ruin makes the whole step pay for it, and
# long ruins rarely pay: 15-300 at 2 s per instance, 1507.6 against 1501.8 with any slice.
LONG_SPAN = 5
# Every LONG_EVERY-th step, though, the long moves may ruin any slice: those steps pay for the long
# refills together and the rest stay short. ONERA-500 at 30 s needs them: 175.50 against 175.34
# with span 5 alone, 175.38 with any slice (docs/RESULTS.md, "Shorter ruins").
LONG_EVERY = 4
# One-orbit lanes refill in this many batches, sorted by the observations they ruin: a batch's loop
# runs to its own longest refill, not the step's (same results, less idle lane work).
LANE_GROUPS = 4
EVERY_WINDOW = MAX_ACTIONS  # a `reach` no orbit has: every window is a candidate for every gap
# The walk's tolerance is a share of the whole value, but a move rebuilds one orbit: with M orbits
# a share of the value is M times as large against what one orbit holds. Up to TOLERANCE_ORBITS
# orbits the tolerance applies as given (tuned on the 9- and 15-orbit sets); beyond, it shrinks by
# sqrt(TOLERANCE_ORBITS / M) where every orbit walks at once, by TOLERANCE_ORBITS / M for the
# one-lane walk. With one lane per step 16 / M was best: ONERA-500 (104 revolutions), 4000 steps
# from greedy, 175.48 mean with 0.01 as given, 175.64 with 0.002, 175.77 with 0.001. Where every
# orbit walks, each gives up at most 1/M of the walk's room (walk_choice), so 16 / M counts the
# orbits twice: ONERA-500 at 30 s gives 176.20-176.29 with the square root (0.0039 used) against
# 176.03-176.08 (0.0015), three seeds, ONERA-1000 299.53 against 299.06, and 21-200 / 42-120 at
# fixed steps stay level (-0.02 % / -0.01 %, four and two seeds) (docs/RESULTS.md, "The tolerance
# with the walk in every orbit").
TOLERANCE_ORBITS = 16


@array_dataclass
class Schedule:
    """One instance's schedule; M, W = padded orbits and windows per orbit."""

    seq: chex.Array  # [M, W] int32, window ids in execution order, -1 from `length` on
    length: chex.Array  # [M] int32, observations per orbit

    if TYPE_CHECKING:

        def replace(self, **changes) -> Schedule: ...


@array_dataclass
class Timeline:
    """What a schedule implies, per orbit (earliest-start replay, as `env.step` does)."""

    begin: chex.Array  # [M, W] float32, start of the observation at each position
    finish: chex.Array  # [M, W] float32, its end
    memory: chex.Array  # [M, W + 1] float32, memory used by positions < t (t <= length: the running sum)
    energy: chex.Array  # [M, W + 1] float32, energy used by positions < t, slews included
    slew_in: chex.Array  # [M, W] float32, slew energy into each position from the one before
    slack: chex.Array  # [M, W] float32, the latest start of each position that keeps every later one feasible
    fail: chex.Array  # [M, N] float32, per orbit and task, prod of (1 - p) over its observations


@array_dataclass
class WindowOrder:
    """Each orbit's windows by earliest start (`window_order`): a gap is refilled from the `reach`
    windows that can open in it, not from all W (ONERA-1000 pads 680 per orbit)."""

    order: chex.Array  # [M, W] int32, window ids by (earliest start, id), padded windows last
    rank: chex.Array  # [M, W] int32, each window's position in `order`
    start: chex.Array  # [M, W] float32, the starts in that order, +inf for padding
    opening: chex.Array  # [M] float32, the orbit's longest latest - start: a window that starts
    # before t - opening cannot begin at t or later


@array_dataclass
class Move:
    """One lane's move: rebuild positions [cut, resume) of orbit `orbit`."""

    orbit: chex.Array  # [] int32
    cut: chex.Array  # [] int32
    resume: chex.Array  # [] int32, cut <= resume <= length[orbit]

    if TYPE_CHECKING:

        def replace(self, **changes) -> Move: ...


@array_dataclass
class Refill:
    """What one recreate put in one gap."""

    value: chex.Array  # [] float32, the whole schedule's expected profit with the gap so filled
    segment: chex.Array  # [W] int32, the windows put in the gap, in order, -1 after `count`
    count: chex.Array  # [] int32


@array_dataclass
class Marginals:
    """What every lane of a step reads of the schedule (`marginals`), computed once per step. A
    task has at most one window per orbit, so with O_ki the product of (1 - p) over the task's
    observations outside orbit k, a schedule whose orbit k observes the windows S is worth

        sum_i w_i (1 - O_ki) + sum_{j in S} w_(task j) O_k(task j) p_j   (= base_k + gains of S):

    a lane's value and its candidates' priorities are then gathers and sums over windows, with no
    [N] scatter per lane (which XLA's CPU backend runs one update at a time)."""

    outside: chex.Array  # [M, W] float32, O_k(task j) per window
    gain: chex.Array  # [M, W] float32, w O p: what observing the window adds to the value
    base: chex.Array  # [M] float32, the value with orbit k observing nothing
    kept: chex.Array  # [M, W + 1] float32, the gains of positions < t of each orbit's sequence
    position: chex.Array  # [M, W] int32, each window's position in its orbit's sequence (W: not observed)


@array_dataclass
class Candidate:
    """One lane's result: D = orbits per move (static), the moves applied in order."""

    value: chex.Array  # [] float32, the whole schedule's expected profit with the moves applied
    move: Move  # fields [D]
    segment: chex.Array  # [D, W] int32
    count: chex.Array  # [D] int32
    active: chex.Array  # [D] bool, whether each move applies (a second orbit needs two real orbits)


@array_dataclass
class ImproveState:
    """The improvement pass of one instance."""

    schedule: Schedule  # the current schedule
    value: chex.Array  # [] float32, its expected profit
    best: Schedule  # the best schedule seen
    best_value: chex.Array  # [] float32
    tolerance: chex.Array  # [] float32, the walk's starting tolerance (`improve_step`), cooled to 0 over the horizon
    accepted: chex.Array  # [] int32, moves applied (plateau moves included)
    improved: chex.Array  # [] int32, moves that raised the best value

    if TYPE_CHECKING:

        def replace(self, **changes) -> ImproveState: ...


def observed_failure(problem: Problem, k, windows: chex.Array, mask: chex.Array, base: chex.Array) -> chex.Array:
    """[N]: `base` times, per task, the product of (1 - p) over orbit k's `windows` ([W] ids, -1
    allowed) where `mask` ([W] bool) holds."""
    safe = jnp.maximum(windows, 0)
    return base.at[problem.task[k, safe]].multiply(jnp.where(mask, 1.0 - problem.p[k, safe], 1.0))


def orbit_timeline(problem: Problem, k, seq: chex.Array, length: chex.Array, steps=None):
    """Orbit k's (begin [W], finish [W], memory [W + 1], energy [W + 1], slew_in [W], fail [N],
    slack [W]). `steps` ([] int32, >= length): positions replayed; the rest of begin, finish,
    slew_in, slack stay 0 and memory, energy hold the running sum. The replay is serial, so
    `timeline` runs it for the longest sequence (~50 of ONERA-1000's 680 padded positions), not W.

    slack[t] = min(latest start of t, slack[t + 1] - duration of t - setup t -> t + 1), the last
    observation's own latest start: any start of t up to it leaves a feasible start for every
    later observation (earliest-start replay), so a refill may push the tail of an agile orbit
    later instead of ending before the tail's current start."""
    w = seq.shape[0]

    def body(t, carry):
        last, ready, memory, energy, out = carry
        j = jnp.maximum(seq[t], 0)
        has_last = last >= 0
        setup = jnp.where(has_last, problem.setup[k, jnp.maximum(last, 0), j], 0.0)
        slew = jnp.where(has_last, problem.slew[k, jnp.maximum(last, 0), j], 0.0)
        begin = jnp.maximum(problem.start[k, j], jnp.where(has_last, ready + setup, -jnp.inf))
        finish = begin + problem.duration[k, j]
        out = jax.tree.map(lambda buf, x: buf.at[t].set(x), out, (begin, finish, memory, energy, slew))
        after = (j, finish, memory + problem.memory_need[k, j], energy + problem.energy_need[k, j] + slew)
        return (*jax.tree.map(lambda new, old: jnp.where(t < length, new, old), after, (last, ready, memory, energy)), out)

    zeros = jnp.zeros(w, jnp.float32)
    start = (jnp.int32(-1), jnp.float32(0.0), jnp.float32(0.0), jnp.float32(0.0), (zeros,) * 5)
    last_t = w if steps is None else jnp.minimum(steps, w)
    _, _, memory, energy, (begin, finish, mem_before, energy_before, slew) = jax.lax.fori_loop(0, last_t, body, start)
    valid = jnp.arange(w) < length

    def back(i, slack):
        t = last_t - 1 - i
        j, after = jnp.maximum(seq[t], 0), jnp.maximum(seq[jnp.minimum(t + 1, w - 1)], 0)
        bound = jnp.where(t + 1 < length, slack[jnp.minimum(t + 1, w - 1)] - problem.duration[k, j] - problem.setup[k, j, after], jnp.inf)
        return slack.at[t].set(jnp.where(t < length, jnp.minimum(problem.latest[k, j], bound), 0.0))

    slack = jax.lax.fori_loop(0, last_t, back, zeros)
    # Past `length` the sums stay at the orbit's total, as the running sum of a full replay.
    mem_before = jnp.where(valid, mem_before, memory)
    energy_before = jnp.where(valid, energy_before, energy)
    n = problem.profit.shape[0]
    fail = observed_failure(problem, k, seq, valid, jnp.ones(n, jnp.float32))
    return begin, finish, jnp.append(mem_before, memory), jnp.append(energy_before, energy), slew, fail, slack


def timeline(problem: Problem, schedule: Schedule) -> Timeline:
    m = schedule.seq.shape[0]
    begin, finish, memory, energy, slew_in, fail, slack = jax.vmap(orbit_timeline, in_axes=(None, 0, 0, 0, None))(
        problem, jnp.arange(m), schedule.seq, schedule.length, jnp.max(schedule.length))
    return Timeline(begin=begin, finish=finish, memory=memory, energy=energy, slew_in=slew_in, fail=fail, slack=slack)


def schedule_value(problem: Problem, line: Timeline) -> chex.Array:
    """[] expected profit: sum_i w_i (1 - prod_k fail_ki) (`profit_sum`)."""
    return profit_sum(problem, problem.profit * (1.0 - jnp.prod(line.fail, axis=0)))


def outside_failure(fail: chex.Array) -> chex.Array:
    """[M, N]: row k = prod over the orbits other than k (no division, so p = 1 is safe)."""
    ones = jnp.ones_like(fail[:1])
    before = jnp.cumprod(jnp.concatenate([ones, fail[:-1]]), axis=0)
    after = jnp.cumprod(jnp.concatenate([ones, fail[:0:-1]]), axis=0)[::-1]
    return before * after


def marginals(problem: Problem, schedule: Schedule, fail: chex.Array) -> Marginals:
    """The step's `Marginals`; fail: [M, N] failure products per orbit (`Timeline.fail`)."""
    m, w = schedule.seq.shape
    others = outside_failure(fail)  # [M, N]
    outside = jnp.take_along_axis(others, problem.task, axis=1)  # [M, W]
    gain = problem.profit[problem.task] * outside * problem.p
    base = profit_sum(problem, problem.profit * (1.0 - others))
    pos = jnp.arange(w)
    observed = pos[None, :] < schedule.length[:, None]
    safe = jnp.maximum(schedule.seq, 0)
    kept = jnp.cumsum(jnp.where(observed, jnp.take_along_axis(gain, safe, axis=1), 0.0), axis=1)
    position = jnp.full((m, w), w, jnp.int32).at[jnp.arange(m)[:, None], safe].min(jnp.where(observed, pos[None, :], w))
    return Marginals(outside=outside, gain=gain, base=base, kept=jnp.concatenate([jnp.zeros((m, 1)), kept], axis=1),
                     position=position)


def sample_move(problem: Problem, schedule: Schedule, key: chex.PRNGKey, other_than=None, span: int = LONG_SPAN) -> Move:
    """A random orbit of the instance (with `other_than`: any other, where there is one), and a
    slice of its sequence: half the lanes a short one (at most SMALL_SPAN observations, possibly
    none: pure insertion), half a long one (at most `span` observations, [] int, 0: any)."""
    k_orbit, k_cut, k_span, k_kind = jax.random.split(key, 4)
    m = jnp.maximum(problem.num_orbits, 1)
    if other_than is None:
        k = jax.random.randint(k_orbit, (), 0, m)
    else:
        k = (other_than + 1 + jax.random.randint(k_orbit, (), 0, jnp.maximum(m - 1, 1))) % m
    length = schedule.length[k]
    cut = jax.random.randint(k_cut, (), 0, length + 1)
    room = length - cut
    short = jax.random.bernoulli(k_kind)
    long_room = jnp.where(span > 0, jnp.minimum(room, span), room)
    ruined = jax.random.randint(k_span, (), 0, jnp.where(short, jnp.minimum(room, SMALL_SPAN), long_room) + 1)
    return Move(orbit=k.astype(jnp.int32), cut=cut.astype(jnp.int32), resume=(cut + ruined).astype(jnp.int32))


def window_order(problem: Problem) -> WindowOrder:
    """The problem's `WindowOrder` (computed once per call of the pass: the windows never move)."""
    valid = problem.latest > -jnp.inf
    key = jnp.where(valid, problem.start, jnp.inf)
    order = jnp.argsort(key, axis=-1, stable=True).astype(jnp.int32)
    rank = jnp.argsort(order, axis=-1).astype(jnp.int32)
    opening = jnp.max(jnp.where(valid, problem.latest - problem.start, 0.0), axis=-1)
    return WindowOrder(order=order, rank=rank, start=jnp.take_along_axis(key, order, axis=-1), opening=opening)


def reach_from(order: WindowOrder, k, head_time, reach: int) -> chex.Array:
    """[] int32: where orbit k's `reach` candidate windows begin in `order` for a gap that opens at
    `head_time`: the first window that may still begin then (or the last `reach`)."""
    w = order.order.shape[1]
    lo = jnp.searchsorted(order.start[k], head_time - order.opening[k], side="left")
    return jnp.clip(lo, 0, w - reach).astype(jnp.int32)


def head_finish(line: Timeline, k, cut) -> chex.Array:
    """[]: when the observation before position `cut` of orbit k ends (0 with none: orbit-local)."""
    return jnp.where(cut > 0, line.finish[k, jnp.maximum(cut - 1, 0)], 0.0)


def within_reach(problem: Problem, order: WindowOrder, schedule: Schedule, line: Timeline, move: Move, reach: int) -> Move:
    """`move` with its slice ended before the first observation outside the gap's `reach`
    candidate windows: a ruined observation can always be put back. With every window a
    candidate (reach >= W, static) the move is returned as it is."""
    w = problem.task.shape[1]
    if reach >= w:
        return move
    k, seq, length = move.orbit, schedule.seq[move.orbit], schedule.length[move.orbit]
    lo = reach_from(order, k, head_finish(line, k, move.cut), reach)
    pos = jnp.arange(w)
    rank = order.rank[k, jnp.maximum(seq, 0)]
    unreachable = ((rank < lo) | (rank >= lo + reach)) & (pos >= move.cut) & (pos < length)
    return move.replace(resume=jnp.minimum(move.resume, jnp.min(jnp.where(unreachable, pos, length))).astype(jnp.int32))


COMPLETIONS = ("random", "greedy")


def recreate(problem: Problem, order: WindowOrder, schedule: Schedule, line: Timeline, marg: Marginals, move: Move,
             key: chex.PRNGKey, completion: str = "random", reach: int = EVERY_WINDOW) -> Refill:
    """One lane: ruin `move`'s slice (already `within_reach`) and refill the gap (module doc) from
    the `reach` (static) windows of orbit k that can open in it (`reach_from`). `completion`
    (static): "random", the density rollout policy (each fitting window a candidate with
    probability 1/2, the densest candidate taken); "greedy", its deterministic counterpart (the
    densest fitting window, always), for the ablation: then lanes differ only by their move.

    Each window's task is its own in the orbit, so putting a window in changes the failure product
    of no other candidate: the loop works on [reach] vectors, and the value is the step's
    `Marginals` plus the gains of the windows put in."""
    w = problem.task.shape[1]
    g = min(reach, w)
    k, cut, resume = move.orbit, move.cut, move.resume
    seq, length = schedule.seq[k], schedule.length[k]
    head_last = jnp.where(cut > 0, seq[jnp.maximum(cut - 1, 0)], -1)
    head_time = head_finish(line, k, cut)
    has_tail = resume < length
    first = jnp.maximum(seq[jnp.minimum(resume, w - 1)], 0)
    # The gap must end (setup to the tail included) by the tail's slack: the tail may start later.
    tail_begin = jnp.where(has_tail, line.slack[k, jnp.minimum(resume, w - 1)], jnp.inf)
    tail_memory = line.memory[k, length] - line.memory[k, resume]
    # The tail's slew from its old predecessor is replaced by the one from the last window put in.
    tail_energy = line.energy[k, length] - line.energy[k, resume] - jnp.where(has_tail, line.slew_in[k, jnp.minimum(resume, w - 1)], 0.0)
    pos = jnp.arange(w)
    at = marg.position[k]  # [W] each window's position in the sequence (W: not observed)
    used = (at < cut) | ((at >= resume) & (at < length))  # kept: not a candidate

    # The candidates, gathered once: window ids [G] and everything the loop reads of them.
    if g == w:  # every window, in id order: rows are read whole (slices, cheaper than gathers)
        cand = jnp.arange(w, dtype=jnp.int32)

        def pick(x, row=None):  # orbit k's row of x [M, W], or of x [M, W, W] from window `row`
            return x[k] if row is None else x[k, row]

        def into(x, j):  # orbit k's column j of x [M, W, W]: from each candidate into window j
            return x[k, :, j]
    else:
        cand = jax.lax.dynamic_slice(order.order[k], (reach_from(order, k, head_time, g),), (g,))

        def pick(x, row=None):
            return x[k, cand] if row is None else x[k, row, cand]

        def into(x, j):
            return x[k, cand, j]
    task = pick(problem.task)
    start, latest, duration = pick(problem.start), pick(problem.latest), pick(problem.duration)
    memory_need, energy_need, p = pick(problem.memory_need), pick(problem.energy_need), pick(problem.p)
    # A candidate's task is observed in this orbit by no kept window (its only window here is
    # the candidate), so its failure product is the other orbits' alone.
    profit, fail, gain = problem.profit[task], pick(marg.outside), pick(marg.gain)
    into_tail_setup = jnp.where(has_tail, into(problem.setup, first), 0.0)
    into_tail_slew = jnp.where(has_tail, into(problem.slew, first), 0.0)
    ids = jnp.append(cand, w)  # "close the gap" draws the id W, as the end action does in a rollout
    seed = rollout_seed(key)
    slot = jnp.arange(g)

    def body(carry):
        t, last, time, memory, energy, taken, segment, added, _ = carry
        has_last = last >= 0
        row = jnp.maximum(last, 0)
        setup_row, slew_row = pick(problem.setup, row), pick(problem.slew, row)
        slew = jnp.where(has_last, slew_row, 0.0)
        begin = jnp.maximum(start, jnp.where(has_last, time + setup_row, -jnp.inf))
        finish = begin + duration
        fits = (
            ~taken
            & (begin <= latest)
            & (finish + into_tail_setup <= tail_begin)
            & (memory + memory_need + tail_memory <= problem.memory_capacity[k])
            & (energy + energy_need + slew + into_tail_slew + tail_energy <= problem.energy_capacity[k])
        )
        priority = density(profit, fail, p, finish, jnp.where(has_last, time, 0.0))
        legal = jnp.append(fits, ~jnp.any(fits))
        scores = scores_of(seed, t, ids)
        if completion == "greedy":  # the top bit set: every fitting window is a candidate
            scores = scores | jnp.uint32(1 << 31)
        a = choose_by_policy("density", legal, scores, priority)
        go = a < g
        c = jnp.minimum(a, g - 1)
        return (
            t + go.astype(jnp.int32),
            jnp.where(go, cand[c], last),
            jnp.where(go, finish[c], time),
            jnp.where(go, memory + memory_need[c], memory),
            jnp.where(go, energy + energy_need[c] + slew[c], energy),
            taken | (go & (slot == c)),
            jnp.where(go & (pos == t), cand[c], segment),
            jnp.where(go, added + gain[c], added),
            go,
        )

    start_carry = (jnp.int32(0), head_last.astype(jnp.int32), head_time, line.memory[k, cut], line.energy[k, cut], used[cand],
                   jnp.full(w, -1, jnp.int32), jnp.float32(0.0), jnp.bool_(True))
    count, *_, segment, added, _ = jax.lax.while_loop(lambda c: c[-1], body, start_carry)
    kept = marg.kept[k, cut] + (marg.kept[k, length] - marg.kept[k, resume])
    return Refill(value=marg.base[k] + kept + added, segment=segment, count=count)


def candidates(problem: Problem, order: WindowOrder, schedule: Schedule, line: Timeline, keys: chex.Array,
               completion: str = "random", orbits_per_move: int = 1, reach: int = EVERY_WINDOW, span: int = LONG_SPAN,
               groups: int | None = None) -> Candidate:
    """[B] lanes (lane keys [B, 2]), each a move over `orbits_per_move` (static, 1 or 2) distinct
    orbits: the second is recreated after the first, seeing its new failure products, so a task can
    leave one orbit for another in one move. `reach` (static): candidate windows per gap
    (`recreate`); `span` ([] int, may be traced): the most observations a long move ruins
    (`sample_move`; 0: any slice). Every field gains a leading [B]."""
    marg = marginals(problem, schedule, line.fail)  # every lane's first move sees the same other orbits
    groups = LANE_GROUPS if groups is None else groups
    if orbits_per_move == 1 and groups > 1:
        return _grouped_candidates(problem, order, schedule, line, marg, keys, completion, reach, span, groups)

    def lane(key):
        keys = jax.random.split(key, 2 * orbits_per_move + 1)
        refills, moves, seen = [], [], marg
        first = sample_move(problem, schedule, keys[-1], span=span)
        for d in range(orbits_per_move):
            move = first if d == 0 else sample_move(problem, schedule, keys[2 * d], other_than=first.orbit, span=span)
            move = within_reach(problem, order, schedule, line, move, reach)
            if d > 0:  # the second orbit sees the first one's new failure products
                k = moves[0].orbit
                row, length = splice_row(schedule.seq[k], schedule.length[k], moves[0].cut, moves[0].resume, refills[0].segment,
                                         refills[0].count)
                rows = line.fail.at[k].set(observed_failure(problem, k, row, jnp.arange(row.shape[0]) < length,
                                                            jnp.ones_like(line.fail[k])))
                seen = marginals(problem, schedule, rows)
            refill = recreate(problem, order, schedule, line, seen, move, keys[2 * d + 1], completion, reach)
            refills.append(refill)
            moves.append(move)
        active = jnp.arange(orbits_per_move) < jnp.minimum(problem.num_orbits, orbits_per_move)
        value = jnp.where(active[-1], refills[-1].value, refills[0].value)
        stack = partial(jax.tree.map, lambda *x: jnp.stack(x))
        return Candidate(value=value, move=stack(*moves), segment=jnp.stack([r.segment for r in refills]),
                         count=jnp.stack([r.count for r in refills]), active=active)

    return jax.vmap(lane)(keys)


@partial(jax.jit, static_argnames=("completion", "reach"))
def _refill_group(problem: Problem, order: WindowOrder, schedule: Schedule, line: Timeline, marg: Marginals, moves: Move,
                  keys: chex.Array, completion: str, reach: int) -> Refill:
    """`recreate` of one batch of lanes ([L] moves and keys). A jitted function of its own, so the
    LANE_GROUPS groups of a step call one function traced once instead of each tracing its own
    copy of the refill loop: the same program and bits, a shorter trace (a solve of data/sets/9-30
    at `--time-limit 10`, warm compile cache: the step's trace 2.0 -> 1.2 s, the solve's compile
    12.9 -> 9.5 s, cold 35.4 -> 33.7 s)."""
    return jax.vmap(lambda m, k: recreate(problem, order, schedule, line, marg, m, k, completion, reach))(moves, keys)


def _grouped_candidates(problem: Problem, order: WindowOrder, schedule: Schedule, line: Timeline, marg: Marginals,
                        keys: chex.Array, completion: str, reach: int, span, groups: int) -> Candidate:
    """`candidates` of one-orbit moves, the refills run in `groups` (static) batches of lanes
    sorted by how many observations they ruin: a batch's loop runs to its own longest refill, not
    the step's. Same lanes, same keys, same values as one batch; only the order of work differs."""
    b = keys.shape[0]
    split = jax.vmap(lambda key: jax.random.split(key, 3))(keys)  # as `lane` splits a one-orbit lane's key

    def move_of(ks):
        return within_reach(problem, order, schedule, line, sample_move(problem, schedule, ks[-1], span=span), reach)

    moves = jax.vmap(move_of)(split)
    by_length = jnp.argsort(moves.resume - moves.cut, stable=True)
    per = -(-b // groups)
    slots = jnp.minimum(jnp.arange(groups * per), b - 1).reshape(groups, per)  # the last lane repeats as padding
    refills = []
    for g in range(groups):
        lanes = by_length[slots[g]]
        move = jax.tree.map(lambda x, lanes=lanes: x[lanes], moves)
        refills.append(_refill_group(problem, order, schedule, line, marg, move, split[lanes, 1], completion, reach))
    done = jax.tree.map(lambda *x: jnp.concatenate(x), *refills)
    # done's first b rows are the lanes in by_length order (padding only after them): invert the sort
    refill = jax.tree.map(lambda x: x[jnp.argsort(by_length)], done)
    return Candidate(value=refill.value, move=jax.tree.map(lambda x: x[:, None], moves), segment=refill.segment[:, None],
                     count=refill.count[:, None], active=jnp.broadcast_to(problem.num_orbits >= 1, (b, 1)))


def splice_row(seq: chex.Array, length: chex.Array, cut, resume, segment: chex.Array, count) -> tuple[chex.Array, chex.Array]:
    """One orbit's sequence [W] with its slice [cut, resume) replaced by segment[:count]: (row, length)."""
    w = seq.shape[0]
    t = jnp.arange(w)
    new_length = length - (resume - cut) + count
    from_tail = jnp.clip(t - cut - count + resume, 0, w - 1)
    row = jnp.where(t < cut, seq, jnp.where(t < cut + count, segment[jnp.clip(t - cut, 0, w - 1)], seq[from_tail]))
    return jnp.where(t < new_length, row, -1), new_length


def splice(schedule: Schedule, move: Move, segment: chex.Array, count: chex.Array) -> Schedule:
    """The schedule with orbit `move.orbit`'s slice [cut, resume) replaced by segment[:count]."""
    k = move.orbit
    row, new_length = splice_row(schedule.seq[k], schedule.length[k], move.cut, move.resume, segment, count)
    return Schedule(seq=schedule.seq.at[k].set(row), length=schedule.length.at[k].set(new_length))


def combine(schedule: Schedule, found: Candidate, choice: chex.Array) -> tuple[Schedule, chex.Array]:
    """(the schedule with every orbit's chosen one-orbit lane applied at once, [] how many orbits
    changed). found: [B] one-orbit candidates; choice: [B] float32, -inf for a lane no orbit may
    take; per orbit the first lane of highest choice is applied (improving lanes by their value,
    or `walk_choice`). Each lane's value assumed the other orbits unchanged; moves on different
    orbits interact only through shared tasks, so the caller re-values the combination."""
    m, b = schedule.seq.shape[0], found.value.shape[0]
    orbit = found.move.orbit[:, 0]
    eligible = choice > -jnp.inf
    best = jax.ops.segment_max(choice, orbit, num_segments=m)  # [M]
    lane = jnp.arange(b)
    chosen = jax.ops.segment_min(jnp.where(eligible & (choice == best[orbit]), lane, b), orbit, num_segments=m)  # [M], b: none

    def row(k, c):
        has, c = c < b, jnp.minimum(c, b - 1)
        new, length = splice_row(schedule.seq[k], schedule.length[k], found.move.cut[c, 0], found.move.resume[c, 0],
                                 found.segment[c, 0], found.count[c, 0])
        return jnp.where(has, new, schedule.seq[k]), jnp.where(has, length, schedule.length[k])

    seq, length = jax.vmap(row)(jnp.arange(m), chosen)
    return Schedule(seq=seq, length=length), jnp.sum(chosen < b)


def apply(schedule: Schedule, candidate: Candidate) -> Schedule:
    """The schedule with one lane's moves spliced in, in order (unbatched `candidate`)."""
    for d in range(candidate.count.shape[0]):
        move = jax.tree.map(lambda x, d=d: x[d], candidate.move)
        spliced = splice(schedule, move, candidate.segment[d], candidate.count[d])
        schedule = jax.tree.map(lambda new, old, d=d: jnp.where(candidate.active[d], new, old), spliced, schedule)
    return schedule


def orbit_tolerance(problem: Problem, tolerance, orbit_walk: bool = False) -> chex.Array:
    """[] float32: the walk's tolerance for this instance, `tolerance` times
    min(1, sqrt(TOLERANCE_ORBITS / orbits)) with `orbit_walk` (static; every orbit walks at once),
    min(1, TOLERANCE_ORBITS / orbits) without it (one walk lane per step)."""
    share = TOLERANCE_ORBITS / jnp.maximum(problem.num_orbits, 1).astype(jnp.float32)
    return jnp.float32(tolerance) * jnp.minimum(1.0, jnp.sqrt(share) if orbit_walk else share)


def init_improve(problem: Problem, schedule: Schedule, tolerance=0.0, orbit_walk: bool = False) -> ImproveState:
    """The pass's state at `schedule`, its walk's tolerance scaled to the orbit count (`orbit_tolerance`;
    `orbit_walk`, static, as improve_steps is given it)."""
    value = schedule_value(problem, timeline(problem, schedule))
    zero = jnp.int32(0)
    return ImproveState(schedule=schedule, value=value, best=schedule, best_value=value,
                        tolerance=orbit_tolerance(problem, tolerance, orbit_walk), accepted=zero, improved=zero)


# A lane's value is the step's Marginals plus its gains, in float32, so a lane that changes nothing
# (it puts back what it ruined) can come out an ulp or two off the current value: taken for a
# change, it was a walk that did nothing or a "gain" of rounding noise. Such lanes are no move
# (`unchanged`). At fixed steps from greedy (scripts/bench_recreate_steps.py, seed 0), before ->
# after: 9-50 (10000 steps) 99.81 -> 99.95 % of the optima, 9-60 (5000) 99.70 -> 99.88 %, 15-300
# (3000) 1518.06 -> 1519.41. Tried instead: counting every lane within 1e-6 (relative) of the
# current value as no move: about as good on those (99.93 / 99.88 %, 1520.62), but it also blocks
# ONERA's small true gains (ONERA-500 at 30 s: 175.32-175.37 against 175.51-175.54).
def unchanged(schedule: Schedule, found: Candidate) -> chex.Array:
    """[B] bool: lanes whose moves put back exactly what they ruined (the schedule unchanged)."""
    w = schedule.seq.shape[1]
    t = jnp.arange(w)
    old = schedule.seq[found.move.orbit[..., None], jnp.clip(found.move.cut[..., None] + t, 0, w - 1)]  # [B, D, W]
    same = (found.count == found.move.resume - found.move.cut) & jnp.all((t >= found.count[..., None]) | (found.segment == old), axis=-1)
    return jnp.all(same | ~found.active, axis=-1)


def lane_scores(values: chex.Array, state: ImproveState, cooling, key: chex.PRNGKey,
                changes: chex.Array) -> tuple[chex.Array, chex.Array]:
    """([B] bool: lanes that raise the value, [B] score; the step takes the lane of the highest
    score if it is >= 0) for lane `values` [B]: the best lane if it raises the value; else a random
    lane of those that change the value but stay within state.tolerance * cooling of the best (a
    walk off the local optimum, record-to-record travel). `changes` [B]: lanes that change the
    schedule (~`unchanged`); the others are no move, whatever their float32 value."""
    improving = changes & (values > state.value)
    walk = changes & (values != state.value) & (values >= walk_floor(state, cooling))
    return improving, jnp.where(improving, 2.0 + values - state.value,
                                jnp.where(walk, jax.random.uniform(key, values.shape), -1.0))


def walk_floor(state: ImproveState, cooling) -> chex.Array:
    """[]: the least value the walk may move to, best_value * (1 - tolerance * cooling)."""
    return state.best_value * (1.0 - state.tolerance * cooling)


def walk_choice(problem: Problem, values: chex.Array, state: ImproveState, cooling, improving: chex.Array,
                score: chex.Array) -> chex.Array:
    """[B] float32, `combine`'s choice for a step of the walk in every orbit at once: each orbit
    takes its improving lane of highest value, else a random one of its walk lanes (`lane_scores`)
    that gives up at most 1 / M of the walk's room (value >= value - (value - walk_floor) / M);
    -inf for the rest. Moves on different orbits add up, so M orbits each within their share stay
    near the floor together; the caller keeps the combination only if it, re-valued, does."""
    orbits = jnp.maximum(problem.num_orbits, 1).astype(jnp.float32)
    share = state.value - (state.value - walk_floor(state, cooling)) / orbits
    return jnp.where(improving | ((score >= 0.0) & (values >= share)), score, -jnp.inf)


def improve_step(problem: Problem, state: ImproveState, key: chex.PRNGKey, lanes: int, evaluate, cooling=1.0,
                 every_orbit: bool = False, order: WindowOrder | None = None, span=LONG_SPAN,
                 orbit_walk: bool = False) -> ImproveState:
    """One step: `lanes` candidate moves from the current schedule; the best is applied if it
    raises the value, else a random one that stays within state.tolerance * cooling of the best.
    With `every_orbit` (static; one-orbit moves), where lanes raise the value on several orbits,
    the best lane of every such orbit is applied at once (`combine`) if that, re-valued, beats the
    best lane alone: on instances of ~100 orbits a step then improves many orbits, not one.
    With `orbit_walk` too (static), every orbit takes its own step of the walk (`walk_choice`: its
    best improving lane, else a random walk lane within 1 / M of the walk's room), and the
    combination replaces the single lane whenever, re-valued, it stays at or above `walk_floor`: the walk
    moves in M orbits per step instead of one. At fixed steps from greedy 15-300 gains 0.4 %
    (docs/RESULTS.md, "The walk in every orbit").
    `evaluate(problem, order, schedule, timeline, span, lane_keys) -> Candidate [B]` is
    `candidates`, or its split over devices; `order`: `window_order(problem)` (computed here if
    None); `span`: the most observations a long move ruins this step (0: any slice)."""
    order = window_order(problem) if order is None else order
    line = timeline(problem, state.schedule)
    k_lanes, k_pick = jax.random.split(key)
    found = evaluate(problem, order, state.schedule, line, span, jax.random.split(k_lanes, lanes))
    improving, score = lane_scores(found.value, state, cooling, k_pick, ~unchanged(state.schedule, found))
    b = jnp.argmax(score)  # the first of equal scores: the same lane on any device count
    pick = jax.tree.map(lambda x: x[b], found)
    accept = score[b] >= 0.0
    moved = apply(state.schedule, pick)
    schedule = jax.tree.map(lambda new, old: jnp.where(accept, new, old), moved, state.schedule)
    value = jnp.where(accept, pick.value, state.value)
    if every_orbit and found.move.orbit.shape[1] == 1:
        if orbit_walk:
            choice = walk_choice(problem, found.value, state, cooling, improving, score)
        else:
            choice = jnp.where(improving, found.value, -jnp.inf)
        joint, changed = combine(state.schedule, found, choice)
        joint_value = schedule_value(problem, timeline(problem, joint))
        kept = (joint_value >= walk_floor(state, cooling)) if orbit_walk else (joint_value > value)
        better_jointly = (changed > 1) & kept
        schedule = jax.tree.map(lambda new, old: jnp.where(better_jointly, new, old), joint, schedule)
        value = jnp.where(better_jointly, joint_value, value)
    better = value > state.best_value
    return ImproveState(
        schedule=schedule,
        value=value,
        best=jax.tree.map(lambda new, old: jnp.where(better, new, old), schedule, state.best),
        best_value=jnp.where(better, value, state.best_value),
        tolerance=state.tolerance,
        accepted=state.accepted + accept.astype(jnp.int32),
        improved=state.improved + better.astype(jnp.int32),
    )


def improve_steps(problem: Problem, state: ImproveState, key: chex.PRNGKey, first, stop, horizon, lanes: int, evaluate,
                  every_orbit: bool = False, span: int = LONG_SPAN, long_every: int = LONG_EVERY,
                  orbit_walk: bool = False, pair_every: int = 0, pair_evaluate=None) -> ImproveState:
    """Steps first..stop-1 of a pass planned for `horizon` steps: step i uses fold_in(key, i) and
    the tolerance cooled linearly, state.tolerance * (1 - i / horizon) (threshold accepting: wide
    walks early, a pure ascent at the end). Long moves ruin at most `span` observations, except on
    every `long_every`-th step (static; 0: never), whose long moves may ruin any slice. Every
    `pair_every`-th step (static; 0: never) evaluates its lanes with `pair_evaluate` instead, two
    orbits per move (`candidates`), one move applied: a task can then change orbits in one step
    where each orbit's half alone loses (a cycle of 3 tasks over 3 orbits on 9-10_s0_06, docs/RESULTS.md
    "Two-orbit steps"). The step kind depends on i alone, so it is the same in every row and on
    every device, and a run cut in chunks equals one run."""

    order = window_order(problem)  # once per call: the windows do not move

    def one(i, s):
        cooling = jnp.clip(1.0 - i / jnp.maximum(horizon, 1), 0.0, 1.0)
        any_slice = (i % long_every == long_every - 1) if long_every > 0 else False
        step_key, step_span = jax.random.fold_in(key, i), jnp.where(any_slice, 0, span)

        def single(s):
            return improve_step(problem, s, step_key, lanes, evaluate, cooling, every_orbit, order, step_span, orbit_walk)

        if not pair_every:
            return single(s)

        def pair(s):
            return improve_step(problem, s, step_key, lanes, pair_evaluate, cooling, False, order, step_span, orbit_walk)

        # i is the loop's counter, never batched: a real branch under vmap, not both sides computed
        return jax.lax.cond(i % pair_every == pair_every - 1, pair, single, s)

    return jax.lax.fori_loop(first, stop, one, state)
