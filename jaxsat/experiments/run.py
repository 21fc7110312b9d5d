"""The paper's experiments, re-run with one command: `jaxsat experiment CONFIG --out DIR [--quick]`.

A config (see configs/experiments/paper.toml) names the sets and four sections:

- [exploration]  Table 2: c x variants at one budget;
- [budgets]      Tables 3 (9-orbit sets) and 4 (every set): simulation budgets x variants;
- [comparison]   Tables 5-6 and Figures 4-5: MCTS configurations, rollout-only, greedy, CP-SAT at
                 the same wall time per instance, and CP-SAT given longer to prove the optimum;
- [quick]        overrides of the above for `--quick`.

Work is split into cells (plan.py), run here one after the other. Each cell prints one progress
line; a cell that raises is reported, recorded in `errors.csv`, and the rest
still run (exit status 1 at the end). Every schedule is written under `schedules/`, after the
NumPy checker accepted it, and `cells.csv` holds the checker's value of each.

MCTS, rollout-only and greedy cells are reproducible from the seed. CP-SAT cells run under a
wall-clock limit (that is what "same wall time" means) and may differ between runs. They call
`solve_exact` with its "auto" model: since issue 17 that is the flow model (SCIP) wherever every
window is fixed; the cells keep the name "cp-sat", and their schedules' solver block names the
solver that ran.
"""

from __future__ import annotations

import csv
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from ..baselines.exact import solve_exact
from ..baselines.greedy import solve_greedy
from ..core.search import SearchConfig
from ..engine import Solver, release_compiled
from ..errors import InputError
from ..instance import Instance
from ..provenance import runtime_info
from ..results.files import csv_text, write_atomic, write_json
from .config import load_sets
from .plan import ROW_COLUMNS, Cell, belongs, comparison_sims, is_mcts_row, plan_cells, run_id
from .tables import write_all


def _mcts_rows(cell: Cell, instances: list[Instance], cfg: dict, out: Path) -> list[dict]:
    m = cell.mcts
    config = SearchConfig(
        variant=m.variant, c=m.c, simulations=m.capacity, batch_rollouts=cfg["experiment"]["batch_rollouts"], rollout_policy=m.rollout_policy
    )
    by_budget = Solver(config, seed=cell.seed, devices=cfg.get("devices", 1)).solve_anytime(instances, m.budgets)
    rows = []
    for budget, results in by_budget.items():
        for r in results:
            rows.append(_row(cell, out, run_id(cell, budget), r.instance, r.document, r.report.value, r.seconds,
                             variant=m.variant, rollout_policy=m.rollout_policy, c=m.c, simulations=budget, rollouts=r.rollouts, status=r.winner))
    return rows


def _row(cell: Cell, out: Path, run_id: str, inst: Instance, document: dict, value: float, seconds: float, **extra) -> dict:
    rel = Path("schedules") / cell.set_name / run_id / f"{inst.name}.schedule.json"
    write_json(out / rel, document)
    row = {k: "" for k in ROW_COLUMNS}
    row.update(set=cell.set_name, instance=inst.name, solver=cell.kind if cell.kind != "mcts" else ("rollout" if extra.get("variant") == "rollout" else "mcts"),
               seed=cell.seed, value=f"{value:.9f}", seconds=f"{seconds:.4f}", schedule=str(rel))
    row.update({k: (f"{v:g}" if isinstance(v, float) else v) for k, v in extra.items()})
    return row


def _greedy_rows(cell: Cell, instances: list[Instance], cfg: dict, out: Path) -> list[dict]:
    rows = []
    for inst in instances:
        r = solve_greedy(inst)
        rows.append(_row(cell, out, run_id(cell), inst, r.document, r.report.value, r.seconds, variant="greedy"))
    return rows


def _cpsat_rows(cell: Cell, instances: list[Instance], cfg: dict, out: Path, limits: dict[str, float]) -> list[dict]:
    comp = cfg["comparison"]
    rows = []
    for inst in instances:
        limit = limits[inst.name]
        r = solve_exact(inst, time_limit=limit, seed=cell.seed, workers=comp["cpsat_workers"])
        rows.append(_row(cell, out, run_id(cell), inst, r.document, r.value, r.seconds, variant="cp-sat",
                         status=r.status, bound="" if math.isnan(r.bound) else f"{r.bound:.6f}", time_limit=f"{limit:.3f}"))
    return rows


def run_cell(cell: Cell, instances: list[Instance], cfg: dict, out: Path, rows_so_far: list[dict]) -> list[dict]:
    """Run one cell; its rows (schedules already written)."""
    if cell.kind == "mcts":
        return _mcts_rows(cell, instances, cfg, out)
    if cell.kind == "greedy":
        return _greedy_rows(cell, instances, cfg, out)
    if cell.kind == "cpsat-time":
        first = cfg["comparison"]["mcts"][0]
        sims = comparison_sims(cfg, first, cell.set_name)
        pick = is_mcts_row(first["variant"], first["rollout_policy"], first["c"], sims)
        ref = {r["instance"]: float(r["seconds"]) for r in rows_so_far if r["set"] == cell.set_name and r["seed"] == cell.seed and pick(r)}
        if len(ref) != len(instances):
            raise RuntimeError(f"no MCTS time to match: the {first['name']!r} cell of {cell.set_name} seed {cell.seed} did not finish")
        floor = cfg["comparison"]["cpsat_min_seconds"]
        return _cpsat_rows(cell, instances, cfg, out, {n: max(floor, s) for n, s in ref.items()})
    if cell.kind == "cpsat-optimum":
        limit = float(cfg["comparison"]["optimum_time_limit"])
        return _cpsat_rows(cell, instances, cfg, out, {i.name: limit for i in instances})
    raise ValueError(cell.kind)


def _read_rows(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise InputError(str(path), "--resume", f"cannot read: {e.strerror or e}") from None
    if rows and set(ROW_COLUMNS) - set(rows[0]):
        raise InputError(str(path), "--resume", "not a jaxsat experiment cells.csv")
    for r in rows:
        r["seed"] = int(r["seed"])
    return rows


def run_experiment(
    cfg: dict,
    out: Path,
    sets: dict[str, list[Instance]] | None = None,
    log: Callable[[str], None] | None = None,
    fail_cell: Callable[[Cell], None] | None = None,
    resume: bool = False,
) -> int:
    """Run every cell, then write the tables and figures. Returns the number of failed cells.
    `sets` defaults to `load_sets(cfg)`; `fail_cell(cell)` runs before each cell (tests inject
    crashes). With `resume`, cells whose rows `out/cells.csv` already holds in full are kept, not rerun."""
    sets = load_sets(cfg) if sets is None else sets
    log = log or (lambda line: print(line, flush=True))  # flushed: progress shows through pipes and files
    cells = plan_cells(cfg)
    rows: list[dict] = _read_rows(out / "cells.csv") if resume and (out / "cells.csv").exists() else []
    resumed = 0
    errors: list[dict] = []
    started = time.perf_counter()
    for n, cell in enumerate(cells, 1):
        t0 = time.perf_counter()
        if n > 1 and cells[n - 2].mcts is not None and (cell.mcts is None or cell.set_name != cells[n - 2].set_name):
            release_compiled()  # that set's searches are not needed again
        mine = [r for r in rows if belongs(cell, r)]
        if mine and len(mine) == len(sets[cell.set_name]) * (len(cell.mcts.budgets) if cell.mcts else 1):
            resumed += 1
            log(f"[{n:3d}/{len(cells)}] {_clock(time.perf_counter() - started)}  {cell.title}: kept from {out / 'cells.csv'}")
            continue
        rows = [r for r in rows if not belongs(cell, r)]  # a partial cell runs again in full
        try:
            if fail_cell is not None:
                fail_cell(cell)
            new = run_cell(cell, sets[cell.set_name], cfg, out, rows)
        except Exception as e:  # one broken cell must not sink the run: report it and go on
            errors.append({"cell": cell.title, "kind": cell.kind, "set": cell.set_name, "error": f"{type(e).__name__}: {e}"})
            log(f"[{n:3d}/{len(cells)}] {_clock(time.perf_counter() - started)}  {cell.title}: FAILED ({type(e).__name__}: {e})")
            continue
        rows += new
        top = [r for r in new if r["simulations"] == max((x["simulations"] for x in new), key=_num)]
        mean_value = statistics.fmean(float(r["value"]) for r in top)
        mean_s = statistics.fmean(float(r["seconds"]) for r in top)
        log(f"[{n:3d}/{len(cells)}] {_clock(time.perf_counter() - started)}  {cell.title}: "
            f"mean value {mean_value:.3f}, {mean_s:.3f} s/instance ({time.perf_counter() - t0:.1f} s)")
        write_atomic(out / "cells.csv", csv_text(rows, ROW_COLUMNS))  # progress survives an interrupted run
    write_atomic(out / "cells.csv", csv_text(rows, ROW_COLUMNS))
    write_atomic(out / "errors.csv", csv_text(errors, ("cell", "kind", "set", "error")))
    write_all(cfg, sets, rows, errors, out)
    write_json(out / "experiment.json", {
        "format": "jaxsat.experiment.v1",
        "config": {k: v for k, v in cfg.items()},
        "cells": len(cells),
        "cells_kept_from_an_earlier_run": resumed,
        "failed_cells": errors,
        "wall_seconds": time.perf_counter() - started,
        "reproducible": "mcts, rollout and greedy cells from the seeds; cp-sat cells run under wall-clock limits",
        **runtime_info(),
    })
    log(f"{len(cells) - len(errors)}/{len(cells)} cells done in {_clock(time.perf_counter() - started)}; tables and figures in {out}/")
    return len(errors)


def _num(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return -math.inf


def _clock(seconds: float) -> str:
    return f"{int(seconds // 60):3d}m{int(seconds % 60):02d}s"
