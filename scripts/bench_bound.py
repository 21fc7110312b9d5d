"""The bound's gap on the repository's sets: solve each file at a time limit (the default pipeline,
one call per set), read the gap each solve wrote (its bound had BOUND_SHARE of the limit, in the
call's own cache folder, so its compile is a first run's), then `jaxsat bound --schedules` on the
results with a fixed number of steps; one JSON row per set (mean and worst gap of both, the timed
bound's steps and seconds per instance, the untimed one's seconds per instance).

    .venv/bin/python scripts/bench_bound.py --sets 9-40 9-50 9-60 --generated 21-120 42-120 15-300 \\
        --per-instance 10 --out results/bound.jsonl
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
JAXSAT = [sys.executable, "-m", "jaxsat"]


def run(args: list[str], env: dict | None = None) -> str:
    p = subprocess.run(JAXSAT + args, capture_output=True, text=True, cwd=ROOT, env=env)
    if p.returncode != 0:
        raise SystemExit(f"jaxsat {' '.join(args)} failed:\n{p.stderr[-2000:]}")
    return p.stdout


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="*", default=["9-40", "9-50", "9-60"], help="folders of data/sets")
    ap.add_argument("--generated", nargs="*", default=[], help="set shapes to generate (3 instances, seed 0)")
    ap.add_argument("--per-instance", type=float, default=10.0, help="solve seconds per instance")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--work", type=Path, default=ROOT / "results" / "bound")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "bound.jsonl")
    a = ap.parse_args()
    cases = [(s, sorted((ROOT / "data" / "sets" / s).glob("*.json"))) for s in a.sets]
    for s in a.generated:
        folder = a.work / "instances" / s
        run(["generate", "--set", s, "--count", "3", "--seed", "0", "--out", str(folder)])
        cases.append((s, sorted(folder.glob("*.json"))))
    for name, files in cases:
        out = a.work / f"solve-{name}"
        cache = a.work / f"cache-{name}"
        shutil.rmtree(cache, ignore_errors=True)  # a first run: every compile counted
        run(["solve", *map(str, files), "--time-limit", str(a.per_instance * len(files)), "--out", str(out), "--quiet", "--force"],
            env={**os.environ, "JAXSAT_CACHE_DIR": str(cache)})
        solved = [json.loads((out / f"{f.stem}.schedule.json").read_text()) for f in files]
        timed = [100.0 * d["solver"]["bound"]["gap"] for d in solved]
        t0 = time.perf_counter()
        table = run(["bound", *map(str, files), "--schedules", str(out), "--iterations", str(a.iterations)])
        wall = time.perf_counter() - t0
        gaps = [float(m.group(1)) for m in re.finditer(r"\s(-?[0-9.]+)%\s", table)]
        seconds = [float(line.split()[-1]) for line in table.splitlines()[2:]]
        row = {"set": name, "instances": len(files), "per_instance_limit": a.per_instance,
               "solve_gap_mean_pct": statistics.fmean(timed), "solve_gap_worst_pct": max(timed),
               "solve_bound_steps": solved[0]["solver"]["bound"]["iterations"],
               "solve_bound_seconds_per_instance": solved[0]["solver"]["times"]["bound_seconds"],
               "memory_labels": solved[0]["solver"]["bound"].get("memory_labels"),
               "orbit_term": solved[0]["solver"]["bound"].get("orbit_term"), "grid_step": solved[0]["solver"]["bound"].get("grid_step"),
               "iterations": a.iterations,
               "mean_gap_pct": statistics.fmean(gaps), "worst_gap_pct": max(gaps), "bound_seconds_per_instance": seconds[0],
               "bound_command_wall_s": wall}
        print(json.dumps(row), flush=True)
        a.out.parent.mkdir(parents=True, exist_ok=True)
        with a.out.open("a") as f:
            f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
