"""Reference solvers: CP-SAT equals brute force; greedy and rollout-only write checked schedules."""

import dataclasses
import json

import numpy as np
import pytest
from jaxsat.baselines.exact import solve_exact
from jaxsat.baselines.greedy import greedy_until, greedy_windows, solve_greedy
from jaxsat.check import check_schedule
from jaxsat.cli import main
from jaxsat.engine import Solver
from jaxsat.generate import generate_instance
from jaxsat.instance import load_instance
from jaxsat.schedule import realize_orbit

from conftest import FIXTURES, SMALL
from reference import brute_force_optimum, plain_greedy_windows, random_tiny_instance


@pytest.mark.parametrize("model_kind", ["sets", "circuit"])
def test_exact_equals_brute_force(tiny_instances, model_kind):
    for inst in tiny_instances:
        r = solve_exact(inst, time_limit=20.0, model_kind=model_kind)
        assert r.model == model_kind and r.document["solver"]["model"] == model_kind
        assert r.status == "OPTIMAL", inst.name
        assert r.value == pytest.approx(brute_force_optimum(inst), abs=1e-9), inst.name
        assert r.bound == pytest.approx(r.value, abs=1e-5)
        assert check_schedule(inst, r.document).feasible
        assert r.document["solver"]["repaired"] == 0  # the integer model's rounding is conservative


@pytest.mark.parametrize("model_kind", ["sets", "circuit"])
def test_two_cp_sat_workers_prove_the_brute_force_optimum(tiny_instances, model_kind):
    """Two CP-SAT workers side by side under a wall-clock limit (CP-SAT's parallel search), and
    interleaved on one thread under a deterministic limit (reproducible wherever they stop): the
    same proven optimum as brute force either way, and the solver block says which ran."""
    for inst in tiny_instances[:8]:
        optimum = brute_force_optimum(inst)
        for deterministic in (False, True):
            r = solve_exact(inst, time_limit=20.0, workers=2, deterministic=deterministic, model_kind=model_kind)
            solver = r.document["solver"]
            assert solver["workers"] == 2 and solver["interleave_search"] is deterministic
            assert r.status == "OPTIMAL" and r.value == pytest.approx(optimum, abs=1e-9), (inst.name, deterministic)
            assert check_schedule(inst, r.document).feasible
    assert solve_exact(tiny_instances[0], time_limit=20.0, model_kind=model_kind).document["solver"]["interleave_search"] is False


def test_flow_model_equals_brute_force_on_fixed_windows():
    """SCIP's flow model: the brute-force optimum, OPTIMAL, on 40 random fixed-window instances
    (binding budgets, arbitrary setups and slews), and hinted with greedy it still proves it."""
    rng = np.random.default_rng(20261216)
    for n in range(40):
        inst = random_tiny_instance(rng, f"fixed-{n:02d}", agile=False)
        hint = greedy_windows(inst) if n % 2 else None
        r = solve_exact(inst, time_limit=20.0, model_kind="flow", hint=hint)
        assert r.model == "flow" and r.document["solver"]["name"] == "scip" and r.status == "OPTIMAL", inst.name
        assert r.value == pytest.approx(brute_force_optimum(inst), abs=1e-9), inst.name
        assert r.bound == pytest.approx(r.value, abs=1e-6) and r.document["solver"]["repaired"] == 0
        assert check_schedule(inst, r.document).feasible


@pytest.mark.parametrize("scale", [1e-8, 1e12])
def test_flow_model_proves_the_optimum_at_any_profit_scale(scale):
    """Profits of 1e-8 or 1e12 (the objective is solved in units of the largest profit): still the
    brute-force optimum, OPTIMAL, on fixed-window instances."""
    rng = np.random.default_rng(5)
    for n in range(4):
        inst = random_tiny_instance(rng, f"scaled-{n}", agile=False)
        inst = dataclasses.replace(inst, profit=inst.profit * scale)
        r = solve_exact(inst, time_limit=20.0, model_kind="flow")
        want = brute_force_optimum(inst)
        assert r.status == "OPTIMAL" and r.value == pytest.approx(want, rel=1e-9, abs=0.0) and want > 0, inst.name


def test_flow_arcs_follow_the_checker_and_refuse_slack_and_cycles():
    from jaxsat.baselines.exact import flow_arcs
    from jaxsat.schedule import realize_orbit

    rng = np.random.default_rng(7)
    for n in range(10):
        o = random_tiny_instance(rng, f"fixed-{n}", agile=False).orbits[0]
        arcs = set(flow_arcs(o))
        for a in range(o.num_windows):
            for b in range(o.num_windows):
                if a != b:  # an arc iff the checker's replay keeps b right after a (budgets aside)
                    timed = dataclasses.replace(o, memory_capacity=1e9, energy_capacity=1e9)
                    assert ((a, b) in arcs) == (realize_orbit(timed, [a, b])[1] == 0), (n, a, b)
    agile = next(i for i in (random_tiny_instance(rng, f"agile-{n}") for n in range(20))
                 if any(np.any(o.latest_start > o.start) for o in i.orbits))
    assert any(flow_arcs(o) is None for o in agile.orbits)
    with pytest.raises(ValueError, match="fixed windows"):
        solve_exact(agile, model_kind="flow")
    # two zero-length windows at one time, no setup: each may follow the other, a cycle
    base = random_tiny_instance(rng, "zero", agile=False).orbits[0]
    w = base.num_windows
    zero = dataclasses.replace(base, start=np.full(w, 5.0), end=np.full(w, 5.0), duration=np.zeros(w),
                               latest_start=np.full(w, 5.0), setup_time=np.zeros((w, w)))
    assert w < 2 or flow_arcs(zero) is None


def test_auto_picks_the_flow_model_and_deterministic_skips_it():
    inst = generate_instance("9-20", 0, 0)
    r = solve_exact(inst, time_limit=30.0)
    assert r.model == "flow" and r.status == "OPTIMAL" and r.document["solver"]["mip_solver"].startswith("SCIP")
    two = solve_exact(inst, time_limit=30.0, workers=2)  # SCIP beside CP-SAT on the sets model, the first proof wins
    solver = two.document["solver"]
    assert two.status == "OPTIMAL" and two.value == pytest.approx(r.value, abs=1e-9) and check_schedule(inst, two.document).feasible
    assert solver["workers"] == 2 and sorted(run["model"] for run in solver["portfolio"]) == ["flow", "sets"]
    assert solver["portfolio"][0]["status"] == "OPTIMAL" and two.model == solver["portfolio"][0]["model"] == solver["model"]
    if two.model == "sets":  # the portfolio's wall time, CP-SAT's own beside it
        assert solver["times"]["solve_seconds"] >= solver["times"]["cp_sat_seconds"] > 0
    scip = solve_exact(inst, time_limit=30.0, workers=2, model_kind="flow")  # asked for flow: two SCIP processes
    assert scip.status == "OPTIMAL" and scip.value == pytest.approx(r.value, abs=1e-9)
    assert [run["model"] for run in scip.document["solver"]["portfolio"]] == ["flow", "flow"]
    assert scip.document["solver"]["winning_seed"] in (0, 1)
    d = solve_exact(inst, time_limit=0.5, deterministic=True)
    assert d.model == "sets" and d.value <= r.value + 1e-9
    with pytest.raises(ValueError, match="deterministic"):
        solve_exact(inst, model_kind="flow", deterministic=True)


def test_window_sets_are_exactly_the_feasible_maximal_sets(tiny_instances):
    """Every enumerated set replays feasibly; every feasible set lies inside an enumerated one."""
    import itertools

    from jaxsat.baselines.exact import orbit_window_sets
    from jaxsat.schedule import realize_orbit

    for inst in tiny_instances[:12]:
        for o in inst.orbits:
            sets = orbit_window_sets(o, 10_000)
            for seq in sets:
                assert realize_orbit(o, list(seq))[1] == 0
            kept = [set(seq) for seq in sets]
            for r in range(o.num_windows + 1):
                for subset in itertools.combinations(range(o.num_windows), r):
                    if any(realize_orbit(o, list(order))[1] == 0 for order in itertools.permutations(subset)):
                        assert any(set(subset) <= k for k in kept), (inst.name, subset)
            assert orbit_window_sets(o, 0) is None or sets == [()]


def test_window_sets_equal_the_plain_depth_first_walk(tiny_instances):
    """The breadth-first enumeration finds the sets the plain depth-first walk does, on real orbits
    (9-10, 9-20), agile tiny ones and one of 70 windows (two words per set), and turns down what
    its caps say."""
    from jaxsat.baselines.exact import orbit_window_sets
    from jaxsat.instance import Orbit

    from reference import depth_first_window_sets

    files = [FIXTURES.parent.parent / "data" / "sets" / s / f"{s}_s0_0{i}.json" for s in ("9-10", "9-20") for i in (0, 1, 5)]
    orbits = [o for f in files for o in load_instance(f).orbits] + [o for inst in tiny_instances for o in inst.orbits]
    rng = np.random.default_rng(7)
    w = 70  # fixed windows 10 s apart, memory for three of them, a setup that rules out neighbours
    start = np.arange(w) * 10.0 + rng.uniform(0, 1, w)
    orbits.append(Orbit(memory_capacity=3.0, memory_rate=1.0, energy_capacity=100.0, energy_rate=0.0,
                        task=np.arange(w), start=start, end=start + 1.0, duration=np.ones(w), latest_start=start.copy(),
                        p=np.full(w, 0.5), setup_time=np.full((w, w), 12.0), slew_energy=np.zeros((w, w))))
    for o in orbits:
        stats: dict = {}
        sets = orbit_window_sets(o, 100_000, stats=stats)
        assert sets is not None
        assert {frozenset(s) for s in sets} == depth_first_window_sets(o) and len(set(sets)) == len(sets)
        assert all(realize_orbit(o, list(seq))[1] == 0 for seq in sets)  # each comes in a feasible order
        if len(sets) > 1:
            assert orbit_window_sets(o, len(sets) - 1) is None  # past max_sets
            assert orbit_window_sets(o, 100_000, max_states=stats["states"] - 1) is None
            assert orbit_window_sets(o, 100_000, deadline=0.0) is None
    assert len(sets) == sum(1 for a in range(w) for b in range(a + 2, w) for c in range(b + 2, w))  # every 3 non-neighbours


def test_every_model_agrees_on_a_9_10_optimum():
    inst = load_instance(FIXTURES.parent.parent / "data" / "sets" / "9-10" / "9-10_s0_01.json")
    r = solve_exact(inst, time_limit=20.0)
    assert r.model == "flow" and r.status == "OPTIMAL" and r.bound == pytest.approx(r.value, abs=1e-6)
    sets = solve_exact(inst, time_limit=20.0, model_kind="sets")
    assert sets.status == "OPTIMAL" and sets.value == pytest.approx(r.value, abs=1e-9)
    circuit = solve_exact(inst, time_limit=2.0, model_kind="circuit")
    assert circuit.value <= r.value + 1e-9 and circuit.bound >= r.value - 1e-4


def test_exact_command(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["exact", str(FIXTURES / "hand-2x3.instance.json"), "--time-limit", "5", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "status OPTIMAL" in printed and "value 9.300000" in printed
    doc = json.loads(out.read_text())
    assert doc["expected_value"] == pytest.approx(9.3) and doc["solver"]["name"] == "cp-sat"
    assert main(["check", str(FIXTURES / "hand-2x3.instance.json"), str(out)]) == 0


def test_exact_is_deterministic_and_relaxes_many_orbit_tasks():
    inst = generate_instance("21-20", 0, 0)  # tasks seen in ~10 of 21 orbits: some exceed the subset limit
    a, b = (solve_exact(inst, time_limit=1.0, seed=3, max_subset_orbits=8, deterministic=True, model_kind="circuit") for _ in range(2))
    assert a.document["orbits"] == b.document["orbits"]
    c, d = (solve_exact(inst, time_limit=5.0, seed=3, max_subset_orbits=8, deterministic=True) for _ in range(2))
    assert c.model == "sets" and c.document["orbits"] == d.document["orbits"] and c.value > 0
    assert c.relaxed_tasks and c.status != "OPTIMAL" and c.bound >= c.value - 1e-6
    assert a.relaxed_tasks and a.status != "OPTIMAL"  # a relaxed objective is only a bound
    assert a.bound >= a.value - 1e-6


def test_greedy_and_rollout_only_schedules_pass_the_checker(tiny_instances):
    instances = tiny_instances[:8] + [load_instance(FIXTURES / "hand-2x3.instance.json"), generate_instance("9-30", 0, 0)]
    optima = [brute_force_optimum(i) for i in instances[:9]]
    for inst, opt in zip(instances, optima + [np.inf]):
        r = solve_greedy(inst)
        assert check_schedule(inst, r.document).feasible
        assert r.report.value <= opt + 1e-9
    rollout_only = Solver(dataclasses.replace(SMALL, variant="rollout"), seed=0).solve(instances)
    for inst, r, opt in zip(instances, rollout_only, optima + [np.inf]):
        assert check_schedule(inst, r.document).feasible and r.report.value <= opt + 1e-9
        assert r.document["solver"]["tree_nodes"] == 1  # no tree was built


def test_greedy_command_writes_checked_files(tmp_path):
    out = tmp_path / "g"
    assert main(["greedy", str(FIXTURES / "hand-2x3.instance.json"), "--out", str(out)]) == 0
    doc = json.loads((out / "hand-2x3.schedule.json").read_text())
    inst = load_instance(FIXTURES / "hand-2x3.instance.json")
    report = check_schedule(inst, doc)
    assert report.feasible and doc["expected_value"] == report.value
    assert report.value == pytest.approx(9.3)  # greedy happens to be optimal here
    assert "greedy" in (out / "summary.csv").read_text()


def test_vectorised_greedy_equals_the_plain_one(tiny_instances):
    """Window for window on the tiny instances (agile windows, arbitrary setups) and on generated
    sets with dense orbits, where positions and candidates tie most often."""
    dense = [generate_instance(name, i, 4) for name in ("9-40", "21-60") for i in range(2)]
    for inst in tiny_instances + dense:
        assert greedy_windows(inst) == plain_greedy_windows(inst), inst.name


def test_greedy_stopped_early_is_feasible_and_shorter():
    inst = generate_instance("21-60", 0, 4)
    full, complete = greedy_until(inst, None)
    cut, stopped = greedy_until(inst, 0.0)  # a deadline already past: nothing inserted
    assert complete and not stopped and all(seq == [] for seq in cut)
    assert solve_greedy(inst).report.value > 0 and sum(map(len, full)) > 0


def test_exact_without_a_solution_writes_strict_json(tmp_path, capsys):
    """CP-SAT stopped before its first solution: an empty checked schedule, bound null (no NaN)."""
    inst = generate_instance("9-60", 0, 0)
    r = solve_exact(inst, time_limit=1e-9, deterministic=True, model_kind="circuit")
    assert r.status == "UNKNOWN" and r.value == 0.0
    text = json.dumps(r.document, allow_nan=False)
    assert json.loads(text)["solver"]["best_bound"] is None
    assert check_schedule(inst, r.document).feasible


@pytest.mark.parametrize("model_kind", ["sets", "flow", "circuit"])
def test_exact_hint_starts_from_the_hinted_value(model_kind):
    """Hinted with greedy's schedule, CP-SAT stopped early still returns at least greedy's value
    (on this instance the circuit model finds 94.5 without it in the same deterministic time)."""
    inst = generate_instance("9-20", 0, 0)
    greedy = solve_greedy(inst)
    hint = [[obs["window"] for obs in seq] for seq in greedy.document["orbits"]]
    r = solve_exact(inst, time_limit=0.5, deterministic=model_kind != "flow", model_kind=model_kind, hint=hint)
    assert r.value >= greedy.report.value - 1e-9 > 0
    assert check_schedule(inst, r.document).feasible
