"""Greedy insertion: the vectorised implementation against the plain one it replaced (same windows).

    .venv/bin/python scripts/bench_greedy.py [--plain-up-to 21-200] [--files F ...] [--baseline CHECKOUT]

One generated instance per set shape (seed 0, as `jaxsat generate`), then each of --files (ONERA
imports, say); median of 3 runs of the vectorised `jaxsat.greedy.greedy_windows` and one run of
tests/reference.py's plain version (every trial insertion replayed in Python), which is skipped
after --plain-up-to and on --files (it takes minutes on 15-300 and 15-500). With --baseline, the
"plain" columns time that checkout's jaxsat/baselines/greedy.py instead (median of 3, loaded
beside this checkout's package), for an A/B of two versions in one process. Prints a Markdown
table; "same" says the two chose identical windows.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from jaxsat.baselines.greedy import greedy_windows  # noqa: E402
from jaxsat.check import expected_value  # noqa: E402
from jaxsat.generate import SETS, generate_instance  # noqa: E402
from jaxsat.instance import load_instance  # noqa: E402

from reference import plain_greedy_windows  # noqa: E402


def _baseline_greedy(checkout: str):
    """`greedy_windows` of another checkout's greedy module, its relative imports served by this
    checkout's package (only the greedy module is compared)."""
    spec = importlib.util.spec_from_file_location("jaxsat.baselines._greedy_baseline",
                                                  Path(checkout) / "jaxsat" / "baselines" / "greedy.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.greedy_windows


def _median_seconds(fn, inst, runs: int = 3):
    times, out = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn(inst)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plain-up-to", default="42-200", help="last set (in SETS order) timed with the plain version")
    ap.add_argument("--files", nargs="*", default=[], help="instance files timed after the sets")
    ap.add_argument("--baseline", help="a checkout whose greedy module is timed in place of the plain version")
    args = ap.parse_args()
    names = list(SETS)
    last_plain = names.index(args.plain_up_to)
    other = _baseline_greedy(args.baseline) if args.baseline else None
    label = "baseline" if other else "plain"
    print(f"| set | windows | observations | value | vectorised s | {label} s | speed-up | same |")
    print("|---|---|---|---|---|---|---|---|")
    cases = [(name, lambda name=name: generate_instance(name, 0, 0), i <= last_plain) for i, name in enumerate(names)]
    cases += [(Path(f).stem, lambda f=f: load_instance(f), False) for f in args.files]
    for name, make, plain_ok in cases:
        inst = make()
        fast_s, fast = _median_seconds(greedy_windows, inst)
        plain_s, same = "–", "–"
        if other is not None:
            plain_s, plain = _median_seconds(other, inst)
            same = "yes" if plain == fast else "NO"
        elif plain_ok:
            t0 = time.perf_counter()
            plain = plain_greedy_windows(inst)
            plain_s = time.perf_counter() - t0
            same = "yes" if plain == fast else "NO"
        windows = sum(o.num_windows for o in inst.orbits)
        ratio = f"{plain_s / fast_s:.1f}x" if plain_s != "–" else "–"
        plain_text = f"{plain_s:.3f}" if plain_s != "–" else "–"
        print(f"| {name} | {windows} | {sum(map(len, fast))} | {expected_value(inst, fast):.2f} | {fast_s:.3f} | {plain_text} | {ratio} | {same} |",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
