#!/usr/bin/env bash
# docs/RESULTS.md "The batched recreate pass" and docs/BENCHMARKS.md §8: the recreate pass beside
# configs/ascent.toml (the orbit ascent) at 2, 10 and 60 s per instance, the deterministic-completion
# ablation, two chains against one, ONERA's 500- and 1000-request files at 30 s (needs
# ../shared/eosp), then moves per second and CPU use on 1 and 2 devices. About 70 minutes on 2
# cores; run it with nothing else on the machine. The tables in docs/RESULTS.md were measured with
# one chain of 256 lanes (CONFIG=one-chain reproduces them); the default is now 2 chains of 128.
# Usage: [CONFIG=default] [ONLY=onera] scripts/bench-recreate.sh [DIR]   (rows appended to DIR/tl.jsonl, DIR/speed.jsonl)
set -euo pipefail
cd "$(dirname "$0")/.."
o=${1:-results/recreate}
c=${CONFIG:-default}
py=.venv/bin/python
mkdir -p "$o"
tl() { "$py" scripts/bench_time_limit.py --out "$o/tl.jsonl" "$@"; }
if [ "${ONLY:-}" != onera ]; then  # ONLY=onera: the ONERA rows alone (about 6 minutes)
tl --set 9-10 9-20 9-30 9-40 9-50 9-60 --per-instance 2 --count 10 --configs "$c" ascent | tee "$o/a-2s.md"
tl --set 9-30 9-40 9-50 9-60 --per-instance 10 --count 10 --configs "$c" | tee "$o/b-10s.md"
tl --set 21-120 21-200 42-120 15-300 --per-instance 10 --count 3 --configs "$c" ascent | tee "$o/c-large-10s.md"
tl --set 9-60 --per-instance 10 --count 10 --configs recreate-greedy chains-2 | tee "$o/d-ablation.md"
tl --set 21-120 --per-instance 10 --count 3 --configs recreate-greedy chains-2 | tee -a "$o/d-ablation.md"
tl --set 21-120 21-200 42-120 15-300 --per-instance 2 --count 3 --configs "$c" | tee "$o/e-large-2s.md"
tl --set 9-60 21-120 21-200 --per-instance 60 --count 3 --configs ascent | tee "$o/f-ascent-60s.md"
"$py" scripts/bench_recreate.py --set 9-60 21-120 --lanes 256 --chains 1 --out "$o/speed.jsonl" | tee "$o/g-speed.md"
"$py" scripts/bench_recreate.py --set 9-60 21-120 --lanes 128 --chains 2 --out "$o/speed.jsonl" | tee -a "$o/g-speed.md"
fi
if [ -d ../shared/eosp ]; then
  for n in 500 1000; do
    [ -f "$o/onera-$n.json" ] || .venv/bin/jaxsat import-eosp "../shared/eosp/$n-0-0-0_seed-0_jan_2x8_POI-None.pb" \
      --out "$o/onera-$n.json" --name "onera-$n"
    .venv/bin/jaxsat solve "$o/onera-$n.json" --time-limit 30 --quiet --out "$o/onera-default-$n"
    .venv/bin/jaxsat solve "$o/onera-$n.json" --time-limit 30 --quiet --config configs/ascent.toml --out "$o/onera-ascent-$n"
    .venv/bin/jaxsat solve "$o/onera-$n.json" --time-limit 30 --quiet --recreate-reach 128 --out "$o/onera-reach-128-$n"
  done
  .venv/bin/jaxsat solve "$o/onera-500.json" --time-limit 30 --quiet --recreate-completion greedy --out "$o/onera-greedy-completion-500"
fi
