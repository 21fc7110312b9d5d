# Everything runs from a virtual environment at .venv, created on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: solve test test-all lint bench-day bench-bound bench-bound-step bench-exact bench-recreate bench-plots bench-9 bench-time-limit bench-onera bench-c-bar experiment experiment-quick clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,lint]'
	touch $(STAMP)

## Solve the bundled sample set (9-10) and print the summary table.
solve: $(STAMP)
	$(BIN)/jaxsat solve data/sets/9-10/*.json --batch-rollouts 512 --out results/sample

## The test suite (fast tests; CI runs this): two workers, one per core; a test file stays on one
## worker, so its module fixtures and compiled searches are shared within it.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

## ruff over the package, tests and scripts; mypy over the pure search (jaxsat/core). CI runs it.
lint: $(STAMP)
	$(BIN)/ruff check jaxsat tests scripts
	$(BIN)/mypy

## Everything, slow tests included.
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m ''

## Scaling plots and CSV for docs/BENCHMARKS.md (installs matplotlib).
bench-plots: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[plot]'
	$(BIN)/python scripts/bench_scaling.py --out docs/img

## The 9-orbit quality/time table of docs/BENCHMARKS.md.
bench-9: $(STAMP)
	scripts/bench-9-orbit.sh results/bench-9

## Quality at a planner's time budget (docs/RESULTS.md): about 50 min on 2 cores.
bench-time-limit: $(STAMP)
	mkdir -p results && scripts/bench-time-limit.sh results/time-limit.jsonl | tee results/time-limit.md

## ONERA's one-shot files, every solver at 30 s (docs/RESULTS.md "ONERA"): about 30 min; needs ../shared/eosp.
## The closed-loop day on 9-60, 21-120 and ONERA-500, 200 days each (docs/RESULTS.md "Re-planning"): up to an hour (ONERA-500); needs ../shared/eosp.
bench-day: $(STAMP)
	mkdir -p results/day && $(BIN)/python scripts/bench_day.py --work results/day | tee results/day/tables.md

bench-bound-step: $(STAMP)
	$(BIN)/python scripts/bench_bound_step.py --sets 9-60 --generated 21-120 15-300 $(if $(BASE),--repo $(BASE)) --repeats 3

bench-onera: $(STAMP)
	mkdir -p results && $(BIN)/python scripts/bench_onera.py --eosp ../shared/eosp --work results/onera --out results/onera.jsonl | tee results/onera.md

## Rollouts/s against a single-threaded C rollout, 1 and 2 devices (docs/BENCHMARKS.md §7): about 15 min; needs cc.
bench-c-bar: $(STAMP)
	mkdir -p results && $(BIN)/python scripts/bench_c_bar.py --cases 9-10 9-30 --out results/c-bar.jsonl | tee results/c-bar.md
	$(BIN)/python scripts/bench_c_bar.py --cases 21-200 15-500 --devices 2 --batch 512 2048 --policies uniform density \
		--out results/c-bar.jsonl | tee -a results/c-bar.md

## The recreate pass against the orbit ascent it replaced (docs/RESULTS.md "Recreate"), then its speed and CPU use on
## 1 and 2 devices (docs/BENCHMARKS.md §8): about 70 min on 2 cores.
bench-recreate: $(STAMP)
	mkdir -p results && scripts/bench-recreate.sh results/recreate

## Proven optima of 9-40..9-60 (exact, flow model, hinted with the 10 s default) and the default's share of them at 2, 10, 60 s (docs/RESULTS.md "Proven optima"): about 80 min.
bench-exact: $(STAMP)
	mkdir -p results && $(BIN)/python scripts/bench_exact.py --sets 9-40 9-50 9-60 --limits 2 10 60 --exact-limit 60 --workers 2 \
		--out results/exact.jsonl

## The bound's gap on 9-40..9-60 and generated 21-120, 42-120, 15-300 at 10 s per instance (docs/RESULTS.md "Upper bounds"): about 15 min.
bench-bound: $(STAMP)
	mkdir -p results && $(BIN)/python scripts/bench_bound.py --sets 9-40 9-50 9-60 --generated 21-120 42-120 15-300 \
		--per-instance 10 --out results/bound.jsonl

## The paper's tables and figures (docs/RESULTS.md): about an hour on 2 cores (63 min measured); the quick one 2 min.
experiment: $(STAMP)
	$(BIN)/jaxsat experiment configs/experiments/paper.toml --out results/paper

experiment-quick: $(STAMP)
	$(BIN)/jaxsat experiment configs/experiments/paper.toml --out results/paper-quick --quick

clean:
	rm -rf results .pytest_cache
