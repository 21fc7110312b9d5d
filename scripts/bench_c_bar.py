"""docs/BENCHMARKS.md §7: jaxsat's rollouts/s against a single-threaded C rollout (the per-core bar).

For each instance: write it as text for scripts/rollout_bar.c, compile that with the system C
compiler (-O3 -march=native: the strongest bar this machine can build), run it for a few seconds,
then run `jaxsat bench` (full search, uniform rollouts; one process per device count, since JAX fixes
its devices at start) in the same run, and print one Markdown row per measurement with the ratio
to the C rate. Also pinned to one core (`taskset -c 0`) where taskset exists.

Usage: python scripts/bench_c_bar.py [--cases 9-10 9-30 21-200 15-500] [--devices 1 2] [--out rows.jsonl]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASES = {  # name -> (bench arguments, how to get the Instance)
    "9-10": ("data/sets/9-10/9-10_s0_00.json", None),
    "9-30": ("data/sets/9-30/9-30_s0_00.json", None),
    "21-200": (None, "21-200"),
    "15-500": (None, "15-500"),
}


def write_text(inst, path: Path) -> None:
    """The instance in rollout_bar.c's input format (orbit-local times, float32-ready)."""
    lines = [f"{inst.num_orbits} {inst.num_tasks}", " ".join(f"{w:.9g}" for w in inst.profit)]
    for o in inst.orbits:
        lines.append(f"{o.num_windows} {o.memory_capacity:.9g} {o.memory_rate:.9g} {o.energy_capacity:.9g} {o.energy_rate:.9g}")
        for j in range(o.num_windows):
            lines.append(f"{o.task[j]} {o.start[j] - o.origin:.9g} {o.latest_start[j] - o.origin:.9g} {o.duration[j]:.9g} {o.p[j]:.9g}")
        for m in (o.setup_time, o.slew_energy):
            lines += [" ".join(f"{x:.9g}" for x in row) for row in m]
    path.write_text("\n".join(lines) + "\n")


def c_rate(binary: Path, text: Path, seconds: float, pin: bool) -> float:
    cmd = ([shutil.which("taskset"), "-c", "0"] if pin else []) + [str(binary), str(text), str(seconds)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.split()
    return float(out[out.index("rate") + 1])


def jax_bench(source: list[str], devices: int, batch: int, policy: str, simulations: int, pin: bool) -> dict:
    cmd = ([shutil.which("taskset"), "-c", "0"] if pin else []) + [
        sys.executable, "-m", "jaxsat", "bench", *source, "--batch-rollouts", str(batch), "--rollout-policy", policy,
        "--simulations", str(simulations), "--devices", str(devices), "--repeats", "3", "--no-mctx", "--json"]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        raise RuntimeError(p.stderr)
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    ap.add_argument("--devices", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--batch", nargs="+", type=int, default=[512, 2048])
    ap.add_argument("--policies", nargs="+", default=["uniform"])
    ap.add_argument("--seconds", type=float, default=3.0, help="C run length")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from jaxsat.generate import generate_instance
    from jaxsat.instance import load_instance

    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise SystemExit("no C compiler (cc / gcc / clang) on PATH")
    work = Path(tempfile.mkdtemp(prefix="jaxsat-cbar-"))
    binary = work / "rollout_bar"
    subprocess.run([cc, "-O3", "-march=native", "-o", str(binary), str(ROOT / "scripts" / "rollout_bar.c")], check=True)
    print("| instance | C rollouts/s (1 core) | jaxsat run | devices | B | policy | search rollouts/s | per device | CPU/wall | x C |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for case in a.cases:
        path, set_name = CASES[case]
        inst = load_instance(ROOT / path) if path else generate_instance(set_name, 0, 0)
        text = work / f"{case}.txt"
        write_text(inst, text)
        bar = c_rate(binary, text, a.seconds, pin=False)
        source = [path] if path else ["--set", set_name]
        sims = 64 if inst.max_windows < 100 else 16
        runs = [(d, b, pol, False) for d in a.devices for b in a.batch for pol in a.policies]
        if shutil.which("taskset"):
            runs.append((1, a.batch[-1], "uniform", True))
        for devices, batch, policy, pin in runs:
            r = jax_bench(source, devices, batch, policy, sims, pin)
            row = {"case": case, "c_rate": bar, "devices": devices, "batch": batch, "policy": policy, "pinned": pin,
                   "search_rate": r["search_rollouts_per_s"], "per_device": r["search_rollouts_per_s_per_device"],
                   "cores_busy": r["search_cores_busy"], "kernel_rate": r["rollouts_per_s"], "simulations": sims}
            how = "taskset -c 0" if pin else "both cores"
            print(f"| {case} | {bar:,.0f} | {how} | {devices} | {batch} | {policy} | {row['search_rate']:,.0f} | "
                  f"{row['per_device']:,.0f} | {row['cores_busy']:.2f} | {row['search_rate'] / bar:.2f} |", flush=True)
            if a.out:
                with a.out.open("a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
