"""Writing results: atomic files, `summary.csv`, and the table printed after a solve."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from pathlib import Path
from typing import Sequence

SUMMARY_COLUMNS = ("instance", "variant", "value", "rollouts", "simulations", "seconds", "feasible", "winner")
_REQUIRED_COLUMNS = ("instance", "variant", "value", "rollouts", "seconds", "feasible", "winner")  # older files lack simulations


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file and a rename: never a half-written file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n")  # strict JSON: no NaN or Infinity


def summary_rows(results, normalize: bool = False) -> list[dict]:
    rows = []
    for r in results:
        value = r.report.value
        if normalize:
            value /= float(r.instance.profit.sum())
        rows.append(
            {
                "instance": r.instance.name,
                "variant": r.document["solver"]["variant"],
                "value": f"{value:.6f}",
                "rollouts": r.rollouts,
                "simulations": r.simulations,
                "seconds": f"{r.seconds:.4f}",
                "feasible": r.report.feasible,
                "winner": r.winner,
            }
        )
    return rows


def csv_text(rows: Sequence[dict], columns: Sequence[str]) -> str:
    """`rows` as CSV with these columns (keys outside them are left out)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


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
    from .instance import InstanceError

    rows = []
    for folder in folders:
        path = Path(folder) / "summary.csv"
        try:
            with open(path, newline="") as f:
                records = list(csv.DictReader(f))
        except OSError as e:
            raise InstanceError(str(path), "$", f"cannot read: {e.strerror or e}") from None
        if not records or set(_REQUIRED_COLUMNS) - set(records[0]):
            raise InstanceError(str(path), "$", f"not a jaxsat summary (columns {', '.join(_REQUIRED_COLUMNS)})")
        values = [float(r["value"]) for r in records]
        seconds = [float(r["seconds"]) for r in records]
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
