"""Scaling sweeps for docs/BENCHMARKS.md: rollouts/s against batch-rollouts, instances and tasks.

    .venv/bin/python scripts/bench_scaling.py --out docs/img        (needs matplotlib: make bench-plots)

Writes scaling.csv and three PNG plots into --out. Every point is `jaxsat.bench.run_bench` (median
of --repeats timed runs after a warm-up) with the stock-mctx comparison off to keep the sweep short;
the per-set table with mctx is `jaxsat bench` itself.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

from jaxsat.bench import run_bench
from jaxsat.compile_cache import enable_compilation_cache
from jaxsat.core.search import SearchConfig
from jaxsat.generate import generate_instance


def point(set_name: str, instances: int, batch: int, simulations: int, repeats: int) -> dict:
    insts = [generate_instance(set_name, i, 0) for i in range(instances)]
    r = run_bench(insts, SearchConfig(simulations=simulations, batch_rollouts=batch), repeats=repeats, with_mctx=False)
    return {
        "set": set_name,
        "instances": instances,
        "batch_rollouts": batch,
        "simulations": simulations,
        "kernel_rollouts_per_s": round(r["rollouts_per_s"]),
        "search_rollouts_per_s": round(r["search_rollouts_per_s"]),
        "compile_s": round(r["compile_s"], 2),
        "tree_mib_per_instance": round(r["tree_bytes_per_instance"] / 2**20, 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--simulations", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    enable_compilation_cache()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sweeps = {
        "batch": [point("9-10", 1, b, args.simulations, args.repeats) for b in (64, 256, 512, 1024, 2048, 4096, 8192)],
        "instances": [point("9-10", k, 512, args.simulations, args.repeats) for k in (1, 2, 4, 8, 16, 32, 64)],
        "tasks": [point(s, 1, 512, args.simulations, args.repeats) for s in ("9-10", "9-20", "9-30", "9-40", "9-50", "9-60")],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    rows = [dict(sweep=name, **row) for name, pts in sweeps.items() for row in pts]
    with open(args.out / "scaling.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)

    axes = {"batch": ("batch_rollouts", "rollouts per expansion (B), one 9-10 instance"),
            "instances": ("instances", "instances per compiled call (K), B = 512, 9-10"),
            "tasks": ("set", "set (9 orbits, tasks), one instance, B = 512")}
    for name, (x_key, label) in axes.items():
        pts = sweeps[name]
        xs = [p[x_key] for p in pts]
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for key, style in (("kernel_rollouts_per_s", "o-"), ("search_rollouts_per_s", "s-")):
            ax.plot(range(len(xs)) if name == "tasks" else xs, [p[key] for p in pts], style, label=key.replace("_", " "))
        if name == "tasks":
            ax.set_xticks(range(len(xs)), xs)
        else:
            ax.set_xscale("log", base=2)
        ax.set_xlabel(label)
        ax.set_ylabel("rollouts / s")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.out / f"scaling-{name}.png", dpi=110)
        plt.close(fig)
    for row in rows:
        print(row)


if __name__ == "__main__":
    main()
