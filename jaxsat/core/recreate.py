"""Ruin and recreate on one orbit: the improvement move of the default pipeline, pure and unbatched.

A schedule holds, per orbit, the observed windows in execution order. One move of one lane:
  1. pick an orbit k of the instance and a slice [cut, resume) of its sequence (`sample_move`);
  2. ruin: drop the slice; the head (before `cut`) and the tail (from `resume`) stay as they are;
  3. recreate: from the end of the head, a randomised density completion (the rollout policy of
     `rollout.py`, same random stream) fills the gap with windows that still connect to the tail:
     a window is legal when it fits the orbit's memory and energy with the tail's usage reserved,
     and ends, plus the setup to the tail's first window, before that window's start;
  4. the lane's value is the whole schedule's expected profit with orbit k so rebuilt (the other
     orbits' failure products enter the density priority, so a task already seen elsewhere is
     worth less here: redundancy is placed where it pays).
B lanes are one vectorised batch (`candidates`; with `orbits_per_move` 2 a second orbit is rebuilt
after the first). `improve_step` applies the best lane if it raises the value, else a random lane
that stays within a tolerance of the best value (record-to-record travel; `improve_steps` cools the
tolerance linearly to 0 over the planned steps), and keeps the best schedule seen apart.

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

from ..problem import Problem
from .arrays import array_dataclass
from .rollout import action_scores, choose_by_policy, rollout_seed, window_priority

SMALL_SPAN = 3  # half the moves ruin at most this many observations (fine moves), half any slice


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
    fail: chex.Array  # [M, N] float32, per orbit and task, prod of (1 - p) over its observations


@array_dataclass
class Move:
    """One lane's move: rebuild positions [cut, resume) of orbit `orbit`."""

    orbit: chex.Array  # [] int32
    cut: chex.Array  # [] int32
    resume: chex.Array  # [] int32, cut <= resume <= length[orbit]


@array_dataclass
class Refill:
    """What one recreate put in one gap."""

    value: chex.Array  # [] float32, the whole schedule's expected profit with the gap so filled
    segment: chex.Array  # [W] int32, the windows put in the gap, in order, -1 after `count`
    count: chex.Array  # [] int32
    orbit_fail: chex.Array  # [N] float32, the orbit's new failure-product row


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


def orbit_timeline(problem: Problem, k, seq: chex.Array, length: chex.Array):
    """Orbit k's (begin [W], finish [W], memory [W + 1], energy [W + 1], slew_in [W], fail [N])."""

    def body(carry, t):
        last, ready, memory, energy = carry
        j = jnp.maximum(seq[t], 0)
        has_last = last >= 0
        setup = jnp.where(has_last, problem.setup[k, jnp.maximum(last, 0), j], 0.0)
        slew = jnp.where(has_last, problem.slew[k, jnp.maximum(last, 0), j], 0.0)
        begin = jnp.maximum(problem.start[k, j], jnp.where(has_last, ready + setup, -jnp.inf))
        finish = begin + problem.duration[k, j]
        after = (j, finish, memory + problem.memory_need[k, j], energy + problem.energy_need[k, j] + slew)
        carry_out = jax.tree.map(lambda new, old: jnp.where(t < length, new, old), after, carry)
        return carry_out, (begin, finish, memory, energy, slew)

    start = (jnp.int32(-1), jnp.float32(0.0), jnp.float32(0.0), jnp.float32(0.0))
    (_, _, memory, energy), (begin, finish, mem_before, energy_before, slew) = jax.lax.scan(body, start, jnp.arange(seq.shape[0]))
    valid = jnp.arange(seq.shape[0]) < length
    n = problem.profit.shape[0]
    fail = observed_failure(problem, k, seq, valid, jnp.ones(n, jnp.float32))
    return begin, finish, jnp.append(mem_before, memory), jnp.append(energy_before, energy), slew, fail


def timeline(problem: Problem, schedule: Schedule) -> Timeline:
    m = schedule.seq.shape[0]
    begin, finish, memory, energy, slew_in, fail = jax.vmap(orbit_timeline, in_axes=(None, 0, 0, 0))(
        problem, jnp.arange(m), schedule.seq, schedule.length)
    return Timeline(begin=begin, finish=finish, memory=memory, energy=energy, slew_in=slew_in, fail=fail)


def schedule_value(problem: Problem, line: Timeline) -> chex.Array:
    """[] expected profit: sum_i w_i (1 - prod_k fail_ki)."""
    return jnp.sum(problem.profit * (1.0 - jnp.prod(line.fail, axis=0)))


def outside_failure(fail: chex.Array) -> chex.Array:
    """[M, N]: row k = prod over the orbits other than k (no division, so p = 1 is safe)."""
    ones = jnp.ones_like(fail[:1])
    before = jnp.cumprod(jnp.concatenate([ones, fail[:-1]]), axis=0)
    after = jnp.cumprod(jnp.concatenate([ones, fail[:0:-1]]), axis=0)[::-1]
    return before * after


def sample_move(problem: Problem, schedule: Schedule, key: chex.PRNGKey, other_than=None) -> Move:
    """A random orbit of the instance (with `other_than`: any other, where there is one), and a
    slice of its sequence: half the lanes a short one (at most SMALL_SPAN observations, possibly
    none: pure insertion), half any."""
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
    span = jax.random.randint(k_span, (), 0, jnp.where(short, jnp.minimum(room, SMALL_SPAN), room) + 1)
    return Move(orbit=k.astype(jnp.int32), cut=cut.astype(jnp.int32), resume=(cut + span).astype(jnp.int32))


COMPLETIONS = ("random", "greedy")


def recreate(problem: Problem, schedule: Schedule, line: Timeline, outside: chex.Array, move: Move, key: chex.PRNGKey,
             completion: str = "random") -> Refill:
    """One lane: ruin `move`'s slice and refill the gap (module doc). `completion` (static):
    "random", the density rollout policy (each fitting window a candidate with probability 1/2,
    the densest candidate taken); "greedy", its deterministic counterpart (the densest fitting
    window, always), for the ablation: then lanes differ only by their move."""
    w = problem.task.shape[1]
    k, cut, resume = move.orbit, move.cut, move.resume
    seq, length = schedule.seq[k], schedule.length[k]
    pos = jnp.arange(w)
    head_last = jnp.where(cut > 0, seq[jnp.maximum(cut - 1, 0)], -1)
    has_tail = resume < length
    first = jnp.maximum(seq[jnp.minimum(resume, w - 1)], 0)
    tail_begin = jnp.where(has_tail, line.begin[k, jnp.minimum(resume, w - 1)], jnp.inf)
    tail_memory = line.memory[k, length] - line.memory[k, resume]
    # The tail's slew from its old predecessor is replaced by the one from the last window put in.
    tail_energy = line.energy[k, length] - line.energy[k, resume] - jnp.where(has_tail, line.slew_in[k, jnp.minimum(resume, w - 1)], 0.0)
    keep = (pos < cut) | ((pos >= resume) & (pos < length))
    safe = jnp.maximum(seq, 0)
    used = jnp.zeros(w, bool).at[safe].max(keep)
    kept_fail = observed_failure(problem, k, seq, keep, jnp.ones_like(outside[0]))
    into_tail_setup = jnp.where(has_tail, problem.setup[k, :, first], 0.0)  # [W]: setup from each window to the tail
    into_tail_slew = jnp.where(has_tail, problem.slew[k, :, first], 0.0)
    seed = rollout_seed(key)

    def legal_and_begin(last, time, memory, energy, used):
        has_last = last >= 0
        row = jnp.maximum(last, 0)
        slew = jnp.where(has_last, problem.slew[k, row], 0.0)
        begin = jnp.maximum(problem.start[k], jnp.where(has_last, time + problem.setup[k, row], -jnp.inf))
        finish = begin + problem.duration[k]
        fits = (
            ~used
            & (begin <= problem.latest[k])
            & (finish + into_tail_setup <= tail_begin)
            & (memory + problem.memory_need[k] + tail_memory <= problem.memory_capacity[k])
            & (energy + problem.energy_need[k] + slew + into_tail_slew + tail_energy <= problem.energy_capacity[k])
        )
        return fits, begin, finish, slew

    def body(carry):
        t, last, time, memory, energy, used, fail, segment, _ = carry
        fits, begin, finish, slew = legal_and_begin(last, time, memory, energy, used)
        now = jnp.where(last >= 0, time, 0.0)
        priority = window_priority("density", problem, k, fail[problem.task[k]], finish, now, memory, energy, slew)
        legal = jnp.append(fits, ~jnp.any(fits))
        scores = action_scores(seed, t, w + 1)
        if completion == "greedy":  # the top bit set: every fitting window is a candidate
            scores = scores | jnp.uint32(1 << 31)
        a = choose_by_policy("density", legal, scores, priority)
        go = a < w
        j = jnp.minimum(a, w - 1)
        hit = jnp.arange(fail.shape[0]) == problem.task[k, j]
        return (
            t + go.astype(jnp.int32),
            jnp.where(go, j, last),
            jnp.where(go, finish[j], time),
            jnp.where(go, memory + problem.memory_need[k, j], memory),
            jnp.where(go, energy + problem.energy_need[k, j] + slew[j], energy),
            used | (go & (pos == j)),
            jnp.where(go & hit, fail * (1.0 - problem.p[k, j]), fail),
            jnp.where(go & (pos == t), j, segment),
            go,
        )

    head_time = jnp.where(cut > 0, line.finish[k, jnp.maximum(cut - 1, 0)], 0.0)
    start = (jnp.int32(0), head_last.astype(jnp.int32), head_time, line.memory[k, cut], line.energy[k, cut], used,
             outside[k] * kept_fail, jnp.full(w, -1, jnp.int32), jnp.bool_(True))
    count, *_, fail, segment, _ = jax.lax.while_loop(lambda c: c[-1], body, start)
    orbit_fail = observed_failure(problem, k, segment, segment >= 0, kept_fail)
    return Refill(value=jnp.sum(problem.profit * (1.0 - fail)), segment=segment, count=count, orbit_fail=orbit_fail)


def candidates(problem: Problem, schedule: Schedule, line: Timeline, keys: chex.Array, completion: str = "random",
               orbits_per_move: int = 1) -> Candidate:
    """[B] lanes (lane keys [B, 2]), each a move over `orbits_per_move` (static, 1 or 2) distinct
    orbits: the second is recreated after the first, seeing its new failure products, so a task can
    leave one orbit for another in one move. Every field gains a leading [B]."""

    def lane(key):
        keys = jax.random.split(key, 2 * orbits_per_move + 1)
        rows, refills, moves = line.fail, [], []
        first = sample_move(problem, schedule, keys[-1])
        for d in range(orbits_per_move):
            move = first if d == 0 else sample_move(problem, schedule, keys[2 * d], other_than=first.orbit)
            refill = recreate(problem, schedule, line, outside_failure(rows), move, keys[2 * d + 1], completion)
            rows = rows.at[move.orbit].set(refill.orbit_fail)
            refills.append(refill)
            moves.append(move)
        active = jnp.arange(orbits_per_move) < jnp.minimum(problem.num_orbits, orbits_per_move)
        value = jnp.where(active[-1], refills[-1].value, refills[0].value)
        stack = partial(jax.tree.map, lambda *x: jnp.stack(x))
        return Candidate(value=value, move=stack(*moves), segment=jnp.stack([r.segment for r in refills]),
                         count=jnp.stack([r.count for r in refills]), active=active)

    return jax.vmap(lane)(keys)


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


def combine(schedule: Schedule, found: Candidate, improving: chex.Array) -> tuple[Schedule, chex.Array]:
    """(the schedule with every orbit's best improving one-orbit lane applied at once, [] how many
    orbits changed). found: [B] one-orbit candidates; improving: [B] bool. Each lane's value assumed
    the other orbits unchanged; moves on different orbits interact only through shared tasks, so
    the caller re-values the combination."""
    m, b = schedule.seq.shape[0], found.value.shape[0]
    orbit = found.move.orbit[:, 0]
    value = jnp.where(improving, found.value, -jnp.inf)
    best = jax.ops.segment_max(value, orbit, num_segments=m)  # [M]
    lane = jnp.arange(b)
    chosen = jax.ops.segment_min(jnp.where(improving & (value == best[orbit]), lane, b), orbit, num_segments=m)  # [M], b: none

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


def init_improve(problem: Problem, schedule: Schedule, tolerance=0.0) -> ImproveState:
    value = schedule_value(problem, timeline(problem, schedule))
    zero = jnp.int32(0)
    return ImproveState(schedule=schedule, value=value, best=schedule, best_value=value, tolerance=jnp.float32(tolerance),
                        accepted=zero, improved=zero)


def improve_step(problem: Problem, state: ImproveState, key: chex.PRNGKey, lanes: int, evaluate, cooling=1.0,
                 every_orbit: bool = False) -> ImproveState:
    """One step: `lanes` candidate moves from the current schedule; the best is applied if it
    raises the value, else a random one that stays within state.tolerance * cooling of the best.
    With `every_orbit` (static; one-orbit moves), where lanes raise the value on several orbits,
    the best lane of every such orbit is applied at once (`combine`) if that, re-valued, beats the
    best lane alone: on instances of ~100 orbits a step then improves many orbits, not one.
    `evaluate(problem, schedule, timeline, lane_keys) -> Candidate [B]` is `candidates`, or its
    split over devices."""
    line = timeline(problem, state.schedule)
    k_lanes, k_pick = jax.random.split(key)
    found = evaluate(problem, state.schedule, line, jax.random.split(k_lanes, lanes))
    # The best lane if it raises the value; else a random lane of those that change the value but
    # stay within `tolerance` of the best (a walk off the local optimum, record-to-record travel).
    improving = found.value > state.value
    walk = (found.value != state.value) & (found.value >= state.best_value * (1.0 - state.tolerance * cooling))
    score = jnp.where(improving, 2.0 + found.value - state.value, jnp.where(walk, jax.random.uniform(k_pick, (lanes,)), -1.0))
    b = jnp.argmax(score)  # the first of equal scores: the same lane on any device count
    pick = jax.tree.map(lambda x: x[b], found)
    accept = score[b] >= 0.0
    moved = apply(state.schedule, pick)
    schedule = jax.tree.map(lambda new, old: jnp.where(accept, new, old), moved, state.schedule)
    value = jnp.where(accept, pick.value, state.value)
    if every_orbit and found.move.orbit.shape[1] == 1:
        joint, changed = combine(state.schedule, found, improving)
        joint_value = schedule_value(problem, timeline(problem, joint))
        better_jointly = (changed > 1) & (joint_value > value)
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
                  every_orbit: bool = False) -> ImproveState:
    """Steps first..stop-1 of a pass planned for `horizon` steps: step i uses fold_in(key, i) and
    the tolerance cooled linearly, state.tolerance * (1 - i / horizon) (threshold accepting: wide
    walks early, a pure ascent at the end). A run cut in chunks equals one run."""

    def one(i, s):
        cooling = jnp.clip(1.0 - i / jnp.maximum(horizon, 1), 0.0, 1.0)
        return improve_step(problem, s, jax.random.fold_in(key, i), lanes, evaluate, cooling, every_orbit)

    return jax.lax.fori_loop(first, stop, one, state)
