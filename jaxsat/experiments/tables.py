"""Tables (CSV + Markdown) and figures (PNG) of `jaxsat experiment`, computed from its cells' rows.

Every number here is an aggregate of `cells.csv` values, which are the NumPy checker's values of
the written schedules. A set's value for one solver setting is the mean over its instances for
each seed, then the mean (and sample standard deviation when there are several seeds) over seeds;
a cell with missing instances (a failed cell) shows as "-".
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from pathlib import Path

from ..results.files import csv_text, write_atomic
from ..viz.bars import plot_percent_bars
from .plan import Pick, Row, budget_sims, comparison_sims, is_mcts_row

MISSING = "-"


def _per_seed_means(rows: list[Row], set_name: str, size: int, pick: Pick, column: str = "value") -> list[float]:
    """One mean over the set's instances per seed that has all `size` of them."""
    by_seed: dict[int, list[float]] = {}
    for r in rows:
        if r["set"] == set_name and pick(r):
            by_seed.setdefault(int(r["seed"]), []).append(float(r[column]))
    return [statistics.fmean(v) for _, v in sorted(by_seed.items()) if len(v) == size]


def _stat(rows, set_name, size, pick, column="value") -> tuple[float | None, float | None]:
    means = _per_seed_means(rows, set_name, size, pick, column)
    if not means:
        return None, None
    return statistics.fmean(means), (statistics.stdev(means) if len(means) > 1 else None)


def _fmt(mean: float | None, sd: float | None = None, digits: int = 2) -> str:
    if mean is None:
        return MISSING
    return f"{mean:.{digits}f}" + (f" ± {sd:.{digits}f}" if sd is not None else "")


class Table:
    """A titled table; `csv` keeps raw numbers (mean, sd columns), `markdown` the formatted cells."""

    def __init__(self, name: str, title: str, note: str, columns: list[str]):
        self.name, self.title, self.note, self.columns = name, title, note, columns
        self.md_rows: list[list[str]] = []
        self.csv_rows: list[dict] = []

    def add(self, label: str, cells: list[tuple[float | None, float | None] | str], digits: int = 2) -> None:
        self.md_rows.append([label] + [c if isinstance(c, str) else _fmt(*c, digits=digits) for c in cells])
        row = {"set": label}
        for col, c in zip(self.columns, cells):
            if isinstance(c, str):
                row[col] = c
            else:
                row[f"{col} mean"] = "" if c[0] is None else f"{c[0]:.6f}"
                row[f"{col} sd"] = "" if c[1] is None else f"{c[1]:.6f}"
        self.csv_rows.append(row)

    def markdown(self) -> str:
        head = ["set"] + self.columns
        lines = [f"### {self.title}", "", self.note, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in self.md_rows]
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        fields: list[str] = []
        for r in self.csv_rows:
            fields += [k for k in r if k not in fields]
        return csv_text(self.csv_rows, fields)


def _budget_table(name, title, cfg, sets, rows, set_names) -> Table:

    bu = cfg["budgets"]
    labels = [f"{v} S{j + 1}" for v in bu["variants"] for j in range(len(bu["simulations"]))]
    note = (f"Mean expected profit (± sd over seeds), c = {bu['c']:g}, {bu['rollout_policy']} rollouts, "
            f"{cfg['experiment']['batch_rollouts']} rollouts per simulation; S1..S{len(bu['simulations'])} are the "
            "simulation budgets in the `simulations` column (the paper: 1M / 5M / 10M rollouts).")
    table = Table(name, title, note, ["simulations"] + labels)
    for s in set_names:
        sims = budget_sims(cfg, s)
        cells = ["/".join(map(str, sims))]
        for v in bu["variants"]:
            cells += [_stat(rows, s, len(sets[s]), is_mcts_row(v, bu["rollout_policy"], bu["c"], n)) for n in sims]
        table.add(s, cells)
    return table


def _comparison_columns(cfg) -> list[tuple[str, Callable[[str], Pick]]]:
    """(label, set -> row filter) of every solver compared per set."""

    comp = cfg["comparison"]
    cols = [
        (e["name"], lambda s, e=e: is_mcts_row(e["variant"], e["rollout_policy"], e["c"], comparison_sims(cfg, e, s)))
        for e in comp["mcts"]
    ]
    if comp["rollout_only"]:
        first = comp["mcts"][0]
        cols.append(("rollout-only", lambda s: is_mcts_row("rollout", first["rollout_policy"], first["c"], comparison_sims(cfg, first, s), solver="rollout")))
    if comp["greedy"]:
        cols.append(("greedy", lambda s: lambda r: r["solver"] == "greedy"))
    cols.append(("CP-SAT same time", lambda s: lambda r: r["solver"] == "cpsat-time"))
    return cols


def best_known(rows: list[Row]) -> dict[str, float]:
    """Per instance, the best checker value any cell reached (CP-SAT optima included)."""
    best: dict[str, float] = {}
    for r in rows:
        best[r["instance"]] = max(best.get(r["instance"], 0.0), float(r["value"]))
    return best


def _proven(rows: list[Row]) -> dict[str, float]:
    return {r["instance"]: float(r["value"]) for r in rows if r["solver"] == "cpsat-optimum" and r["status"] == "OPTIMAL"}


def _ratio_stat(rows, set_name, size, pick, reference: dict[str, float]) -> tuple[float | None, float | None]:
    """Mean (over seeds) of the mean over instances of value / reference, in percent."""
    ratio_rows = [
        {**r, "ratio": 100.0 * float(r["value"]) / reference[r["instance"]]}
        for r in rows if r["set"] == set_name and r["instance"] in reference and reference[r["instance"]] > 0 and pick(r)
    ]
    return _stat(ratio_rows, set_name, size, lambda r: True, column="ratio")


def build_tables(cfg: dict, sets: dict, rows: list[Row]) -> list[Table]:
    ex, bu, comp = cfg["exploration"], cfg["budgets"], cfg["comparison"]
    tables = []

    t2 = Table(
        "table2_exploration", "Table 2: exploration coefficient c x variant",
        f"Mean expected profit (± sd over seeds), {ex['simulations']} simulations x "
        f"{cfg['experiment']['batch_rollouts']} rollouts, {ex['rollout_policy']} rollouts.",
        [f"{v} c={c:g}" for v in ex["variants"] for c in ex["c"]],
    )
    for s in ex["sets"]:
        t2.add(s, [_stat(rows, s, len(sets[s]), is_mcts_row(v, ex["rollout_policy"], c, ex["simulations"])) for v in ex["variants"] for c in ex["c"]])
    tables.append(t2)
    tables.append(_budget_table("table3_budgets_9_orbit", "Table 3: simulation budgets, 9-orbit sets", cfg, sets, rows, bu["nine_orbit_sets"]))
    tables.append(_budget_table("table4_budgets_all_sets", "Table 4: simulation budgets, every set", cfg, sets, rows, bu["sets"]))

    cols = _comparison_columns(cfg)
    best = best_known(rows)
    proven = _proven(rows)
    mcts_names = [e["name"] for e in comp["mcts"]]
    t5 = Table(
        "table5_comparison_value", "Table 5: value per set against the references",
        "Mean expected profit (± sd over seeds). best MCTS: the comparison MCTS configuration with the highest mean "
        "on the set. CP-SAT same time: each instance gets the seconds the first MCTS configuration took on it "
        "(its share of the batch), in brackets the instances solved to optimality. CP-SAT optimum: mean of the "
        "proven optima (proven / instances). best known: the best value any run reached, per instance.",
        [c for c, _ in cols] + ["best MCTS", "CP-SAT optimum", "best known"],
    )
    t6 = Table(
        "table6_comparison_seconds", "Table 6: seconds per instance",
        "Mean wall seconds per instance (MCTS: search time of the batch / instances, compile excluded; CP-SAT: "
        "solve time, model building excluded).",
        [c for c, _ in cols] + ["CP-SAT optimum"],
    )
    for s in comp["sets"]:
        size = len(sets[s])
        stats = {label: _stat(rows, s, size, make(s)) for label, make in cols}
        cells5: list = []
        for label, _ in cols:
            if label == "CP-SAT same time":
                n_opt = sum(1 for r in rows if r["set"] == s and r["solver"] == "cpsat-time" and r["status"] == "OPTIMAL")
                cells5.append(_fmt(*stats[label]) + (f" [{n_opt}/{size}]" if stats[label][0] is not None else ""))
            else:
                cells5.append(stats[label])
        have = [n for n in mcts_names if stats[n][0] is not None]
        top = max(have, key=lambda n: stats[n][0]) if have else None
        cells5.append(f"{_fmt(*stats[top])} ({top})" if top else MISSING)
        opt = [v for r in sets[s] if (v := proven.get(r.name)) is not None]
        ran_opt = s in comp["optimum_sets"]
        cells5.append(f"{statistics.fmean(opt):.2f} ({len(opt)}/{size})" if opt else (f"none proven (0/{size})" if ran_opt else "not run"))
        cells5.append((statistics.fmean(best[i.name] for i in sets[s]), None) if all(i.name in best for i in sets[s]) else (None, None))
        t5.add(s, cells5)
        cells6 = [_stat(rows, s, size, make(s), column="seconds") for _, make in cols]
        cells6.append(_stat(rows, s, size, lambda r: r["solver"] == "cpsat-optimum", column="seconds") if ran_opt else "not run")
        t6.add(s, cells6, digits=3)
    tables += [t5, t6]

    gap = Table(
        "gap_to_optimum", "Gap to the proven optimum",
        "Over the instances CP-SAT proved optimal: value / optimum in percent, mean over instances (± sd over "
        "seeds); the worst instance (its mean over seeds); instances at >= 99.5%.",
        ["proven", "mean %", "worst %", ">= 99.5%"],
    )
    for s in comp["optimum_sets"]:
        ref = {i.name: proven[i.name] for i in sets[s] if i.name in proven}
        for label, make in cols:
            pick = make(s)
            per_inst: dict[str, list[float]] = {}
            for r in rows:
                if r["set"] == s and r["instance"] in ref and pick(r):
                    per_inst.setdefault(r["instance"], []).append(100.0 * float(r["value"]) / ref[r["instance"]] if ref[r["instance"]] > 0 else 100.0)
            means = {i: statistics.fmean(v) for i, v in per_inst.items()}
            cells: list = [f"{len(ref)}/{len(sets[s])}"]
            if ref and len(means) == len(ref):
                at_goal = sum(m >= 99.5 - 1e-9 for m in means.values())
                cells += [_ratio_stat(rows, s, len(ref), pick, ref), f"{min(means.values()):.2f}", f"{at_goal}/{len(ref)}"]
            else:
                cells += [MISSING, MISSING, MISSING]
            gap.add(f"{s}: {label}", cells)
    tables.append(gap)
    return tables


def percent_of_best(cfg: dict, sets: dict, rows: list[Row], set_names: list[str]) -> dict[str, list[float | None]]:
    """{solver label: [mean % of best known per set]} for the figure's sets."""
    best = best_known(rows)
    out = {}
    for label, make in _comparison_columns(cfg):
        out[label] = [_ratio_stat(rows, s, len(sets[s]), make(s), best)[0] for s in set_names]
    return out


def write_all(cfg: dict, sets: dict, rows: list[Row], errors: list[dict], out: Path) -> None:
    """Every table as CSV and Markdown, both figures, and results.md joining them."""
    tables = build_tables(cfg, sets, rows)
    parts = [
        "# jaxsat experiment results",
        "",
        f"Config: `{cfg['config_file']}`{' (--quick)' if cfg['quick'] else ''}; seeds {cfg['experiment']['seeds']}; "
        "every value is the NumPy checker's expected profit of a written schedule (`cells.csv`, `schedules/`).",
        "",
    ]
    if errors:
        parts += ["**Failed cells** (their table entries show '-'):", ""] + [f"- {e['cell']}: {e['error']}" for e in errors] + [""]
    for t in tables:
        write_atomic(out / f"{t.name}.csv", t.csv())
        write_atomic(out / f"{t.name}.md", t.markdown())
        parts.append(t.markdown())
    for fig in ("figure4", "figure5"):
        names = cfg["comparison"][f"{fig}_sets"]
        title = f"{'Figure 4' if fig == 'figure4' else 'Figure 5'}: % of best known, " + ", ".join(names)
        plot_percent_bars(out / f"{fig}_best_known.png", title, names, percent_of_best(cfg, sets, rows, names))
        parts.append(f"![{title}]({fig}_best_known.png)\n")
    write_atomic(out / "results.md", "\n".join(parts))
