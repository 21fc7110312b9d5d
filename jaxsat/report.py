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


TEMP_SUFFIX = ".jaxsat-tmp"  # write_atomic's temporary files: `.NAME.XXXXXXXX.jaxsat-tmp`


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write `text` (or bytes, e.g. a PNG) to `path` through a temporary file and a rename: never a
    half-written file. The file gets the usual mode (0666 less the umask), not the temporary 0600."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    data = text.encode("utf-8") if isinstance(text, str) else text
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n")  # strict JSON: no NaN or Infinity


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
        try:
            values = [float(r["value"]) for r in records]
            seconds = [float(r["seconds"]) for r in records]
        except (TypeError, ValueError):
            bad = next(n for n, r in enumerate(records, 2) if not _is_number(r["value"]) or not _is_number(r["seconds"]))
            raise InstanceError(str(path), f"line {bad}", "value and seconds must be numbers") from None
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


def remove_stale_temporaries(folder: Path) -> int:
    """Delete the temporary files an interrupted (killed) run left in `folder`; returns how many."""
    count = 0
    for tmp in Path(folder).glob(f".*{TEMP_SUFFIX}") if Path(folder).is_dir() else []:
        tmp.unlink(missing_ok=True)
        count += 1
    return count


def check_output_folder(out: Path, names: Sequence[str]) -> None:
    """Refuse, before any work, an output folder that cannot take the files a run will write:
    not a folder, not writable, or holding a folder where a schedule or summary.csv must go."""
    from .instance import InstanceError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InstanceError(str(out), "--out", "exists and is not a folder")
    ancestor = out
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise InstanceError(str(out), "--out", f"{ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise InstanceError(str(out), "--out", f"{ancestor} is not writable")
    for name in [f"{n}.schedule.json" for n in names] + ["summary.csv"]:
        if (out / name).is_dir():
            raise InstanceError(str(out / name), "--out", "is a folder; a result file must be written there")


def rebuild_summary(out: Path) -> list[dict]:
    """Rewrite `out/summary.csv` from every schedule file in `out`; returns its rows."""
    rows = folder_summary_rows(out)
    write_atomic(out / "summary.csv", summary_csv(rows))
    return rows


def folder_summary_rows(out: Path) -> list[dict]:
    """summary.csv rows rebuilt from every schedule file in `out` (so a re-run into a folder, or an
    interrupted one, never leaves a summary that disagrees with the files)."""
    from .instance import InstanceError

    rows = []
    for path in sorted(Path(out).glob("*.schedule.json")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            solver = doc["solver"]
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
                }
            )
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise InstanceError(str(path), "$", f"not a jaxsat schedule file ({type(e).__name__}: {e})") from None
    return rows


def _is_number(text) -> bool:
    try:
        float(text)
        return True
    except (TypeError, ValueError):
        return False
