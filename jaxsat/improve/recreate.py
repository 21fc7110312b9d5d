"""The batched ruin-and-recreate pass (`improve = "recreate"`): every instance of a bucket in one
compiled call, B candidate moves per instance and step (`core/recreate.py`), on every device.

The host only cuts the pass into chunks and reads the clock between them (compile excluded, as in
`engine.Solver.solve_timed`); without a time limit it runs a fixed number of steps, so the same
seed gives the same schedules, on any number of devices. The best schedule of each instance is
realised in float64 and re-valued by the checker's formula, and returned only if that value is
not below the start's (float32 may misjudge a tie or a budget by a rounding; then the start stays).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..check import expected_value
from ..core.recreate import EVERY_WINDOW, LONG_EVERY, LONG_SPAN, Schedule
from ..engine.recreate import compiled_recreate
from ..engine.solver import instance_key, next_chunk
from ..instance import Instance
from ..parallel.layout import choose_layout, pad_rows
from ..problem import group_by_bucket, pad_instance, stack_problems
from ..schedule import realize

# Steps between two reads of the best values when a target may stop the pass without a time limit.
TARGET_CHUNK = 25
# The automatic reach (`reach` 0): a gap is offered REACH_SLACK times the most windows an orbit has
# open at one instant, in multiples of REACH_STEP (at least one), where that is at most REACH_SHARE
# of the widest orbit's windows (where it is not, the few left out of a gap cost more than they
# save); every window elsewhere. 15-300 (25 open at most, 235 windows): 32,
# and at 2 s per instance 1513.98 against 1510.47 with every window, 1511.01 with 64, 1485.5 with 16
# (4 / 4 / 2 seeds); ONERA-500 (160 open of 338): 175.46 with 224 against 175.67 with every window,
# 171.45 with 32; 9-60 (40 windows) lost with 32 (docs/RESULTS.md, "Lanes by ruin length").
AUTO_REACH = 0
REACH_SLACK = 1.25
REACH_STEP = 32
REACH_SHARE = 0.25
# The automatic lanes (`lanes` 0): WIDE_LANES candidate moves per chain and step where a bucket's
# instances have WIDE_ORBITS orbits or more, NARROW_LANES below. With more orbits each orbit sees
# fewer lanes a step (ONERA-500: 104 orbits, ~1.2 lanes each at 128), and there 256 was at or
# above 128 at equal time on every shape measured: interleaved solves, ONERA-500 at 30 s +0.09 %
# (4 seeds, 3 higher), at 10 s +0.07 % (2 seeds); ONERA-1000 at 30 s +0.05 %; 15-300 at 10 s and
# 2 s per instance +0.11 % (every instance at 10 s); 21-200 and 42-120 at 10 s level. On 9-60 at
# 10 s per instance it lost 0.06 % (worst file 99.74 % of its optimum against 99.93 %), so the
# 9-orbit sets keep 128 (docs/RESULTS.md, "More lanes per chain from 15 orbits up").
AUTO_LANES = 0
NARROW_LANES = 128
WIDE_LANES = 256
WIDE_ORBITS = 15


def most_open(inst: Instance) -> int:
    """The most windows of one orbit of `inst` open at one instant ([start, latest start] intervals)."""
    most = 0
    for o in inst.orbits:
        if o.num_windows:
            start, latest = np.sort(o.start), np.sort(o.latest_start)
            # at each start x: windows started by x, less those whose latest start is before x
            most = max(most, int(np.max(np.searchsorted(start, start, side="right") - np.searchsorted(latest, start, side="left"))))
    return most


def auto_lanes(instances: Sequence[Instance]) -> int:
    """The lanes per chain `lanes` 0 stands for, for one bucket of `instances`."""
    return WIDE_LANES if max(i.num_orbits for i in instances) >= WIDE_ORBITS else NARROW_LANES


def bucket_lanes(lanes: int, instances: Sequence[Instance]) -> int:
    """The lanes per chain a bucket of `instances` runs for the setting `lanes` (AUTO_LANES: auto_lanes)."""
    return auto_lanes(instances) if lanes == AUTO_LANES else lanes


def auto_reach(instances: Sequence[Instance]) -> int:
    """The reach `reach` 0 stands for, for one bucket of `instances` (EVERY_WINDOW: every window)."""
    need = REACH_STEP * max(1, int(np.ceil(REACH_SLACK * max(most_open(i) for i in instances) / REACH_STEP)))
    widest = max(o.num_windows for i in instances for o in i.orbits)
    return EVERY_WINDOW if need > REACH_SHARE * widest else need


@dataclass
class RecreateResult:
    windows: list[list[int]]  # per orbit, the window sequence (feasible order)
    value: float  # the checker's formula on `windows`
    start_value: float  # the value it started from
    steps: int  # steps run (each: `lanes` candidate moves)
    accepted: int  # moves applied in its best chain, plateau moves included
    improved: int  # moves that raised that chain's best value
    lanes: int  # candidate moves per step over all its chains
    reach: int  # candidate windows per gap its bucket used (EVERY_WINDOW: every window)
    seconds: float  # this instance's share of the pass's time, compile excluded
    compile_seconds: float  # compile time of its bucket (0 when reused)
    cpu_per_wall: float  # process CPU seconds / wall seconds over its bucket's steps: how busy the cores were
    tolerance: float  # the walk's starting tolerance on this instance (core.recreate.orbit_tolerance: scaled past 16 orbits)

    @property
    def rollouts(self) -> int:
        return self.steps * self.lanes

    def details(self) -> dict:
        return {"name": "recreate", "steps": self.steps, "lanes": self.lanes, "accepted": self.accepted,
                "improved": self.improved, "start_value": self.start_value,
                "reach": "every window" if self.reach >= EVERY_WINDOW else self.reach, "tolerance": self.tolerance}


def schedule_arrays(inst: Instance, windows: list[list[int]], shape: tuple[int, int, int]) -> Schedule:
    """The window sequences of `inst` as a padded `Schedule` of `shape`'s (M, W)."""
    m, w, _ = shape
    seq = np.full((m, w), -1, np.int32)
    length = np.zeros(m, np.int32)
    for k, orbit_seq in enumerate(windows):
        seq[k, : len(orbit_seq)] = orbit_seq
        length[k] = len(orbit_seq)
    return Schedule(seq=seq, length=length)


def chains_per_copy(members: int, chains: int, devices: int) -> int:
    """How many chains of an instance read one copy of its arrays (its rows of the batch, nested
    [copies, chains per copy]): all of them, except for a lone instance on several devices, whose
    chains are what keeps the devices busy (a chain per device, each with its own copy). Ten 21-120
    instances in 2 chains run ~1.2x the moves on two devices with one copy each as with one per
    chain (docs/RESULTS.md, "Every core (goal 5)"): the setup and slew matrices are most of a
    bucket's memory. Not "share where the members fill the devices": 2..D-1 members on D devices
    would then run nested [Q, G] on one device and flat [Q * G] on D; here they run nested on both,
    their lanes split over the devices ("lanes" layout). The values are summed so that no batch
    shape changes their bits (`core.sums.profit_sum`; a float32 sum once differed by an ulp
    between a nested and a flat batch), and the layout does not lean on that alone."""
    return 1 if members == 1 and devices > 1 else chains


def recreate_pass(
    instances: Sequence[Instance],
    starts: Sequence[list[list[int]]],
    lanes: int,
    steps: int,
    seed: int = 0,
    time_limit: float | None = None,
    devices: int = 1,
    completion: str = "random",
    tolerance: float = 0.01,
    orbits_per_move: int = 1,
    chains: int = 1,
    progress=None,
    targets: Sequence[float] | None = None,
    every_orbit: bool = False,
    shape: tuple[int, int, int] | None = None,
    reach: int = EVERY_WINDOW,
    span: int = LONG_SPAN,
    long_every: int = LONG_EVERY,
    orbit_walk: bool = False,
    pair_every: int = 0,
) -> list[RecreateResult]:
    """Improve each `starts[i]` (window sequences per orbit). Without `time_limit`: `steps` steps
    per instance; with it: until the seconds are spent (each bucket its share by instance count),
    at most `steps` steps. Each instance runs `chains` independent chains from its start (own
    keys; the best is kept): rows of the batch like instances, so one instance keeps several
    devices busy without a collective per step, and the result is the same on any device count.
    `every_orbit`: a step may apply the best move of every orbit at once (core.recreate.improve_step);
    `orbit_walk` (with it): every orbit takes its own step of the walk, applied together.
    `lanes`: candidate moves per chain and step (AUTO_LANES: `auto_lanes` of each bucket);
    `reach`: candidate windows per gap (core.recreate.recreate; AUTO_REACH: `auto_reach` of each
    bucket); `span`: the most observations a
    long move ruins (core.recreate.sample_move; 0: any slice), except on every `long_every`-th step
    (0: never), where it may ruin any slice. `pair_every`: every this many steps, two orbits per
    move (0: never; core.recreate.improve_steps).
    `targets`: a bucket stops once each of its instances' best value reaches its target (read
    between chunks; without a time limit the chunks are TARGET_CHUNK steps, so the steps run are
    a multiple of it and the same for the same seed). `shape`: every instance in that one bucket."""
    results: list = [None] * len(instances)
    groups = group_by_bucket(instances, shape)
    spent, left = 0.0, len(instances)
    for bucket, members in groups.items():
        # Row r holds chain r % chains of member r // chains (rows past that are layout padding).
        shared = chains_per_copy(len(members), chains, devices)
        real_copies = len(members) * chains // shared
        layout = choose_layout(real_copies, devices)
        copies = pad_rows(list(range(real_copies)), layout.padded)
        rows = [c * shared + g for c in copies for g in range(shared)]
        owner = [members[c * shared // chains] for c in copies]
        problems = layout.place(stack_problems([pad_instance(instances[i], bucket) for i in owner]))
        schedules = layout.place(jax.tree.map(lambda *x: np.stack(x), *[schedule_arrays(instances[i], starts[i], bucket) for i in owner]))
        keys = layout.place(jnp.stack([jax.random.fold_in(instance_key(seed, instances[members[r // chains]].name), 1 + r % chains)
                                       for r in rows]))
        bucket_reach = auto_reach([instances[i] for i in members]) if reach == AUTO_REACH else reach
        per_chain = bucket_lanes(lanes, [instances[i] for i in members])
        compiled, compile_s = compiled_recreate(problems, schedules, keys, per_chain, completion, orbits_per_move, layout, every_orbit,
                                                bucket_reach, span, long_every, orbit_walk, shared, pair_every)
        share = None if time_limit is None else max(0.0, time_limit - spent) * len(members) / left
        t0, cpu0 = time.perf_counter(), time.process_time()
        states = compiled.init(problems, schedules, jnp.float32(tolerance))
        # The tolerance cools over the planned steps: `steps`, or under a limit the steps done so
        # far plus those the remaining time is expected to fit (re-estimated after every chunk).
        done, chunk, horizon = 0, (1 if share is not None else steps if targets is None else TARGET_CHUNK), steps
        goal = None if targets is None else np.array([targets[i] for i in members])
        while done < steps:
            stop = min(steps, done + chunk)
            tc = time.perf_counter()
            states = jax.block_until_ready(compiled.steps(problems, states, keys, jnp.int32(done), jnp.int32(stop), jnp.int32(horizon)))
            now = time.perf_counter()
            per_step = (now - tc) / (stop - done)
            done = stop
            if progress is not None or goal is not None:
                best = np.asarray(states.best_value)[: len(members) * chains].reshape(len(members), chains).max(axis=1)
            if progress is not None:
                progress(stage="recreate", steps=done, best=float(best.mean()), elapsed=spent + now - t0)
            if goal is not None and np.all(best >= goal):
                break
            if share is not None:
                remaining = t0 + share - now
                if remaining <= 0:
                    break
                horizon = int(min(steps, done + remaining / max(per_step, 1e-9)))
                chunk = next_chunk(remaining, per_step)
            elif goal is not None:
                chunk = TARGET_CHUNK
        seconds = time.perf_counter() - t0
        busy = (time.process_time() - cpu0) / max(seconds, 1e-9)
        spent += seconds
        left -= len(members)
        host = jax.tree.map(np.asarray, states)
        for m, i in enumerate(members):
            chain = m * chains + int(np.argmax(host.best_value[m * chains: (m + 1) * chains]))  # the first of equals
            results[i] = _finish(instances[i], starts[i], host, chain, done, per_chain * chains, bucket_reach, seconds / len(members),
                                 compile_s, busy)
    return results


def _finish(inst: Instance, start: list[list[int]], host, row: int, steps: int, lanes: int, reach: int, seconds: float,
            compile_s: float, busy: float):
    seq, length = host.best.seq[row], host.best.length[row]
    windows = realize(inst, [[int(j) for j in seq[k, : length[k]]] for k in range(inst.num_orbits)]).windows
    value, start_value = expected_value(inst, windows), expected_value(inst, start)
    if value < start_value:
        windows, value = [list(s) for s in start], start_value
    return RecreateResult(windows, value, start_value, steps, int(host.accepted[row]), int(host.improved[row]), lanes,
                          min(reach, EVERY_WINDOW), seconds, compile_s, busy, float(host.tolerance[row]))
