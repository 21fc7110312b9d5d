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

TEMP_PREFIX, TEMP_SUFFIX = ".jaxsat-", ".jaxsat-tmp"  # write_atomic's temporary files: `.jaxsat-XXXXXXXX.jaxsat-tmp`
NAME_MAX = 255  # bytes in one file name (Linux, macOS)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write `text` (or bytes, e.g. a PNG) to `path` through a temporary file and a rename: never a
    half-written file. The file gets the usual mode (0666 less the umask), not the temporary 0600.
    A symlink is written through (its target is replaced, not the link). Any OS failure (a full
    disk, a folder that vanished) is an OutputError: one line, and the temporary file is gone."""
    path = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
    data = text.encode("utf-8") if isinstance(text, str) else text
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # The temporary name does not embed the file's own name: a 255-byte name must still fit.
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=TEMP_PREFIX, suffix=TEMP_SUFFIX)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(str(path), "write", f"cannot write: {e.strerror or e}") from None
    finally:
        if tmp is not None and os.path.lexists(tmp):
            Path(tmp).unlink(missing_ok=True)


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


def _refuse_dangling(path: Path, shown: str, option: str, named: bool = False) -> None:
    """A symlink whose target does not exist can neither be written through nor replaced safely."""
    if path.is_symlink() and not path.exists():
        raise OutputError(shown, option, f"{f'{path} ' if named else ''}is a symlink to {os.readlink(path)}, which does not exist")


def _existing_ancestor(path: Path, shown: str, option: str) -> Path:
    """`path` itself, or its nearest ancestor that exists (where its folders would be made); a
    dangling symlink on the way is refused (nothing could be made through it)."""
    while not path.exists():
        _refuse_dangling(path, shown, option, named=True)
        if path == path.parent:
            break
        path = path.parent
    return path


def _writable_place(path: Path, shown: str, option: str) -> None:
    """The folder that would hold `path` exists as a folder, or can be made, and is writable."""
    ancestor = _existing_ancestor(path.parent, shown, option)
    if not ancestor.is_dir():
        raise OutputError(shown, option, f"{ancestor} is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputError(shown, option, f"{ancestor} is not writable")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.realpath(a) == os.path.realpath(b) or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def _not_an_input(path: Path, inputs: Sequence[Path], shown: str, option: str) -> None:
    for given in inputs:
        if given is not None and _same_file(path, Path(given)):
            raise OutputError(shown, option, f"is the input file {given}: it would be overwritten")


def check_output_file(path: Path, option: str, inputs: Sequence[Path] = (), suffixes: Sequence[str] = ()) -> None:
    """Refuse, before any work, a file path that cannot be written: a folder, a dangling symlink,
    under a non-folder or an unwritable folder, a name too long, one of the command's `inputs`, or
    (with `suffixes`) a name not ending in one of them."""
    path = Path(path)
    shown = str(path)
    if len(os.fsencode(path.name)) > NAME_MAX:  # first: every other question about it would fail
        raise OutputError(shown, option, f"the file name is {len(os.fsencode(path.name))} bytes; at most {NAME_MAX}")
    _refuse_dangling(path, shown, option)
    if path.is_dir():
        raise OutputError(shown, option, "is a folder; give the file to write")
    if suffixes and path.suffix.lower() not in suffixes:
        raise OutputError(shown, option, f"must end in {' or '.join(suffixes)} (the format is taken from it)")
    _writable_place(path, shown, option)
    _not_an_input(path, inputs, shown, option)


def check_output_folder(out: Path, names: Sequence[str], inputs: Sequence[Path] = (), option: str = "--out") -> None:
    """Refuse, before any work, an output folder that cannot take the files a run will write
    (`names`: the file names, summary.csv among them where it is written): not a folder, a dangling
    symlink, not writable, holding a folder where a file must go, or where a file would overwrite
    one of the command's `inputs`."""
    out = Path(out)
    _refuse_dangling(out, str(out), option)
    if out.exists() and not out.is_dir():
        raise OutputError(str(out), option, "exists and is not a folder")
    _writable_place(out / "x", str(out), option)
    for name in names:
        target = out / name
        if target.is_dir():
            raise OutputError(str(target), option, "is a folder; a result file must be written there")
        _refuse_dangling(target, str(target), option)
        _not_an_input(target, inputs, str(target), option)
