"""The `jaxsat` command: solve, check, simulate, plot, generate, import-eosp, bench, exact, greedy, experiment, report.

Exit codes: 0 success; 1 a schedule failed `check`, or an experiment cell failed; 2 bad input (file, field and reason on one line,
nothing written).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .instance import InstanceError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
# What an interrupted command had finished, said in its one line (set as the command goes on).
INTERRUPT_NOTE = ["nothing was written"]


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
    solve.add_argument("--variant", choices=("avg", "max", "rollout"), help="rollout: best random rollout, no tree")
    solve.add_argument("--c", type=float, help="UCT exploration coefficient")
    solve.add_argument("--simulations", type=int, help="tree expansions per instance")
    solve.add_argument("--batch-rollouts", type=int, dest="batch_rollouts", help="rollouts per expansion")
    solve.add_argument("--rollout-policy", dest="rollout_policy", choices=("uniform", "density", "budget"),
                       help="uniform: the paper's; density (default): see jaxsat/rollout.py")
    solve.add_argument("--commit-every", type=int, dest="commit_every",
                       help="progressive commitment: re-root the main tree after this many simulations (0: one tree)")
    solve.add_argument("--warm-start", dest="warm_start", choices=("greedy", "none"),
                       help="greedy (default): the greedy schedule is a candidate and may start the ascent")
    solve.add_argument("--improve", choices=("orbits", "none"),
                       help="orbits (default): orbit-by-orbit ascent after the search (jaxsat/improve/)")
    solve.add_argument("--improve-simulations", type=int, dest="improve_simulations",
                       help="simulations of each one-orbit search in the ascent (its tree capacity)")
    solve.add_argument("--improve-batch-rollouts", type=int, dest="improve_batch_rollouts",
                       help="rollouts per expansion in the one-orbit searches")
    solve.add_argument("--improve-sweeps", type=int, dest="improve_sweeps",
                       help="most ascent sweeps without --time-limit (with it: until the time is spent)")
    solve.add_argument("--time-limit", type=float, dest="time_limit", metavar="SECONDS",
                       help="search time for the whole call (all files, all stages; compile excluded): "
                            "the search runs in chunks and the best checked schedule so far is kept; "
                            "--simulations is then the main tree's capacity")
    solve.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    solve.add_argument("--force", action="store_true",
                       help="re-solve instances whose checked schedule is already in --out (default: skip them "
                            "when it was made with the same settings; refuse when the settings changed)")
    solve.add_argument("--max-memory", type=float, dest="max_memory", metavar="GIB",
                       help="refuse runs whose estimated search memory exceeds this (default: 75%% of RAM)")
    solve.add_argument("--devices", type=int, help="XLA devices (default: one host device per CPU core, or every local GPU); "
                            "the same seed gives the same schedules on any number")
    solve.add_argument("--coordinator", metavar="HOST:PORT",
                       help="multi-process run: the jax.distributed coordinator (process 0 listens there); see docs/scale-out.md")
    solve.add_argument("--num-processes", type=int, dest="num_processes", metavar="P", help="processes in the run")
    solve.add_argument("--process-id", type=int, dest="process_id", metavar="I",
                       help="this process (0..P-1): it solves files I, I+P, I+2P, ...")
    solve.add_argument("--join-timeout", type=float, dest="join_timeout", default=60.0, metavar="SECONDS",
                       help="how long a process waits for the coordinator before giving up (default 60)")
    solve.add_argument("--seed", type=int)
    solve.add_argument("--normalize", action="store_true", default=None, help="report value / total profit")
    solve.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")
    solve.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    check = sub.add_parser("check", help="check a schedule against its instance (NumPy, float64)")
    check.add_argument("instance", type=Path)
    check.add_argument("schedule", type=Path)

    bench = sub.add_parser("bench", help="rollouts per second: kernel, full search, stock mctx")
    bench.add_argument("files", nargs="*", type=Path, help="instance files (or use --set)")
    bench.add_argument("--set", dest="set_name", help="generate the instances of this set in memory (e.g. 15-500)")
    bench.add_argument("--instances", type=_positive_int, default=None, help="instances per batch (K; default: the files given, or 1 for --set)")
    bench.add_argument("--batch-rollouts", type=_positive_int, dest="batch_rollouts", default=512)
    bench.add_argument("--simulations", type=_positive_int, default=64)
    bench.add_argument("--variant", choices=("avg", "max"), default="max")
    bench.add_argument("--c", type=float, default=10.0)
    bench.add_argument("--rollout-policy", dest="rollout_policy", choices=("uniform", "density"), default="density")
    bench.add_argument("--repeats", type=_positive_int, default=5)
    bench.add_argument("--devices", type=int, help="XLA devices (default: one host device per CPU core, or every local GPU); "
                            "the same seed gives the same schedules on any number")
    bench.add_argument("--no-mctx", action="store_true", help="skip the stock mctx comparison")
    bench.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    bench.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    exact = sub.add_parser("exact", help="solve one instance with OR-Tools CP-SAT (optimum or bound)")
    exact.add_argument("instance", type=Path)
    exact.add_argument("--time-limit", type=float, default=60.0, help="wall-clock seconds (see --deterministic)")
    exact.add_argument("--deterministic", action="store_true",
                       help="count the limit in CP-SAT's deterministic time: reproducible even when stopped by it")
    exact.add_argument("--workers", type=_positive_int, default=1)
    exact.add_argument("--model", choices=("auto", "sets", "circuit"), default="auto",
                       help="orbit model: enumerated window sets (tight; small orbits) or a circuit (any size); auto picks")
    exact.add_argument("--seed", type=int, default=0)
    exact.add_argument("--hint", type=Path, metavar="SCHEDULE",
                       help="a checked schedule (e.g. greedy's) that CP-SAT tries first: it starts from that value")
    exact.add_argument("--out", type=Path, required=True, help="schedule file to write")

    greedy = sub.add_parser("greedy", help="greedy insertion baseline (see jaxsat/greedy.py)")
    greedy.add_argument("files", nargs="+", type=Path)
    greedy.add_argument("--normalize", action="store_true")
    greedy.add_argument("--out", type=Path, default=Path("results"))

    experiment = sub.add_parser("experiment", help="re-run the paper's tables and figures (see configs/experiments/)")
    experiment.add_argument("config", type=Path, help="experiment TOML file, e.g. configs/experiments/paper.toml")
    experiment.add_argument("--out", type=Path, required=True, help="output folder (tables, figures, schedules)")
    experiment.add_argument("--quick", action="store_true", help="apply the config's [quick] overrides (a short run)")
    experiment.add_argument("--resume", action="store_true",
                            help="continue an interrupted run: keep the cells OUT/cells.csv already holds")
    experiment.add_argument("--devices", type=int, help="XLA devices (default: one host device per CPU core, or every local GPU); "
                            "the same seed gives the same schedules on any number")
    experiment.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    report = sub.add_parser("report", help="mean value and seconds of solve output folders (summary.csv)")
    report.add_argument("folders", nargs="+", type=Path)

    imp = sub.add_parser("import-eosp", help="ONERA benchmark file (.pb) -> jaxsat.instance.v1 (one-shot requests)")
    imp.add_argument("file", type=Path, help="an EOSP .pb file (format: docs/onera.md)")
    imp.add_argument("--out", type=Path, required=True, help="the instance file to write")
    imp.add_argument("--name", help="instance name (default: the file name without .pb)")
    imp.add_argument("--profit", default="1", help="every task's profit: a number > 0 (default 1), or 'duration' (seconds)")
    imp.add_argument("--period", type=float, metavar="SECONDS", help="orbital period (default: estimated from the passes)")
    imp.add_argument("--altitude", type=float, metavar="KM", help="satellite altitude (default: from the period by Kepler)")
    imp.add_argument("--slew-rate", type=float, dest="slew_rate", metavar="DEG_S", help="attitude slew rate (default 3)")
    imp.add_argument("--settle", type=float, metavar="SECONDS", help="settle time after every slew (default 5)")
    imp.add_argument("--slew-energy", type=float, dest="slew_energy", metavar="PER_DEG", help="energy per degree slewed (default 0.1)")
    imp.add_argument("--memory-capacity", type=float, dest="memory_capacity", help="per revolution (default 600)")
    imp.add_argument("--memory-rate", type=float, dest="memory_rate", help="per observed second (default 1)")
    imp.add_argument("--energy-capacity", type=float, dest="energy_capacity", help="per revolution (default 500)")
    imp.add_argument("--energy-rate", type=float, dest="energy_rate", help="per observed second (default 1)")
    imp.add_argument("--keep-zero-score", action="store_true", dest="keep_zero_score",
                     help="keep windows whose SCORE is 0 (they cannot add expected profit)")

    sim = sub.add_parser("simulate", help="Monte Carlo cloud realisations of a schedule: spread of the realised profit")
    sim.add_argument("schedule", type=Path)
    sim.add_argument("--instance", type=Path, required=True)
    sim.add_argument("--draws", type=_positive_int, default=10000)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--plot", type=Path, metavar="PNG", help="also write the histogram of realised profit")
    sim.add_argument("--out", type=Path, metavar="JSON", help="also write every number (per task too) as JSON")
    sim.add_argument("--tasks", type=int, default=20, metavar="N",
                     help="print the N tasks least likely to be seen among those observed (default 20; -1: all)")

    plot = sub.add_parser("plot", help="Gantt chart of a schedule (needs matplotlib)")
    plot.add_argument("schedule", type=Path)
    plot.add_argument("--instance", type=Path, required=True)
    plot.add_argument("--out", type=Path, required=True, metavar="PNG")
    plot.add_argument("--orbits", metavar="A:B", help="only orbits A..B-1 (Python slice, e.g. 0:16)")

    gen = sub.add_parser("generate", help="generate benchmark sets shaped like the paper's")
    gen.add_argument("--set", required=True, dest="set_name", help="orbits-tasks, e.g. 9-10 (see docs/instances.md)")
    gen.add_argument("--count", type=_positive_int, default=10)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--out", type=Path, required=True)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command in ("solve", "bench", "experiment") and not args.no_cache:
        from .compile_cache import enable_compilation_cache

        enable_compilation_cache()
    try:
        return {"solve": cmd_solve, "check": cmd_check, "generate": cmd_generate, "bench": cmd_bench, "report": cmd_report,
         "exact": cmd_exact, "greedy": cmd_greedy, "experiment": cmd_experiment, "import-eosp": cmd_import_eosp,
         "simulate": cmd_simulate, "plot": cmd_plot}[
            args.command
        ](args)
    except InstanceError as e:
        print(f"jaxsat: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"\njaxsat: interrupted; {INTERRUPT_NOTE[0]}", file=sys.stderr)
        return EXIT_INTERRUPTED


def start_devices(command: str, requested: int | None) -> int:
    """Fix the XLA device count before JAX's backend starts (parallel/devices.py)."""
    from .parallel import DeviceError, configure

    try:
        return configure(requested)
    except DeviceError as e:
        raise InstanceError(f"jaxsat {command}", "--devices", str(e)) from None


def resolve_settings(args) -> dict:
    """Built-in defaults < --config FILE < flags; every flag is validated like a config key."""
    from .config import DEFAULTS, load_config, validate_setting

    settings = dict(DEFAULTS)
    if args.config is not None:
        settings.update(load_config(args.config))
    for key in DEFAULTS:
        value = getattr(args, key, None)
        if value is not None:
            flag = "--" + key.replace("_", "-")
            settings[key] = validate_setting(key, value, lambda msg, f=flag: InstanceError(f"jaxsat {args.command}", f, msg))
    return settings


class Progress:
    """One self-overwriting status line on stderr for runs longer than about 2 s; silent when
    stderr is not a terminal or with --quiet."""

    def __init__(self, enabled: bool, after: float = 2.0):
        import time

        self.enabled, self.after, self.clock, self.start, self.shown = enabled, after, time.perf_counter, time.perf_counter(), False

    def __call__(self, **k) -> None:
        if not self.enabled or self.clock() - self.start < self.after:
            return
        if "sweep" in k:
            line = f"ascent: sweep {k['sweep']}, {k['instances']} instance(s) improving, mean value {k['best']:.3f}, {k['elapsed']:.1f} s"
        else:
            rate = k["rollouts"] / max(k["elapsed"], 1e-9)
            limit = f"/{k['limit']:.1f}" if k.get("limit") is not None else ""
            line = (f"search: bucket {k['bucket']}/{k['buckets']}, {k['instances']} instance(s), {k['simulations']} simulations, "
                    f"mean best {k['best']:.3f}, {rate / 1e3:.0f}k rollouts/s, {k['elapsed']:.1f}{limit} s")
        print(f"\r\033[K{line}", end="", file=sys.stderr, flush=True)
        self.shown = True

    def close(self) -> None:
        if self.shown:
            print(file=sys.stderr)


def load_all(files: list[Path], out: Path):
    """Validate every file (and the output folder) before any work is done."""
    from .instance import load_instance

    instances = [load_instance(f) for f in files]
    seen: dict[str, Path] = {}
    for f, inst in zip(files, instances):
        if inst.name in seen:
            raise InstanceError(str(f), "$.name", f"duplicate instance name {inst.name!r} (also in {seen[inst.name]})")
        seen[inst.name] = f
    from .padding import BUCKET_STEP, MAX_ACTIONS, bucket_shape
    from .report import check_output_folder

    for f, inst in zip(files, instances):
        windows = bucket_shape(inst)[1]
        if windows + 1 > MAX_ACTIONS:
            raise InstanceError(str(f), "$.orbits", f"an orbit has {inst.max_windows} windows (padded to {windows}); "
                                f"at most {MAX_ACTIONS - BUCKET_STEP} per orbit are supported")
    check_output_folder(out, [inst.name for inst in instances])
    return instances


def write_results(results, out: Path, normalize: bool, extra_solver: dict, reused: int = 0, summary: bool = True) -> None:
    """Write every checked schedule, then (with `summary`) summary.csv rebuilt from all the schedule
    files in `out` (earlier runs' included), and print this run's table."""
    from .report import folder_summary_rows, rebuild_summary, table, write_json

    for number, r in enumerate(results, 1):
        r.document["solver"]["config"] = extra_solver
        if normalize:
            r.document["normalized_value"] = r.report.value / float(r.instance.profit.sum())
        write_json(out / f"{r.instance.name}.schedule.json", r.document)
        INTERRUPT_NOTE[0] = f"{reused + number} schedule(s) in {out}/ are finished; re-run the same command for the rest"
    rows = rebuild_summary(out) if summary else folder_summary_rows(out)
    if results:  # this run's rows, in input order, read back from the files just written
        by_name = {row["instance"]: row for row in rows}
        print(table([by_name[r.instance.name] for r in results]))


def reusable(instances, out: Path, settings: dict, force: bool):
    """(instances still to solve, number reused): an instance whose schedule in `out` was made with
    these settings and still passes the checker against it is skipped; one made with other settings
    is an error naming the setting, unless `force`."""
    from .check import check_schedule

    todo, reused = [], 0
    for inst in instances:
        path = out / f"{inst.name}.schedule.json"
        if force or not path.is_file():
            todo.append(inst)
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            before = doc["solver"]["config"]
        except (OSError, ValueError, KeyError, TypeError):
            todo.append(inst)  # not one of ours, or damaged: solve again and replace it
            continue
        # devices: a layout, never a result (the same seed gives the same schedules on any number)
        changed = sorted(k for k in settings if k not in ("normalize", "devices") and before.get(k) != settings[k])
        if changed:
            k = changed[0]
            raise InstanceError(str(path), f"solver.config.{k}",
                                f"made with {k} = {before.get(k)!r}, this run has {settings[k]!r}; use --force to re-solve")
        if check_schedule(inst, doc).feasible:
            reused += 1
        else:
            todo.append(inst)
    return todo, reused


def cmd_solve(args) -> int:
    from .parallel.processes import ProcessError, join, leave, parse_group, share

    settings = resolve_settings(args)
    try:
        group = parse_group(args.coordinator, args.num_processes, args.process_id)
    except ProcessError as e:
        raise InstanceError("jaxsat solve", e.flag, str(e)) from None
    instances = load_all(args.files, args.out)
    search_config(settings)  # a bad combination is refused before anything runs
    try:
        join(group, timeout_s=max(1, int(round(args.join_timeout))))  # before the backend starts
    except ProcessError as e:
        raise InstanceError("jaxsat solve", e.flag, str(e)) from None
    settings["devices"] = start_devices("solve", settings["devices"])
    try:
        return _solve_share(args, settings, share(instances, group), group)
    finally:
        leave(group)


def _solve_share(args, settings: dict, instances, group) -> int:
    """Solve this process' share of the files and write them (process 0 writes the summary after
    every process has written its schedules)."""
    from .memory import check_memory
    from .parallel.processes import barrier
    from .pipeline import solve_instances
    from .report import remove_stale_temporaries

    removed = remove_stale_temporaries(args.out)
    todo, reused = reusable(instances, args.out, settings, args.force)
    check_memory(todo, settings, args.max_memory)
    INTERRUPT_NOTE[0] = (f"{reused} schedule(s) in {args.out}/ were already finished; none written by this run"
                         if reused else "no schedule was written")
    progress = Progress(enabled=not args.quiet and sys.stderr.isatty())
    try:
        results = solve_instances(todo, settings, progress) if todo else []
    finally:
        progress.close()
    extra = {**settings, "config_file": str(args.config) if args.config else None}
    if group.distributed:
        extra["processes"] = {"count": group.count, "index": group.index}
    write_results(results, args.out, settings["normalize"], extra, reused, summary=not group.distributed)
    barrier(group, "jaxsat-solve-written")
    if group.distributed and group.index == 0:
        from .report import rebuild_summary

        rebuild_summary(args.out)
    compile_s = sum({r.bucket: r.compile_seconds for r in results}.values())
    total = sum(r.seconds for r in results)
    limit = f" of {settings['time_limit']:g} s allowed" if settings["time_limit"] is not None else ""
    notes = [f"{reused} already solved with these settings, skipped"] if reused else []
    notes += [f"{removed} stale temporary file(s) removed"] if removed else []
    print(f"\n{len(results)} schedules checked and written to {args.out}/ "
          f"(search {total:.2f} s{limit}, compile {compile_s:.2f} s, {settings['devices']} device(s))"
          + "".join(f"; {n}" for n in notes))
    return 0


def search_config(settings: dict):
    from .config import search_config as build

    try:
        return build(settings)
    except ValueError as e:
        raise InstanceError("jaxsat solve", "settings", str(e)) from None


def cmd_check(args) -> int:
    from .check import check_schedule, load_schedule
    from .instance import load_instance

    inst = load_instance(args.instance)
    schedule = load_schedule(args.schedule)
    report = check_schedule(inst, schedule)
    for line in report.violations:
        print(f"violation: {line}")
    verdict = "feasible" if report.feasible else f"INFEASIBLE ({len(report.violations)} violations)"
    print(f"{args.schedule}: {verdict}; {report.observations} observations; expected value {report.value:.6f}")
    return 0 if report.feasible else 1


def require_known_set(name: str) -> None:
    from .generate import SETS

    if name not in SETS:
        raise InstanceError("--set", name, f"unknown set (known: {', '.join(SETS)})")


def cmd_bench(args) -> int:
    from .bench import format_table, run_bench
    from .generate import generate_instance
    from .instance import load_instance
    from .search import SearchConfig

    if args.set_name is not None:
        if args.files:
            raise InstanceError("--set", args.set_name, "give instance files or --set, not both")
        require_known_set(args.set_name)
        instances = [generate_instance(args.set_name, i, 0) for i in range(args.instances or 1)]
    elif args.files:
        loaded = [load_instance(f) for f in args.files]
        count = args.instances or len(loaded)
        instances = [loaded[i % len(loaded)] for i in range(count)]
    else:
        raise InstanceError("bench", "FILES", "give instance files or --set NAME")
    config = SearchConfig(
        variant=args.variant,
        c=args.c,
        simulations=args.simulations,
        batch_rollouts=args.batch_rollouts,
        rollout_policy=args.rollout_policy,
    )
    devices = start_devices("bench", args.devices)
    result = run_bench(instances, config, repeats=args.repeats, with_mctx=not args.no_mctx, devices=devices)
    print(format_table(result))
    if args.json:
        print(json.dumps(result))
    return 0


def cmd_exact(args) -> int:
    try:
        import ortools  # noqa: F401
    except ImportError:
        raise InstanceError("jaxsat exact", "ortools", "needs OR-Tools: pip install 'jaxsat[exact]'") from None
    from .exact import solve_exact
    from .instance import load_instance
    from .report import write_json

    if not 0 < args.time_limit < float("inf"):
        raise InstanceError("jaxsat exact", "--time-limit", f"must be a finite number of seconds > 0, got {args.time_limit}")
    inst = load_instance(args.instance)
    if args.out.is_dir():
        raise InstanceError(str(args.out), "--out", "is a folder; give the schedule file to write")
    hint = None
    if args.hint is not None:
        loaded = load_checked(args.instance, args.hint)
        if loaded is None:
            return 1
        hint = [[obs["window"] for obs in seq] for seq in loaded[1]["orbits"]]
    try:
        r = solve_exact(inst, time_limit=args.time_limit, seed=args.seed, workers=args.workers,
                        deterministic=args.deterministic, model_kind=args.model, hint=hint)
    except ValueError as e:  # --model sets on an orbit too dense to enumerate
        raise InstanceError(str(args.instance), "--model", str(e)) from None
    write_json(args.out, r.document)
    note = f" (relaxed objective for {len(r.relaxed_tasks)} tasks: bound only)" if r.relaxed_tasks else ""
    if r.status == "UNKNOWN":
        note += f"; no solution within {args.time_limit:g} s: the schedule written is empty"
    bound = f"{r.bound:.6f}" if r.bound == r.bound else "none"
    print(f"{inst.name}: status {r.status}, value {r.value:.6f}, best bound {bound}, {r.seconds:.2f} s, {r.model} model{note}")
    print(f"checked schedule written to {args.out}")
    return 0


def cmd_experiment(args) -> int:
    for module, extra in (("ortools", "exact"), ("matplotlib", "plot")):
        try:
            __import__(module)
        except ImportError:
            raise InstanceError("jaxsat experiment", module, f"needs {module}: pip install 'jaxsat[{extra}]'") from None
    from .experiment import load_experiment, load_sets, run_experiment

    cfg = load_experiment(args.config, quick=args.quick)
    if args.out.exists() and not args.out.is_dir():
        raise InstanceError(str(args.out), "--out", "exists and is not a folder")
    sets = load_sets(cfg)  # every instance file is validated before any cell runs
    cfg = {**cfg, "devices": start_devices("experiment", args.devices)}  # a layout: the same rows on any number
    INTERRUPT_NOTE[0] = f"{args.out / 'cells.csv'} holds every finished cell; re-run with --resume for the rest"
    failed = run_experiment(cfg, args.out, sets, resume=args.resume)
    if failed:
        print(f"jaxsat: {failed} cell(s) failed; see {args.out / 'errors.csv'}", file=sys.stderr)
    return 1 if failed else 0


def cmd_greedy(args) -> int:
    from .greedy import solve_greedy

    instances = load_all(args.files, args.out)
    write_results([solve_greedy(inst) for inst in instances], args.out, args.normalize, {"solver": "greedy"})
    return 0


def cmd_report(args) -> int:
    from .report import summarize_folders, table

    rows = summarize_folders(args.folders)
    print(table(rows, columns=list(rows[0])))
    return 0


def load_checked(instance_path: Path, schedule_path: Path):
    """(instance, schedule document, the checker's report) after the checker passed it; None after
    printing the violations."""
    from .check import check_schedule, load_schedule
    from .instance import load_instance

    inst = load_instance(instance_path)
    schedule = load_schedule(schedule_path)
    report = check_schedule(inst, schedule)
    if not report.feasible:
        for line in report.violations:
            print(f"violation: {line}")
        print(f"{schedule_path}: INFEASIBLE ({len(report.violations)} violations): refusing to use it")
        return None
    return inst, schedule, report


def require_matplotlib(command: str) -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise InstanceError(f"jaxsat {command}", "matplotlib", "needs matplotlib: pip install 'jaxsat[plot]'") from None


def cmd_simulate(args) -> int:
    if not 0 <= args.seed < 2**32:
        raise InstanceError("jaxsat simulate", "--seed", f"must be an integer in 0..2^32-1, got {args.seed}")
    if args.plot is not None:
        require_matplotlib("simulate")
    loaded = load_checked(args.instance, args.schedule)
    if loaded is None:
        return 1
    inst, schedule, _ = loaded
    from .clouds import simulate
    from .provenance import runtime_info
    from .report import write_json

    r = simulate(inst, schedule, args.draws, args.seed)
    q = r.quantiles()
    z = (r.mean - r.expected_value) / r.standard_error if r.standard_error > 0 else 0.0
    print(f"{args.schedule}: {int(r.observations.sum())} observations of {int((r.observations > 0).sum())} tasks; "
          f"expected value {r.expected_value:.6f}")
    print(f"{r.draws} cloud draws (seed {r.seed}): mean realised profit {r.mean:.6f} "
          f"(standard error {r.standard_error:.6f}; {z:+.2f} standard errors from the expected value)")
    print(f"standard deviation {r.std:.6f}; quantiles 5% {q[0.05]:g}, 50% {q[0.5]:g}, 95% {q[0.95]:g}")
    label = (lambda i: inst.task_labels[i]) if inst.task_labels else (lambda i: f"task {i}")
    observed = [i for i in range(inst.num_tasks) if r.observations[i] > 0]
    observed.sort(key=lambda i: (r.seen_probability[i], i))
    shown = observed if args.tasks < 0 else observed[: args.tasks]
    if shown:
        print(f"P(seen) per task ({'all' if len(shown) == len(observed) else f'the {len(shown)} least likely of {len(observed)}'}"
              f" observed tasks; {inst.num_tasks - len(observed)} tasks not observed):")
        width = max(len(label(i)) for i in shown)
        print(f"  {'task':<{width}}  {'profit':>8}  {'obs':>3}  {'drawn':>7}  {'exact':>7}")
        for i in shown:
            print(f"  {label(i):<{width}}  {inst.profit[i]:>8g}  {r.observations[i]:>3d}  {r.seen_rate[i]:>7.4f}  {r.seen_probability[i]:>7.4f}")
    if args.out is not None:
        write_json(args.out, {
            "format": "jaxsat.simulation.v1",
            "instance": inst.name,
            "schedule": str(args.schedule),
            "draws": r.draws,
            "seed": r.seed,
            "expected_value": r.expected_value,
            "mean": r.mean,
            "std": r.std,
            "standard_error": r.standard_error,
            "quantiles": {f"{k:g}": v for k, v in q.items()},
            "tasks": [
                {"task": i, "label": label(i), "profit": float(inst.profit[i]), "observations": int(r.observations[i]),
                 "seen_rate": float(r.seen_rate[i]), "seen_probability": float(r.seen_probability[i])}
                for i in range(inst.num_tasks)
            ],
            "runtime": runtime_info(),
        })
        print(f"wrote {args.out}")
    if args.plot is not None:
        from .viz import plot_histogram

        plot_histogram(r, args.plot, f"{inst.name}: realised profit over {r.draws} cloud draws")
        print(f"wrote {args.plot}")
    return 0


def cmd_plot(args) -> int:
    require_matplotlib("plot")
    loaded = load_checked(args.instance, args.schedule)
    if loaded is None:
        return 1
    inst, schedule, report = loaded
    orbits = None
    if args.orbits is not None:
        try:
            a, b = (int(x) if x else None for x in args.orbits.split(":"))
        except ValueError:
            raise InstanceError("jaxsat plot", "--orbits", f"expected A:B (e.g. 0:16), got {args.orbits!r}") from None
        orbits = range(inst.num_orbits)[slice(a, b)]
        if not orbits:
            raise InstanceError("jaxsat plot", "--orbits", f"{args.orbits!r} selects no orbit of {inst.num_orbits}")
    from .viz import plot_gantt

    plot_gantt(inst, schedule, report, args.out, orbits)
    print(f"wrote {args.out}")
    return 0


def cmd_import_eosp(args) -> int:
    import dataclasses
    import hashlib
    import math

    from .instance import parse_instance
    from .io import AttitudeModel, Budgets, eosp_instance, read_eosp
    from .provenance import package_version
    from .report import write_atomic

    def positive(flag: str, value):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise InstanceError("jaxsat import-eosp", flag, f"must be a finite number > 0, got {value}")
        return value

    def non_negative(flag: str, value):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InstanceError("jaxsat import-eosp", flag, f"must be a finite number >= 0, got {value}")
        return value

    profit = args.profit
    if profit != "duration":
        try:
            profit = positive("--profit", float(profit))
        except ValueError:
            raise InstanceError("jaxsat import-eosp", "--profit", f"a number > 0 or 'duration', got {args.profit!r}") from None
    period = positive("--period", args.period)
    for flag, value in (("--altitude", args.altitude), ("--slew-rate", args.slew_rate)):
        positive(flag, value)
    budgets = Budgets(**{
        key: non_negative("--" + key.replace("_", "-"), getattr(args, key))
        for key in ("memory_capacity", "memory_rate", "energy_capacity", "energy_rate")
        if getattr(args, key) is not None
    })
    attitude_options = {
        key: non_negative(flag, value)
        for key, flag, value in (("slew_rate_deg_s", "--slew-rate", args.slew_rate), ("settle_s", "--settle", args.settle),
                                 ("energy_per_degree", "--slew-energy", args.slew_energy), ("altitude_km", "--altitude", args.altitude))
        if value is not None
    }
    eosp = read_eosp(args.file)
    name = args.name or args.file.name.removesuffix(".pb")
    data, report = eosp_instance(eosp, name, profit=profit, period=period, attitude=AttitudeModel(**attitude_options),
                                 budgets=budgets, keep_zero_score=args.keep_zero_score)
    data["provenance"] = {
        "importer": "jaxsat import-eosp",
        "source": args.file.name,
        "source_sha256": hashlib.sha256(args.file.read_bytes()).hexdigest(),
        "jaxsat": package_version("jaxsat"),
        "period_s": report.period_s,
        "attitude": dataclasses.asdict(report.attitude),
        "budgets": dataclasses.asdict(budgets),
        "profit": profit,
        "keep_zero_score": args.keep_zero_score,
    }
    parse_instance(data, str(args.out))  # what is written must load: validated before it is written
    write_atomic(args.out, json.dumps(data, separators=(",", ":"), allow_nan=False) + "\n")
    for line in report.lines():
        print(line)
    print(f"wrote {args.out}")
    return 0


def cmd_generate(args) -> int:
    from .generate import generate_instance
    from .instance import instance_to_json
    from .report import write_atomic

    require_known_set(args.set_name)
    if not 0 <= args.seed < 2**32:
        raise InstanceError("jaxsat generate", "--seed", f"must be an integer in 0..2^32-1, got {args.seed}")
    for i in range(args.count):
        inst = generate_instance(args.set_name, i, args.seed)
        text = json.dumps(instance_to_json(inst), separators=(",", ":")) + "\n"
        write_atomic(args.out / f"{inst.name}.json", text)
    print(f"wrote {args.count} instances of set {args.set_name} (seed {args.seed}) to {args.out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
