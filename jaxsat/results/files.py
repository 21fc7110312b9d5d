"""Writing files safely: atomic writes (never a half-written file), CSV text, and the checks an
output folder must pass before any work starts."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

from ..errors import OutputError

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


def remove_stale_temporaries(folder: Path) -> int:
    """Delete the temporary files an interrupted (killed) run left in `folder`; returns how many."""
    count = 0
    for tmp in Path(folder).glob(f".*{TEMP_SUFFIX}") if Path(folder).is_dir() else []:
        tmp.unlink(missing_ok=True)
        count += 1
    return count


def _existing_ancestor(path: Path) -> Path:
    """`path` itself, or its nearest ancestor that exists (where its folders would be made)."""
    while not path.exists():
        path = path.parent
    return path


def check_output_folder(out: Path, names: Sequence[str]) -> None:
    """Refuse, before any work, an output folder that cannot take the files a run will write:
    not a folder, not writable, or holding a folder where a schedule or summary.csv must go."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(str(out), "--out", "exists and is not a folder")
    ancestor = _existing_ancestor(out)
    if not ancestor.is_dir():
        raise OutputError(str(out), "--out", f"{ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(str(out), "--out", f"{ancestor} is not writable")
    for name in [f"{n}.schedule.json" for n in names] + ["summary.csv"]:
        if (out / name).is_dir():
            raise OutputError(str(out / name), "--out", "is a folder; a result file must be written there")


def check_output_file(path: Path, option: str) -> None:
    """Refuse, before any work, a file path that cannot be written: a folder, or under a non-folder."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(str(path), option, "is a folder; give the file to write")
    ancestor = _existing_ancestor(path.parent)
    if not ancestor.is_dir():
        raise OutputError(str(path), option, f"{ancestor} is not a folder")
