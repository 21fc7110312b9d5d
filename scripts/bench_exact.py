"""Proven optima and the default's distance to them: for each set, the default pipeline at each
`--limits` seconds per instance (one `jaxsat solve` call per limit), then `jaxsat exact` on every
file, hinted with the schedule of the `--hint-limit` solve, `--exact-limit` seconds, `--workers`;
one JSON row per instance: the exact status, value, solver bound and Lagrangian bound, and per
limit the default's value, its bound and gap (from summary.csv) and its share of the optimum.

    .venv/bin/python scripts/bench_exact.py --sets 9-40 9-50 9-60 --limits 2 10 60 --exact-limit 60 --workers 2 \\
        --out results/exact.jsonl
    .venv/bin/python scripts/bench_exact.py --tables results/exact.jsonl data/optima.json   # docs/RESULTS.md's tables
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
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


def tables(rows: list[dict], optima: dict | None = None) -> str:
    """The two Markdown tables of docs/RESULTS.md "Proven optima" from the rows; the second uses
    `optima` (data/optima.json's) for instances the rows' own exact run did not prove."""
    import statistics

    optima = optima or {}

    out = ["| set | proven within the limit | seconds: median, max | Lagrangian bound above the optimum: mean, max |",
           "|---|---|---|---|"]
    sets = sorted({r["set"] for r in rows})
    for name in sets:
        rs = [r for r in rows if r["set"] == name]
        ok = [r for r in rs if r["exact_status"] == "OPTIMAL"]
        secs = [r["exact_seconds"] for r in ok]
        above = [100 * (r["lagrangian_bound"] / r["exact_value"] - 1) for r in ok if r.get("lagrangian_bound")]
        out.append(f"| {name} | {len(ok)}/{len(rs)} | {statistics.median(secs):.1f}, {max(secs):.1f} | "
                   f"{statistics.fmean(above):.2f} %, {max(above):.2f} % |" if ok else f"| {name} | 0/{len(rs)} | – | – |")
    out += ["", "| set | s / instance | % of the optimum: mean, worst | >= 99.5 % | gap: mean, worst | bound above the optimum: mean | schedule below it: mean |",
            "|---|---|---|---|---|---|---|"]
    for name in sets:
        rs = [r if r["exact_status"] == "OPTIMAL" else {**r, "exact_value": optima[r["instance"]]["value"]}
              for r in rows if r["set"] == name and (r["exact_status"] == "OPTIMAL" or r["instance"] in optima)]
        for r in rs:
            for key in [k for k in r if k.startswith("default_")]:
                r[key] = {**r[key], "pct_of_optimum": 100 * r[key]["value"] / r["exact_value"]}
        limits = sorted({k for r in rs for k in r if k.startswith("default_")}, key=lambda k: float(k[8:-1]))
        for key in limits:
            pct = [r[key]["pct_of_optimum"] for r in rs]
            gap = [100 * r[key]["gap"] for r in rs]
            above = [100 * (r[key]["bound"] / r["exact_value"] - 1) for r in rs]
            out.append(f"| {name} ({len(rs)}) | {key[8:-1]} | {statistics.fmean(pct):.2f} %, {min(pct):.2f} % | "
                       f"{sum(p >= 99.5 for p in pct)}/{len(pct)} | {statistics.fmean(gap):.2f} %, {max(gap):.2f} % | "
                       f"{statistics.fmean(above):.2f} % | {100 - statistics.fmean(pct):.2f} % |")
    return "\n".join(out)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--tables"]:  # --tables ROWS [OPTIMA]
        known = json.loads(Path(sys.argv[3]).read_text())["optima"] if len(sys.argv) > 3 else None
        print(tables([json.loads(line) for line in Path(sys.argv[2]).read_text().splitlines()], known))
    else:
        main()
