"""The recreate pass at a fixed number of steps from greedy (no time limit, so the same run on
any machine): the default settings' lanes, chains, acceptance and moves, one batch per set.
Prints, per set, the mean value and, where data/optima.json proves the optima, the mean and worst
share of them; `--repo` runs another checkout (e.g. a git worktree of an older commit) beside
this one, each in a fresh process.

    .venv/bin/python scripts/bench_recreate_steps.py --set 9-50 9-60 --steps 10000
    .venv/bin/python scripts/bench_recreate_steps.py --set 15-300 --steps 3000 --repo ../old
    .venv/bin/python scripts/bench_recreate_steps.py --files onera-500.json --steps 4000 --seeds 0 1 2
    .venv/bin/python scripts/bench_recreate_steps.py --set 9-60 --steps 3000 --config tolerance.toml
"""

from __future__ import annotations

import argparse
from pathlib import Path

from checkouts import ROOT, checkouts, emit, run_row

CODE = """
import json, sys
import numpy as np
sys.path.insert(0, {repo!r})
from jaxsat.baselines.greedy import greedy_windows
from jaxsat.generate import generate_instance
from jaxsat.improve.recreate import recreate_pass
from jaxsat.instance import load_instance
from jaxsat.parallel import available_cores
from jaxsat.settings import Settings
s = Settings.from_file({config!r}) if {config!r} else Settings()
files = {files!r}
insts = [load_instance(f) for f in files] if files else [generate_instance({name!r}, i, 0) for i in range({count!r})]
res = recreate_pass(insts, [greedy_windows(i) for i in insts], s.recreate_lanes, {steps!r}, seed={seed!r}, devices=available_cores(),
                    completion=s.recreate_completion, tolerance=s.recreate_tolerance, chains=s.recreate_chains,
                    every_orbit=s.recreate_every_orbit, reach=s.recreate_reach, span=s.recreate_span, long_every=s.recreate_long_every,
                    **({{"orbit_walk": s.recreate_orbit_walk}} if hasattr(s, "recreate_orbit_walk") else {{}}))  # older checkouts lack it
optima = json.load(open({optima!r}))["optima"]
share = [100 * r.value / optima[i.name]["value"] for r, i in zip(res, insts) if i.name in optima]
print(json.dumps({{"values": [r.value for r in res], "mean_value": float(np.mean([r.value for r in res])),
                  "optimum_share_mean_pct": float(np.mean(share)) if share else None,
                  "optimum_share_worst_pct": min(share) if share else None,
                  "accepted": sum(r.accepted for r in res)}}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--set", nargs="+", default=[], dest="sets", help="data/sets folders, or shapes to generate (seed 0)")
    ap.add_argument("--files", nargs="+", default=[], help="instance files, solved as one more batch")
    ap.add_argument("--seeds", nargs="+", type=int, default=[0], help="the pass's seeds, one row each")
    ap.add_argument("--config", help="a settings file (as `jaxsat solve --config`) for the pass's settings")
    ap.add_argument("--count", type=int, default=3, help="instances of a generated shape")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repo", type=Path, help="another checkout to run beside this one (the baseline)")
    ap.add_argument("--out", type=Path, help="a JSON-lines file the rows are appended to")
    a = ap.parse_args()
    if not a.sets and not a.files:
        ap.error("give --set or --files")
    batches = [(name, [str(f) for f in sorted((ROOT / "data" / "sets" / name).glob("*.json"))]) for name in a.sets]
    if a.files:
        batches.append((" ".join(Path(f).stem for f in a.files), [str(Path(f).resolve()) for f in a.files]))
    for name, files in batches:
        for seed in a.seeds:
            for label, repo in checkouts(a.repo):
                code = CODE.format(repo=str(repo), files=files, name=name, count=a.count, steps=a.steps, seed=seed,
                                   config=str(Path(a.config).resolve()) if a.config else "",
                                   optima=str(ROOT / "data" / "optima.json"))
                emit({"set": name, "steps": a.steps, "seed": seed, "config": a.config, "checkout": label, "repo": str(repo), **run_row(code, repo)}, a.out)


if __name__ == "__main__":
    main()
