"""Monte Carlo cloud realisations of a checked schedule.

The objective is an expectation: each chosen observation succeeds independently with its p (it is
cloud free), and task i pays w_i once if any of its observations succeeds. A planner also wants to
know how much a schedule can disappoint, so `simulate` draws D cloud realisations and returns every
draw's realised profit, plus how often each task was seen.

Vectorised in JAX: a chunk of DRAW_CHUNK draws is one [chunk, K] uniform sample against the K
observations' p, reduced per task with a segment max; draws are made chunk by chunk with keys
`fold_in(key(seed), chunk)`, so the same seed gives the same numbers whatever the machine, and
the first D draws of a longer run are the D draws of a shorter one. Profits are summed in float64
in NumPy.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ..check import document_windows, failure_product
from ..instance import Instance

DRAW_CHUNK = 1024  # draws per compiled call; fixed so that results never depend on memory


@dataclass(frozen=True)
class Realisations:
    """D cloud realisations of one schedule. n = tasks, K = chosen observations."""

    seed: int
    profits: np.ndarray  # [D] float64, realised profit of each draw
    seen_rate: np.ndarray  # [n] float64, fraction of draws in which task i was seen
    seen_probability: np.ndarray  # [n] float64, exact 1 - prod(1 - p) over i's observations
    observations: np.ndarray  # [n] int64, how many chosen observations task i has
    expected_value: float  # the exact expectation, sum_i w_i * seen_probability_i

    @property
    def draws(self) -> int:
        return int(self.profits.shape[0])

    @property
    def mean(self) -> float:
        return float(self.profits.mean())

    @property
    def std(self) -> float:
        return float(self.profits.std(ddof=1)) if self.draws > 1 else 0.0

    @property
    def standard_error(self) -> float:
        return self.std / np.sqrt(self.draws)

    def quantiles(self, qs=(0.05, 0.5, 0.95)) -> dict[float, float]:
        return {q: float(np.quantile(self.profits, q)) for q in qs}


def scheduled_observations(inst: Instance, schedule: dict) -> tuple[np.ndarray, np.ndarray]:
    """(task [K] int64, p [K] float64) of every observation in a (checked) schedule document."""
    tasks, probs = [], []
    for orbit, seq in zip(inst.orbits, schedule["orbits"]):
        for obs in seq:
            tasks.append(int(orbit.task[obs["window"]]))
            probs.append(float(orbit.p[obs["window"]]))
    return np.array(tasks, dtype=np.int64), np.array(probs, dtype=np.float64)


@partial(jax.jit, static_argnames=("num_tasks",))
def _seen_chunk(key: jax.Array, task: jax.Array, p: jax.Array, num_tasks: int) -> jax.Array:
    """[DRAW_CHUNK, n] bool: was task i seen in each draw. task, p: [K]."""
    success = jax.random.uniform(key, (DRAW_CHUNK, task.shape[0])) < p[None, :]  # [chunk, K]
    per_task = jax.ops.segment_max(success.T.astype(jnp.int32), task, num_segments=num_tasks)  # [n, chunk]
    return per_task.T > 0


def simulate(inst: Instance, schedule: dict, draws: int, seed: int) -> Realisations:
    """Draw `draws` cloud realisations of `schedule` (a document that passed the checker)."""
    if draws < 1:
        raise ValueError(f"draws must be >= 1, got {draws}")
    task, p = scheduled_observations(inst, schedule)
    n = inst.num_tasks
    seen_probability = 1.0 - failure_product(inst, document_windows(schedule))
    counts = np.bincount(task, minlength=n).astype(np.int64)
    profits = np.zeros(draws)
    seen_total = np.zeros(n)
    if task.size:
        key = jax.random.key(seed)
        task_j, p_j = jnp.asarray(task, dtype=jnp.int32), jnp.asarray(p, dtype=jnp.float32)
        for c, lo in enumerate(range(0, draws, DRAW_CHUNK)):
            seen = np.asarray(_seen_chunk(jax.random.fold_in(key, c), task_j, p_j, n))[: draws - lo]
            profits[lo : lo + seen.shape[0]] = seen.astype(np.float64) @ inst.profit
            seen_total += seen.sum(axis=0)
    return Realisations(
        seed=seed,
        profits=profits,
        seen_rate=seen_total / draws,
        seen_probability=seen_probability,
        observations=counts,
        expected_value=float(np.sum(inst.profit * seen_probability)),
    )
