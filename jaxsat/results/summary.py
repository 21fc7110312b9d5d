"""`summary.csv` and the tables printed after a solve, always rebuilt from the schedule files in
the output folder (so an interrupted or repeated run never leaves a summary that disagrees with
the files), and `jaxsat report`'s per-folder means."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

from ..errors import InputError
from .files import csv_text, write_atomic

SUMMARY_COLUMNS = ("instance", "variant", "value", "rollouts", "simulations", "seconds", "feasible", "winner", "bound", "gap",
                   "bound_method")
_REQUIRED_COLUMNS = ("instance", "variant", "value", "rollouts", "seconds", "feasible", "winner")  # older files lack simulations


def summary_csv(rows: Sequence[dict]) -> str:
    return csv_text(rows, SUMMARY_COLUMNS)


def table(rows: Sequence[dict], columns: Sequence[str] = SUMMARY_COLUMNS) -> str:
    """A plain aligned text table."""
    cells = [list(columns)] + [[str(row[c]) for c in columns] for row in rows]
    widths = [max(len(line[i]) for line in cells) for i in range(len(columns))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(line, widths)).rstrip() for line in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def summarize_folders(folders: Sequence[Path]) -> list[dict]:
    """One row per `solve --out` folder: mean value and seconds over its summary.csv."""
    rows = []
    for folder in folders:
        path = Path(folder) / "summary.csv"
        try:
            with open(path, newline="") as f:
                records = list(csv.DictReader(f))
        except OSError as e:
            raise InputError(str(path), "$", f"cannot read: {e.strerror or e}") from None
        if not records or set(_REQUIRED_COLUMNS) - set(records[0]):
            raise InputError(str(path), "$", f"not a jaxsat summary (columns {', '.join(_REQUIRED_COLUMNS)})")
        try:
            values = [float(r["value"]) for r in records]
            seconds = [float(r["seconds"]) for r in records]
        except (TypeError, ValueError):
            bad = next(n for n, r in enumerate(records, 2) if not _is_number(r["value"]) or not _is_number(r["seconds"]))
            raise InputError(str(path), f"line {bad}", "value and seconds must be numbers") from None
        rows.append(
            {
                "folder": str(folder),
                "instances": len(records),
                "variant": ",".join(sorted({r["variant"] for r in records})),
                "mean_value": f"{sum(values) / len(values):.3f}",
                "mean_seconds": f"{sum(seconds) / len(seconds):.3f}",
                "all_feasible": all(r["feasible"] == "True" for r in records),
            }
        )
    return rows


def rebuild_summary(out: Path) -> list[dict]:
    """Rewrite `out/summary.csv` from every schedule file in `out`; returns its rows."""
    rows = folder_summary_rows(out)
    write_atomic(out / "summary.csv", summary_csv(rows))
    return rows


def folder_summary_rows(out: Path) -> list[dict]:
    """summary.csv rows rebuilt from every schedule file in `out` (so a re-run into a folder, or an
    interrupted one, never leaves a summary that disagrees with the files)."""
    rows = []
    for path in sorted(Path(out).glob("*.schedule.json")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            solver = doc["solver"]
            bound = solver.get("bound")
            scale = float(doc["normalized_value"]) / float(doc["expected_value"]) if "normalized_value" in doc and doc["expected_value"] else 1.0
            rows.append(
                {
                    "instance": doc["instance"],
                    "variant": solver.get("variant", solver.get("name")),
                    "value": f"{float(doc.get('normalized_value', doc['expected_value'])):.6f}",
                    "rollouts": solver.get("rollouts_total", solver.get("rollouts", 0)),
                    "simulations": solver.get("simulations", 0),
                    "seconds": f"{float(solver['times'].get('seconds', solver['times'].get('search_seconds', 0.0))):.4f}",
                    "feasible": True,  # only checked schedules are written
                    "winner": solver.get("winner", solver.get("name")),
                    # The upper bound (on the value's scale: normalized with it) and 1 - value / bound.
                    "bound": f"{float(bound['value']) * scale:.6f}" if bound else "",
                    "gap": f"{float(bound['gap']):.6f}" if bound else "",
                    # proof (the proven optimum), cp-sat (an unproven attempt's, below the Lagrangian) or lagrange
                    "bound_method": bound.get("method", "") if bound else "",
                }
            )
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise InputError(str(path), "$", f"not a jaxsat schedule file ({type(e).__name__}: {e})") from None
    return rows


def _is_number(text) -> bool:
    try:
        float(text)
        return True
    except (TypeError, ValueError):
        return False
