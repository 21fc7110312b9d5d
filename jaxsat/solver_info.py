"""The `solver` block of every schedule file: what made it, with which settings, and on what.

Every solver (the MCTS engine, the pipeline, greedy, CP-SAT) builds its block here, so the fields a
reader relies on are always there: `name`, `variant`, `seed`, `winner` (which candidate the
checker preferred), `repaired` (observations float64 dropped), `times` (seconds per stage),
the solver's own details, then the versions and devices of the run (provenance.runtime_info).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .provenance import runtime_info


@dataclass(frozen=True)
class SolverInfo:
    name: str  # "jaxsat-mcts", "greedy", "cp-sat" (also a solve's proven instance), "scip"
    variant: str  # avg, max, rollout, greedy, cp-sat
    winner: str  # the candidate written: tree, incumbent, greedy, ascent, recreate, hint, cp-sat, proof
    times: dict  # seconds per stage; "seconds" is the total where a solver knows it
    seed: int | None = None
    repaired: int = 0  # observations dropped when replayed in float64 (numerics.py)
    details: dict = field(default_factory=dict)  # the solver's own fields (budgets, tree size, status, ...)
    versions: dict = field(default_factory=dict)  # extra package versions (e.g. ortools)

    def replace(self, **changes) -> SolverInfo:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        runtime = runtime_info()
        return {
            "name": self.name,
            "variant": self.variant,
            **self.details,
            "seed": self.seed,
            "winner": self.winner,
            "repaired": self.repaired,
            "times": dict(self.times),
            **runtime,
            "versions": {**runtime["versions"], **self.versions},
        }
