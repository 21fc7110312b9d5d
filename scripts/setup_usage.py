"""Where a schedule's orbit time goes, against what the time cuts assume (jaxsat/bound/cuts.py):
per orbit with two or more observations, the observed seconds, the setups the schedule actually
takes between consecutive observations, the least setups the cuts charge for the same windows
(sigma_v, `least_setups`: the least setup out of a window into any window that can follow it),
and the idle seconds between its first start and its last end. The gap between the actual and
the least setups is room the cuts' relaxation has and no sequence has.

    .venv/bin/python scripts/setup_usage.py onera-1000.json results/onera-1000/onera-1000.schedule.json
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from jaxsat.bound.cuts import least_setups
from jaxsat.check import check_schedule, document_windows, load_schedule
from jaxsat.instance import load_instance


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("instance")
    ap.add_argument("schedule")
    ap.add_argument("--full", type=int, default=200, help="orbits with more windows than this are counted apart")
    args = ap.parse_args()
    inst = load_instance(args.instance)
    doc = load_schedule(args.schedule)
    report = check_schedule(inst, doc)
    if not report.feasible:
        raise SystemExit(f"{args.schedule}: infeasible: {report.violations[0]}")
    rows = []
    for k, (o, windows) in enumerate(zip(inst.orbits, document_windows(doc))):
        if len(windows) < 2:
            continue
        sigma = least_setups(o, np.arange(o.num_windows))
        starts = [float(e["start"]) for e in doc["orbits"][k]]
        observed = float(o.duration[windows].sum())
        actual = float(sum(o.setup_time[a, b] for a, b in zip(windows, windows[1:])))
        least = float(sigma[windows[:-1]].sum())
        span = starts[-1] + float(o.duration[windows[-1]]) - starts[0]
        rows.append((o.num_windows, observed, actual, least, span - observed - actual))
    table = np.array(rows)
    for name, part in (("all orbits", table), (f"orbits with > {args.full} windows", table[table[:, 0] > args.full])):
        print(json.dumps({"instance": inst.name, "value": report.value, "orbits": name, "count": len(part),
                          "observed_s": round(float(part[:, 1].sum()), 1), "actual_setups_s": round(float(part[:, 2].sum()), 1),
                          "least_setups_s": round(float(part[:, 3].sum()), 1), "idle_s": round(float(part[:, 4].sum()), 1)}))


if __name__ == "__main__":
    main()
