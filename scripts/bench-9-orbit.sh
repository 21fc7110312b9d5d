#!/usr/bin/env bash
# The 9-orbit table of docs/BENCHMARKS.md: every shipped 9-orbit set, both MCTS variants (c = 10)
# with the paper's uniform rollouts and with the default density rollouts, the rollout-only and
# greedy baselines; then one summary table.   Usage: scripts/bench-9-orbit.sh [OUT] [SIMULATIONS]
set -euo pipefail
out=${1:-results/bench-9}
sims=${2:-256}
jaxsat=${JAXSAT:-.venv/bin/jaxsat}
for set in 9-10 9-20 9-30 9-40 9-50 9-60; do
  files=(data/sets/$set/*.json)
  for policy in uniform density; do
    for variant in max avg rollout; do
      $jaxsat solve "${files[@]}" --variant $variant --c 10 --simulations "$sims" --batch-rollouts 512 \
        --rollout-policy $policy --seed 0 --out "$out/$set-$variant-$policy" > /dev/null
    done
  done
  $jaxsat greedy "${files[@]}" --out "$out/$set-greedy" > /dev/null
done
$jaxsat report "$out"/*
