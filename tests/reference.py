"""Plain-Python references for the tests: brute-force optimum and random tiny instances.

Deliberately naive (enumerate every window subset and every order) so that it is obviously right.
"""

from __future__ import annotations

import itertools

import numpy as np
from jaxsat.instance import Instance, Orbit


def orbit_sequence_feasible(orbit: Orbit, order: tuple[int, ...]) -> bool:
    """Earliest-start replay of `order`; starting earlier never hurts a fixed order."""
    t_ready, mem, energy, last = -np.inf, 0.0, 0.0, None
    for j in order:
        setup = 0.0 if last is None else orbit.setup_time[last, j]
        slew = 0.0 if last is None else orbit.slew_energy[last, j]
        start = max(orbit.start[j], t_ready + setup)
        if start > orbit.latest_start[j] + 1e-9:
            return False
        mem += orbit.memory_rate * orbit.duration[j]
        energy += orbit.energy_rate * orbit.duration[j] + slew
        t_ready, last = start + orbit.duration[j], j
    return mem <= orbit.memory_capacity + 1e-9 and energy <= orbit.energy_capacity + 1e-9


def feasible_subsets(orbit: Orbit) -> list[tuple[int, ...]]:
    """Every window subset of the orbit that some order makes feasible (the empty one included)."""
    out = []
    for r in range(orbit.num_windows + 1):
        for subset in itertools.combinations(range(orbit.num_windows), r):
            if any(orbit_sequence_feasible(orbit, order) for order in itertools.permutations(subset)):
                out.append(subset)
    return out


def brute_force_optimum(inst: Instance) -> float:
    """max over all combinations of per-orbit feasible subsets of the expected value."""
    per_orbit = [feasible_subsets(o) for o in inst.orbits]
    best = 0.0
    for combo in itertools.product(*per_orbit):
        fail = np.ones(inst.num_tasks)
        for orbit, subset in zip(inst.orbits, combo):
            for j in subset:
                fail[orbit.task[j]] *= 1.0 - orbit.p[j]
        best = max(best, float(np.sum(inst.profit * (1.0 - fail))))
    return best


def random_tiny_instance(rng: np.random.Generator, name: str, max_orbits: int = 3, max_tasks: int = 5, agile: bool = True) -> Instance:
    """Up to 3 orbits x 5 tasks, mixed fixed and agile windows (only fixed ones with `agile` False:
    the same draws, the slack dropped), tight budgets, arbitrary setups."""
    n = int(rng.integers(2, max_tasks + 1))
    m = int(rng.integers(1, max_orbits + 1))
    orbits = []
    for _ in range(m):
        tasks = np.flatnonzero(rng.random(n) < 0.8)
        rng.shuffle(tasks)
        w = tasks.size
        start = np.round(rng.uniform(0, 60, w), 1)
        duration = np.round(rng.uniform(3, 12, w), 1)
        slack = np.where(rng.random(w) < 0.5, 0.0, np.round(rng.uniform(0, 15, w), 1))
        if not agile:
            slack = np.zeros(w)
        end = start + duration + slack
        setup = np.round(rng.uniform(0, 8, (w, w)), 1)
        slew = np.round(rng.uniform(0, 4, (w, w)), 1)
        np.fill_diagonal(setup, 0)
        np.fill_diagonal(slew, 0)
        orbits.append(
            Orbit(
                memory_capacity=float(np.round(rng.uniform(0.4, 0.8) * duration.sum(), 1)),
                memory_rate=1.0,
                energy_capacity=float(np.round(rng.uniform(0.5, 1.0) * (duration.sum() + 2 * w), 1)),
                energy_rate=1.0,
                task=tasks.astype(np.int64),
                start=start,
                end=end,
                duration=duration,
                latest_start=np.maximum(start, end - duration) if agile else start.copy(),  # fixed: exactly the start, as parsed
                p=np.round(rng.uniform(0.2, 0.95, w), 2),
                setup_time=setup,
                slew_energy=slew,
            )
        )
    profit = rng.integers(1, 10, n).astype(float)
    return Instance(name=name, profit=profit, orbits=tuple(orbits))


def plain_greedy_windows(inst: Instance) -> list[list[int]]:
    """jaxsat.greedy's rule the slow, obvious way (the implementation it had before it was
    vectorised): every trial insertion replayed in full, every candidate scanned in Python."""
    from jaxsat.schedule import realize_orbit

    def fits(orbit, seq):
        _, dropped, mem, energy = realize_orbit(orbit, seq)
        return dropped == 0, mem, energy

    def best_insertion(orbit, seq, energy_now, j):
        best = None
        for pos in range(len(seq) + 1):
            ok, _, energy = fits(orbit, seq[:pos] + [j] + seq[pos:])
            if ok and (best is None or energy < best[1]):
                best = (pos, energy)
        if best is None:
            return None
        cost = orbit.memory_rate * orbit.duration[j] / max(orbit.memory_capacity, 1e-12)
        return best[0], cost + (best[1] - energy_now) / max(orbit.energy_capacity, 1e-12)

    seqs = [[] for _ in inst.orbits]
    energy_used = [0.0] * inst.num_orbits
    fail = np.ones(inst.num_tasks)

    def options_of(k):
        o = inst.orbits[k]
        return {j: ins for j in range(o.num_windows) if j not in seqs[k] and (ins := best_insertion(o, seqs[k], energy_used[k], j))}

    options = [options_of(k) for k in range(inst.num_orbits)]
    while True:
        best = None
        for k, opts in enumerate(options):
            o = inst.orbits[k]
            for j, (pos, cost) in opts.items():
                gain = inst.profit[o.task[j]] * fail[o.task[j]] * o.p[j]
                if gain > 0 and (best is None or gain / (cost + 1e-9) > best[0]):
                    best = (gain / (cost + 1e-9), k, j, pos)
        if best is None:
            return seqs
        _, k, j, pos = best
        seqs[k].insert(pos, j)
        fail[inst.orbits[k].task[j]] *= 1.0 - inst.orbits[k].p[j]
        energy_used[k] = fits(inst.orbits[k], seqs[k])[2]
        options[k] = options_of(k)


def plain_recreate(problem, seq: list[list[int]], k: int, cut: int, resume: int, scores: np.ndarray, greedy: bool,
                   reach: int | None = None) -> tuple[list[int], int]:
    """The windows `core.recreate.recreate` puts between positions cut and resume of orbit k, by a
    plain loop over the padded NumPy arrays of `problem` (float32 arithmetic in the kernel's order).

    scores[t] ([W + 1] uint32): the random stream's scores at step t, by window id. A fitting window
    is a candidate when its score's top bit is set (`greedy`: always); the densest candidate is
    taken (ties within the kernel's 2^-11 relative band: the later in the candidate list); with
    none, the fitting window of the highest score; with no fitting window the gap is closed.

    With `reach` < W only `reach` windows are offered: those from the first, in order of earliest
    start (padding last, ties by id), that starts no earlier than the head's end minus the orbit's
    longest latest - start (or the last `reach`); the slice then ends before the first observation
    outside them. The gap ends, setup to the tail included, by the tail's slack (its latest start
    that keeps the rest of the tail feasible). Returns (the windows put in, the slice's end)."""
    f = np.float32
    row = seq[k]
    w = problem["task"].shape[1]

    def step(last, time, j):  # (begin, slew) of window j after `last` ended at `time`
        if last is None:
            return problem["start"][k, j], f(0)
        return max(problem["start"][k, j], f(time + problem["setup"][k, last, j])), problem["slew"][k, last, j]

    # Running sums over the current sequence, as the kernel's timeline keeps them.
    begins, finishes, memory_sum, energy_sum, slew_in = [], [], [f(0)], [f(0)], []
    last, time = None, f(0)
    for j in row:
        begin, slew = step(last, time, j)
        begins.append(begin)
        slew_in.append(slew)
        time = f(begin + problem["duration"][k, j])
        finishes.append(time)
        memory_sum.append(f(memory_sum[-1] + problem["memory_need"][k, j]))
        energy_sum.append(f(f(energy_sum[-1] + problem["energy_need"][k, j]) + slew))
        last = j
    time = finishes[cut - 1] if cut else f(0)
    order = list(range(w))
    if reach is not None and reach < w:
        valid = problem["latest"][k] != -np.inf
        key = np.where(valid, problem["start"][k], np.float32(np.inf)).astype(f)
        ranked = sorted(range(w), key=lambda j: (key[j], j))
        opening = max([f(problem["latest"][k, j] - problem["start"][k, j]) for j in range(w) if valid[j]], default=f(0))
        lo = sum(1 for j in ranked if key[j] < f(time - opening))
        lo = min(max(lo, 0), w - reach)
        order = ranked[lo: lo + reach]
        outside = [t for t in range(cut, len(row)) if row[t] not in order]
        resume = min([resume] + outside[:1])
    head, tail = row[:cut], row[resume:]
    last = head[-1] if head else None
    memory, energy = memory_sum[cut], energy_sum[cut]
    # The tail's slack: the latest start of its first observation that keeps the rest feasible.
    slack = np.inf
    for t in range(len(row) - 1, resume - 1, -1):
        j = row[t]
        bound = f(f(slack - problem["duration"][k, j]) - problem["setup"][k, j, row[t + 1]]) if t + 1 < len(row) else np.inf
        slack = min(problem["latest"][k, j], bound)
    tail_begin = slack if tail else np.inf
    tail_memory = f(memory_sum[len(row)] - memory_sum[resume])
    tail_energy = f(f(energy_sum[len(row)] - energy_sum[resume]) - (slew_in[resume] if tail else f(0)))
    fail = np.ones(problem["profit"].shape[0])
    for o, orbit_row in enumerate(seq):
        for j in (orbit_row if o != k else head + tail):
            fail[problem["task"][o, j]] *= 1.0 - float(problem["p"][o, j])
    used = set(head + tail)
    out = []
    def packed(t, position, j):
        return (int(scores[t, j]) & ~0xFFF) | position

    for t in range(w + 1):
        fitting, best, best_key = [], None, None
        for position, j in enumerate(order):
            if j in used or problem["latest"][k, j] == -np.inf:
                continue
            begin, slew = step(last, time, j)
            finish = f(begin + problem["duration"][k, j])
            into_setup = problem["setup"][k, j, tail[0]] if tail else f(0)
            into_slew = problem["slew"][k, j, tail[0]] if tail else f(0)
            fits = (begin <= problem["latest"][k, j] and f(finish + into_setup) <= tail_begin
                    and f(f(memory + problem["memory_need"][k, j]) + tail_memory) <= problem["memory_capacity"][k]
                    and f(f(f(f(energy + problem["energy_need"][k, j]) + slew) + into_slew) + tail_energy)
                    <= problem["energy_capacity"][k])
            if not fits:
                continue
            fitting.append((position, j))
            if not (greedy or scores[t, j] >> 31):
                continue
            now = time if last is not None else f(0)
            task = problem["task"][k, j]
            density = f(f(f(problem["profit"][task]) * f(fail[task])) * problem["p"][k, j]) / max(f(finish - now), f(1e-3))
            key = (int(np.float32(density).view(np.uint32)) & ~0xFFF) | position
            if best_key is None or key > best_key:
                best, best_key = j, key
        if not fitting:
            return out, resume
        j = best if best is not None else max(fitting, key=lambda c: packed(t, *c))[1]
        begin, slew = step(last, time, j)
        time = f(begin + problem["duration"][k, j])
        memory = f(memory + problem["memory_need"][k, j])
        energy = f(f(energy + problem["energy_need"][k, j]) + slew)
        fail[problem["task"][k, j]] *= 1.0 - float(problem["p"][k, j])
        used.add(j)
        last = j
        out.append(j)
    return out, resume


def depth_first_window_sets(orbit: Orbit) -> set[frozenset[int]]:
    """The window sets no one extra window keeps feasible, by a plain depth-first walk over orders
    (Pareto-pruned per (set, last window) on finish time and energy), in the checker's arithmetic:
    the scalar loop `exact.orbit_window_sets` replaced."""
    from jaxsat.numerics import TIME_TOL, budget_tolerance

    o = orbit
    memory_cap = o.memory_capacity + budget_tolerance(o.memory_capacity)
    energy_cap = o.energy_capacity + budget_tolerance(o.energy_capacity)
    start, latest_start = o.start - o.origin, o.latest_start - o.origin
    found = {frozenset()}
    fronts: dict[tuple[frozenset, int], list[tuple[float, float]]] = {}

    def visit(chosen: frozenset, last: int | None, ready: float, mem: float, energy: float) -> None:
        if last is not None:
            front = fronts.setdefault((chosen, last), [])
            if any(r <= ready and e <= energy for r, e in front):
                return
            front[:] = [(r, e) for r, e in front if not (ready <= r and energy <= e)] + [(ready, energy)]
            found.add(chosen)
        for j in range(o.num_windows):
            if j in chosen:
                continue
            mem2 = mem + o.memory_rate * o.duration[j]
            e2 = energy + o.energy_rate * o.duration[j] + (0.0 if last is None else o.slew_energy[last, j])
            earliest = start[j] if last is None else max(start[j], ready + o.setup_time[last, j])
            if mem2 <= memory_cap and e2 <= energy_cap and earliest <= latest_start[j] + TIME_TOL:
                visit(chosen | {j}, j, float(min(earliest, latest_start[j]) + o.duration[j]), mem2, e2)

    visit(frozenset(), None, 0.0, 0.0, 0.0)
    return {s for s in found if not any(s | {j} in found for j in range(o.num_windows) if j not in s)}
