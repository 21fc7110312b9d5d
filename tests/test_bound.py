"""The Lagrangian bound (jaxsat/bound/): never below the optimum (brute force on 240 random tiny
instances, fixed and agile windows, budgets that bind; CP-SAT's proven optimum on 9-10 files), the
orbit DP equal to a plain enumeration, the bound never rising with more iterations, the command."""

from functools import partial
from pathlib import Path

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxsat.baselines.greedy import solve_greedy
from jaxsat.bound import dual_problem, lagrangian_bounds, longest_path
from jaxsat.bound.lagrange import MEMORY_UNITS
from jaxsat.cli import main
from jaxsat.instance import load_instance

from reference import brute_force_optimum, random_tiny_instance

ROOT = Path(__file__).parent.parent


@pytest.fixture(scope="module")
def tiny_pairs():
    rng = np.random.default_rng(20261216)
    insts = [random_tiny_instance(rng, f"b{i:03d}", agile=i % 2 == 0) for i in range(240)]
    return insts, np.array([brute_force_optimum(inst) for inst in insts])


def test_bound_is_never_below_the_brute_force_optimum(tiny_pairs):
    insts, optima = tiny_pairs
    greedy = [solve_greedy(inst) for inst in insts]
    starts = [[[o["window"] for o in seq] for seq in g.document["orbits"]] for g in greedy]
    bounds = np.array([r.bound for r in lagrangian_bounds(insts, [g.report.value for g in greedy], 150, starts=starts)])
    assert np.all(bounds >= optima - 1e-9), np.flatnonzero(bounds < optima - 1e-9)
    fixed = np.arange(len(insts)) % 2 == 1
    # informative, not loose: on fixed windows the bound is within a few % of the optimum on average
    gap = (bounds - optima) / np.maximum(optima, 1e-9)
    assert np.mean(gap[fixed & (optima > 0)]) < 0.10, np.mean(gap[fixed & (optima > 0)])


def test_bound_never_rises_with_more_iterations(tiny_pairs):
    insts, optima = tiny_pairs
    runs = [np.array([r.bound for r in lagrangian_bounds(insts[:40], iterations=n, chunk=10)]) for n in (10, 40, 160)]
    assert np.all(runs[1] <= runs[0] + 1e-12) and np.all(runs[2] <= runs[1] + 1e-12)
    assert np.all(runs[2] >= optima[:40] - 1e-9) and np.sum(runs[2] < runs[0] - 1e-9) > 20  # and it does fall


@pytest.fixture
def traced_descend(monkeypatch):
    """The bound's dual step, allowed one trace (chex.assert_max_traces), in place of lagrange._descend."""
    from jaxsat.bound import lagrange

    chex.clear_trace_counter()
    traced = jax.jit(chex.assert_max_traces(lagrange._descend_steps, n=1), static_argnames=lagrange.DESCEND_STATIC)
    monkeypatch.setattr(lagrange, "_descend", traced)
    return traced


def test_dual_step_compiles_once_across_chunks(tiny_pairs, traced_descend):
    """A timed bound runs in chunks: every chunk after the first reuses its executable (the first
    chunk's inputs once were weakly typed, and the second chunk compiled again)."""
    from jaxsat.bound import lagrange

    insts, _ = tiny_pairs
    results = lagrange.lagrangian_bounds(insts[1:8:2], iterations=30, chunk=10)  # fixed windows: the ordered DP
    assert all(r.iterations == 30 for r in results)


def test_background_compile_is_the_one_the_bound_uses(tiny_pairs, traced_descend):
    """The pipeline compiles the dual step beside the search (compile_in_background); the bound
    that follows, with another start, runs on that executable (one trace in all) and on the batch
    the thread built, with the bounds the bound builds for itself."""
    from jaxsat.bound import lagrange

    traced = traced_descend
    insts, optima = tiny_pairs
    batch = insts[0:10:2]  # agile windows: the knapsack kernel
    prepared = lagrange.compile_in_background(batch, iterations=20, chunk=10)()
    assert prepared is not None and traced._cache_size() == 1
    targets = [0.5 * v for v in optima[0:10:2]]
    results = lagrange.lagrangian_bounds(batch, targets, iterations=20, chunk=10, prepared=prepared)
    assert traced._cache_size() == 1 and all(r.bound >= v - 1e-9 for r, v in zip(results, optima[0:10:2]))
    own = lagrange.lagrangian_bounds(batch, targets, iterations=20, chunk=10)
    assert [r.bound for r in own] == [r.bound for r in results]


def test_the_bound_compiles_after_the_greedy_warm_start(monkeypatch):
    """Under a time limit the bound's dual step compiles in a thread beside the search, not beside
    greedy: its tracing holds the interpreter greedy's Python loop needs (15-300 at 2 s per
    instance: greedy was cut at its deadline on every instance, 1273 of 1523 on one)."""
    from jaxsat import pipeline
    from jaxsat.settings import Settings

    events = []
    warm, compile_ = pipeline._warm_start, pipeline.compile_in_background
    monkeypatch.setattr(pipeline, "_warm_start", lambda *a, **k: (events.append("greedy"), warm(*a, **k))[1])
    monkeypatch.setattr(pipeline, "compile_in_background", lambda *a, **k: (events.append("compile"), compile_(*a, **k))[1])
    inst = load_instance(sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[0])
    settings = Settings(time_limit=1.0, simulations=8, batch_rollouts=16, recreate_lanes=8, devices=1, bound_iterations=20,
                        proof_sets=0)
    result = pipeline.solve_instances([inst], settings)[0]
    assert events == ["greedy", "compile"] and result.info.details["warm_start"]["complete"]


def test_timed_term_bounds_agile_instances_tighter_than_the_knapsack(tiny_pairs, monkeypatch):
    """A batch without a sequenced orbit takes the timed term (time-indexed paths, setups kept):
    never below the brute-force optimum, and closer to it than the unsequenced knapsack term
    (grid_step None) from the same start."""
    from jaxsat.bound import lagrange

    insts, optima = tiny_pairs
    pick = [r for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]])]
    batch, opt = [insts[r] for r in pick], optima[pick]
    assert len(batch) >= 40 and lagrange._batch(batch)[2] == "timed"
    timed = np.array([r.bound for r in lagrangian_bounds(batch, iterations=150)])
    assert np.all(timed >= opt - 1e-9), np.flatnonzero(timed < opt - 1e-9)
    monkeypatch.setattr(lagrange, "grid_step", lambda *_: None)
    assert lagrange._batch(batch)[2] == "knapsack"
    knapsack = np.array([r.bound for r in lagrangian_bounds(batch, iterations=150)])
    live = opt > 0
    gap_t, gap_k = (timed - opt)[live] / opt[live], (knapsack - opt)[live] / opt[live]
    assert np.mean(gap_t) < 0.9 * np.mean(gap_k), (np.mean(gap_t), np.mean(gap_k))


def test_timed_bound_under_a_limit_warms_up_on_the_knapsack_and_compiles_once(tiny_pairs, monkeypatch):
    """Under a time limit an agile batch takes knapsack steps first, then timed ones from their
    prices: the background compile builds both executables, the bound runs on them (no new trace),
    and reports the term of its last steps."""
    from jaxsat.bound import lagrange

    chex.clear_trace_counter()
    traced = jax.jit(chex.assert_max_traces(lagrange._descend_steps, n=2), static_argnames=lagrange.DESCEND_STATIC)
    monkeypatch.setattr(lagrange, "_descend", traced)
    insts, optima = tiny_pairs
    pick = [r for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]])][:6]
    batch = [insts[r] for r in pick]
    prepared = lagrange.compile_in_background(batch, iterations=12, chunk=10)()
    assert prepared is not None and traced._cache_size() == 2
    results = lagrange.lagrangian_bounds(batch, iterations=12, chunk=10, time_limit=1e9, prepared=prepared)
    assert traced._cache_size() == 2
    # the WARM_STEPS knapsack steps come on top of the timed ones, which run on past their 12 while
    # the share lasts, up to RUN_ON times them
    want = lagrange.WARM_STEPS + lagrange.RUN_ON * 12
    assert all(r.iterations == want and r.orbit_term == "timed" and r.grid_step == 0.25 for r in results)
    assert all(r.bound >= v - 1e-9 for r, v in zip(results, optima[pick]))


def test_a_time_limited_bound_starts_no_chunk_its_share_cannot_hold(tiny_pairs):
    """Under a time limit a chunk starts only where its measured cost fits the share: a timed step
    known (from the warm-up) to cost more than the whole share is never started, and the bound
    stays the knapsack's; known to be cheap, the same call runs every timed step. The background
    warm-up measures that cost."""
    from jaxsat.bound import lagrange

    insts, _ = tiny_pairs
    batch = [insts[r] for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]])][:6]
    prepared = lagrange.compile_in_background(batch, iterations=120, chunk=10)()
    assert prepared is not None and prepared[2] == "timed" and prepared[6]["timed"] > 0
    slow = lagrange.lagrangian_bounds(batch, iterations=120, chunk=10, time_limit=60.0, prepared=(*prepared[:6], {"timed": 1e3}))
    assert all(r.orbit_term == "knapsack" and r.iterations == lagrange.WARM_STEPS for r in slow)
    cheap = lagrange.lagrangian_bounds(batch, iterations=12, chunk=10, time_limit=60.0, prepared=(*prepared[:6], {"timed": 0.0}))
    # the warm-up on top, and the timed steps run on while the share lasts
    assert all(r.orbit_term == "timed" and r.iterations == lagrange.WARM_STEPS + lagrange.RUN_ON * 12 for r in cheap)
    assert all(c.bound <= s.bound + 1e-9 for c, s in zip(cheap, slow))


def test_a_short_share_takes_a_coarser_grid(tiny_pairs, monkeypatch):
    """Under a time limit the timed term's grid comes from the bound's share: the finest within
    GRID_WORK where it buys SHARE_STEPS timed steps (and without a share), else the first coarser
    grid that buys them, else the coarsest within GRID_WORK; the batch the background compile
    builds for that share has it."""
    from jaxsat.bound import lagrange

    insts, _ = tiny_pairs
    batch = [insts[r] for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]])][:6]
    finest = lagrange.grid_step(batch)
    assert finest is not None and lagrange.grid_step(batch, share=1e9) == finest
    coarser = [(s, plan) for s in lagrange.GRID_STEPS if s > finest[0] and (plan := lagrange._grid_plan(batch, s)) is not None
               and plan[1] <= lagrange.GRID_WORK]
    assert len(coarser) >= 2  # (else this test compares the finest grid with itself)
    work = lagrange._grid_plan(batch, finest[0])[1]
    assert work > coarser[0][1][1] > coarser[1][1][1]
    # a step's cost where the finest grid buys too few steps in the half of a 5 s share a long
    # warm-up leaves and the next coarser enough
    monkeypatch.setattr(lagrange, "KNAPSACK_CELL_SECONDS", 1.0)
    steps = (1.0 - lagrange.WARM_SHARE) * 5.0 / lagrange.SHARE_STEPS / len(batch)
    monkeypatch.setattr(lagrange, "TIMED_CELL_SECONDS", steps / np.sqrt(work * coarser[0][1][1]))
    assert lagrange.grid_step(batch, share=5.0) == (coarser[0][0], coarser[0][1][0])
    # the finest a little short of its steps in the half a long warm-up leaves: the next coarser;
    # a quick warm-up leaves the timed steps the whole share, and there the finest buys them
    monkeypatch.setattr(lagrange, "TIMED_CELL_SECONDS", steps / work * 1.2)
    assert lagrange.grid_step(batch, share=5.0) == (coarser[0][0], coarser[0][1][0])
    # ... and so does a warm-up whose knapsack takes fewer labels (memory_labels under a short
    # share): one that at 48 labels fills its half of the share takes ~1/25 of it at 1 label
    shape = lagrange.batch_shape(batch)
    monkeypatch.setattr(lagrange, "KNAPSACK_CELL_SECONDS",
                        lagrange.WARM_SHARE * 5.0 / (lagrange.WARM_STEPS * len(batch) * shape[0] * shape[1] * 49))
    assert lagrange.grid_step(batch, share=5.0) == (coarser[0][0], coarser[0][1][0])
    assert lagrange.grid_step(batch, share=5.0, labels=1) == finest
    monkeypatch.setattr(lagrange, "KNAPSACK_CELL_SECONDS", 0.0)
    assert lagrange.grid_step(batch, share=5.0) == finest
    monkeypatch.setattr(lagrange, "TIMED_CELL_SECONDS", 1.0)  # a timed step costs more than any share here
    short = lagrange.grid_step(batch, share=5.0)
    assert short == (coarser[-1][0], coarser[-1][1][0])
    assert lagrange.grid_step(batch) == finest  # no share: the finest, whatever a step costs
    prepared = lagrange.compile_in_background(batch, iterations=20, chunk=10, share=5.0)()
    assert prepared is not None and prepared[4] == coarser[-1][0]
    results = lagrange.lagrangian_bounds(batch, iterations=20, chunk=10, time_limit=5.0, prepared=prepared)
    assert all(r.grid_step == coarser[-1][0] and r.orbit_term == "timed" for r in results)


def test_bound_grid_step_flag(tiny_pairs, tmp_path, capsys):
    """`jaxsat bound --grid-step S` runs the timed term on an S-second grid (the bound valid, the
    step recorded); a step longer than an observation plus its setup, or not positive, is one
    error naming the flag, exit 2."""
    import json

    from jaxsat.bound import lagrange
    from jaxsat.instance import instance_to_json

    insts, optima = tiny_pairs
    r = next(r for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]]) and optima[r] > 0)
    result = lagrangian_bounds([insts[r]], iterations=60, grid_step=0.5)[0]
    assert result.grid_step == 0.5 and result.orbit_term == "timed" and result.bound >= optima[r] - 1e-9
    path = tmp_path / "agile.json"
    path.write_text(json.dumps(instance_to_json(insts[r])))
    # the Lagrangian bound's own flags: no proof first (a proven instance needs no grid)
    assert main(["bound", str(path), "--iterations", "20", "--grid-step", "0.5", "--proof-sets", "0"]) == 0
    row = next(line.split() for line in capsys.readouterr().out.splitlines() if line.startswith(insts[r].name))
    assert float(row[2]) >= optima[r] - 1e-6
    assert main(["bound", str(path), "--grid-step", "500", "--proof-sets", "0"]) == 2
    assert "--grid-step" in capsys.readouterr().err
    assert main(["bound", str(path), "--grid-step", "-1"]) == 2


def _plain_longest_path(prize, units, follows, cost):
    """Every path in start order (subsets, each consecutive pair an edge) within the labels, each
    edge's cost taken off."""
    import itertools

    w = len(prize)
    best = 0.0
    for r in range(1, w + 1):
        for subset in itertools.combinations(range(w), r):
            steps = list(zip(subset, subset[1:]))
            if units[list(subset)].sum() > MEMORY_UNITS or any(not follows[a, b] for a, b in steps):
                continue
            best = max(best, float(prize[list(subset)].sum()) - sum(cost[a, b] for a, b in steps))
    return best


def test_orbit_dp_equals_plain_enumeration():
    """With and without edge costs (the priced slew energy): the value, and the path it reports
    (its windows and each one's predecessor) is worth exactly that."""
    rng = np.random.default_rng(3)
    dp = jax.jit(jax.vmap(longest_path))
    with jax.enable_x64(True):
        for n in range(6):
            w = 8
            prize = rng.normal(0.5, 1.0, (20, w))
            units = rng.integers(0, 20, (20, w)).astype(np.int32)
            follows = np.triu(rng.random((20, w, w)) < 0.6, 1)
            cost = rng.uniform(0.0, 0.8, (20, w, w)) if n % 2 else np.zeros((20, w, w))
            value, chosen, before = dp(jnp.asarray(prize), jnp.asarray(units), jnp.asarray(follows), jnp.asarray(cost))
            for b in range(20):
                want = _plain_longest_path(prize[b], units[b], follows[b], cost[b])
                assert float(value[b]) == pytest.approx(want, abs=1e-9)
                picked = np.flatnonzero(np.asarray(chosen[b]))
                pred = np.asarray(before[b])[picked]
                assert list(pred) == [-1] + list(picked[:-1])  # one path, in start order
                worth = prize[b][picked].sum() - sum(cost[b][u, v] for u, v in zip(picked, picked[1:]))
                assert float(worth) == pytest.approx(want, abs=1e-9)


def test_unsequenced_orbit_dp_equals_plain_enumeration():
    """The running-max kernel of an unsequenced orbit (every earlier window may precede, no edge
    cost): the same value as plain enumeration, and a path worth it."""
    rng = np.random.default_rng(4)
    dp = jax.jit(jax.vmap(partial(longest_path, ordered=False)))
    w = 8
    follows = np.broadcast_to(np.triu(np.ones((w, w), bool), 1), (20, w, w))
    with jax.enable_x64(True):
        for _ in range(4):
            prize = rng.normal(0.3, 1.0, (20, w))
            units = rng.integers(0, 25, (20, w)).astype(np.int32)
            value, chosen, before = dp(jnp.asarray(prize), jnp.asarray(units), jnp.asarray(follows), jnp.zeros((20, w, w)))
            for b in range(20):
                want = _plain_longest_path(prize[b], units[b], follows[b], np.zeros((w, w)))
                assert float(value[b]) == pytest.approx(want, abs=1e-9)
                picked = np.flatnonzero(np.asarray(chosen[b]))
                assert list(np.asarray(before[b])[picked]) == [-1] + list(picked[:-1])
                assert float(prize[b][picked].sum()) == pytest.approx(want, abs=1e-9)
                assert units[b][picked].sum() <= MEMORY_UNITS


def test_memory_labels_follow_the_batch_size():
    """More labels where the sequenced DP is small (the rounding is the 9-orbit bound's slack),
    the floor of 48 where it is large or the batch is unsequenced; always a multiple of 16."""
    from jaxsat.bound.lagrange import MAX_MEMORY_UNITS, memory_labels

    small, mid, large = (9, 40, 64, 9), (21, 72, 120, 16), (42, 72, 120, 29)
    assert memory_labels(small, True) == MAX_MEMORY_UNITS
    assert MEMORY_UNITS < memory_labels(mid, True) < MAX_MEMORY_UNITS
    assert memory_labels(large, True) == MEMORY_UNITS == memory_labels(small, False)
    for m in range(1, 50, 7):
        for w in (8, 32, 72, 240, 680):
            labels = memory_labels((m, w, 8, 1), True)
            assert labels % 16 == 0 and MEMORY_UNITS <= labels <= MAX_MEMORY_UNITS


def test_a_time_limits_share_buys_more_labels_where_it_pays_for_them():
    """Under a time limit a sequenced batch gets more labels the longer its share (never fewer
    than the size rule, at most MAX_SHARE_LABELS, a multiple of 16); fewer per instance in a larger
    batch or for more steps; an unsequenced batch never gets more than 48 (its slack is not the
    rounding)."""
    from jaxsat.bound.lagrange import MAX_MEMORY_UNITS, MAX_SHARE_LABELS, memory_labels

    shape = (9, 32, 40, 8)  # 9-40's batch shape
    floor = memory_labels(shape, True)
    assert floor == MAX_MEMORY_UNITS
    assert memory_labels(shape, True, 10, 2.0, 300) == floor  # 9-40 at 2 s per instance: the share buys no more
    ten = memory_labels(shape, True, 10, 10.0, 300)  # ... at 10 s per instance
    assert floor < ten < MAX_SHARE_LABELS and ten % 16 == 0
    assert memory_labels(shape, True, 20, 10.0, 300) < ten  # twice the instances in the same share
    assert memory_labels(shape, True, 10, 10.0, 600) < ten  # twice the steps
    assert memory_labels(shape, True, 10, 600.0, 300) == MAX_SHARE_LABELS
    assert memory_labels(shape, False, 10, 600.0, 300) == MEMORY_UNITS
    labels = [memory_labels(shape, True, 10, share, 300) for share in np.linspace(0.1, 100.0, 60)]
    assert labels == sorted(labels) and all(x % 16 == 0 for x in labels)


def test_dual_problem_orders_windows_and_keeps_every_feasible_pair(hand_instance):
    d = dual_problem(hand_instance)
    follows = np.asarray(d.follows)
    # orbit 0 (fixed windows 0 [10,20], 1 [24,32]; agile 2): an agile orbit drops the order: all pairs
    assert not bool(d.sequenced[0]) and follows[0, 0, 1] and follows[0, 1, 2]
    assert int(np.asarray(d.units).max()) <= MEMORY_UNITS


def test_bound_at_least_every_proven_optimum_shipped():
    """data/optima.json holds the optima `jaxsat exact` proved on the shipped sets
    (scripts/prove_optima.py); the bound is never below one of them, and the 9-10 ones are proved
    again here (the flow model, well under a second each) so the file cannot drift."""
    pytest.importorskip("ortools")
    import json

    from jaxsat.baselines.exact import solve_exact

    optima = json.loads((ROOT / "data" / "optima.json").read_text())["optima"]
    assert len(optima) == 60
    insts = [load_instance(ROOT / "data" / "sets" / row["set"] / f"{name}.json") for name, row in optima.items()]
    # one padded batch, one compile, for all of them
    for inst, r in zip(insts, lagrangian_bounds(insts, [optima[i.name]["value"] for i in insts], iterations=40)):
        assert r.bound >= optima[inst.name]["value"] - 1e-6, inst.name
    for inst in insts:
        if optima[inst.name]["set"] == "9-10":
            exact = solve_exact(inst, time_limit=30)
            assert exact.status == "OPTIMAL" and exact.value == pytest.approx(optima[inst.name]["value"], abs=1e-9)


def test_memory_labels_flag_and_the_share_rule_reach_the_dp(capsys):
    """`labels` (`jaxsat bound --memory-labels N`) sets a sequenced batch's labels, few or many,
    and the bound stays above the proven optima; a time-limited bound takes memory_labels of its
    share; a bad count is one error naming the flag, exit 2."""
    import json

    from jaxsat.bound import lagrange

    optima = json.loads((ROOT / "data" / "optima.json").read_text())["optima"]
    files = sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[:3]
    insts = [load_instance(f) for f in files]
    values = [optima[i.name]["value"] for i in insts]
    for labels in (16, 1024):
        results = lagrangian_bounds(insts, values, iterations=30, labels=labels)
        assert all(r.labels == labels and r.bound >= v - 1e-6 for r, v in zip(results, values))
    timed = lagrangian_bounds(insts, values, iterations=30, time_limit=5.0)
    assert timed[0].labels == lagrange.memory_labels(lagrange.batch_shape(insts), True, 3, 5.0, 30) > lagrange.MAX_MEMORY_UNITS
    assert main(["bound", str(files[0]), "--iterations", "20", "--memory-labels", "32", "--proof-sets", "0"]) == 0
    row = next(line.split() for line in capsys.readouterr().out.splitlines() if line.startswith(insts[0].name))
    assert float(row[2]) >= values[0] - 1e-6
    assert main(["bound", str(files[0]), "--memory-labels", "0"]) == 2
    assert "--memory-labels" in capsys.readouterr().err


def test_bound_command(tmp_path, capsys):
    """Greedy's value, the bound and the gap per file: on 9-10 files the proven optimum (method
    "proof"), with --proof-sets 0 the Lagrangian bound above it."""
    import json

    optima = json.loads((ROOT / "data" / "optima.json").read_text())["optima"]
    files = sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[:2]
    for proof, method in ((["--proof-sets", "20000"], "proof"), (["--proof-sets", "0"], "lagrange")):
        assert main(["bound", *map(str, files), "--iterations", "50", *proof]) == 0
        out = capsys.readouterr().out
        for f in files:
            name = load_instance(f).name
            row = next(line.split() for line in out.splitlines() if line.startswith(name))
            greedy, bound, gap = float(row[1]), float(row[2]), float(row[3].rstrip("%"))
            assert bound >= greedy and gap == pytest.approx(100 * (1 - greedy / bound), abs=0.01) and row[4] == method
            assert bound == pytest.approx(optima[name]["value"], abs=1e-6) if method == "proof" else bound >= optima[name]["value"] - 1e-6
    assert main(["bound", str(files[0]), "--iterations", "0"]) == 2


def test_zero_length_windows_at_one_instant_keep_the_bound_valid():
    """Four zero-length windows at the same start with no setup may be observed in any order: the
    orbit has no start order to keep, and the bound still holds every one of them."""
    from jaxsat.instance import Instance, Orbit

    w = 4
    orbit = Orbit(memory_capacity=10.0, memory_rate=1.0, energy_capacity=10.0, energy_rate=1.0, task=np.arange(w),
                  start=np.full(w, 10.0), end=np.full(w, 10.0), duration=np.zeros(w), latest_start=np.full(w, 10.0),
                  p=np.full(w, 0.5), setup_time=np.zeros((w, w)), slew_energy=np.ones((w, w)) - np.eye(w))
    inst = Instance(name="zero", profit=np.array([1.0, 2.0, 3.0, 4.0]), orbits=(orbit,))
    assert not bool(dual_problem(inst).sequenced[0])
    optimum = brute_force_optimum(inst)
    assert optimum == pytest.approx(5.0)  # all four: sum w p
    assert lagrangian_bounds([inst], iterations=50)[0].bound >= optimum - 1e-9


def test_solve_writes_the_bound_and_a_gap_that_equals_the_files(tmp_path, capsys):
    """Every schedule solve writes carries the bound (never below its value) and the gap; summary.csv
    and the printed table hold the same numbers, recomputed here from the schedule files; with
    --normalize the bound is on the value's scale; --bound-iterations 0 writes none."""
    import csv
    import json

    files = sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[:3]
    budget = ["--simulations", "16", "--batch-rollouts", "32", "--recreate-lanes", "16", "--recreate-steps", "20",
              "--bound-iterations", "40", "--devices", "1", "--quiet", "--proof-sets", "0"]
    for normalize in ([], ["--normalize"]):
        out = tmp_path / f"out{len(normalize)}"
        assert main(["solve", *map(str, files), "--out", str(out), *budget, *normalize]) == 0
        printed = capsys.readouterr().out
        rows = list(csv.DictReader(open(out / "summary.csv")))
        assert len(rows) == 3
        for row in rows:
            doc = json.loads((out / f"{row['instance']}.schedule.json").read_text())
            bound = doc["solver"]["bound"]
            assert bound["method"] == "lagrange" and bound["iterations"] == 40
            assert bound["value"] >= doc["expected_value"] - 1e-9
            assert bound["gap"] == pytest.approx(1 - doc["expected_value"] / bound["value"], abs=1e-12)
            assert float(row["gap"]) == pytest.approx(1 - float(row["value"]) / float(row["bound"]), abs=2e-6)
            assert row["bound_method"] == "lagrange"
            total = sum(load_instance(ROOT / "data" / "sets" / "9-10" / f"{row['instance']}.json").profit)
            scale = 1 / total if normalize else 1.0
            assert float(row["bound"]) == pytest.approx(bound["value"] * scale, abs=1e-6)
            assert row["bound"] in printed and row["gap"] in printed
            assert doc["solver"]["times"]["bound_seconds"] > 0
    out = tmp_path / "none"
    assert main(["solve", str(files[0]), "--out", str(out), *budget[:-7], "--bound-iterations", "0", "--devices", "1", "--quiet",
                 "--proof-sets", "0"]) == 0
    assert "bound" not in json.loads((out / f"{load_instance(files[0]).name}.schedule.json").read_text())["solver"]
    assert {k: v for k, v in next(csv.DictReader(open(out / "summary.csv"))).items() if k.startswith(("bound", "gap"))} == {
        "bound": "", "gap": "", "bound_method": ""}


@pytest.mark.parametrize("improve", ["recreate", "orbits"])
def test_gap_limit_stops_the_improvement_once_every_instance_is_within_it(tmp_path, improve):
    """--gap-limit: the bound comes first (from greedy's schedules) and is the one written; the
    improvement stops at the first check where every instance is within the limit, so it runs
    fewer steps than the same solve without a limit, and every schedule's gap is within it. A
    limit no schedule can reach (0.001 %) runs the full budget and says it was not met."""
    import json

    files = sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[:2]
    names = [load_instance(f).name for f in files]
    budget = ["--simulations", "16", "--batch-rollouts", "32", "--recreate-lanes", "16", "--recreate-steps", "400",
              "--improve-sweeps", "8", "--improve", improve, "--bound-iterations", "100", "--devices", "1", "--quiet",
              "--proof-sets", "0"]

    def solve(name: str, *extra: str) -> list[dict]:
        assert main(["solve", *map(str, files), "--out", str(tmp_path / name), *budget, *extra]) == 0
        return [json.loads((tmp_path / name / f"{n}.schedule.json").read_text())["solver"] for n in names]

    def work(s: dict) -> int:
        return s["improve"]["steps"] if improve == "recreate" else s["improve"]["sweeps"]

    free, loose, tight = solve("free"), solve("loose", "--gap-limit", "5"), solve("tight", "--gap-limit", "0.001")
    for f, lo, ti in zip(free, loose, tight):
        assert lo["bound"]["gap"] <= 0.05 and lo["bound"]["within_gap_limit"] and lo["bound"]["gap_limit"] == 0.05
        assert work(lo) < work(f)
        assert not ti["bound"]["within_gap_limit"] and work(ti) == work(f)
        assert lo["config"]["gap_limit"] == 5.0 and "gap_limit" not in f["bound"]


def test_gap_limit_needs_a_bound_and_a_percentage(tmp_path, capsys):
    file = str(sorted((ROOT / "data" / "sets" / "9-10").glob("*.json"))[0])
    for bad in (["--gap-limit", "0"], ["--gap-limit", "-1"], ["--gap-limit", "101"], ["--gap-limit", "nan"],
                ["--gap-limit", "1", "--bound-iterations", "0"]):
        assert main(["solve", file, "--out", str(tmp_path / "x"), *bad]) == 2
        err = capsys.readouterr().err
        assert "--gap-limit" in err and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "x").exists()


def test_orbit_sums_add_in_orbit_order_whatever_the_padding():
    """The dual value and the step's norm sum their per-orbit terms left to right (orbit_sum), so a
    batch padded with empty orbits for the devices (a padded orbit adds 0.0) gives the same bits:
    against Python's own left-to-right float sum, on values whose sum depends on the order."""
    from jaxsat.bound.lagrange import orbit_sum

    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        for m in (3, 15, 107):
            x = rng.standard_normal(m) * 10.0 ** rng.integers(-8, 8, m)
            left = 0.0
            for v in x:
                left += float(v)
            assert float(orbit_sum(jnp.asarray(x))) == left
            assert float(orbit_sum(jnp.asarray(np.concatenate([x, np.zeros(5)])))) == left


def test_a_short_share_buys_the_knapsack_fewer_labels_and_the_bound_stays_valid(tiny_pairs, monkeypatch):
    """Under a time limit an unsequenced batch takes the most of KNAPSACK_LABELS whose labels' part
    of its steps (KNAPSACK_LABEL_SECONDS per window and label) fits KNAPSACK_LABEL_SHARE of the
    share, 48 without a limit or with a long share: fewer the shorter the share, the more
    instances or steps; ONERA-500's shape at 10 s (a 1 s share) gets a handful. The DP runs with
    what the rule gives, and the bound stays above the brute-force optima with one label."""
    from jaxsat.bound import lagrange

    onera = (104, 344, 504, 37)  # ONERA-500's batch shape
    assert lagrange.memory_labels(onera, False) == lagrange.memory_labels(onera, False, 1, 1e4, 300) == lagrange.MEMORY_UNITS
    shares = np.geomspace(0.01, 100.0, 40)
    labels = [lagrange.memory_labels(onera, False, 1, share, 300) for share in shares]
    assert labels == sorted(labels) and set(labels) <= set(lagrange.KNAPSACK_LABELS) and len(set(labels)) >= 5
    for share, got in zip(shares, labels):
        cost = 300 * lagrange.KNAPSACK_LABEL_SECONDS * onera[0] * onera[1] * (got + 1)
        assert got == lagrange.KNAPSACK_LABELS[-1] or cost <= lagrange.KNAPSACK_LABEL_SHARE * share
        finer = [x for x in lagrange.KNAPSACK_LABELS if x > got]
        assert not finer or 300 * lagrange.KNAPSACK_LABEL_SECONDS * onera[0] * onera[1] * (min(finer) + 1) > lagrange.KNAPSACK_LABEL_SHARE * share
    at_ten = lagrange.memory_labels(onera, False, 1, 1.0, 300)
    assert 1 < at_ten < 16
    assert lagrange.memory_labels(onera, False, 2, 1.0, 300) <= at_ten >= lagrange.memory_labels(onera, False, 1, 1.0, 600)
    assert lagrange.memory_labels(onera, False, 2, 1.0, 300) < lagrange.memory_labels(onera, False, 1, 4.0, 300)

    insts, optima = tiny_pairs
    pick = [r for r in range(0, len(insts), 2) if not lagrange.any_sequenced([insts[r]])][:40]
    batch = [insts[r] for r in pick]
    monkeypatch.setattr(lagrange, "grid_step", lambda *_: None)  # the knapsack term
    monkeypatch.setattr(lagrange, "KNAPSACK_LABEL_SECONDS", 1.0)  # so that any share buys one label
    results = lagrange.lagrangian_bounds(batch, iterations=60, chunk=10, time_limit=60.0)
    assert all(r.labels == 1 and r.orbit_term == "knapsack" for r in results)
    bounds = np.array([r.bound for r in results])
    assert np.all(bounds >= optima[pick] - 1e-9), np.flatnonzero(bounds < optima[pick] - 1e-9)


def test_a_knapsack_batch_halves_its_step_by_the_steps_its_share_buys(tiny_pairs, monkeypatch):
    """Under a time limit an unsequenced batch (the knapsack term, ONERA's) halves its step after
    budget_patience of the steps its share buys at the cost of its own chunks, set again after each
    (PATIENCE until one is timed): a share that buys ~70 steps halves after 3 stalled ones, one
    that buys thousands after a 20th of the most it may run, whatever step cost the warm-up
    measured beside the search (a high one gave ONERA-500 a patience of 3 for 240 steps); without
    a limit, a 20th of its iterations. The sequenced DP takes the same rule under a limit, never
    below PATIENCE, and PATIENCE without one. The clock is a fake one that ticks per reading."""
    import time
    import types

    from jaxsat.bound import lagrange

    insts, _ = tiny_pairs
    agile = [i for i in insts[0::2] if not lagrange.any_sequenced([i])][:4]
    monkeypatch.setattr(lagrange, "grid_step", lambda *_: None)  # the knapsack term
    seen = []
    descend = lagrange._descend

    momenta = set()

    def spy(*args, **kw):
        seen.append(int(np.asarray(args[10])[0]))  # the patience row
        momenta.add(kw["momentum"])
        return descend(*args, **kw)

    monkeypatch.setattr(lagrange, "_descend", spy)
    prepared = lagrange.compile_in_background(agile, iterations=300, chunk=10)()
    assert prepared is not None and prepared[2] == "knapsack"
    assert momenta == {lagrange.MOMENTUM["knapsack"]} and lagrange.MOMENTUM["knapsack"] > 0  # its own term: a heavy ball
    # ... where an agile batch's knapsack warm-up keeps plain steps and its timed steps take theirs
    warm, timed = lagrange._phases("timed", 120, 10, timed=True)
    assert (warm.kernel, warm.momentum, timed.kernel, timed.momentum) == ("knapsack", 0.0, "timed", lagrange.MOMENTUM["timed"])

    def clock(tick):
        now = [0.0]

        def perf_counter():
            now[0] += tick
            return now[0]

        monkeypatch.setattr(lagrange, "time", types.SimpleNamespace(perf_counter=perf_counter))

    # a chunk of 10 steps reads one tick (so a step costs tick / 10), the bound's start and each
    # chunk's bookkeeping a few more: a 0.11 s tick in a 1 s share buys ~70 steps by estimate
    # (thousands: the most its phase may run, RUN_ON times its 300 steps; the knapsack's is uncapped)
    many = lagrange.budget_patience(lagrange.RUN_ON * 300, "knapsack")
    assert many > lagrange.PATIENCE
    for tick, warm_cost, want in ((0.11, 1e-6, lagrange.budget_patience(70)), (1e-4, 1.0 / 60, many)):
        clock(tick)
        seen.clear()
        lagrange.lagrangian_bounds(agile, iterations=300, chunk=10, time_limit=1.0, prepared=(*prepared[:6], {"knapsack": warm_cost}))
        assert len(seen) >= 2 and seen[0] == lagrange.PATIENCE and set(seen[1:]) == {want}, (tick, seen)
    assert lagrange.budget_patience(70) == lagrange.MIN_PATIENCE < lagrange.PATIENCE
    assert lagrange.share_step_patience(300, 10, 0.67, 0.011) == lagrange.budget_patience(70)
    assert lagrange.share_step_patience(300, 10, 100.0, 1e-3) == lagrange.budget_patience(300) == lagrange.PATIENCE
    assert lagrange.share_step_patience(300, 10, 100.0, 1e-3, "knapsack") == 300 // lagrange.PATIENCE_DIVISOR
    # the sequenced DP under a limit: at least PATIENCE, more where its share buys more steps (its
    # first two chunks run at PATIENCE: unprepared, the first holds the compile and is not timed)
    fixed = insts[1:8:2]
    assert lagrange.budget_patience(lagrange.RUN_ON * 20, "ordered") == lagrange.PATIENCE
    for iterations in (20, 100):
        clock(1e-4)
        seen.clear()
        lagrange.lagrangian_bounds(fixed, iterations=iterations, chunk=10, time_limit=1.0)
        want = lagrange.budget_patience(lagrange.RUN_ON * iterations, "ordered")
        assert seen[:2] == [lagrange.PATIENCE] * 2 and set(seen[2:]) == {want}, (iterations, seen)
    assert want > lagrange.PATIENCE
    monkeypatch.setattr(lagrange, "time", time)  # the real clock again
    seen.clear()
    lagrange.lagrangian_bounds(agile, iterations=100, chunk=10)  # without a limit: from its iterations, uncapped too
    assert set(seen) == {lagrange.budget_patience(100, "knapsack")}
    seen.clear()
    lagrange.lagrangian_bounds(fixed, iterations=20, chunk=10)  # ... and the sequenced DP's PATIENCE
    assert set(seen) == {lagrange.PATIENCE}


def test_exact_task_term_equals_its_enumeration():
    """A task's exact term (the subsets of its slots as two halves, their misses multiplied) equals
    the plain enumeration of every subset, and picks one of its real slots only."""
    import itertools

    from jaxsat.bound.lagrange import _exact_task

    rng = np.random.default_rng(11)
    with jax.enable_x64(True):
        for e in (1, 2, 3, 5, 9, 10):
            subsets = np.array(list(itertools.product((0.0, 1.0), repeat=e)))
            for _ in range(30):
                w, lam, p = rng.uniform(0, 10), rng.uniform(-1, 3, e), rng.uniform(0, 0.99, e)
                slots, log_miss = rng.random(e) < 0.8, np.log1p(-p)
                value, pick = _exact_task(w, jnp.asarray(lam), jnp.asarray(log_miss), jnp.asarray(slots), jnp.asarray(subsets))
                plain = max(w * (1 - np.exp(s @ log_miss)) - s @ lam for s in subsets if np.all((s == 0) | slots))
                s = np.asarray(pick)
                assert abs(float(value) - plain) <= 1e-9 * max(1.0, abs(plain)), (e, float(value), plain)
                assert np.all((s == 0) | slots) and abs(w * (1 - np.exp(s @ log_miss)) - s @ lam - plain) <= 1e-9 * max(1.0, abs(plain))
