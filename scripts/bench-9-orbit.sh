#!/usr/bin/env bash
# Solve every shipped 9-orbit set with both variants (c = 10) at two budgets; print the report.
# Usage: scripts/bench-9-orbit.sh [OUT]   (default OUT: results/bench-9)
set -euo pipefail
out=${1:-results/bench-9}
jaxsat=${JAXSAT:-.venv/bin/jaxsat}
for sims in 256 2048; do
  for variant in max avg; do
    for set in 9-10 9-20 9-30 9-40 9-50 9-60; do
      "$jaxsat" solve data/sets/$set/*.json --variant $variant --c 10 --simulations $sims \
        --batch-rollouts 512 --seed 0 --out "$out/$set-$variant-s$sims" > /dev/null
    done
  done
done
"$jaxsat" report "$out"/*
