"""Greedy insertion: the vectorised implementation against the plain one it replaced (same windows).

    .venv/bin/python scripts/bench_greedy.py [--plain-up-to 21-200]

One generated instance per set shape (seed 0, as `jaxsat generate`); median of 3 runs of the
vectorised `jaxsat.greedy.greedy_windows` and one run of tests/reference.py's plain version (every
trial insertion replayed in Python), which is skipped after --plain-up-to (it takes minutes on
15-300 and 15-500). Prints a Markdown table; "same" says the two chose identical windows.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from jaxsat.baselines.greedy import greedy_windows  # noqa: E402
from jaxsat.check import expected_value  # noqa: E402
from jaxsat.generate import SETS, generate_instance  # noqa: E402

from reference import plain_greedy_windows  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plain-up-to", default="42-200", help="last set (in SETS order) timed with the plain version")
    args = ap.parse_args()
    names = list(SETS)
    last_plain = names.index(args.plain_up_to)
    print("| set | windows | observations | value | vectorised s | plain s | speed-up | same |")
    print("|---|---|---|---|---|---|---|---|")
    for i, name in enumerate(names):
        inst = generate_instance(name, 0, 0)
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            fast = greedy_windows(inst)
            runs.append(time.perf_counter() - t0)
        fast_s = statistics.median(runs)
        plain_s, same = "–", "–"
        if i <= last_plain:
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
