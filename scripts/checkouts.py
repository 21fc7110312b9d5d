"""What the version-comparing benchmark scripts share: this checkout and a baseline one
(`--repo`), a JSON row from a snippet run in a fresh process importing jaxsat from a checkout,
and the row printed and appended to a JSON-lines file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def checkouts(repo: Path | None) -> list[tuple[str, Path]]:
    """("this", this checkout), then ("baseline", `repo`) where given."""
    return [("this", ROOT), *([("baseline", repo.resolve())] if repo else [])]


def run_row(code: str, repo: Path) -> dict:
    """The JSON object `code` prints last, run by this interpreter in `repo` (code puts `repo`
    first on sys.path itself)."""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=repo)
    return json.loads(out.stdout.strip().splitlines()[-1])


def emit(row: dict, out: Path | None) -> None:
    print(json.dumps(row), flush=True)
    if out:
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
