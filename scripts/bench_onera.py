"""docs/RESULTS.md "ONERA": the one-shot EOSP files, every solver at the same wall time.

For each file: import it (`jaxsat import-eosp`, default options), then greedy, the default pipeline
with the max and the avg variant under `--time-limit T`, the paper's configurations under the same
limit, and CP-SAT (`jaxsat exact`, 2 workers, plain and hinted with the greedy schedule) given the wall
time the default max solve took (its compile included) as its limit (CP-SAT's model building comes on top). Each solver runs as its own `jaxsat`
process; seconds are that process' wall time. Rows go to a JSONL file, the Markdown table to stdout.

Usage: python scripts/bench_onera.py --eosp ../shared/eosp --sizes 50 250 500 1000 --limit 30 \
           --work results/onera --out results/onera.jsonl
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def run(args: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "jaxsat", *args], capture_output=True, text=True)
    seconds = time.perf_counter() - t0
    if p.returncode != 0:
        raise RuntimeError(f"jaxsat {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return seconds, p.stdout


def schedule_value(path: Path) -> float:
    return float(json.loads(path.read_text())["expected_value"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--eosp", type=Path, default=Path("../shared/eosp"))
    ap.add_argument("--sizes", nargs="+", default=["50", "250", "500", "1000"])
    ap.add_argument("--limit", type=float, default=30.0, help="--time-limit of every solve (seconds)")
    ap.add_argument("--work", type=Path, default=Path("results/onera"))
    ap.add_argument("--out", type=Path, default=Path("results/onera.jsonl"))
    ap.add_argument("--skip-exact-above", type=int, default=10**9, help="no CP-SAT on files with more requests")
    ap.add_argument("--no-paper", action="store_true", help="skip the paper-configuration rows")
    a = ap.parse_args()
    a.work.mkdir(parents=True, exist_ok=True)
    rows = []
    for size in a.sizes:
        src = a.eosp / f"{size}-0-0-0_seed-0_jan_2x8_POI-None.pb"
        inst = a.work / f"onera-{size}.json"
        _, imported = run(["import-eosp", str(src), "--out", str(inst), "--name", f"onera-{size}"])
        shape = imported.splitlines()[0]
        found = {}

        def record(solver: str, seconds: float, value: float, note: str = "") -> None:
            row = {"file": src.name, "requests": int(size), "solver": solver, "value": value, "seconds": round(seconds, 2),
                   "limit": a.limit, "note": note, "shape": shape}
            rows.append(row)
            found[solver] = row
            with a.out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"  {size:>5} {solver:<22} {value:10.4f} {seconds:8.1f} s {note}", file=sys.stderr, flush=True)

        seconds, _ = run(["greedy", str(inst), "--out", str(a.work / f"greedy-{size}")])
        record("greedy", seconds, schedule_value(a.work / f"greedy-{size}" / f"onera-{size}.schedule.json"))
        for solver, flags in (
            ("jaxsat max", ["--variant", "max"]),
            ("jaxsat avg", ["--variant", "avg"]),
            ("paper max (configs/)", ["--config", "configs/paper-max.toml"]),
            ("paper avg (configs/)", ["--config", "configs/paper-avg.toml"]),
        ):
            if a.no_paper and solver.startswith("paper"):
                continue
            out = a.work / f"{solver.split(' (')[0].replace(' ', '-')}-{size}"
            seconds, _ = run(["solve", str(inst), *flags, "--time-limit", str(a.limit), "--out", str(out), "--quiet", "--force"])
            record(solver, seconds, schedule_value(out / f"onera-{size}.schedule.json"))
        if int(size) <= a.skip_exact_above:
            budget = found["jaxsat max"]["seconds"]
            out = a.work / f"exact-{size}.schedule.json"
            try:
                greedy_schedule = a.work / f"greedy-{size}" / f"onera-{size}.schedule.json"
                for solver, extra in (("CP-SAT (equal wall)", []), ("CP-SAT hinted by greedy", ["--hint", str(greedy_schedule)])):
                    seconds, printed = run(["exact", str(inst), "--time-limit", f"{budget:.1f}", "--workers", "2",
                                            "--out", str(out), *extra])
                    status = printed.split("status ")[1].split(",")[0]
                    bound = printed.split("best bound ")[1].split(",")[0]
                    record(solver, seconds, schedule_value(out), f"{status}, bound {bound}")
            except RuntimeError as e:
                record("CP-SAT (equal wall)", float("nan"), float("nan"), str(e).splitlines()[-1][:120])
    print("| requests | solver | value | vs greedy | seconds | note |\n|---|---|---|---|---|---|")
    greedy = {r["requests"]: r["value"] for r in rows if r["solver"] == "greedy"}
    for r in rows:
        rel = f"{100 * (r['value'] / greedy[r['requests']] - 1):+.2f} %" if r["value"] == r["value"] else "—"
        print(f"| {r['requests']} | {r['solver']} | {r['value']:.4f} | {rel} | {r['seconds']:.1f} | {r['note']} |")


if __name__ == "__main__":
    main()
