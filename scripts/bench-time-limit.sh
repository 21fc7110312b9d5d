#!/usr/bin/env bash
# docs/RESULTS.md, "At a planner's time budget": the default pipeline against greedy at 2 s and 10 s
# per instance on every set shape, then the ablation. About 50 minutes on 2 cores.
# Usage: scripts/bench-time-limit.sh [OUT.jsonl]   (rows are appended; the Markdown goes to stdout)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-results/time-limit.jsonl}
py=.venv/bin/python
bench() { "$py" scripts/bench_time_limit.py --out "$out" "$@"; }
bench --set 9-10 9-20 9-30 --per-instance 2 --count 10
bench --set 9-30 9-40 9-50 9-60 --per-instance 10 --count 10
bench --set 21-20 21-40 21-60 21-120 21-180 21-200 42-120 42-180 42-200 15-300 15-500 --per-instance 10 --count 3
bench --set 9-30 9-60 --per-instance 10 --count 10 --configs no-improve no-warm-start search-only commit
bench --set 21-120 --per-instance 10 --count 3 --configs no-improve no-warm-start search-only commit
bench --set 9-30 9-60 --per-instance 10 --count 10 --configs budget-rollouts ascent-1-sim
