"""Instance generator for the paper's set shapes (orbits-tasks); every choice is in docs/instances.md.

Wang-like sets (9-10 ... 42-200): fixed windows (the observation fills its window), each task seen in
about half the orbits. Barkaoui-like sets (15-300, 15-500): far denser and agile (a visibility window
longer than the observation), so hundreds of windows overlap in each orbit.

Setup time comes from an attitude model: every window has a look angle (roll, pitch) in degrees and
the satellite slews between looks at a fixed rate after a fixed settling time,
    setup[a][b] = settle + |angle_a - angle_b| / rate,
a metric plus a constant, hence the triangle inequality holds. Slew energy is proportional to the
same angle distance. Budgets are a fraction of what observing every window would need, so memory
and energy both bind. Deterministic: instance i of set S under seed s uses SeedSequence([s, crc32(S), i]).
"""

from __future__ import annotations

import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import FlagError
from .instance import Instance, Orbit, instance_to_json


@dataclass(frozen=True)
class Family:
    """Distribution parameters of one family of sets (see docs/instances.md)."""

    availability: float  # probability a task has a window in a given orbit
    horizon: float  # seconds of the pass over the target region
    duration: tuple[float, float]  # observation seconds, uniform
    slack: tuple[float, float]  # extra visibility seconds beyond the duration (0 = fixed windows)
    budget_fraction: tuple[float, float]  # budget / need-of-all-windows, uniform per orbit
    settle: float = 2.0  # seconds of settling after each slew
    slew_rate: float = 1.5  # degrees per second
    slew_energy_per_degree: float = 0.5
    roll: float = 30.0  # look angles uniform in [-roll, roll] x [-pitch, pitch] degrees
    pitch: float = 20.0


WANG = Family(availability=0.5, horizon=900.0, duration=(10.0, 30.0), slack=(0.0, 0.0), budget_fraction=(0.3, 0.5))
BARKAOUI = Family(availability=0.7, horizon=900.0, duration=(5.0, 20.0), slack=(20.0, 60.0), budget_fraction=(0.15, 0.3))

SETS: dict[str, tuple[int, int, Family]] = {
    **{f"9-{n}": (9, n, WANG) for n in (10, 20, 30, 40, 50, 60)},
    **{f"21-{n}": (21, n, WANG) for n in (20, 40, 60, 120, 180, 200)},
    **{f"42-{n}": (42, n, WANG) for n in (120, 180, 200)},
    "15-300": (15, 300, BARKAOUI),
    "15-500": (15, 500, BARKAOUI),
}


def generate_instance(set_name: str, index: int, seed: int) -> Instance:
    """Instance `index` of set `set_name` (a key of SETS) under `seed`."""
    num_orbits, num_tasks, fam = SETS[set_name]
    rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(set_name.encode()), index]))
    profit = rng.integers(1, 11, size=num_tasks).astype(float)  # priorities 1..10
    duration = np.round(rng.uniform(*fam.duration, size=num_tasks), 1)
    base_p = rng.uniform(0.3, 0.95, size=num_tasks)  # a task's typical cloud-free chance

    seen = rng.random((num_orbits, num_tasks)) < fam.availability
    for i in np.flatnonzero(~seen.any(axis=0)):  # every task gets at least one window
        seen[rng.integers(num_orbits), i] = True

    orbits = []
    for k in range(num_orbits):
        tasks = np.flatnonzero(seen[k])
        d = duration[tasks]
        span = d + np.round(rng.uniform(*fam.slack, size=tasks.size), 1)
        start = np.round(rng.uniform(0.0, fam.horizon - span), 1)
        order = np.argsort(start, kind="stable")  # windows listed in time order
        tasks, d, span, start = tasks[order], d[order], span[order], start[order]
        end = np.round(start + span, 1)
        fixed = fam.slack == (0.0, 0.0)
        if fixed:  # the observation fills the window exactly
            d = end - start
        p = np.round(np.clip(base_p[tasks] + rng.normal(0.0, 0.15, size=tasks.size), 0.05, 0.99), 3)
        angle = np.stack(
            [rng.uniform(-fam.roll, fam.roll, tasks.size), rng.uniform(-fam.pitch, fam.pitch, tasks.size)], axis=1
        )
        dist = np.linalg.norm(angle[:, None, :] - angle[None, :, :], axis=-1)
        setup = np.round(fam.settle + dist / fam.slew_rate, 2)
        slew = np.round(fam.slew_energy_per_degree * dist, 2)
        np.fill_diagonal(setup, 0.0)
        np.fill_diagonal(slew, 0.0)
        mean_slew = float(slew.sum() / max(1, tasks.size * (tasks.size - 1)))
        need_memory = float(d.sum())
        need_energy = float(d.sum() + mean_slew * max(0, tasks.size - 1))
        longest = float(d.max()) if tasks.size else 0.0  # any single window alone always fits
        memory = max(longest, round(rng.uniform(*fam.budget_fraction) * need_memory, 1))
        energy = max(longest, round(rng.uniform(*fam.budget_fraction) * need_energy, 1))
        orbits.append(
            Orbit(
                memory_capacity=memory,
                memory_rate=1.0,
                energy_capacity=energy,
                energy_rate=1.0,
                task=tasks.astype(np.int64),
                start=start,
                end=end,
                duration=d,
                latest_start=start if fixed else np.maximum(start, end - d),
                p=p,
                setup_time=setup,
                slew_energy=slew,
            )
        )
    return Instance(name=instance_name(set_name, seed, index), profit=profit, orbits=tuple(orbits))


def require_known_set(name: str) -> None:
    """A set shape of SETS, or one line naming the flag and the known shapes."""
    if name not in SETS:
        raise FlagError("--set", name, f"unknown set (known: {', '.join(SETS)})")


def instance_name(set_name: str, seed: int, index: int) -> str:
    return f"{set_name}_s{seed}_{index:02d}"


def set_file_names(set_name: str, count: int, seed: int) -> list[str]:
    """The files `write_set` writes."""
    return [f"{instance_name(set_name, seed, i)}.json" for i in range(count)]


def write_set(set_name: str, count: int, seed: int, out: Path) -> None:
    """`count` instances of `set_name` as `jaxsat.instance.v1` files in `out` (atomic writes)."""
    from .results.files import write_atomic

    for i in range(count):
        inst = generate_instance(set_name, i, seed)
        write_atomic(out / f"{inst.name}.json", json.dumps(instance_to_json(inst), separators=(",", ":")) + "\n")
