"""Markdown table from `jaxsat bench --json` lines (scripts/bench-sets.sh's output).

    .venv/bin/python scripts/bench_table.py results/bench-sets.jsonl
"""

import json
import sys


def main(path: str) -> None:
    rows = [json.loads(line) for line in open(path) if line.strip()]
    print("| set | policy | K x B, sims | bucket (M, W, N) | kernel rollouts/s | search rollouts/s | stock mctx rollouts/s | search / mctx | compile s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        name = r["instances"][0].rsplit("_s", 1)[0]
        b = r["bucket"]
        print(
            f"| {name} | {r['rollout_policy']} | {b['batch']} x {r['batch_rollouts']}, {r['simulations']} "
            f"| {b['orbits']}, {b['windows']}, {b['tasks']} | {r['rollouts_per_s']:,.0f} | {r['search_rollouts_per_s']:,.0f} "
            f"| {r['mctx_rollouts_per_s']:,.0f} | {r['search_over_mctx']:.1f}x | {r['compile_s']:.1f} |"
        )
    print(f"\njax {rows[0]['jax_version']}, devices {', '.join(rows[0]['devices'])}, {rows[0]['cpu_count']} CPUs; medians of {rows[0]['repeats']} runs after warm-up.")


if __name__ == "__main__":
    main(sys.argv[1])
