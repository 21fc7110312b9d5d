"""Quality at a planner's time budget: `jaxsat solve --time-limit` against greedy, per set.

    .venv/bin/python scripts/bench_time_limit.py --set 9-30 9-60 --per-instance 10 --count 10 \
        --configs default no-improve --out results/time-limit.jsonl

For every set: the instances of data/sets/NAME (or, where that folder is missing, the same
instances generated in memory: generate.generate_instance(NAME, i, 0)), the greedy baseline once,
then each named configuration (ABLATION below: the default pipeline and the same with one
mechanism removed) solving the whole set in one call with a limit of per-instance x count seconds.
Prints one Markdown row per (set, configuration, seed) and appends it as JSON to --out, with the
versions. Values are the checker's; "vs optimum" uses the CP-SAT optima recorded in
docs/results/paper/cells.csv where that file has them.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from jaxsat.baselines.greedy import solve_greedy  # noqa: E402
from jaxsat.generate import generate_instance  # noqa: E402
from jaxsat.instance import load_instance  # noqa: E402
from jaxsat.pipeline import solve_instances  # noqa: E402
from jaxsat.provenance import runtime_info  # noqa: E402
from jaxsat.settings import Settings  # noqa: E402

# Each configuration is the default with the listed settings changed. Without the ascent the main
# search gets the whole limit, so its tree capacity is raised to use it (65,536 nodes).
BIG = {"simulations": 65536}
ABLATION = {
    "default": {},
    "no-improve": {"improve": "none", **BIG},  # greedy warm start + main MCTS
    "no-warm-start": {"warm_start": "none"},  # main MCTS + orbit ascent from its schedule
    "search-only": {"improve": "none", "warm_start": "none", **BIG},  # the main MCTS alone, time-limited
    "commit": {"improve": "none", "warm_start": "none", "commit_every": 16, "simulations": 65536},
    "budget-rollouts": {"improve": "none", "warm_start": "none", "rollout_policy": "budget", **BIG},
    "ascent-1-sim": {"improve_simulations": 1},  # the ascent's one-orbit searches cut to one expansion (128 rollouts)
    "paper-max": {"improve": "none", "warm_start": "none", "rollout_policy": "uniform", "simulations": 65536},
    # The recreate pass (the default since issue 16) against the pipeline it replaced, and its parts.
    "ascent": {"improve": "orbits"},  # configs/ascent.toml: the default before issue 16
    "recreate-greedy": {"recreate_completion": "greedy"},  # deterministic completions: same moves, no randomness
    "no-search": {"search_share": 0.0},  # greedy straight into the recreate pass
    "tolerance-0": {"recreate_tolerance": 0.0},
    "tolerance-0.005": {"recreate_tolerance": 0.005},
    "tolerance-0.02": {"recreate_tolerance": 0.02},
    "lanes-128": {"recreate_lanes": 128},
    "lanes-512": {"recreate_lanes": 512},
    "chains-2": {"recreate_chains": 2, "recreate_lanes": 128},  # the same moves per step in two chains
    "one-chain": {"recreate_chains": 1, "recreate_lanes": 256},
    "two-orbit-moves": {"recreate_orbits": 2},
    "lanes-2048": {"recreate_lanes": 2048},
    "every-orbit": {"recreate_every_orbit": True},  # a step applies the best move of every improved orbit at once
    "one-move": {"recreate_every_orbit": False},  # one move per step (the default before every-orbit became it)
    "orbit-walk": {"recreate_orbit_walk": True},  # every orbit takes its own step of the walk at once
    "lane-walk": {"recreate_orbit_walk": False},  # the walk moves one lane (the default before orbit-walk became it)
    "span-any": {"recreate_span": 0, "recreate_long_every": 0},  # a long move may ruin any slice (the default before recreate_span)
    "span-5": {"recreate_span": 5, "recreate_long_every": 0},  # long moves always at most 5 observations
    "long-every-4": {"recreate_span": 5, "recreate_long_every": 4},
}


def instances_of(name: str, count: int):
    folder = ROOT / "data" / "sets" / name
    files = sorted(folder.glob("*.json"))[:count]
    if files:
        return [load_instance(f) for f in files]
    return [generate_instance(name, i, 0) for i in range(count)]


def optima() -> dict[str, float]:
    """Proven optima by instance name: data/optima.json (every shipped set), else the paper
    protocol's CP-SAT cells."""
    out: dict[str, float] = {}
    path = ROOT / "docs" / "results" / "paper" / "cells.csv"
    if path.exists():
        with open(path, newline="") as f:
            out = {r["instance"]: float(r["value"]) for r in csv.DictReader(f) if r["solver"] == "cpsat-optimum" and r["status"] == "OPTIMAL"}
    shipped = ROOT / "data" / "optima.json"
    if shipped.exists():
        out.update({name: float(row["value"]) for name, row in json.loads(shipped.read_text())["optima"].items()})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", nargs="+", required=True, dest="sets")
    ap.add_argument("--count", type=int, default=10, help="instances per set")
    ap.add_argument("--per-instance", type=float, default=10.0, help="seconds of search per instance")
    ap.add_argument("--configs", nargs="+", default=["default"], choices=sorted(ABLATION))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--devices", type=int, default=None, help="XLA host devices (default, like the CLI: one per core)")
    args = ap.parse_args()
    import jax
    from jaxsat.parallel import available_cores

    args.devices = args.devices or available_cores()
    jax.config.update("jax_num_cpu_devices", args.devices)  # before anything runs on the backend
    best_known = optima()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    print(f"devices: {args.devices}")
    print("| set | configuration | seed | n | value | greedy | vs greedy | worst vs greedy | below greedy | s / instance | vs optimum (worst, mean, n) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in args.sets:
        instances = instances_of(name, args.count)
        t0 = time.perf_counter()
        greedy = np.array([solve_greedy(inst).report.value for inst in instances])
        greedy_seconds = (time.perf_counter() - t0) / len(instances)
        for config in args.configs:
            for seed in args.seeds:
                settings = Settings(**ABLATION[config], seed=seed, time_limit=args.per_instance * len(instances),
                                    devices=args.devices)
                t1 = time.perf_counter()
                results = solve_instances(instances, settings)
                wall = time.perf_counter() - t1
                values = np.array([r.report.value for r in results])
                ratio = values / greedy
                opt = [v / best_known[inst.name] for v, inst in zip(values, instances) if inst.name in best_known]
                row = {
                    "set": name, "configuration": config, "seed": seed, "instances": len(instances),
                    "per_instance_limit": args.per_instance, "mean_value": float(values.mean()),
                    "greedy_mean": float(greedy.mean()), "greedy_seconds": greedy_seconds,
                    "vs_greedy_pct": float(100 * (values.mean() / greedy.mean() - 1)),
                    "worst_vs_greedy": float(ratio.min()), "below_greedy": int(np.sum(values < greedy - 1e-9)),
                    "seconds_per_instance": float(np.mean([r.seconds for r in results])), "wall_seconds": wall,
                    "compile_seconds": float(max(r.compile_seconds for r in results)),
                    "vs_optimum_worst": float(min(opt)) if opt else None, "vs_optimum_mean": float(np.mean(opt)) if opt else None,
                    "optima": len(opt), "settings": settings.as_dict(), **runtime_info(),
                    "values": {inst.name: float(v) for inst, v in zip(instances, values)},
                    # The Lagrangian bound written with each schedule (None with bound_iterations = 0).
                    "mean_gap_pct": (float(np.mean([100 * r.info.details["bound"]["gap"] for r in results]))
                                     if all("bound" in r.info.details for r in results) else None),
                    "gaps_pct": ({inst.name: 100 * r.info.details["bound"]["gap"] for inst, r in zip(instances, results)}
                                 if all("bound" in r.info.details for r in results) else None),
                }
                with open(args.out, "a") as f:
                    f.write(json.dumps(row) + "\n")
                opt_text = f"{100 * min(opt):.2f} %, {100 * np.mean(opt):.2f} %, {len(opt)}" if opt else "–"
                print(f"| {name} | {config} | {seed} | {len(instances)} | {values.mean():.2f} | {greedy.mean():.2f} | "
                      f"{row['vs_greedy_pct']:+.2f} % | {ratio.min():.4f} | {row['below_greedy']} | "
                      f"{row['seconds_per_instance']:.2f} | {opt_text} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
