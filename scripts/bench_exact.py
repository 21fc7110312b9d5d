"""Proven optima and the default's distance to them: for each set, the default pipeline at each
`--limits` seconds per instance (one `jaxsat solve` call per limit), then `jaxsat exact` on every
file, hinted with the schedule of the `--hint-limit` solve, `--exact-limit` seconds, `--workers`;
one JSON row per instance: the exact status, value, solver bound and Lagrangian bound, and per
limit the default's value, its bound and gap (from summary.csv) and its share of the optimum.

    .venv/bin/python scripts/bench_exact.py --sets 9-40 9-50 9-60 --limits 2 10 60 --exact-limit 60 --workers 2 \\
        --out results/exact.jsonl
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

from bench_bound import ROOT, run  # scripts/ is on the path when this runs as a script


def summary(folder: Path) -> dict[str, dict]:
    with (folder / "summary.csv").open() as f:
        return {row["instance"]: row for row in csv.DictReader(f)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="*", default=["9-40", "9-50", "9-60"], help="folders of data/sets")
    ap.add_argument("--limits", nargs="+", type=float, default=[10.0], help="solve seconds per instance")
    ap.add_argument("--hint-limit", type=float, default=10.0, help="the solve whose schedules hint exact")
    ap.add_argument("--exact-limit", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--work", type=Path, default=ROOT / "results" / "exact")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "exact.jsonl")
    ap.add_argument("--optima", type=Path, help="rows of an earlier run: instances proven there are not solved again")
    a = ap.parse_args()
    earlier = {}
    if a.optima:
        for line in a.optima.read_text().splitlines():
            r = json.loads(line)
            if r["exact_status"] == "OPTIMAL":
                earlier[(r["set"], r["instance"])] = {k: v for k, v in r.items() if k.startswith("exact_") or k in ("lagrangian_bound", "workers", "printed")}
    limits = sorted(set(a.limits) | {a.hint_limit})
    for name in a.sets:
        files = sorted((ROOT / "data" / "sets" / name).glob("*.json"))
        solved = {}
        for limit in limits:
            out = a.work / name / f"solve-{limit:g}s"
            run(["solve", *map(str, files), "--time-limit", str(limit * len(files)), "--out", str(out), "--quiet", "--force"])
            solved[limit] = (out, summary(out))
        for f in files:
            inst = f.stem
            if (name, inst) in earlier:
                row = {"set": name, "instance": inst, **earlier[(name, inst)], "exact_from": str(a.optima)}
            else:
                hint = solved[a.hint_limit][0] / f"{inst}.schedule.json"
                target = a.work / name / "exact" / f"{inst}.schedule.json"
                target.parent.mkdir(parents=True, exist_ok=True)
                printed = run(["exact", str(f), "--hint", str(hint), "--time-limit", str(a.exact_limit),
                               "--workers", str(a.workers), "--out", str(target)]).strip()
                doc = json.loads(target.read_text())
                s = doc["solver"]
                row = {"set": name, "instance": inst, "exact_status": s["status"], "exact_model": s["model"],
                       "exact_value": doc["expected_value"], "exact_bound": s["best_bound"],
                       "lagrangian_bound": (s.get("lagrangian_bound") or {}).get("value"),
                       "exact_seconds": s["times"]["solve_seconds"], "exact_build_seconds": s["times"]["build_seconds"],
                       "exact_limit": a.exact_limit, "workers": a.workers, "hint_limit": a.hint_limit, "printed": printed}
            proven = row["exact_status"] == "OPTIMAL"
            best = max(row["exact_value"], *(float(sm[inst]["value"]) for _, sm in solved.values()))
            for limit, (_, sm) in solved.items():
                r = sm[inst]
                value = float(r["value"])
                row[f"default_{limit:g}s"] = {"value": value, "bound": float(r["bound"]) if r.get("bound") else None,
                                              "gap": float(r["gap"]) if r.get("gap") else None,
                                              "pct_of_optimum" if proven else "pct_of_best": 100 * value / best}
            print(json.dumps(row), flush=True)
            a.out.parent.mkdir(parents=True, exist_ok=True)
            with a.out.open("a") as fh:
                fh.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
