#!/usr/bin/env bash
# The per-set throughput table of docs/BENCHMARKS.md: `jaxsat bench --json` on every set shape,
# kernel / full search / stock mctx in the same run, for both rollout policies.
# Usage: scripts/bench-sets.sh [OUT.jsonl]    (9-orbit sets: the 10 shipped files in one batch;
# larger sets: generated in memory, seed 0, with fewer instances and simulations to keep it short)
set -euo pipefail
out=${1:-results/bench-sets.jsonl}
jaxsat=${JAXSAT:-.venv/bin/jaxsat}
mkdir -p "$(dirname "$out")"
: > "$out"
run() { $jaxsat bench "$@" --batch-rollouts 512 --repeats 3 --json | tail -n 1 >> "$out"; }
for policy in uniform density; do
  for set in 9-10 9-20 9-30 9-40 9-50 9-60; do
    run data/sets/$set/*.json --simulations 64 --rollout-policy $policy
  done
  for set in 21-20 21-60 21-120 21-200 42-120 42-200; do
    run --set $set --instances 2 --simulations 16 --rollout-policy $policy
  done
  for set in 15-300 15-500; do
    run --set $set --instances 1 --simulations 8 --rollout-policy $policy
  done
done
echo "wrote $out"
