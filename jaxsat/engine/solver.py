"""Solve many instances: bucket, stack, one compiled batched search per bucket, then check.

This is the glue between the JAX search and the files a user gets: every schedule returned here has
been realised in float64 and passed the NumPy checker, and carries the checker's value. Fixed
budgets (`solve`, `solve_anytime`) and time limits (`solve_timed`: the compiled search in chunks,
the clock read between them) share one bucket set-up and one per-row finish.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ..check import CheckReport
from ..core.search import SearchConfig
from ..instance import Instance
from ..parallel.layout import choose_layout, pad_rows
from ..problem import group_by_bucket, pad_instance, stack_problems
from ..schedule import checked_document, decode_actions, plan_value, realize
from ..solver_info import SolverInfo
from .compiled import compiled_search

CHUNK_SECONDS = 0.25  # under a time limit, at most about this long between clock readings


def next_chunk(remaining: float, per_unit: float) -> int:
    """How many simulations (or steps) the next chunk of a timed run gets: about CHUNK_SECONDS
    and never past the deadline, so the limit is kept within a chunk's time, while reading the
    clock costs one host round trip per chunk; at least 1."""
    return int(max(1, min(CHUNK_SECONDS, remaining) / max(per_unit, 1e-9)))


def instance_key(seed: int, name: str) -> jax.Array:
    """PRNG key of one instance: depends on the seed and the instance's name only, never on
    which other files are solved alongside it or in which order."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), zlib.crc32(name.encode()) & 0x7FFFFFFF)


@dataclass
class SolveResult:
    instance: Instance
    document: dict  # the checked `jaxsat.schedule.v1` document
    report: CheckReport  # the checker's verdict on `document`
    winner: str  # "tree" or "incumbent"
    rollouts: int  # random rollouts spent on this instance
    seconds: float  # this instance's share of its batch's search time
    compile_seconds: float  # compile time of its bucket (0 when reused)
    bucket: tuple[int, int, int] | None  # None for solvers without one (greedy)
    simulations: int = 0  # simulations its search ran (with a time limit: as many as fitted)
    info: SolverInfo | None = None  # what `document["solver"]` was built from


@dataclass
class Solver:
    """Solves lists of instances with one search configuration and seed."""

    config: SearchConfig
    seed: int = 0
    kernel: str = "fast"  # the rollout implementation (core.search.ROLLOUT_KERNELS): same results, other speed

    # With `shape`, every instance is padded to that one bucket (M, W, N) instead of its own, so
    # callers that solve changing sets of similar instances (improve.orbit_ascent) compile once.
    shape: tuple[int, int, int] | None = None
    # XLA devices each bucket's search is laid out over (parallel/layout.py); the same seed gives
    # the same schedules for any number.
    devices: int = 1

    def _groups(self, instances: Sequence[Instance]) -> dict:
        return group_by_bucket(instances, self.shape)

    def solve(self, instances: Sequence[Instance]) -> list[SolveResult]:
        """Solve every instance with `config.simulations` simulations; results in input order."""
        return self.solve_anytime(instances, [self.config.simulations])[self.config.simulations]

    def solve_anytime(self, instances: Sequence[Instance], budgets: Sequence[int]) -> dict[int, list[SolveResult]]:
        """{budget: results in input order} from one search per instance, read out after each budget
        (simulations, each <= config.simulations). Each result equals a search run with exactly that
        budget; its seconds are the search time spent up to that point."""
        budgets = sorted(set(budgets))
        if not budgets or budgets[0] < 1 or budgets[-1] > self.config.simulations:
            raise ValueError(f"budgets must lie in 1..{self.config.simulations}, got {budgets}")
        results: dict[int, list] = {b: [None] * len(instances) for b in budgets}
        c = jnp.float32(self.config.c)
        for bucket, members in self._groups(instances).items():
            problems, keys, search, compile_s = self.compiled_bucket(instances, bucket, members)
            t0 = time.perf_counter()
            trees = search.new_trees(problems)
            done = 0
            for budget in budgets:
                trees, out = jax.block_until_ready(search.advance(problems, keys, trees, jnp.int32(done), jnp.int32(budget), c))
                seconds = (time.perf_counter() - t0) / len(members)
                done = budget
                self._finish_bucket(results[budget], instances, members, out, bucket, seconds, compile_s, budget)
        return results

    def solve_timed(self, instances: Sequence[Instance], time_limit: float, progress=None) -> list[SolveResult]:
        """Search until `time_limit` seconds of search time are spent over the whole call (compile
        excluded), `config.simulations` (the tree's capacity) is reached, or no simulation can change
        a result; results in input order. Each bucket gets a share of the time in proportion to
        its instances. The compiled search runs in chunks and the clock is read between them; a
        result equals a fixed-budget search with the simulations it reports (anytime)."""
        results: list = [None] * len(instances)
        c = jnp.float32(self.config.c)
        groups = self._groups(instances)
        spent, left = 0.0, len(instances)
        for number, (bucket, members) in enumerate(groups.items(), 1):
            problems, keys, search, compile_s = self.compiled_bucket(instances, bucket, members)
            share = max(0.0, time_limit - spent) * len(members) / left
            t0 = time.perf_counter()
            trees = search.new_trees(problems)
            done, chunk = 0, 1
            while True:
                stop = min(self.config.simulations, done + chunk)
                tc = time.perf_counter()
                trees, out = jax.block_until_ready(search.advance(problems, keys, trees, jnp.int32(done), jnp.int32(stop), c))
                now = time.perf_counter()
                per_simulation = (now - tc) / (stop - done)
                done = stop
                if progress is not None:
                    progress(bucket=number, buckets=len(groups), instances=len(members), simulations=done,
                             best=float(np.mean(np.asarray(out.incumbent_value)[: len(members)])), elapsed=spent + now - t0,
                             limit=time_limit, rollouts=done * self.config.batch_rollouts * len(members))
                remaining = t0 + share - now
                if done >= self.config.simulations or remaining <= 0 or bool(np.all(np.asarray(out.finished)[: len(members)])):
                    break
                chunk = next_chunk(remaining, per_simulation)
            seconds = time.perf_counter() - t0
            spent += seconds
            left -= len(members)
            self._finish_bucket(results, instances, members, out, bucket, seconds / len(members), compile_s, done, time_limit)
        return results

    def compiled_bucket(self, instances: Sequence[Instance], bucket, members: list[int]):
        """(problems, keys, the CompiledSearch, compile seconds) of one bucket's members (rows
        beyond len(members) are padding for the device layout, never read). `jaxsat bench` times
        the same set-up."""
        layout = choose_layout(len(members), self.devices)
        rows = pad_rows(members, layout.padded)
        problems = layout.place(stack_problems([pad_instance(instances[i], bucket) for i in rows]))
        keys = layout.place(jnp.stack([instance_key(self.seed, instances[i].name) for i in rows]))
        return (problems, keys, *compiled_search(self.config, problems, keys, layout, self.kernel))

    def _finish_bucket(self, results: list, instances, members: list[int], out, bucket, seconds: float, compile_s: float,
                       simulations: int, time_limit: float | None = None) -> None:
        """Write each member's checked result (row `row` of the batched `out`) into `results`."""
        out = jax.tree.map(np.asarray, out)
        for row, i in enumerate(members):
            one = jax.tree.map(lambda x, row=row: x[row], out)
            results[i] = self._finish(instances[i], one, bucket, len(members), seconds, compile_s, simulations, time_limit)

    def _finish(self, inst: Instance, out, bucket, batch: int, seconds: float, compile_s: float, simulations: int,
                time_limit: float | None = None) -> SolveResult:
        end_action = bucket[1]
        candidates = {}
        for name, actions in (("tree", out.tree_actions), ("incumbent", out.incumbent_actions)):
            plan = realize(inst, decode_actions(inst, actions, end_action))
            candidates[name] = (plan, plan_value(inst, plan))
        # Keep the better by the checker's value; the tree's path on ties.
        winner = max(candidates, key=lambda n: (candidates[n][1], n == "tree"))
        plan = candidates[winner][0]
        cfg = self.config
        info = SolverInfo(
            name="jaxsat-mcts",
            variant=cfg.variant,
            winner=winner,
            seed=self.seed,
            repaired=plan.repaired,
            times={"search_seconds": seconds, "compile_seconds": compile_s},
            details={
                "c": cfg.c,
                "simulations": simulations,
                "batch_rollouts": cfg.batch_rollouts,
                "kernel": self.kernel,
                "rollout_policy": cfg.rollout_policy,
                "commit_every": cfg.commit_every,
                "simulation_capacity": cfg.simulations,
                "time_limit": time_limit,
                "rollouts": simulations * cfg.batch_rollouts,
                "tree_value": candidates["tree"][1],
                "incumbent_value": candidates["incumbent"][1],
                "search_value_float32": float(out.incumbent_value),
                "tree_nodes": int(out.nodes),
                "tree_max_depth": int(out.max_depth),
                "bucket": {"orbits": bucket[0], "windows": bucket[1], "tasks": bucket[2], "batch": batch},
                "devices_used": self.devices,  # ("devices" lists every device JAX has)
            },
        )
        document, report = checked_document(inst, plan, info.as_dict())
        return SolveResult(inst, document, report, winner, simulations * cfg.batch_rollouts, seconds, compile_s, bucket,
                           simulations, info)
