"""How long the proofs of small instances take (jaxsat/bound/proof.py): per file of each set, the
window sets its orbits enumerate, the enumeration's and CP-SAT's seconds (1 worker, hinted with
greedy's schedule, `--seconds` wall-clock each) and the status, against data/optima.json; one JSON
row per file, a summary line per set. With `--lanes 1 2`, also per set and lane count: the wall
time of `prove_all` over the whole set (`--effort` deterministic seconds of CP-SAT per attempt, so
every lane count proves the same files and the times compare work done on 1 and 2 threads).

    .venv/bin/python scripts/bench_proof.py --sets 9-10 9-20 9-30 9-40 --seconds 30 --out results/proof.jsonl
    .venv/bin/python scripts/bench_proof.py --sets 9-30 9-40 --no-files --lanes 1 2
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from jaxsat.baselines.exact import MAX_TASK_WINDOWS, instance_window_sets, solve_exact
from jaxsat.baselines.greedy import greedy_windows
from jaxsat.bound.proof import prove_all
from jaxsat.instance import load_instance
from jaxsat.settings import Settings

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="*", default=["9-10", "9-20", "9-30", "9-40"], help="folders of data/sets")
    ap.add_argument("--seconds", type=float, default=10.0, help="CP-SAT's wall-clock limit per file")
    ap.add_argument("--max-sets", type=int, default=Settings().proof_sets, help="the most window sets (solve's --proof-sets)")
    ap.add_argument("--lanes", type=int, nargs="*", default=[], help="also time prove_all over each set on these lane counts")
    ap.add_argument("--effort", type=float, default=Settings().proof_effort, help="CP-SAT's deterministic seconds per attempt (--lanes)")
    ap.add_argument("--no-files", action="store_true", help="skip the per-file rows")
    ap.add_argument("--out", type=Path, help="JSON rows (default: printed only)")
    args = ap.parse_args()
    optima = json.loads((ROOT / "data" / "optima.json").read_text())["optima"]
    rows = []
    for name in args.sets:
        done = []
        for path in [] if args.no_files else sorted((ROOT / "data" / "sets" / name).glob("*.json")):
            inst = load_instance(path)
            t0 = time.perf_counter()
            sets = instance_window_sets(inst, args.max_sets)
            enumeration = time.perf_counter() - t0
            row = {"set": name, "instance": inst.name, "window_sets": None, "enumeration_s": enumeration, "status": "too many sets"}
            if sets is not None:
                t1 = time.perf_counter()
                r = solve_exact(inst, time_limit=args.seconds, workers=1, model_kind="sets", max_subset_orbits=MAX_TASK_WINDOWS,
                                hint=greedy_windows(inst), window_sets=sets)
                row.update(window_sets=sum(len(s) for s in sets), solve_s=time.perf_counter() - t1, status=r.status, value=r.value,
                           optimum=optima.get(inst.name, {}).get("value"))
            rows.append(row)
            done.append(row)
            print(json.dumps(row), flush=True)
        proven = [r for r in done if r["status"] == "OPTIMAL"]
        times = sorted(r["enumeration_s"] + r["solve_s"] for r in proven)
        span = f", {times[0]:.2f}-{times[-1]:.2f} s" if times else ""
        if done:
            print(f"# {name}: {len(proven)}/{len(done)} proven within {args.seconds:g} s{span}", flush=True)
        if args.lanes:
            instances = [load_instance(p) for p in sorted((ROOT / "data" / "sets" / name).glob("*.json"))]
            hints = [greedy_windows(inst) for inst in instances]  # once per set, not per lane count
            rows += [_lanes_row(name, instances, hints, lanes, args) for lanes in args.lanes]
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))


def _lanes_row(name: str, instances: list, hints: list, lanes: int, args) -> dict:
    t0 = time.perf_counter()
    attempts = prove_all(instances, hints, args.max_sets, effort=args.effort, lanes=lanes)
    row = {"set": name, "lanes": lanes, "effort": args.effort, "wall_s": time.perf_counter() - t0,
           "proven": sum(a is not None and a.proven for a in attempts), "files": len(instances)}
    print(json.dumps(row), flush=True)
    return row


if __name__ == "__main__":
    main()
