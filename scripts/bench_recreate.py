"""How busy the cores are and how fast the recreate pass runs, on 1 and 2 devices (docs/BENCHMARKS.md).

    .venv/bin/python scripts/bench_recreate.py --set 9-60 21-120 --out results/recreate-speed.jsonl

For each set and batch size (1 instance, 10 instances): the recreate pass from greedy schedules
for a fixed number of steps, once per device count, each in a fresh process (JAX fixes its device
count at start-up). Reports candidate moves evaluated per second (steps x lanes x instances over
the pass's wall time, compile excluded), the ratio 2 devices / 1 device, and the process CPU time
over wall time during the pass. Then one whole `jaxsat solve --time-limit 30` process per set: its
CPU time (user + system of the child) over its wall time, start-up and compile included.
Medians over --repeats runs; every number of one table comes from the same run.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from jaxsat.provenance import runtime_info  # noqa: E402

PASS = """
import json, os, sys, time
if {pin} is not None:
    os.sched_setaffinity(0, {pin})  # before JAX starts its threads: this process runs on these cores only
import jax
jax.config.update("jax_num_cpu_devices", {devices})
sys.path.insert(0, {root!r})
from scripts.bench_time_limit import instances_of
from jaxsat.baselines.greedy import greedy_until
from jaxsat.improve.recreate import recreate_pass
from jaxsat.settings import Settings
import jaxsat.core.recreate
if {groups} is not None:
    jaxsat.core.recreate.LANE_GROUPS = {groups}
if {copy_per_chain}:
    import jaxsat.improve.recreate
    jaxsat.improve.recreate.chains_per_copy = lambda members, chains, devices: 1  # the layout before shared copies
s = Settings(recreate_lanes={lanes}, recreate_chains={chains})
insts = instances_of({name!r}, {count})
starts = [greedy_until(i, None)[0] for i in insts]
recreate_pass(insts, starts, s.recreate_lanes, 2, devices={devices}, orbits_per_move=s.recreate_orbits,
              chains=s.recreate_chains, span={span}, long_every={long_every}, reach={reach})  # compile
rows = []
for _ in range({repeats}):
    t0 = time.perf_counter()
    r = recreate_pass(insts, starts, s.recreate_lanes, {steps}, devices={devices}, tolerance=s.recreate_tolerance,
                      orbits_per_move=s.recreate_orbits, chains=s.recreate_chains, span={span},
                      long_every={long_every}, reach={reach})
    wall = time.perf_counter() - t0
    seconds = r[0].seconds * len(insts)
    rows.append({{"moves_per_s": sum(x.rollouts for x in r) / seconds, "lanes_used": r[0].lanes // s.recreate_chains, "cpu_per_wall": r[0].cpu_per_wall,
                 "pass_seconds": seconds, "call_seconds": wall}})
print(json.dumps(rows))
"""


def run_pass(name: str, count: int, devices: int, steps: int, repeats: int, lanes: int, chains: int, span: int,
             long_every: int, groups: int | None = None, reach: int = 0, pin: set[int] | None = None,
             copy_per_chain: bool = False) -> list[dict]:
    code = textwrap.dedent(PASS.format(devices=devices, root=str(ROOT), name=name, count=count, steps=steps, repeats=repeats,
                                       lanes=lanes, chains=chains, span=span, long_every=long_every, groups=groups,
                                       reach=reach, pin=pin, copy_per_chain=copy_per_chain))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(p.stderr[-3000:])
    return json.loads(p.stdout.strip().splitlines()[-1])


def whole_solve(name: str, seconds: float, flags: list[str]) -> dict:
    """CPU / wall of one `jaxsat solve --time-limit` process on one instance of `name`."""
    from jaxsat.instance import instance_to_json
    from scripts.bench_time_limit import instances_of

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name}.json"
        path.write_text(json.dumps(instance_to_json(instances_of(name, 1)[0])))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([str(ROOT / ".venv" / "bin" / "jaxsat"), "solve", str(path), "--time-limit", str(seconds),
                        "--out", str(Path(tmp) / "out"), *flags], check=True, capture_output=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_seconds": wall, "cpu_seconds": cpu, "cpu_per_wall": cpu / wall}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", nargs="+", default=["9-60", "21-120"], dest="sets")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--solve-seconds", type=float, default=30.0)
    ap.add_argument("--lanes", type=int, default=None, help="recreate_lanes (default: the default setting's)")
    ap.add_argument("--chains", type=int, default=None, help="recreate_chains (default: the default setting's)")
    ap.add_argument("--span", type=int, default=None, help="recreate_span (default: the default setting's)")
    ap.add_argument("--long-every", type=int, default=None, help="recreate_long_every (default: the default setting's)")
    ap.add_argument("--reach", type=int, default=None, help="recreate_reach (default: the default setting's)")
    ap.add_argument("--lane-groups", type=int, default=None,
                    help="core.recreate.LANE_GROUPS (default: the module's; results are the same, only the speed differs)")
    ap.add_argument("--counts", nargs="+", type=int, default=[1, 10], help="instances per batch")
    ap.add_argument("--no-solve", action="store_true", help="skip the whole-process solves")
    ap.add_argument("--one-core", action="store_true",
                    help="run the 1-device pass on one core (os.sched_setaffinity): device scaling with a core per "
                         "device, where XLA's own threads would otherwise give one device both cores")
    ap.add_argument("--copy-per-chain", action="store_true",
                    help="give every chain its own copy of its instance, as before the chains shared one "
                         "(improve.recreate.chains_per_copy); results are the same at these steps, only the speed differs")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    from jaxsat.settings import Settings

    defaults = Settings()
    lanes = args.lanes or defaults.recreate_lanes
    chains = args.chains or defaults.recreate_chains
    span = defaults.recreate_span if args.span is None else args.span
    long_every = defaults.recreate_long_every if args.long_every is None else args.long_every
    from jaxsat.core.recreate import LANE_GROUPS

    reach = defaults.recreate_reach if args.reach is None else args.reach
    groups = LANE_GROUPS if args.lane_groups is None else args.lane_groups
    print(f"recreate_lanes = {lanes or 'auto'}, recreate_chains = {chains}, recreate_span = {span}, recreate_long_every = {long_every}, "
          f"recreate_reach = {reach}, lane groups = {groups}")
    print("| set | instances | moves/s, 1 device | moves/s, 2 devices | ratio | CPU/wall, 1 device | CPU/wall, 2 devices |")
    print("|---|---|---|---|---|---|---|")
    for name in args.sets:
        for count in args.counts:
            runs = {d: run_pass(name, count, d, args.steps, args.repeats, lanes, chains, span, long_every, groups, reach,
                                pin={0} if args.one_core and d == 1 else None, copy_per_chain=args.copy_per_chain)
                    for d in (1, 2)}
            med = {d: {k: float(np.median([r[k] for r in rows])) for k in rows[0]} for d, rows in runs.items()}
            ratio = med[2]["moves_per_s"] / med[1]["moves_per_s"]
            row = {"set": name, "instances": count, "steps": args.steps, "repeats": args.repeats, "lanes": lanes, "chains": chains, "span": span, "long_every": long_every,
                   "lane_groups": groups, "reach": reach, "one_device_cores": 1 if args.one_core else "all",
                   "copies": "per chain" if args.copy_per_chain else "per instance", "one_device": med[1],
                   "two_devices": med[2], "ratio": ratio, **runtime_info()}
            with open(args.out, "a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"| {name} | {count} | {med[1]['moves_per_s']:,.0f} | {med[2]['moves_per_s']:,.0f} | {ratio:.2f} | "
                  f"{med[1]['cpu_per_wall']:.2f} | {med[2]['cpu_per_wall']:.2f} |", flush=True)
    if args.no_solve:
        return 0
    print()
    print(f"| set | whole `jaxsat solve --time-limit {args.solve_seconds:g}` process: wall s | CPU s | CPU/wall |")
    print("|---|---|---|---|")
    for name in args.sets:
        w = whole_solve(name, args.solve_seconds, ["--recreate-lanes", str(lanes), "--recreate-chains", str(chains),
                                                   "--recreate-reach", str(reach)])
        with open(args.out, "a") as f:
            f.write(json.dumps({"set": name, "whole_solve": w, "time_limit": args.solve_seconds, "lanes": lanes, "chains": chains,
                                **runtime_info()}) + "\n")
        print(f"| {name} | {w['wall_seconds']:.1f} | {w['cpu_seconds']:.1f} | {w['cpu_per_wall']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
