"""The cells of an experiment: one set x one solver setting x one seed, merged where they can
share work. MCTS cells that differ only in budget share one anytime search
(`Solver.solve_anytime`), and every MCTS cell of one set, variant and rollout policy shares one
compiled search (c and budget are runtime arguments). Also which rows of `cells.csv` belong to
which cell, and which rows a table column picks.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

Row = dict
Pick = Callable[[Row], bool]

@dataclass(frozen=True)
class Mcts:
    """One anytime MCTS (or rollout-only) search over a set with one seed."""

    variant: str  # avg, max, rollout
    rollout_policy: str
    c: float
    capacity: int  # simulations compiled for (shared by every cell of this set/variant/policy)
    budgets: tuple[int, ...]  # read out after each


@dataclass
class Cell:
    set_name: str
    kind: str  # mcts, greedy, cpsat-time, cpsat-optimum
    seed: int
    mcts: Mcts | None = None
    labels: list[str] = field(default_factory=list)  # what it is for (tables), for the progress line

    @property
    def title(self) -> str:
        if self.mcts is None:
            return f"{self.set_name} {self.kind} seed {self.seed}"
        m = self.mcts
        return f"{self.set_name} {m.variant}/{m.rollout_policy} c={m.c:g} sims {','.join(map(str, m.budgets))} seed {self.seed}"


def comparison_sims(cfg: dict, entry: dict, set_name: str) -> int:
    return cfg["comparison"]["simulations_by_set"].get(set_name, entry["simulations"])


def budget_sims(cfg: dict, set_name: str) -> list[int]:
    return list(cfg["budgets"]["simulations_by_set"].get(set_name, cfg["budgets"]["simulations"]))


def plan_cells(cfg: dict) -> list[Cell]:
    """Every cell, MCTS first (CP-SAT's time limits come from them), merged where they share a search."""
    seeds = cfg["experiment"]["seeds"]
    wanted: dict[tuple, set[int]] = {}  # (set, variant, policy, c, seed) -> budgets
    why: dict[tuple, set[str]] = {}

    def want(set_name, variant, policy, c, sims, label):
        for seed in seeds:
            key = (set_name, variant, policy, float(c), seed)
            wanted.setdefault(key, set()).update(sims)
            why.setdefault(key, set()).add(label)

    ex = cfg["exploration"]
    for s in ex["sets"]:
        for v in ex["variants"]:
            for c in ex["c"]:
                want(s, v, ex["rollout_policy"], c, [ex["simulations"]], "table2")
    bu = cfg["budgets"]
    for s in bu["sets"]:
        for v in bu["variants"]:
            want(s, v, bu["rollout_policy"], bu["c"], budget_sims(cfg, s), "table3-4")
    comp = cfg["comparison"]
    for s in comp["sets"]:
        for entry in comp["mcts"]:
            want(s, entry["variant"], entry["rollout_policy"], entry["c"], [comparison_sims(cfg, entry, s)], "table5-6")
        if comp["rollout_only"]:
            first = comp["mcts"][0]
            want(s, "rollout", first["rollout_policy"], first["c"], [comparison_sims(cfg, first, s)], "table5-6")

    capacity: dict[tuple, int] = {}
    for (s, v, p, _, _), budgets in wanted.items():
        capacity[(s, v, p)] = max(capacity.get((s, v, p), 0), max(budgets))
    cells = [
        Cell(s, "mcts", seed, Mcts(v, p, c, capacity[(s, v, p)], tuple(sorted(b))), sorted(why[(s, v, p, c, seed)]))
        for (s, v, p, c, seed), b in wanted.items()
    ]
    # One set's MCTS cells together: its compiled searches are released before the next set's.
    order = list(dict.fromkeys(key[0] for key in wanted))
    cells.sort(key=lambda cell: order.index(cell.set_name))
    # Greedy is deterministic; CP-SAT runs once, matched to the MCTS time of the first seed.
    for s in comp["sets"]:
        if comp["greedy"]:
            cells.append(Cell(s, "greedy", seeds[0], labels=["table5-6"]))
        cells.append(Cell(s, "cpsat-time", seeds[0], labels=["table5-6"]))
    for s in comp["optimum_sets"]:
        cells.append(Cell(s, "cpsat-optimum", seeds[0], labels=["table5-6", "gap"]))
    return cells


ROW_COLUMNS = (
    "set", "instance", "solver", "variant", "rollout_policy", "c", "simulations", "rollouts", "seed",
    "time_limit", "value", "seconds", "status", "bound", "schedule",
)


def run_id(cell: Cell, budget: int | None = None) -> str:
    if cell.mcts is None:
        return f"{cell.kind}-seed{cell.seed}"
    m = cell.mcts
    return f"{m.variant}-{m.rollout_policy}-c{m.c:g}-sims{budget}-seed{cell.seed}"



def is_mcts_row(variant: str, policy: str, c: float, sims: int | None = None, solver: str = "mcts") -> Pick:
    """The rows of one MCTS (or rollout-only) setting, at one budget or all."""

    def pick(r: Row) -> bool:
        return (
            r["solver"] == solver and r["variant"] == variant and r["rollout_policy"] == policy
            and float(r["c"]) == float(c) and (sims is None or int(r["simulations"]) == sims)
        )

    return pick


def belongs(cell: Cell, row: dict) -> bool:
    """Whether `row` (from this run or a cells.csv being resumed) is one of `cell`'s."""
    if row["set"] != cell.set_name or int(row["seed"]) != cell.seed:
        return False
    if cell.mcts is None:
        return row["solver"] == cell.kind
    m = cell.mcts
    solver = "rollout" if m.variant == "rollout" else "mcts"
    return is_mcts_row(m.variant, m.rollout_policy, m.c, solver=solver)(row) and int(row["simulations"]) in m.budgets
