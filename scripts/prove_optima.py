"""The proven optima of the shipped sets, as data/optima.json (what tests/test_bound.py checks the
bound against): `jaxsat exact` on every file of `--sets` (no hint, `--time-limit`, `--workers`),
or the OPTIMAL rows of a `scripts/bench_exact.py` run (`--rows`, hinted solves) where it has them.
Only OPTIMAL results are kept; the file records how each was proven.

    .venv/bin/python scripts/prove_optima.py --sets 9-10 9-20 9-30 9-40 9-50 9-60 \\
        --rows results/exact.jsonl --out data/optima.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from bench_bound import ROOT, run  # scripts/ is on the path when this runs as a script

sys.path.insert(0, str(ROOT))
from jaxsat.provenance import package_version  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="+", default=["9-10", "9-20", "9-30"])
    ap.add_argument("--rows", type=Path, help="scripts/bench_exact.py rows to take proven optima from")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "data" / "optima.json")
    a = ap.parse_args()
    rows = {}
    if a.rows:
        for line in a.rows.read_text().splitlines():
            r = json.loads(line)
            if r["exact_status"] == "OPTIMAL":
                how = r.get("exact_how") or (f"jaxsat exact --hint <default at {r['hint_limit']:g} s> --time-limit "
                                             f"{r['exact_limit']:g} --workers {r['workers']} (scripts/bench_exact.py)")
                rows[r["instance"]] = {"value": r["exact_value"], "seconds": r["exact_seconds"], "model": r["exact_model"], "how": how}
    optima = {}
    for name in a.sets:
        for f in sorted((ROOT / "data" / "sets" / name).glob("*.json")):
            if f.stem in rows:
                optima[f.stem] = {"set": name, **rows[f.stem]}
                continue
            with tempfile.TemporaryDirectory() as tmp:
                out = Path(tmp) / "s.json"
                run(["exact", str(f), "--time-limit", str(a.time_limit), "--workers", str(a.workers), "--bound-iterations", "0",
                     "--out", str(out)])
                doc = json.loads(out.read_text())
            s = doc["solver"]
            print(f.stem, s["status"], doc["expected_value"], f"{s['times']['solve_seconds']:.1f} s", flush=True)
            if s["status"] == "OPTIMAL":
                optima[f.stem] = {"set": name, "value": doc["expected_value"], "seconds": s["times"]["solve_seconds"],
                                  "model": s["model"], "how": f"jaxsat exact --time-limit {a.time_limit:g} --workers {a.workers}"}
    versions = {name: package_version(name) for name in ("jaxsat", "ortools", "numpy")}
    a.out.write_text(json.dumps({"format": "jaxsat.optima.v1", "versions": versions, "optima": optima}, indent=1) + "\n")
    print(f"{len(optima)} proven optima written to {a.out}")


if __name__ == "__main__":
    main()
