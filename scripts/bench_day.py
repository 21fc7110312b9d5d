"""docs/RESULTS.md "Re-planning as the day goes": the closed-loop day on 9-60, 21-120 and ONERA-500.

For each set: one instance (9-60: data/sets/9-60/9-60_s0_00.json; 21-120: generated, seed 0, index
0; onera-500: imported from ../shared/eosp with default options), its static plan solved once with
the default pipeline at `--plan-limit` seconds (the day-ahead plan), then `jaxsat day --plan` with
configs/replan.toml (jaxsat day's defaults: each re-solve starts from the plan it replaces) over
`--days` days for each H of `--every`. `--fresh` adds the ablation: re-solves from greedy instead
(`--fresh --warm-start greedy`), written to WORK/<set>.fresh.day.json. The generated sets'
orbits each count from their own start: they are placed on the day's clock every `--period` s.
Each run writes WORK/<set>.day.json; `--tables` prints the RESULTS tables from those files.

Usage: python scripts/bench_day.py --work results/day [--sets 9-60 21-120 onera-500] [--tables]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# How every re-plan and the clairvoyant are solved (configs/replan.toml): start from the plan being
# replaced (--repair), no greedy rebuild (1.6 s per ONERA-500 day), a short batched recreate pass, no bound.
REPLAN = ["--config", str(ROOT / "configs" / "replan.toml")]  # jaxsat day's defaults, written out


def run(args: list[str]) -> str:
    p = subprocess.run([sys.executable, "-m", "jaxsat", *args], capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"jaxsat {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p.stdout


def instance(name: str, work: Path, eosp: Path) -> tuple[Path, float | None]:
    """(the instance file, its orbit period on the day's clock)."""
    if name == "9-60":
        path = work / "9-60_s0_00.json"
        shutil.copy(ROOT / "data" / "sets" / "9-60" / "9-60_s0_00.json", path)
        return path, PERIOD
    if name == "onera-500":
        path = work / "onera-500.json"
        run(["import-eosp", str(eosp / "500-0-0-0_seed-0_jan_2x8_POI-None.pb"), "--out", str(path), "--name", "onera-500"])
        return path, None
    run(["generate", "--set", name, "--count", "1", "--seed", "0", "--out", str(work / name)])
    return next((work / name).glob("*.json")), PERIOD


def table(work: Path, sets: list[str]) -> str:
    lines = ["| set | days | policy | realised (mean ± se) | gain vs static [95 % CI] | share of the static-to-clairvoyant gap "
             "| re-plans/day | kept previous | seconds |", "|---|---|---|---|---|---|---|---|---|"]
    for name in sets:
        main_path = work / f"{name}.day.json"
        if not main_path.exists():
            continue
        main = json.loads(main_path.read_text())
        lines += _rows(name, main, "", main)
        fresh = work / f"{name}.fresh.day.json"
        if fresh.exists():
            lines += _rows(name, json.loads(fresh.read_text()), " (fresh)", main)
    return "\n".join(lines)


def _rows(name: str, doc: dict, tag: str, main: dict) -> list[str]:
    """The table's rows of one run; shares are of the main run's static-to-clairvoyant gap (same days)."""
    gap = main["policies"]["clairvoyant"]["mean"] - main["policies"]["static"]["mean"]
    rows = []
    for policy, s in doc["policies"].items():
        if tag and policy == "static":
            continue  # the same days and plan as the main run's
        gain = s.get("gain")
        g = "—" if gain is None else f"{gain['mean']:+.2f} [{gain['ci95'][0]:+.2f}, {gain['ci95'][1]:+.2f}]"
        share = "—" if gain is None or policy == "clairvoyant" else f"{100 * gain['mean'] / gap:.1f} %"
        rows.append(f"| {name} | {doc['days']} | {policy}{tag} | {s['mean']:.2f} ± {s['se']:.2f} | {g} | {share} | "
                    f"{s['replans_per_day']} | {s['kept_previous']} | {s['seconds']:.0f} |")
    return rows


PERIOD = 5400.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="+", default=["9-60", "21-120", "onera-500"])
    ap.add_argument("--work", type=Path, default=Path("results/day"))
    ap.add_argument("--eosp", type=Path, default=Path("../shared/eosp"))
    ap.add_argument("--days", type=int, default=200)
    ap.add_argument("--every", nargs="+", default=["3", "6"], help="hours")
    ap.add_argument("--plan-limit", type=float, default=30.0, help="--time-limit of the static plan's solve")
    ap.add_argument("--tables", action="store_true", help="only print the tables of the runs in --work")
    ap.add_argument("--fresh", action="store_true", help="also run the ablation: re-solves from greedy, not from the plan")
    a = ap.parse_args()
    if not a.tables:
        a.work.mkdir(parents=True, exist_ok=True)
        for name in a.sets:
            path, period = instance(name, a.work, a.eosp)
            run(["solve", str(path), "--time-limit", str(a.plan_limit), "--quiet", "--out", str(a.work / f"{name}-plan")])
            plan = next((a.work / f"{name}-plan").glob("*.schedule.json"))
            clock = [] if period is None else ["--orbit-period", str(period)]
            t0 = time.perf_counter()
            day = ["day", str(path), "--plan", str(plan), "--days", str(a.days), "--every", *a.every, *clock, *REPLAN, "--quiet"]
            out = run([*day, "--out", str(a.work / f"{name}.day.json")])
            print(out + f"({time.perf_counter() - t0:.0f} s)\n", flush=True)
            if a.fresh:
                print(run([*day, "--fresh", "--warm-start", "greedy", "--out", str(a.work / f"{name}.fresh.day.json")]), flush=True)
    print(table(a.work, a.sets))


if __name__ == "__main__":
    main()
