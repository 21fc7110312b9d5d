"""The `jaxsat` command: solve, check, generate.

Exit codes: 0 success; 1 a schedule failed `check`; 2 bad input (file, field and reason on one line,
nothing written).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .instance import InstanceError

EXIT_BAD_INPUT = 2


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxsat", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    solve = sub.add_parser("solve", help="schedule instance files with batched MCTS")
    solve.add_argument("files", nargs="+", type=Path, help="jaxsat.instance.v1 files")
    solve.add_argument("--config", type=Path, help="TOML file with a [solve] table (see configs/)")
    solve.add_argument("--variant", choices=("avg", "max"))
    solve.add_argument("--c", type=float, help="UCT exploration coefficient")
    solve.add_argument("--simulations", type=_positive_int, help="tree expansions per instance")
    solve.add_argument("--batch-rollouts", type=_positive_int, dest="batch_rollouts", help="rollouts per expansion")
    solve.add_argument("--seed", type=int)
    solve.add_argument("--normalize", action="store_true", default=None, help="report value / total profit")
    solve.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")

    check = sub.add_parser("check", help="check a schedule against its instance (NumPy, float64)")
    check.add_argument("instance", type=Path)
    check.add_argument("schedule", type=Path)

    gen = sub.add_parser("generate", help="generate benchmark sets shaped like the paper's")
    gen.add_argument("--set", required=True, dest="set_name", help="orbits-tasks, e.g. 9-10 (see docs/instances.md)")
    gen.add_argument("--count", type=_positive_int, default=10)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--out", type=Path, required=True)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return {"solve": cmd_solve, "check": cmd_check, "generate": cmd_generate}[args.command](args)
    except InstanceError as e:
        print(f"jaxsat: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT


def resolve_settings(args) -> dict:
    from .config import DEFAULTS, load_config

    settings = dict(DEFAULTS)
    if args.config is not None:
        settings.update(load_config(args.config))
    for key in DEFAULTS:
        value = getattr(args, key, None)
        if value is not None:
            settings[key] = value
    return settings


def cmd_solve(args) -> int:
    from .instance import load_instance

    settings = resolve_settings(args)
    instances = [load_instance(f) for f in args.files]  # every file validated before any work
    seen: dict[str, Path] = {}
    for f, inst in zip(args.files, instances):
        if inst.name in seen:
            raise InstanceError(str(f), "$.name", f"duplicate instance name {inst.name!r} (also in {seen[inst.name]})")
        seen[inst.name] = f
    if args.out.exists() and not args.out.is_dir():
        raise InstanceError(str(args.out), "--out", "exists and is not a folder")

    from .report import summary_csv, summary_rows, table, write_atomic, write_json
    from .search import SearchConfig
    from .solve import Solver

    config = SearchConfig(
        variant=settings["variant"],
        c=settings["c"],
        simulations=settings["simulations"],
        batch_rollouts=settings["batch_rollouts"],
    )
    results = Solver(config, seed=settings["seed"]).solve(instances)
    for r in results:
        r.document["solver"]["config"] = {**settings, "config_file": str(args.config) if args.config else None}
        if settings["normalize"]:
            r.document["normalized_value"] = r.report.value / float(r.instance.profit.sum())
        write_json(args.out / f"{r.instance.name}.schedule.json", r.document)
    rows = summary_rows(results, settings["normalize"])
    write_atomic(args.out / "summary.csv", summary_csv(rows))
    print(table(rows))
    compile_s = sum({r.bucket: r.compile_seconds for r in results}.values())
    total = sum(r.seconds for r in results)
    print(f"\n{len(results)} schedules checked and written to {args.out}/ "
          f"(search {total:.2f} s, compile {compile_s:.2f} s)")
    return 0


def cmd_check(args) -> int:
    from .check import check_schedule
    from .instance import load_instance

    inst = load_instance(args.instance)
    try:
        schedule = json.loads(args.schedule.read_text(encoding="utf-8"))
    except OSError as e:
        raise InstanceError(str(args.schedule), "$", f"cannot read: {e.strerror or e}") from None
    except ValueError as e:
        raise InstanceError(str(args.schedule), "$", f"not valid JSON: {e}") from None
    report = check_schedule(inst, schedule)
    for line in report.violations:
        print(f"violation: {line}")
    verdict = "feasible" if report.feasible else f"INFEASIBLE ({len(report.violations)} violations)"
    print(f"{args.schedule}: {verdict}; {report.observations} observations; expected value {report.value:.6f}")
    return 0 if report.feasible else 1


def cmd_generate(args) -> int:
    from .generate import SETS, generate_instance
    from .instance import instance_to_json
    from .report import write_atomic

    if args.set_name not in SETS:
        raise InstanceError("--set", args.set_name, f"unknown set (known: {', '.join(SETS)})")
    for i in range(args.count):
        inst = generate_instance(args.set_name, i, args.seed)
        text = json.dumps(instance_to_json(inst), separators=(",", ":")) + "\n"
        write_atomic(args.out / f"{inst.name}.json", text)
    print(f"wrote {args.count} instances of set {args.set_name} (seed {args.seed}) to {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
