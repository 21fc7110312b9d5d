"""Milliseconds per dual step of the Lagrangian bound, per set shape: the median over repeats of
(time of 110 steps - time of 10 steps) / 100 for one batch of the set's files, after a warm-up
(compile excluded). Uses only `lagrangian_bounds`, so the same script times an older checkout
(`--repo DIR`, e.g. a git worktree) beside this one, in the same run.

    .venv/bin/python scripts/bench_bound_step.py --sets 9-60 --generated 21-120 15-300 --repeats 5
    .venv/bin/python scripts/bench_bound_step.py --sets --generated --files onera-500.json --repo ../old
    .venv/bin/python scripts/bench_bound_step.py --sets --generated 15-300 --grid-step 2 --repo ../old
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def files_of(name: str, work: Path) -> list[Path]:
    shipped = sorted((ROOT / "data" / "sets" / name).glob("*.json"))
    if shipped:
        return shipped
    folder = work / name
    if not any(folder.glob("*.json")):
        subprocess.run([sys.executable, "-m", "jaxsat", "generate", "--set", name, "--count", "3", "--seed", "0",
                        "--out", str(folder)], check=True, cwd=ROOT, capture_output=True)
    return sorted(folder.glob("*.json"))


def time_steps(repo: Path, files: list[Path], repeats: int, grid_step: float | None = None, devices: int = 0) -> float:
    """ms per step, measured in a fresh process importing jaxsat from `repo` (`grid_step`: an agile
    batch's timed term on that grid, as `jaxsat bound --grid-step`) with `devices` XLA host devices
    (0: one per core, as the CLI)."""
    code = f"""
import os, sys, time, statistics
import jax
jax.config.update("jax_num_cpu_devices", {devices!r} or len(os.sched_getaffinity(0)))
sys.path.insert(0, {str(repo)!r})
from jaxsat.instance import load_instance
from jaxsat.bound import lagrangian_bounds
insts = [load_instance(f) for f in {[str(f.resolve()) for f in files]!r}]
def run(n):
    t = time.perf_counter(); lagrangian_bounds(insts, iterations=n, chunk=10, grid_step={grid_step!r}); return time.perf_counter() - t
run(10); run(110)
print(statistics.median(1000 * (run(110) - run(10)) / 100 for _ in range({repeats})))
"""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=repo)
    return float(out.stdout.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="*", default=["9-60"], help="folders of data/sets")
    ap.add_argument("--generated", nargs="*", default=["21-120", "15-300"], help="set shapes to generate (3, seed 0)")
    ap.add_argument("--files", nargs="*", type=Path, default=[],
                    help="instance files timed one per batch (e.g. ONERA imports: jaxsat import-eosp)")
    ap.add_argument("--repo", type=Path, help="another checkout to time beside this one (the baseline)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--devices", type=int, default=0, help="XLA host devices (0: one per core, as the CLI)")
    ap.add_argument("--grid-step", type=float, help="an agile batch's grid step in seconds (default: the finest within GRID_WORK)")
    ap.add_argument("--work", type=Path, default=ROOT / "results" / "bound-step")
    a = ap.parse_args()
    batches = [(name, files_of(name, a.work)) for name in [*a.sets, *a.generated]] + [(f.stem, [f]) for f in a.files]
    for name, files in batches:
        row = {"set": name, "instances": len(files), "grid_step": a.grid_step, "devices": a.devices,
               "ms_per_step": time_steps(ROOT, files, a.repeats, a.grid_step, a.devices)}
        if a.repo:
            row["baseline_ms_per_step"] = time_steps(a.repo.resolve(), files, a.repeats, a.grid_step, a.devices)
            row["speedup"] = row["baseline_ms_per_step"] / row["ms_per_step"]
        print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
