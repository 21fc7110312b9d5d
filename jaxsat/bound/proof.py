"""Proofs of optimality for instances small enough to solve exactly, before the search.

Where every orbit of an instance enumerates few window sets (the exact sets model of
baselines/exact.py: one set per orbit, each task's value exact over the subsets of its orbits),
CP-SAT proves the optimum of every 9-10, 9-20 and 9-30 file in 0.02-3.4 s and of the 9-40 files
in 2-21 s (1 worker, greedy's hint; scripts/bench_proof.py). On those sparse instances the
Lagrangian bound stays 0.5-1.7 % above the optimum (its duality gap: docs/RESULTS.md), so a proof
is the only way to a tight bound there, and it ends the instance's solve: the pipeline skips the
search and the bound for it.

A proof is a certified OPTIMAL of the float64 problem (exact.py `_certify`: exact model, no
repair, the checker's value within 1e-6 of the largest profit of the solver's bound); anything
else (the effort ran out, the sets did not fit) is no proof, and the instance is solved as before,
from CP-SAT's best schedule where that is better than its hint (an `Attempt` with status FEASIBLE).

Effort: the enumeration is capped by its work (exact.py WORK_PER_SET); with a time limit each instance's
enumeration and solve also get a deadline; without one CP-SAT gets `effort` deterministic
seconds, so the same inputs give the same proofs on any machine, on any number of lanes.

Lanes: the solve runs one enumeration, then one CP-SAT attempt (1 worker), per core at a time, in
threads, so no core idles through the proofs (`prove_all(lanes=...)`; the pipeline gives one per
core it may use).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

from ..baselines.exact import MAX_TASK_WINDOWS, instance_window_sets, solve_exact
from ..instance import Instance
from ..parallel.lanes import run_on_lanes

# With a time limit, the enumerations of all instances together get at most this share of the
# proofs' seconds, so an instance too dense to prove costs little of its search's time. At 5 %
# (before the CP-SAT lanes) a 2 s limit per 9-30 file left each enumeration ~0.03 s of its 0.03-0.13 s
# (1 of 10 files enumerated) and 10 s per 9-40 file 0.15 s of its 0.2-1.2 s (none); at 20 % all
# of them enumerate; the 9-50 / 9-60 files, too dense (0.6-2.1 s each to find out, exact.py
# WORK_PER_SET), lose up to this share of the proofs' time, within the search's spread
# (docs/RESULTS.md, "Two CP-SAT lanes").
ENUMERATION_SHARE = 0.2
# A CP-SAT attempt may take this many times its fair share of the lane time left: the attempts go
# easiest first, and one that needs a little more than its share is worth more than the last, hardest ones.
ATTEMPT_HEADROOM = 2.0


@dataclass(frozen=True)
class Attempt:
    """What CP-SAT left of one instance: a proof of its optimum, or its best schedule without one."""

    status: str  # OPTIMAL (certified: a proof), FEASIBLE (a schedule, no proof) or UNKNOWN (neither)
    windows: list[list[int]] | None  # per orbit, the best schedule's window sequence (None: none found)
    value: float  # its checker value (0.0 without one)
    solver_bound: float  # CP-SAT's bound on the float objective (>= value) where it gave one, proof or not, UNKNOWN too; else NaN
    seconds: float  # enumeration and solve
    window_sets: int  # sets in the model (all orbits)
    details: dict  # the solver block's fields of CP-SAT's result (status, model, scales, ...)

    @property
    def proven(self) -> bool:
        return self.status == "OPTIMAL"

    @property
    def bound(self) -> float:
        """A proof's bound (the proven optimum, within its tolerance); NaN without a proof."""
        return self.solver_bound if self.proven else float("nan")

    def block(self) -> dict:
        """The `proof` entry of a schedule's solver block (its seconds go to `times.proof_seconds`)."""
        block = {"method": "cp-sat", "model": "sets", "status": self.status, "value": self.value, "window_sets": self.window_sets,
                 "solver_seed": self.details.get("solver_seed"),
                 "deterministic_time": self.details.get("deterministic_time")}
        if self.proven:
            return {**block, "bound": self.bound}
        return {**block, "solver_bound": self.solver_bound} if math.isfinite(self.solver_bound) else block


def prove(inst: Instance, hint: list[list[int]] | None, max_sets: int, seconds: float | None = None,
          effort: float = 2.0, seed: int = 0) -> Attempt | None:
    """The proof of `inst`'s optimum (an Attempt with status OPTIMAL), or None. `hint`: a feasible schedule CP-SAT tries first.
    `seconds`: a wall-clock limit on the whole attempt; without it, `effort` deterministic seconds
    of CP-SAT (reproducible)."""
    attempt = prove_all([inst], [hint], max_sets, seconds, effort, seed)[0]
    return attempt if attempt is not None and attempt.proven else None


def prove_all(instances: Sequence[Instance], hints: Sequence[list[list[int]] | None], max_sets: int,
              seconds: float | None = None, effort: float = 2.0, seed: int = 0, lanes: int = 1) -> list[Attempt | None]:
    """Per instance CP-SAT's Attempt, or None where it was not tried (its sets did not fit, or no
    time was left). Both stages run on `lanes` threads at once (NumPy and CP-SAT release the
    interpreter while they work). With `seconds` for them all: first every enumeration, fewest
    windows first, within ENUMERATION_SHARE of them; then CP-SAT on the instances that fit (one
    worker each), fewest window sets first (the likeliest quick proofs), within the rest. In either
    stage a job gets its share of the lane time left among the jobs waiting and running, so a quick
    one leaves its time to the next."""
    t0 = time.perf_counter()
    sets: list = [None] * len(instances)
    spent = [0.0] * len(instances)

    def enumerate_sets(i: int, limit: float | None) -> None:
        e0 = time.perf_counter()
        sets[i] = instance_window_sets(instances[i], max_sets, None if limit is None else e0 + limit)
        spent[i] = time.perf_counter() - e0

    by_windows = sorted(range(len(instances)), key=lambda i: sum(o.num_windows for o in instances[i].orbits))
    run_on_lanes(by_windows, lanes, None if seconds is None else ENUMERATION_SHARE * seconds, enumerate_sets)
    out: list[Attempt | None] = [None] * len(instances)

    def attempt(i: int, limit: float | None) -> None:
        out[i] = _solve(instances[i], hints[i], sets[i], effort if limit is None else limit, seconds is None, seed, spent[i])

    todo = sorted((i for i, s in enumerate(sets) if s is not None), key=lambda i: sum(len(s) for s in sets[i]))
    run_on_lanes(todo, lanes, None if seconds is None else seconds - (time.perf_counter() - t0), attempt, ATTEMPT_HEADROOM)
    return out


def _solve(inst: Instance, hint, sets, limit: float, deterministic: bool, seed: int, enumeration: float) -> Attempt:
    t0 = time.perf_counter()
    # a timed attempt keeps to its share, the model's building included
    r = solve_exact(inst, time_limit=limit, seed=seed, workers=1, deterministic=deterministic, model_kind="sets",
                    max_subset_orbits=MAX_TASK_WINDOWS, hint=hint, window_sets=sets, limit_includes_build=not deterministic)
    seconds = enumeration + time.perf_counter() - t0
    found = r.windows is not None
    # CP-SAT's bound holds wherever it gave one (exact.py: its integer bound plus what the weights'
    # rounding can hide; NaN where an orbit's numbers were rounded), proof or not, solution or not:
    # the sets model's optimum is the instance's (a relaxed task only raises it)
    solver_bound = max(r.value if found else 0.0, r.bound) if math.isfinite(r.bound) else float("nan")
    return Attempt(r.status if found else "UNKNOWN", r.windows, r.value if found else 0.0, solver_bound, seconds,
                   sum(len(s) for s in sets), r.document["solver"])
