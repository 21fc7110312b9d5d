"""The batched ruin-and-recreate pass (core/recreate.py, engine/recreate.py, improve/recreate.py):
the move against a plain reference, every candidate against the float64 checker, the pass against
brute force, its start and itself (chunks, compiles, devices in tests/test_parallel.py)."""

from functools import partial

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.check import check_schedule, expected_value
from jaxsat.core import recreate as rc
from jaxsat.core.rollout import action_scores, rollout_seed
from jaxsat.engine import recreate as engine_recreate
from jaxsat.improve import recreate as improve_recreate
from jaxsat.improve.recreate import auto_lanes, auto_reach, most_open, recreate_pass, schedule_arrays
from jaxsat.memory import estimate
from jaxsat.parallel.layout import choose_layout
from jaxsat.problem import pad_instance, stack_problems
from jaxsat.schedule import checked_document, realize, realize_orbit
from jaxsat.settings import Settings

from reference import brute_force_optimum, plain_greedy_windows, plain_recreate, random_tiny_instance

SHAPE = (8, 8, 8)  # every tiny instance padded alike: one compile for the whole file


@pytest.fixture(scope="module")
def cases():
    """(instance, a feasible start: the plain greedy's windows) for 40 tiny instances, fixed and agile."""
    rng = np.random.default_rng(20261216)
    out = []
    for i in range(40):
        inst = random_tiny_instance(rng, f"rc-{i:02d}", agile=i % 2 == 0)
        out.append((inst, plain_greedy_windows(inst)))
    return out


def _arrays(inst, windows):
    problem = jax.tree.map(jnp.asarray, pad_instance(inst, SHAPE))
    schedule = jax.tree.map(jnp.asarray, schedule_arrays(inst, windows, SHAPE))
    return problem, schedule


_timeline = jax.jit(rc.timeline)
REACHES = (128, 3)  # every window of the tiny orbits, and 3 of their 8: the candidate slice and the clipped ruin
_candidates = {(c, d, r): jax.jit(lambda p, s, line, keys, c=c, d=d, r=r: rc.candidates(p, rc.window_order(p), s, line, keys, c, d, r))
               for c in rc.COMPLETIONS for d in (1, 2) for r in REACHES}


def test_timeline_is_the_float64_replay(cases):
    slacked = 0
    for inst, windows in cases:
        problem, schedule = _arrays(inst, windows)
        line = jax.tree.map(np.asarray, _timeline(problem, schedule))
        report = check_schedule(inst, checked_document(inst, realize(inst, windows), {})[0])
        for k, (orbit, seq) in enumerate(zip(inst.orbits, windows)):
            kept = realize_orbit(orbit, seq)[0]
            assert len(kept) == len(seq)
            np.testing.assert_allclose(line.begin[k, : len(seq)], [s - orbit.origin for _, s in kept], atol=1e-4)
            assert line.memory[k, len(seq)] == pytest.approx(report.memory_used[k], abs=1e-4)
            assert line.energy[k, len(seq)] == pytest.approx(report.energy_used[k], abs=1e-4)
            # The slack: observation t started as late as it says, the rest replayed at earliest
            # starts, every later start is within its window; and no later start of t is.
            local_latest = orbit.latest_start - orbit.origin
            for t, j in enumerate(seq):
                assert line.begin[k, t] <= line.slack[k, t] + 1e-4 <= local_latest[j] + 2e-4
                for late, feasible in ((float(line.slack[k, t]), True), (float(line.slack[k, t]) + 1e-2, False)):
                    ready, ok = late + orbit.duration[j], late <= local_latest[j] + 1e-4
                    for a, b in zip(seq[t:], seq[t + 1:]):
                        begin = max(orbit.start[b] - orbit.origin, ready + orbit.setup_time[a, b])
                        ok &= begin <= local_latest[b] + 1e-4
                        ready = begin + orbit.duration[b]
                    assert ok == feasible, (inst.name, k, t, late)
            slacked += len(seq)
        assert float(rc.schedule_value(problem, line)) == pytest.approx(expected_value(inst, windows), rel=1e-5)
    assert slacked > 50  # observations checked (88)


def _lanes(inst, windows, completion, lanes=16, seed=0, orbits_per_move=1, reach=REACHES[0]):
    problem, schedule = _arrays(inst, windows)
    keys = jax.random.split(jax.random.PRNGKey(seed), lanes)
    found = jax.tree.map(np.asarray, _candidates[completion, orbits_per_move, reach](problem, schedule, _timeline(problem, schedule), keys))
    return problem, schedule, keys, found


@pytest.mark.parametrize("span", [0, 5, 8])
def test_a_long_move_ruins_at_most_its_span(cases, span):
    """Half the moves ruin at most SMALL_SPAN observations, half at most `span` (0: any slice):
    on orbits of 30 observations every length up to the span occurs and none beyond it."""
    inst = next(i for i, _ in cases if i.num_orbits >= 2)
    problem = jax.tree.map(jnp.asarray, pad_instance(inst, SHAPE))
    schedule = rc.Schedule(seq=jnp.tile(jnp.arange(40, dtype=jnp.int32), (SHAPE[0], 1)), length=jnp.full(SHAPE[0], 30, jnp.int32))
    keys = jax.random.split(jax.random.PRNGKey(span), 4000)
    moves = jax.vmap(lambda key: rc.sample_move(problem, schedule, key, span=span))(keys)
    ruined = np.asarray(moves.resume - moves.cut)
    assert (np.asarray(moves.orbit) < inst.num_orbits).all() and (np.asarray(moves.resume) <= 30).all()
    most = 30 if span == 0 else span
    assert ruined.min() == 0 and ruined.max() <= most
    assert set(range(min(most, 20) + 1)) <= set(ruined.tolist())  # every length up to the span (or 20) is drawn
    assert np.mean(ruined <= rc.SMALL_SPAN) > 0.5  # the short half, and long moves that drew a short slice


@pytest.mark.parametrize("long_every", [0, 1, 4])
def test_every_long_every_th_step_lets_long_moves_ruin_any_slice(cases, long_every):
    """improve_steps hands its lanes span 0 (any slice) on steps i with i % long_every ==
    long_every - 1 and the given span on the others; the steps 2..9 of a run cut at step 2."""
    inst, windows = cases[0]
    problem, schedule = _arrays(inst, windows)
    seen = []

    def spy(problem, order, schedule, line, span, keys):
        jax.debug.callback(seen.append, span, ordered=True)
        return rc.candidates(problem, order, schedule, line, keys, span=span)

    state = rc.init_improve(problem, schedule)
    run = jax.jit(lambda s, first: rc.improve_steps(problem, s, jax.random.PRNGKey(0), first, 10, 10, 8, spy, span=6,
                                                    long_every=long_every))
    jax.block_until_ready(run(state, 2))
    want = [0 if long_every and i % long_every == long_every - 1 else 6 for i in range(2, 10)]
    assert [int(x) for x in seen] == want
    assert (0 in want) == (long_every > 0)


def test_every_pair_every_th_step_is_a_two_orbit_step(cases):
    """improve_steps with pair_every 3 equals improve_step called step by step, with two-orbit
    candidates (and no every-orbit combination) on steps i with i % 3 == 2 and the one-orbit walk
    in every orbit on the others; steps 0..7, cut at step 2."""

    def one_orbit(problem, order, schedule, line, span, keys):
        return rc.candidates(problem, order, schedule, line, keys, span=span)

    def two_orbits(problem, order, schedule, line, span, keys):
        return rc.candidates(problem, order, schedule, line, keys, orbits_per_move=2, span=span)

    key = jax.random.PRNGKey(3)
    run = jax.jit(lambda p, s, first, stop: rc.improve_steps(p, s, key, first, stop, 8, 16, one_orbit, every_orbit=True,
                                                             orbit_walk=True, pair_every=3, pair_evaluate=two_orbits))
    single = jax.jit(lambda p, s, i, span: rc.improve_step(p, s, jax.random.fold_in(key, i), 16, one_orbit, 1.0 - i / 8, True,
                                                            None, span, True))
    pair = jax.jit(lambda p, s, i, span: rc.improve_step(p, s, jax.random.fold_in(key, i), 16, two_orbits, 1.0 - i / 8, False,
                                                          None, span, True))
    for inst, windows in cases[:4]:
        problem, schedule = _arrays(inst, windows)
        start = rc.init_improve(problem, schedule, 0.05, orbit_walk=True)
        got = run(problem, run(problem, start, 0, 2), 2, 8)
        state, pairs = start, 0
        for i in range(8):
            span = 0 if i % rc.LONG_EVERY == rc.LONG_EVERY - 1 else rc.LONG_SPAN
            step = pair if i % 3 == 2 else single
            pairs += step is pair
            state = step(problem, state, jnp.int32(i), jnp.int32(span))
        chex.assert_trees_all_equal(got, state)
        assert pairs == 2


def test_two_orbit_steps_leave_what_one_orbit_moves_cannot(cases):
    """9-10_s0_06 (data/sets) from the schedule the default pipeline stopped at (48.7407, 39,581
    one-orbit steps at 10 s without a gain): its optimum, 49.1482 (data/optima.json), moves three
    tasks over three orbits, and each orbit's part alone loses. One-orbit steps stay put; with a
    two-orbit step every fourth, the pass reaches the optimum. Both runs are checked schedules."""
    import json
    from pathlib import Path

    from jaxsat.instance import load_instance

    root = Path(__file__).resolve().parent.parent
    inst = load_instance(root / "data" / "sets" / "9-10" / "9-10_s0_06.json")
    optimum = json.loads((root / "data" / "optima.json").read_text())["optima"]["9-10_s0_06"]["value"]
    stuck = [[1], [0, 3], [4, 5], [2, 6], [0, 3], [0], [2, 3], [1], [0, 4, 5]]
    start = expected_value(inst, stuck)
    assert start == pytest.approx(48.7407, abs=1e-4) and optimum == pytest.approx(49.1482, abs=1e-4)
    kw = dict(lanes=64, steps=400, seed=0, every_orbit=True, orbit_walk=True)
    (alone,) = recreate_pass([inst], [stuck], **kw)
    (paired,) = recreate_pass([inst], [stuck], pair_every=4, **kw)
    assert alone.value == pytest.approx(start, abs=1e-9)
    assert paired.value == pytest.approx(optimum, abs=1e-6)
    for r in (alone, paired):
        plan = realize(inst, r.windows)
        report = check_schedule(inst, checked_document(inst, plan, {})[0])
        assert plan.repaired == 0 and report.feasible and report.value == pytest.approx(r.value, abs=1e-9)


@pytest.mark.parametrize("reach", REACHES)
@pytest.mark.parametrize("completion", rc.COMPLETIONS)
def test_each_move_equals_the_plain_reference(cases, completion, reach):
    w = SHAPE[1]
    compared = clipped = 0
    for case, (inst, windows) in enumerate(cases):
        problem, schedule, keys, found = _lanes(inst, windows, completion, seed=case, reach=reach)
        padded = jax.tree.map(np.asarray, pad_instance(inst, SHAPE))
        seq = [list(s) for s in windows] + [[] for _ in range(SHAPE[0] - inst.num_orbits)]
        for lane, key in enumerate(keys):
            k_move, k_roll = jax.random.split(key, 3)[2], jax.random.split(key, 3)[1]  # candidates' key layout
            sampled = rc.sample_move(problem, schedule, k_move)
            seed = rollout_seed(k_roll)
            scores = np.asarray(action_scores(seed, jnp.arange(w + 1), w + 1))  # by window id
            move = found.move
            k, cut, resume = int(move.orbit[lane, 0]), int(move.cut[lane, 0]), int(move.resume[lane, 0])
            assert (k, cut) == (int(sampled.orbit), int(sampled.cut))
            assert 0 <= k < inst.num_orbits and 0 <= cut <= resume <= int(sampled.resume) <= len(seq[k])
            want, want_resume = plain_recreate(padded, seq, k, cut, int(sampled.resume), scores, completion == "greedy", reach)
            assert resume == want_resume, (inst.name, lane)
            count = int(found.count[lane, 0])
            assert found.segment[lane, 0, :count].tolist() == want, (inst.name, lane, k, cut, resume)
            assert (found.segment[lane, 0, count:] == -1).all()
            compared += 1
            clipped += resume < int(sampled.resume)
    assert compared == 16 * len(cases)
    assert clipped >= 5 if reach < w else clipped == 0  # a short reach does end slices early (measured: 9 of 640 lanes)


def test_lane_groups_change_no_result(cases):
    """Refilling the lanes in batches sorted by ruin length (LANE_GROUPS) gives every lane the same
    move, refill and value, bit for bit, as one batch: 3 groups of 16 lanes pad the last batch."""
    grouped = {g: jax.jit(lambda p, s, line, keys, span, g=g: rc.candidates(p, rc.window_order(p), s, line, keys, span=span, groups=g))
               for g in (1, 3, 4)}
    differ = 0
    for case, (inst, windows) in enumerate(cases[:12]):
        problem, schedule = _arrays(inst, windows)
        line = _timeline(problem, schedule)
        keys = jax.random.split(jax.random.PRNGKey(500 + case), 16)
        for span in (0, 2):
            one = grouped[1](problem, schedule, line, keys, span)
            ruined = np.asarray(one.move.resume - one.move.cut)[:, 0]
            differ += len(set(ruined.tolist())) > 1  # the sort does reorder these lanes
            for g in (3, 4):
                chex.assert_trees_all_equal(one, grouped[g](problem, schedule, line, keys, span))
    assert differ >= 12


@pytest.mark.parametrize("orbits_per_move,reach", [(1, REACHES[0]), (2, REACHES[0]), (1, REACHES[1])])
def test_every_candidate_is_feasible_and_valued_as_the_checker_does(cases, orbits_per_move, reach):
    moved = 0
    for case, (inst, windows) in enumerate(cases):
        problem, schedule, _, found = _lanes(inst, windows, "random", lanes=32, seed=100 + case, orbits_per_move=orbits_per_move,
                                             reach=reach)
        if orbits_per_move == 2:
            orbits = found.move.orbit
            assert ((orbits[:, 0] != orbits[:, 1]) == (inst.num_orbits > 1)).all()
            assert (found.active[:, 1] == (inst.num_orbits > 1)).all()
        for lane in range(32):
            pick = jax.tree.map(lambda x, lane=lane: jnp.asarray(x[lane]), found)
            new = rc.apply(schedule, pick)
            seq, length = np.asarray(new.seq), np.asarray(new.length)
            assert (seq[inst.num_orbits:] == -1).all()
            proposed = [seq[k, : length[k]].tolist() for k in range(inst.num_orbits)]
            plan = realize(inst, proposed)
            assert plan.repaired == 0, (inst.name, lane, proposed)  # float64 keeps every observation
            assert check_schedule(inst, checked_document(inst, plan, {})[0]).feasible
            assert float(pick.value) == pytest.approx(expected_value(inst, proposed), rel=1e-5, abs=1e-5)
            moved += proposed != windows
    assert moved > (100 if reach >= SHAPE[1] else 50)  # the moves do change schedules (3 windows a gap: 100 of 1280)


def test_every_orbit_combination_applies_each_orbits_best_improving_lane(cases):
    """combine == a plain loop: per orbit, the first lane of highest value among the improving ones
    on that orbit, spliced into that orbit alone (NumPy); the combined schedule is feasible in
    float64. And a pass with every-orbit acceptance never ends below its start, and reaches the
    brute-force optimum from empty schedules as often as the plain one."""
    combined = 0
    for case, (inst, greedy) in enumerate(cases):
        windows = greedy if case % 2 else [[] for _ in inst.orbits]  # from empty, most orbits can improve
        problem, schedule, _, found = _lanes(inst, windows, "random", lanes=32, seed=300 + case)
        value = expected_value(inst, windows)
        improving = found.value > value + 1e-6
        choice = jnp.where(jnp.asarray(improving), jnp.asarray(found.value), -jnp.inf)
        joint, changed = jax.jit(rc.combine)(schedule, jax.tree.map(jnp.asarray, found), choice)
        want = [list(s) for s in windows]
        touched = 0
        for k in range(inst.num_orbits):
            lanes = [b for b in range(32) if improving[b] and found.move.orbit[b, 0] == k]
            if not lanes:
                continue
            top = max(found.value[b] for b in lanes)
            b = next(b for b in lanes if found.value[b] == top)
            cut, resume, count = int(found.move.cut[b, 0]), int(found.move.resume[b, 0]), int(found.count[b, 0])
            want[k] = want[k][:cut] + found.segment[b, 0, :count].tolist() + want[k][resume:]
            touched += 1
        seq, length = np.asarray(joint.seq), np.asarray(joint.length)
        assert [seq[k, : length[k]].tolist() for k in range(inst.num_orbits)] == want, inst.name
        assert int(changed) == touched
        assert realize(inst, want).repaired == 0
        combined += touched > 1
    assert combined >= 8  # several orbits improved in one step (measured: 10 of the 40)
    instances = [inst for inst, _ in cases]
    starts = [w for _, w in cases]
    every = recreate_pass(instances, starts, lanes=16, steps=30, seed=2, every_orbit=True)
    for inst, start, r in zip(instances, starts, every):
        assert r.value >= expected_value(inst, start) and r.value == expected_value(inst, r.windows)


def test_the_walk_in_every_orbit_takes_each_orbits_lane_within_its_share(cases, optima):
    """walk_choice + combine == a plain loop: per orbit, among its improving lanes and its walk
    lanes (lane_scores) whose value gives up at most 1 / M of the room to the walk's floor, the
    first of highest score, spliced into that orbit alone; orbits whose lanes only walk do move.
    A step with the orbit walk stays at or above the floor; the pass with it never ends below its
    start and reaches the brute-force optima as the plain pass does."""
    walked = combined = 0
    tolerance = 0.3  # wide, so that the tiny orbits have walk lanes within their share

    def evaluate(p, o, s, line, span, keys):
        return rc.candidates(p, o, s, line, keys, span=span)

    step = jax.jit(lambda p, st, key: rc.improve_step(p, st, key, 32, evaluate, 1.0, every_orbit=True, orbit_walk=True))
    for case, (inst, greedy) in enumerate(cases):
        problem, schedule, _, found = _lanes(inst, greedy, "random", lanes=32, seed=700 + case)
        value = np.float32(expected_value(inst, greedy))
        state = rc.ImproveState(schedule=schedule, value=jnp.float32(value), best=schedule, best_value=jnp.float32(value),
                                tolerance=jnp.float32(tolerance), accepted=jnp.int32(0), improved=jnp.int32(0))
        improving, score = jax.jit(rc.lane_scores)(jnp.asarray(found.value), state, jnp.float32(1.0), jax.random.PRNGKey(case),
                                                   ~jax.jit(rc.unchanged)(schedule, jax.tree.map(jnp.asarray, found)))
        choice = jax.jit(rc.walk_choice)(problem, jnp.asarray(found.value), state, jnp.float32(1.0), improving, score)
        joint, changed = jax.jit(rc.combine)(schedule, jax.tree.map(jnp.asarray, found), choice)
        improving, score = np.asarray(improving), np.asarray(score)
        floor = value * (np.float32(1) - np.float32(tolerance))  # walk_floor at cooling 1, in float32 as the step
        share = value - (value - floor) / np.float32(inst.num_orbits)
        want, touched = [list(w) for w in greedy], 0
        for k in range(inst.num_orbits):
            lanes = [b for b in range(32) if found.move.orbit[b, 0] == k
                     and (improving[b] or (score[b] >= 0 and found.value[b] >= share - 4 * np.spacing(share)))]  # a few ulps: XLA may fuse
            if not lanes:
                continue
            b = max(lanes, key=lambda b: (score[b], -b))
            walked += not improving[b]
            cut, resume, count = int(found.move.cut[b, 0]), int(found.move.resume[b, 0]), int(found.count[b, 0])
            want[k] = want[k][:cut] + found.segment[b, 0, :count].tolist() + want[k][resume:]
            touched += 1
        seq, length = np.asarray(joint.seq), np.asarray(joint.length)
        assert [seq[k, : length[k]].tolist() for k in range(inst.num_orbits)] == want, inst.name
        assert int(changed) == touched and realize(inst, want).repaired == 0
        combined += touched > 1
        after = step(problem, state, jax.random.PRNGKey(case))
        assert float(after.value) >= float(rc.walk_floor(state, 1.0))
        assert float(after.value) == pytest.approx(expected_value(inst, [np.asarray(after.schedule.seq)[k, : int(after.schedule.length[k])]
                                                                         .tolist() for k in range(inst.num_orbits)]), rel=1e-5)
    assert walked >= 10 and combined >= 4  # orbits that only walk do move, several at once (measured: 17 and 6)
    instances = [inst for inst, _ in cases]
    starts = [w for _, w in cases]
    for start, steps in ((starts, 20), ([[[] for _ in inst.orbits] for inst in instances], 200)):
        results = recreate_pass(instances, start, lanes=32, steps=steps, seed=0, tolerance=tolerance, every_orbit=True, orbit_walk=True)
        for inst, begin, r in zip(instances, start, results):
            assert expected_value(inst, begin) <= r.value == expected_value(inst, r.windows)
            assert realize(inst, r.windows).repaired == 0
    values = np.array([r.value for r in results])  # from empty schedules
    assert (values <= optima + 1e-9).all()
    assert np.sum(np.isclose(values, optima, rtol=1e-9)) >= 38  # as the plain pass (measured: 40 of 40)


def test_a_lane_that_puts_back_what_it_ruined_is_no_move(cases):
    """`unchanged` is True exactly for the lanes whose refill equals the slice they ruined (a
    plain comparison of the rebuilt orbit with the old one), and lane_scores takes such a lane for
    neither a gain nor a walk whatever its float32 value (an ulp off the current one); a real gain
    wins; without one the walk picks only changing lanes within the tolerance of the best."""
    noops = moves = 0
    for case, (inst, greedy) in enumerate(cases[:20]):
        problem, schedule, _, found = _lanes(inst, greedy, "random", lanes=32, seed=500 + case)
        got = np.asarray(jax.jit(rc.unchanged)(schedule, jax.tree.map(jnp.asarray, found)))
        for b in range(32):
            k, cut, resume, count = (int(found.move.orbit[b, 0]), int(found.move.cut[b, 0]), int(found.move.resume[b, 0]),
                                     int(found.count[b, 0]))
            rebuilt = greedy[k][:cut] + found.segment[b, 0, :count].tolist() + greedy[k][resume:]
            assert got[b] == (rebuilt == greedy[k]), (inst.name, b)
            noops += bool(got[b])
            moves += not got[b]
    assert noops > 20 and moves > 20  # both kinds met (measured: many of each)
    state = rc.ImproveState(schedule=None, value=jnp.float32(240.0), best=None, best_value=jnp.float32(240.0),
                            tolerance=jnp.float32(0.01), accepted=jnp.int32(0), improved=jnp.int32(0))
    ulp = float(np.spacing(np.float32(240.0)))
    values = jnp.asarray([240.0 + ulp, 240.0 - 2 * ulp, 239.0, 230.0, 240.5], jnp.float32)
    changes = jnp.asarray([False, False, True, True, False])  # the gain of 0.5 comes from a lane that changes nothing
    scores = jax.jit(rc.lane_scores)
    for seed in range(20):
        improving, score = scores(values, state, jnp.float32(1.0), jax.random.PRNGKey(seed), changes)
        assert not np.any(improving) and int(jnp.argmax(score)) == 2 and np.all(np.asarray(score)[[0, 1, 3, 4]] < 0)
    improving, score = scores(values, state, jnp.float32(1.0), jax.random.PRNGKey(0), jnp.asarray([True, False, True, True, True]))
    assert np.flatnonzero(np.asarray(improving)).tolist() == [0, 4] and int(jnp.argmax(score)) == 4
    _, score = scores(values, state, jnp.float32(0.0), jax.random.PRNGKey(0), changes)  # cooled: no walk at all
    assert np.all(np.asarray(score) < 0)


def test_the_walks_tolerance_shrinks_past_sixteen_orbits(cases):
    """init_improve keeps the tolerance as given up to TOLERANCE_ORBITS orbits and scales it beyond:
    by TOLERANCE_ORBITS / M for the one-lane walk (a move rebuilds one of M orbits), by its square
    root where every orbit walks at once; so a walk that 16 orbits allow is refused at 64 by the
    one-lane rule and allowed by the other."""
    inst, greedy = cases[0]
    problem, schedule = _arrays(inst, greedy)
    for orbit_walk, scale in ((False, lambda m: 16 / m), (True, lambda m: np.sqrt(16 / m))):
        init = jax.jit(partial(rc.init_improve, orbit_walk=orbit_walk))
        got = {m: float(init(problem.replace(num_orbits=jnp.int32(m)), schedule, 0.01).tolerance) for m in (1, 9, 16, 32, 104)}
        assert got[1] == got[9] == got[16] == np.float32(0.01)
        assert got[32] == pytest.approx(0.01 * scale(32), rel=1e-6) and got[104] == pytest.approx(0.01 * scale(104), rel=1e-6)
        values = jnp.asarray([99.6], jnp.float32)  # 0.4 % below the best: within 0.01 and 0.005, not within 0.0025
        for m, walks in ((16, True), (64, orbit_walk)):
            state = init(problem.replace(num_orbits=jnp.int32(m)), schedule, 0.01).replace(value=jnp.float32(100.0),
                                                                                           best_value=jnp.float32(100.0))
            _, score = jax.jit(rc.lane_scores)(values, state, jnp.float32(1.0), jax.random.PRNGKey(0), jnp.asarray([True]))
            assert (float(score[0]) >= 0) == walks, (orbit_walk, m)


def test_the_automatic_reach_covers_the_most_windows_open_at_once(cases, monkeypatch):
    """most_open == a count at every window's start and latest start; auto_reach is REACH_SLACK
    times it in REACH_STEP steps, or every window where that is over REACH_SHARE of the widest orbit's."""
    monkeypatch.setattr(improve_recreate, "REACH_STEP", 2)
    kinds = set()
    for inst, _ in cases:
        counts = [int(np.sum((o.start <= t) & (o.latest_start >= t))) for o in inst.orbits
                  for t in np.concatenate([o.start, o.latest_start])]
        assert most_open(inst) == max(counts, default=0)
        reach, widest = auto_reach([inst]), max(o.num_windows for o in inst.orbits)
        need = 2 * max(1, int(np.ceil(1.25 * max(counts, default=0) / 2)))
        assert reach == (rc.EVERY_WINDOW if need > widest / 4 else need)
        kinds.add(reach == rc.EVERY_WINDOW)
        kinds.add(max(counts) > 1)
    assert kinds == {True, False}  # both branches, and agile orbits with overlapping windows


def test_the_automatic_lanes_follow_the_orbit_count(cases, monkeypatch):
    """lanes 0 runs WIDE_LANES per chain on a bucket with WIDE_ORBITS orbits or more and
    NARROW_LANES below: the same schedules as those lanes given, recorded in the result, and
    counted by the memory guard."""
    monkeypatch.setattr(improve_recreate, "WIDE_ORBITS", 3)
    monkeypatch.setattr(improve_recreate, "NARROW_LANES", 4)
    monkeypatch.setattr(improve_recreate, "WIDE_LANES", 8)
    wide = [(i, w) for i, w in cases if i.num_orbits >= 3][:3]
    narrow = [(i, w) for i, w in cases if i.num_orbits < 3][:3]
    assert len(wide) == len(narrow) == 3
    assert auto_lanes([i for i, _ in wide]) == 8 and auto_lanes([i for i, _ in narrow]) == 4
    assert auto_lanes([wide[0][0], narrow[0][0]]) == 8  # a bucket takes its widest instance's
    for group, lanes in ((wide, 8), (narrow, 4)):
        insts, starts = [i for i, _ in group], [w for _, w in group]
        auto = recreate_pass(insts, starts, lanes=0, steps=6, seed=4, tolerance=0.5, chains=2)
        given = recreate_pass(insts, starts, lanes=lanes, steps=6, seed=4, tolerance=0.5, chains=2)
        other = recreate_pass(insts, starts, lanes=12 - lanes, steps=6, seed=4, tolerance=0.5, chains=2)
        assert [a.windows for a in auto] == [g.windows for g in given]
        assert all(a.lanes == 2 * lanes and a.rollouts == 6 * 2 * lanes for a in auto)
        assert [a.lanes for a in auto] != [o.lanes for o in other]
    monkeypatch.setattr(improve_recreate, "WIDE_LANES", 1 << 16)  # large enough that the pass is the largest stage
    monkeypatch.setattr(improve_recreate, "NARROW_LANES", 1 << 15)
    tiny = Settings(simulations=1, batch_rollouts=1)
    insts = [i for i, _ in wide]
    assert estimate(insts, tiny) == estimate(insts, tiny.replace(recreate_lanes=1 << 16))
    assert estimate(insts, tiny)[0] > estimate(insts, tiny.replace(recreate_lanes=1 << 15))[0]


@pytest.fixture(scope="module")
def optima(cases):
    return np.array([brute_force_optimum(inst) for inst, _ in cases])


def test_pass_from_empty_reaches_the_brute_force_optimum(cases, optima):
    instances = [inst for inst, _ in cases]
    empty = [[[] for _ in inst.orbits] for inst in instances]
    results = recreate_pass(instances, empty, lanes=32, steps=200, seed=0)
    values = np.array([r.value for r in results])
    assert all(r.start_value == 0.0 for r in results)
    assert (values <= optima + 1e-9).all()
    # Measured: 38 of the 40 at this budget (seed 0), 99.81 % of the optima in total.
    assert np.sum(np.isclose(values, optima, rtol=1e-9)) >= 38
    assert values.sum() >= 0.995 * optima.sum()
    for inst, r in zip(instances, results):
        assert expected_value(inst, r.windows) == r.value
        assert realize(inst, r.windows).repaired == 0


def test_pass_never_returns_less_than_its_start(cases):
    instances = [inst for inst, _ in cases]
    starts = [w for _, w in cases]
    results = recreate_pass(instances, starts, lanes=8, steps=5, seed=1, tolerance=0.5)
    for inst, start, r in zip(instances, starts, results):
        assert r.value >= expected_value(inst, start)
        assert r.value == expected_value(inst, r.windows)
    # Three chains per instance: the best of them, never below one chain with the first chain's keys.
    three = recreate_pass(instances, starts, lanes=8, steps=5, seed=1, tolerance=0.5, chains=3)
    assert all(t.value >= r.value for t, r in zip(three, results))
    assert all(t.lanes == 24 for t in three)


def test_chunks_equal_one_run_and_the_step_compiles_once(cases, monkeypatch):
    """One trace of the step per signature, whatever the chunking, the budget or the time limit;
    a run cut into chunks equals one run; another shape traces again (the guard is live)."""
    engine_recreate._EXECUTABLES.clear()
    chex.clear_trace_counter()
    monkeypatch.setattr(engine_recreate, "_steps", chex.assert_max_traces(engine_recreate._steps, n=1))
    instances = [inst for inst, _ in cases[:4]]
    starts = [w for _, w in cases[:4]]
    problems = stack_problems([pad_instance(i, SHAPE) for i in instances])
    schedules = jax.tree.map(lambda *x: jnp.asarray(np.stack(x)), *[schedule_arrays(i, w, SHAPE) for i, w in cases[:4]])
    keys = jnp.stack([jax.random.PRNGKey(i) for i in range(4)])
    compiled, _ = engine_recreate.compiled_recreate(problems, schedules, keys, 16, "random", 1, choose_layout(4, 1))
    start = compiled.init(problems, schedules, jnp.float32(0.01))
    whole = compiled.steps(problems, start, keys, jnp.int32(0), jnp.int32(12), jnp.int32(12))
    half = compiled.steps(problems, start, keys, jnp.int32(0), jnp.int32(5), jnp.int32(12))
    half = compiled.steps(problems, half, keys, jnp.int32(5), jnp.int32(12), jnp.int32(12))
    chex.assert_trees_all_equal(whole, half)
    assert (np.asarray(whole.best_value) >= np.asarray(start.value)).all()
    recreate_pass(instances, starts, lanes=16, steps=7, seed=2)
    recreate_pass(instances[::-1], starts[::-1], lanes=16, steps=1000, seed=3, time_limit=0.3)
    with pytest.raises(AssertionError, match="traced > 1"):
        recreate_pass(instances[:1], starts[:1], lanes=16, steps=2)  # one instance: another batch shape
    engine_recreate._EXECUTABLES.clear()


def test_same_seed_same_schedules_and_the_seed_matters(cases):
    instances = [inst for inst, _ in cases[:12]]
    empty = [[[] for _ in inst.orbits] for inst in instances]
    a = recreate_pass(instances, empty, lanes=4, steps=6, seed=5)
    b = recreate_pass(instances, empty, lanes=4, steps=6, seed=5)
    c = recreate_pass(instances, empty, lanes=4, steps=6, seed=6)
    assert [r.windows for r in a] == [r.windows for r in b]
    assert [r.windows for r in a] != [r.windows for r in c]
    # An instance alone gets what it gets in the batch (keys by name, not by position).
    alone = recreate_pass(instances[3:4], empty[3:4], lanes=4, steps=6, seed=5)
    assert alone[0].windows == a[3].windows


def test_values_are_the_same_bits_in_any_batch():
    """`Marginals.base` and `schedule_value` sum per-task terms (`profit_sum`): the same bits for
    an instance alone and in a batch of two, where a float32 jnp.sum came out an ulp apart on this
    21-120 instance's base (so its schedules differed between 1 and 2 devices); and within the
    fixed-point grid of the float64 sum."""
    from jaxsat.baselines.greedy import greedy_windows
    from jaxsat.generate import generate_instance
    from jaxsat.problem import bucket_shape

    inst = generate_instance("21-120", 0, 0)
    shape = bucket_shape(inst)
    problem = pad_instance(inst, shape)
    schedule = jax.tree.map(jnp.asarray, schedule_arrays(inst, greedy_windows(inst), shape))

    def values(p, s):
        line = rc.timeline(p, s)
        return rc.marginals(p, s, line.fail).base, rc.schedule_value(p, line)

    batched = jax.jit(jax.vmap(values))
    two = batched(stack_problems([problem] * 2), jax.tree.map(lambda x: jnp.stack([x, x]), schedule))
    one = batched(stack_problems([problem]), jax.tree.map(lambda x: x[None], schedule))
    for a, b in zip(two, one):
        assert np.array_equal(np.asarray(a)[0], np.asarray(b)[0]) and np.array_equal(np.asarray(a)[1], np.asarray(b)[0])
    base, value = np.asarray(one[0][0], np.float64), float(one[1][0])
    line = jax.jit(rc.timeline)(problem, schedule)
    fail = np.asarray(line.fail, np.float64)
    profit = np.asarray(problem.profit, np.float64)
    others = np.array([np.prod(np.delete(fail, k, axis=0), axis=0) for k in range(fail.shape[0])])
    grid = len(profit) * profit.max() / 2**29  # the fixed-point grid, at most (rounding half of it per term)
    assert np.allclose(base, (profit * (1 - others)).sum(axis=1), rtol=1e-6, atol=len(profit) * grid)
    assert value == pytest.approx(expected_value(inst, greedy_windows(inst)), rel=1e-5)
