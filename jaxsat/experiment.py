"""The paper's experiments, re-run with one command: `jaxsat experiment CONFIG --out DIR [--quick]`.

A config (see configs/experiments/paper.toml) names the sets and four sections:

- [exploration]  Table 2: c x variants at one budget;
- [budgets]      Tables 3 (9-orbit sets) and 4 (every set): simulation budgets x variants;
- [comparison]   Tables 5-6 and Figures 4-5: MCTS configurations, rollout-only, greedy, CP-SAT at
                 the same wall time per instance, and CP-SAT given longer to prove the optimum;
- [quick]        overrides of the above for `--quick`.

Work is split into cells (one set x one solver setting x one seed). MCTS cells that differ only in
budget share one anytime search (`Solver.solve_anytime`), and every MCTS cell of one set, variant
and rollout policy shares one compiled search (c and budget are runtime arguments). Each cell
prints one progress line; a cell that raises is reported, recorded in `errors.csv`, and the rest
still run (exit status 1 at the end). Every schedule is written under `schedules/`, after the
NumPy checker accepted it, and `cells.csv` holds the checker's value of each.

MCTS, rollout-only and greedy cells are reproducible from the seed. CP-SAT cells run under a
wall-clock limit (that is what "same wall time" means) and may differ between runs.
"""

from __future__ import annotations

import copy
import csv
import math
import statistics
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .config import ConfigError, read_toml
from .instance import Instance, InstanceError, load_instance
from .report import csv_text, write_atomic, write_json

SECTIONS = ("experiment", "exploration", "budgets", "comparison", "quick")

# Every key a config may hold, with its type and default (None: required).
_SCHEMA: dict[str, dict[str, tuple[type | tuple, object]]] = {
    "experiment": {
        "seeds": (list, [0, 1, 2]),
        "batch_rollouts": (int, 512),
        "data": (str, "data/sets"),
        "instances": (int, 10),
        "generated_instances": (int, 2),
        "generated_seed": (int, 0),
    },
    "exploration": {
        "sets": (list, None),
        "variants": (list, ["avg", "max"]),
        "c": (list, [1.5, 5.0, 10.0]),
        "simulations": (int, 64),
        "rollout_policy": (str, "uniform"),
    },
    "budgets": {
        "sets": (list, None),
        "nine_orbit_sets": (list, None),
        "variants": (list, ["avg", "max"]),
        "c": ((int, float), 10.0),
        "simulations": (list, [16, 64, 256]),
        "simulations_by_set": (dict, {}),
        "rollout_policy": (str, "uniform"),
    },
    "comparison": {
        "sets": (list, None),
        "mcts": (list, None),
        "simulations_by_set": (dict, {}),
        "rollout_only": (bool, True),
        "greedy": (bool, True),
        "cpsat_workers": (int, 1),
        "cpsat_min_seconds": ((int, float), 0.1),
        "optimum_sets": (list, []),
        "optimum_time_limit": ((int, float), 30.0),
        "figure4_sets": (list, []),
        "figure5_sets": (list, []),
    },
}
_MCTS_KEYS = {"name": str, "variant": str, "c": (int, float), "simulations": int, "rollout_policy": str}


# ----------------------------------------------------------------------------- configuration


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_experiment(path: Path, quick: bool = False) -> dict:
    """The validated config (defaults filled in; `[quick]` merged when `quick`)."""
    file = str(path)
    raw = read_toml(path)
    for section in raw:
        if section not in SECTIONS:
            raise ConfigError(file, section, f"unknown table (allowed: {', '.join(SECTIONS)})")
    quick_over = raw.pop("quick", {})
    if quick:
        for section in quick_over:
            if section not in _SCHEMA:
                raise ConfigError(file, f"quick.{section}", f"unknown table (allowed: {', '.join(_SCHEMA)})")
        raw = _merge(raw, quick_over)
    cfg = {}
    for section, schema in _SCHEMA.items():
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(file, section, "must be a table")
        for key in table:
            if key not in schema:
                raise ConfigError(file, f"{section}.{key}", f"unknown key (allowed: {', '.join(schema)})")
        cfg[section] = {}
        for key, (want, default) in schema.items():
            if key not in table:
                if default is None:
                    raise ConfigError(file, f"{section}.{key}", "missing")
                cfg[section][key] = copy.deepcopy(default)
                continue
            value = table[key]
            if isinstance(value, bool) and want is not bool or not isinstance(value, want):
                raise ConfigError(file, f"{section}.{key}", f"expected {getattr(want, '__name__', 'a number')}, got {value!r}")
            cfg[section][key] = value
    _validate(cfg, file)
    cfg["experiment"]["data"] = str((Path(path).parent / cfg["experiment"]["data"]).resolve())
    cfg["config_file"] = file
    cfg["quick"] = quick
    return cfg


def _validate(cfg: dict, file: str) -> None:
    from .rollout import POLICIES
    from .search import VARIANTS

    def fail(key, msg):
        raise ConfigError(file, key, msg)

    def positive_ints(key, values):
        if not values or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in values):
            fail(key, f"must be a non-empty list of integers >= 1, got {values!r}")

    ex = cfg["experiment"]
    if not ex["seeds"] or not all(isinstance(s, int) and not isinstance(s, bool) for s in ex["seeds"]):
        fail("experiment.seeds", f"must be a non-empty list of integers, got {ex['seeds']!r}")
    for key in ("batch_rollouts", "instances", "generated_instances"):
        if ex[key] < 1:
            fail(f"experiment.{key}", f"must be >= 1, got {ex[key]}")
    for section in ("exploration", "budgets"):
        for v in cfg[section]["variants"]:
            if v not in ("avg", "max"):
                fail(f"{section}.variants", f"must be 'avg' or 'max', got {v!r}")
        if cfg[section]["rollout_policy"] not in POLICIES:
            fail(f"{section}.rollout_policy", f"must be one of {', '.join(POLICIES)}")
    if not all(isinstance(c, (int, float)) and not isinstance(c, bool) and 0 <= c < math.inf for c in cfg["exploration"]["c"]):
        fail("exploration.c", "must be a list of finite numbers >= 0")
    if cfg["exploration"]["simulations"] < 1:
        fail("exploration.simulations", "must be >= 1")
    positive_ints("budgets.simulations", cfg["budgets"]["simulations"])
    for section in ("budgets", "comparison"):
        for name, sims in cfg[section]["simulations_by_set"].items():
            if section == "budgets":
                positive_ints(f"budgets.simulations_by_set.{name}", sims)
                if len(sims) != len(cfg["budgets"]["simulations"]):
                    fail(f"budgets.simulations_by_set.{name}", "needs as many budgets as budgets.simulations")
            elif not isinstance(sims, int) or isinstance(sims, bool) or sims < 1:
                fail(f"comparison.simulations_by_set.{name}", f"must be an integer >= 1, got {sims!r}")
    if not set(cfg["budgets"]["nine_orbit_sets"]) <= set(cfg["budgets"]["sets"]):
        fail("budgets.nine_orbit_sets", "must be a subset of budgets.sets")
    comp = cfg["comparison"]
    if not comp["mcts"]:
        fail("comparison.mcts", "needs at least one MCTS configuration")
    names = set()
    for n, entry in enumerate(comp["mcts"]):
        key = f"comparison.mcts[{n}]"
        if not isinstance(entry, dict):
            fail(key, "must be a table {name, variant, c, simulations, rollout_policy}")
        for k in entry:
            if k not in _MCTS_KEYS:
                fail(f"{key}.{k}", f"unknown key (allowed: {', '.join(_MCTS_KEYS)})")
        for k, want in _MCTS_KEYS.items():
            if k not in entry:
                fail(f"{key}.{k}", "missing")
            if isinstance(entry[k], bool) or not isinstance(entry[k], want):
                fail(f"{key}.{k}", f"wrong type: {entry[k]!r}")
        if entry["variant"] not in VARIANTS or entry["variant"] == "rollout":
            fail(f"{key}.variant", "must be 'avg' or 'max'")
        if entry["rollout_policy"] not in POLICIES:
            fail(f"{key}.rollout_policy", f"must be one of {', '.join(POLICIES)}")
        if entry["simulations"] < 1 or not 0 <= entry["c"] < math.inf:
            fail(key, "simulations must be >= 1 and c a finite number >= 0")
        if entry["name"] in names:
            fail(f"{key}.name", f"duplicate name {entry['name']!r}")
        names.add(entry["name"])
    for key in ("optimum_sets", "figure4_sets", "figure5_sets"):
        if not set(comp[key]) <= set(comp["sets"]):
            fail(f"comparison.{key}", "must be a subset of comparison.sets")
    if comp["cpsat_workers"] < 1 or comp["optimum_time_limit"] <= 0 or comp["cpsat_min_seconds"] <= 0:
        fail("comparison", "cpsat_workers >= 1, optimum_time_limit > 0 and cpsat_min_seconds > 0 are required")


def load_sets(cfg: dict) -> dict[str, list[Instance]]:
    """Every set the config names: the first `instances` files of DATA/NAME/ if that folder exists,
    else `generated_instances` instances generated in memory (a set shape of docs/instances.md)."""
    from .generate import SETS, generate_instance

    ex = cfg["experiment"]
    names: list[str] = []
    for key in (("exploration", "sets"), ("budgets", "sets"), ("comparison", "sets")):
        names += [n for n in cfg[key[0]][key[1]] if n not in names]
    if not Path(ex["data"]).is_dir():  # a typo here must not silently turn into generated instances
        raise InstanceError(cfg["config_file"], "experiment.data", f"folder {ex['data']} does not exist")
    sets = {}
    for name in names:
        folder = Path(ex["data"]) / name
        if folder.is_dir():
            files = sorted(folder.glob("*.json"))[: ex["instances"]]
            if not files:
                raise InstanceError(str(folder), "experiment.data", f"set {name!r}: no .json instance files")
            sets[name] = [load_instance(f) for f in files]
        elif name in SETS:
            sets[name] = [generate_instance(name, i, ex["generated_seed"]) for i in range(ex["generated_instances"])]
        else:
            raise InstanceError(cfg["config_file"], "sets", f"{name!r} is neither a folder in {ex['data']} nor a known set shape")
    return sets


# ----------------------------------------------------------------------------- cells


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


def _comparison_sims(cfg: dict, entry: dict, set_name: str) -> int:
    return cfg["comparison"]["simulations_by_set"].get(set_name, entry["simulations"])


def _budget_sims(cfg: dict, set_name: str) -> list[int]:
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
            want(s, v, bu["rollout_policy"], bu["c"], _budget_sims(cfg, s), "table3-4")
    comp = cfg["comparison"]
    for s in comp["sets"]:
        for entry in comp["mcts"]:
            want(s, entry["variant"], entry["rollout_policy"], entry["c"], [_comparison_sims(cfg, entry, s)], "table5-6")
        if comp["rollout_only"]:
            first = comp["mcts"][0]
            want(s, "rollout", first["rollout_policy"], first["c"], [_comparison_sims(cfg, first, s)], "table5-6")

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


def _run_id(cell: Cell, budget: int | None = None) -> str:
    if cell.mcts is None:
        return f"{cell.kind}-seed{cell.seed}"
    m = cell.mcts
    return f"{m.variant}-{m.rollout_policy}-c{m.c:g}-sims{budget}-seed{cell.seed}"


def _mcts_rows(cell: Cell, instances: list[Instance], cfg: dict, out: Path) -> list[dict]:
    from .search import SearchConfig
    from .solve import Solver

    m = cell.mcts
    config = SearchConfig(
        variant=m.variant, c=m.c, simulations=m.capacity, batch_rollouts=cfg["experiment"]["batch_rollouts"], rollout_policy=m.rollout_policy
    )
    by_budget = Solver(config, seed=cell.seed, devices=cfg.get("devices", 1)).solve_anytime(instances, m.budgets)
    rows = []
    for budget, results in by_budget.items():
        for r in results:
            rows.append(_row(cell, out, _run_id(cell, budget), r.instance, r.document, r.report.value, r.seconds,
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
    from .greedy import solve_greedy

    rows = []
    for inst in instances:
        r = solve_greedy(inst)
        rows.append(_row(cell, out, _run_id(cell), inst, r.document, r.report.value, r.seconds, variant="greedy"))
    return rows


def _cpsat_rows(cell: Cell, instances: list[Instance], cfg: dict, out: Path, limits: dict[str, float]) -> list[dict]:
    from .exact import solve_exact

    comp = cfg["comparison"]
    rows = []
    for inst in instances:
        limit = limits[inst.name]
        r = solve_exact(inst, time_limit=limit, seed=cell.seed, workers=comp["cpsat_workers"])
        rows.append(_row(cell, out, _run_id(cell), inst, r.document, r.value, r.seconds, variant="cp-sat",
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
        sims = _comparison_sims(cfg, first, cell.set_name)
        from .experiment_report import is_mcts_row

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


def _belongs(cell: Cell, row: dict) -> bool:
    """Whether `row` (from this run or a cells.csv being resumed) is one of `cell`'s."""
    if row["set"] != cell.set_name or int(row["seed"]) != cell.seed:
        return False
    if cell.mcts is None:
        return row["solver"] == cell.kind
    m = cell.mcts
    return (row["solver"] in ("mcts", "rollout") and row["variant"] == m.variant and row["rollout_policy"] == m.rollout_policy
            and float(row["c"]) == m.c and int(row["simulations"]) in m.budgets)


def _read_rows(path: Path) -> list[dict]:
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise InstanceError(str(path), "--resume", f"cannot read: {e.strerror or e}") from None
    if rows and set(ROW_COLUMNS) - set(rows[0]):
        raise InstanceError(str(path), "--resume", "not a jaxsat experiment cells.csv")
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
    from .provenance import runtime_info
    from .solve import release_compiled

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
        mine = [r for r in rows if _belongs(cell, r)]
        if mine and len(mine) == len(sets[cell.set_name]) * (len(cell.mcts.budgets) if cell.mcts else 1):
            resumed += 1
            log(f"[{n:3d}/{len(cells)}] {_clock(time.perf_counter() - started)}  {cell.title}: kept from {out / 'cells.csv'}")
            continue
        rows = [r for r in rows if not _belongs(cell, r)]  # a partial cell runs again in full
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
    from . import experiment_report

    experiment_report.write_all(cfg, sets, rows, errors, out)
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
