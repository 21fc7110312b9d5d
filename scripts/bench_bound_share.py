"""The bound from given schedules in a fixed share, as a time-limited solve computes it: the batch
built and its dual step compiled first (`compile_in_background`, outside the share), then
`lagrangian_bounds(..., time_limit=SHARE, starts=the schedules, targets=their values)`. One JSON
row per run: steps, memory labels, mean and worst gap, and where data/optima.json proves the
optimum, the bound's own slack above it. `--share 0`: untimed, `--iterations` steps.

    .venv/bin/python scripts/bench_bound_share.py --files data/sets/9-40/*.json --schedules results/solve-9-40 --share 10
    .venv/bin/python scripts/bench_bound_share.py --files a.json b.json --schedules DIR --share 3 --repo ../old

Every run is a fresh process importing jaxsat from this checkout, or from `--repo` (another
checkout, e.g. a git worktree of an older commit), so two versions compare in one run; with one XLA
host device per core, as the CLI (`--devices N`: N).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from checkouts import ROOT, checkouts, emit, run_row

CODE = """
import json, os, sys, time
import jax
jax.config.update("jax_num_cpu_devices", {devices!r} or len(os.sched_getaffinity(0)))  # as the CLI: one per core
import numpy as np
sys.path.insert(0, {repo!r})
from jaxsat.bound import lagrange
from pathlib import Path
from jaxsat.bound.rows import reference_schedules
from jaxsat.instance import load_instance
insts = [load_instance(f) for f in {files!r}]
values, starts, _ = zip(*reference_schedules(insts, Path({schedules!r})))  # checked, as `jaxsat bound --schedules`
share, iterations = {share!r}, {iterations!r}
if share:
    prepared = lagrange.compile_in_background(insts, iterations, 10, share=share)()
    t = time.perf_counter()
    r = lagrange.lagrangian_bounds(insts, values, iterations, chunk=10, time_limit=share, starts=starts, prepared=prepared)
else:
    lagrange.lagrangian_bounds(insts, values, 10, chunk=10, starts=starts)  # compile
    t = time.perf_counter()
    r = lagrange.lagrangian_bounds(insts, values, iterations, chunk=50, starts=starts)
seconds = time.perf_counter() - t
gaps = [100 * (1 - v / b.bound) for b, v in zip(r, values)]
optima = json.load(open({optima!r}))["optima"]
above = [100 * (b.bound / optima[i.name]["value"] - 1) for b, i in zip(r, insts) if i.name in optima]
print(json.dumps({{"steps": r[0].iterations, "memory_labels": r[0].labels, "orbit_term": r[0].orbit_term, "grid_step": r[0].grid_step, "seconds": seconds,
                  "gap_mean_pct": float(np.mean(gaps)), "gap_worst_pct": max(gaps), "gaps_pct": gaps,
                  "above_optimum_mean_pct": float(np.mean(above)) if above else None, "optima": len(above)}}))
"""


def run(repo: Path, files: list[Path], schedules: Path, share: float, iterations: int, devices: int) -> dict:
    code = CODE.format(repo=str(repo), files=[str(f.resolve()) for f in files], schedules=str(schedules.resolve()),
                       share=share, iterations=iterations, optima=str(ROOT / "data" / "optima.json"), devices=devices)
    return run_row(code, repo)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", nargs="+", type=Path, required=True, help="instance files (one batch)")
    ap.add_argument("--schedules", type=Path, required=True, help="a solve output folder with <name>.schedule.json for each")
    ap.add_argument("--share", type=float, default=0.0, help="the bound's seconds (a solve's 10 %% of its limit); 0: untimed")
    ap.add_argument("--iterations", type=int, default=300)
    ap.add_argument("--devices", type=int, default=0, help="XLA host devices (0: one per core, as the CLI)")
    ap.add_argument("--repo", type=Path, help="another checkout to run beside this one (the baseline)")
    ap.add_argument("--out", type=Path, help="a JSON-lines file the rows are appended to")
    a = ap.parse_args()
    for label, repo in checkouts(a.repo):
        emit({"checkout": label, "repo": str(repo), "files": len(a.files), "share": a.share, "devices": a.devices,
              **run(repo, a.files, a.schedules, a.share, a.iterations, a.devices)}, a.out)


if __name__ == "__main__":
    main()
