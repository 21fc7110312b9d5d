"""The `jaxsat` command: solve, replan, day, check, bound, simulate, plot, generate, import-eosp, bench, exact, greedy, experiment, report.

Parsing, then one short function per command that calls the library. Exit codes: 0 success; 1 a
schedule failed `check` (or was refused as infeasible), or an experiment cell failed; 2 bad input
(file, field and reason on one line, nothing written: errors.py; also an output that could not be
written: a full disk, a closed pipe); 3 a process of a multi-process run was lost (what was
finished is written, with its summary); 130 interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from . import interrupt
from .baselines.exact import EXACT_MODELS
from .check import document_windows
from .errors import FlagError, InputError, PeerLost
from .results.folder import RunStatus
from .settings import POLICIES, RULES, Rule, Settings, flag_name

EXIT_REFUSED = 1
EXIT_BAD_INPUT = 2
EXIT_PEER_LOST = 3
EXIT_INTERRUPTED = 130
SEED = RULES["seed"]
# Flags of the other commands, checked after parsing by the same rules as the solve settings:
# {command: {attribute: rule}}; a bad value is one line naming the flag.
FLAG_RULES: dict[str, dict[str, Rule]] = {
    "exact": {"time_limit": Rule(float, positive=True), "seed": SEED, "bound_iterations": Rule(int, minimum=0),
              "workers": Rule(int, minimum=1, maximum=256)},  # flow runs one process per worker
    # a realisation costs 8 bytes of profit kept for the quantiles: 1e8 of them is 0.8 GB
    "simulate": {"seed": SEED, "draws": Rule(int, minimum=1, maximum=10**8), "tasks": Rule(int, minimum=-1)},
    "solve": {"join_timeout": Rule(float, positive=True, maximum=86400), "max_memory": Rule(float, positive=True, nullable=True)},
    "generate": {"seed": SEED, "count": Rule(int, minimum=1, maximum=100_000)},
    "bench": {"c": RULES["c"], **{k: Rule(int, minimum=1, nullable=True) for k in ("instances", "batch_rollouts", "simulations", "repeats")}},
    # memory labels: each orbit's DP holds [windows, labels] values
    "bound": {"iterations": Rule(int, minimum=1), "grid_step": Rule(float, positive=True, maximum=3600, nullable=True),
              "memory_labels": Rule(int, minimum=1, maximum=4096, nullable=True), "proof_sets": RULES["proof_sets"],
              "proof_effort": RULES["proof_effort"]},
    "replan": {"now": Rule(float), "orbit_period": Rule(float, positive=True, maximum=1e7, nullable=True)},
    # a day holds [days, forecast times, windows] float64 forecasts: 1e5 days of a small file fit
    "day": {"days": Rule(int, minimum=2, maximum=100_000), "lead_scale": Rule(float, minimum=1e-3, maximum=1e4),
            "every": Rule(float, minimum=1e-3, maximum=1e4),
            "error_floor": Rule(float, minimum=0, maximum=1e4),
            "orbit_period": Rule(float, positive=True, maximum=1e7, nullable=True)},
    # physical ranges, wide, but such that every number the importer derives stays finite
    "import-eosp": {"period": Rule(float, minimum=60, maximum=1e7, nullable=True),
                    "altitude": Rule(float, minimum=1, maximum=1e6, nullable=True),
                    "slew_rate": Rule(float, minimum=1e-6, maximum=1e6, nullable=True),
                    **{k: Rule(float, minimum=0, maximum=1e12, nullable=True) for k in (
                        "settle", "slew_energy", "memory_capacity", "memory_rate", "energy_capacity", "energy_rate")}},
}


def _path(text: str) -> Path:
    """A path argument: not empty, no NUL byte, and encodable for the file system."""
    if not text or "\0" in text:
        raise argparse.ArgumentTypeError(f"expected a path, got {text!r}")
    try:
        os.fsencode(text)
    except UnicodeEncodeError:
        raise argparse.ArgumentTypeError(f"not a valid file name: {text!r}") from None
    return Path(text)


def _add_settings(parser: argparse.ArgumentParser) -> None:
    """One flag per solve setting (settings.py), with its choices and help from the same place."""
    types = {int: int, float: float, str: str}
    for key, rule in RULES.items():
        if rule.kind is bool:
            # --flag / --no-flag: a setting that is on by default can be turned off from the command line
            parser.add_argument(flag_name(key), dest=key, action=argparse.BooleanOptionalAction, default=None, help=rule.help)
        else:
            parser.add_argument(flag_name(key), dest=key, type=types[rule.kind], choices=rule.choices or None,
                                metavar="SECONDS" if key == "time_limit" else None, help=rule.help or None)


def _add_clock(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--orbit-period", type=float, dest="orbit_period", metavar="SECONDS",
                        help="orbit k's times count from k * SECONDS on the day's clock (files whose orbits each start "
                             "their own clock, like every generated set); default: every orbit's times are on one clock")


class Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line, like every other bad input: `jaxsat: error:
    jaxsat solve: --seed: invalid int value: 'x'`, exit 2 (`--help` still prints the usage)."""

    def error(self, message: str):
        error_line(f"{self.prog}: {message}")
        sys.exit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="jaxsat", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    solve = sub.add_parser("solve", help="schedule instance files with batched MCTS")
    solve.add_argument("files", nargs="+", type=_path, help="jaxsat.instance.v1 files")
    solve.add_argument("--config", type=_path, help="TOML file with a [solve] table (see configs/)")
    _add_settings(solve)
    solve.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    solve.add_argument("--force", action="store_true",
                       help="re-solve instances whose checked schedule is already in --out (default: skip them "
                            "when it was made with the same settings; refuse when the settings changed)")
    solve.add_argument("--max-memory", type=float, dest="max_memory", metavar="GIB",
                       help="refuse runs whose estimated search memory exceeds this (default: 75%% of RAM)")
    solve.add_argument("--coordinator", metavar="HOST:PORT",
                       help="multi-process run: process 0 listens there, the others connect to it; see docs/scale-out.md")
    solve.add_argument("--num-processes", type=int, dest="num_processes", metavar="P", help="processes in the run")
    solve.add_argument("--process-id", type=int, dest="process_id", metavar="I",
                       help="this process (0..P-1): it solves files I, I+P, I+2P, ...")
    solve.add_argument("--join-timeout", type=float, dest="join_timeout", default=60.0, metavar="SECONDS",
                       help="how long process 0 waits for every peer to join, and a peer for process 0, before giving up (default 60)")
    solve.add_argument("--out", type=_path, default=Path("results"), help="output folder (default: results)")
    solve.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    replan = sub.add_parser("replan", help="fix what was executed by T, fold in outcomes and forecasts, re-solve the rest of the day")
    replan.add_argument("instance", type=_path, help="the day's jaxsat.instance.v1 file")
    replan.add_argument("schedule", type=_path, help="the plan being executed (a schedule of that instance)")
    replan.add_argument("--now", type=float, required=True, metavar="T",
                        help="the time of the re-plan, on the day's clock (see --orbit-period)")
    replan.add_argument("--outcomes", type=_path, metavar="JSON", help="clear / clouded per executed observation (docs/replan.md)")
    replan.add_argument("--forecast", type=_path, metavar="JSON", help="new p for windows still ahead (docs/replan.md)")
    _add_clock(replan)
    replan.add_argument("--repair", action="store_true",
                        help="start the re-solve from the previous plan's remainder too (default: from greedy and the "
                             "tree only; the previous plan is kept wherever the re-solve does not beat it)")
    replan.add_argument("--config", type=_path, help="TOML file with a [solve] table: how the rest is re-solved")
    _add_settings(replan)
    replan.add_argument("--out", type=_path, required=True, metavar="DIR",
                        help="writes DIR/NAME.schedule.json (the whole day) and DIR/NAME.known.json (the day as known at T)")
    replan.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    day = sub.add_parser("day", help="closed loop: simulated days with re-planning every H hours vs a static plan and a clairvoyant one")
    day.add_argument("instance", type=_path, help="a jaxsat.instance.v1 file")
    day.add_argument("--days", type=int, default=200, help="simulated days (default 200)")
    day.add_argument("--plan", type=_path, metavar="SCHEDULE",
                     help="the static plan, e.g. solve's schedule at a day-ahead budget (default: solved with the settings)")
    day.add_argument("--every", type=float, nargs="+", default=[3.0, 6.0], metavar="HOURS",
                     help="re-plan every H hours, one policy per value (default: 3 6)")
    day.add_argument("--lead-scale", type=float, dest="lead_scale", default=6.0, metavar="HOURS",
                     help="the forecast error's variance grows by 1 per this many hours of lead time (docs/replan.md; default 6)")
    day.add_argument("--error-floor", type=float, dest="error_floor", default=0.5, metavar="VARIANCE",
                     help="the forecast error's variance at lead 0, which no forecast resolves (default 0.5)")
    _add_clock(day)
    day.add_argument("--fresh", action="store_true",
                     help="re-solves start from greedy and the tree only, not from the plan they replace (pair with "
                          "--warm-start greedy; the replaced plan is still kept where the re-solve does not beat it)")
    day.add_argument("--config", type=_path, help="TOML file with a [solve] table: how every plan and re-plan is solved "
                                                  "(default: configs/replan.toml's values)")
    _add_settings(day)
    day.add_argument("--out", type=_path, metavar="JSON", help="also write every number (per day too) as JSON")
    day.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    day.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    check = sub.add_parser("check", help="check a schedule against its instance (NumPy, float64)")
    check.add_argument("instance", type=_path)
    check.add_argument("schedule", type=_path)

    bench = sub.add_parser("bench", help="rollouts per second: kernel, full search, stock mctx")
    bench.add_argument("files", nargs="*", type=_path, help="instance files (or use --set)")
    bench.add_argument("--set", dest="set_name", help="generate the instances of this set in memory (e.g. 15-500)")
    bench.add_argument("--instances", type=int, default=None, help="instances per batch (K; default: the files given, or 1 for --set)")
    bench.add_argument("--batch-rollouts", type=int, dest="batch_rollouts", default=512)
    bench.add_argument("--simulations", type=int, default=64)
    bench.add_argument("--variant", choices=("avg", "max"), default="max")
    bench.add_argument("--c", type=float, default=10.0)
    bench.add_argument("--rollout-policy", dest="rollout_policy", choices=POLICIES, default="density")
    bench.add_argument("--repeats", type=int, default=5)
    bench.add_argument("--devices", type=int, help=RULES["devices"].help)
    bench.add_argument("--no-mctx", action="store_true", help="skip the stock mctx comparison")
    bench.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    bench.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    exact = sub.add_parser("exact", help="solve one instance with OR-Tools (CP-SAT, or SCIP for the flow model): optimum or bound")
    exact.add_argument("instance", type=_path)
    exact.add_argument("--time-limit", type=float, default=60.0, help="wall-clock seconds (see --deterministic)")
    exact.add_argument("--deterministic", action="store_true",
                       help="count the limit in CP-SAT's deterministic time: reproducible even when stopped by it "
                            "(auto then never picks flow)")
    exact.add_argument("--workers", type=int, default=1,
                       help="CP-SAT workers, side by side (interleaved on one thread with --deterministic, so that a "
                            "stop is reproducible); the flow model runs that many solver processes")
    exact.add_argument("--model", choices=EXACT_MODELS, default="auto",
                       help="orbit model: enumerated window sets (CP-SAT; small orbits), a flow through the window "
                            "graph (SCIP; fixed windows) or a circuit (CP-SAT; any orbit); auto picks flow, else sets, else circuit")
    exact.add_argument("--seed", type=int, default=0)
    exact.add_argument("--hint", type=_path, metavar="SCHEDULE",
                       help="a checked schedule (e.g. greedy's or solve's) that the solver tries first: it starts from that value")
    exact.add_argument("--bound-iterations", type=int, default=300,
                       help="subgradient steps of the Lagrangian bound printed beside the solver's (0: none)")
    exact.add_argument("--out", type=_path, required=True, help="schedule file to write")

    bound = sub.add_parser("bound", help="an upper bound on each instance's expected profit (Lagrangian decomposition, JAX)")
    bound.add_argument("files", nargs="+", type=_path, help="jaxsat.instance.v1 files")
    bound.add_argument("--iterations", type=int, default=300, help="subgradient steps (default 300)")
    bound.add_argument("--grid-step", type=float, metavar="SECONDS",
                       help="agile instances: seconds per grid point of the time-indexed orbit term (finer: tighter and"
                            " slower; default: the finest that keeps a step cheap, 1 s on 15-300)")
    bound.add_argument("--memory-labels", type=int, metavar="N",
                       help="fixed-window instances: memory labels per orbit in the DP (more: tighter and slower; default"
                            " by the batch's size, 384 on the 9-orbit sets; a solve under a time limit takes more where"
                            " its share pays for them)")
    bound.add_argument("--proof-sets", type=int, default=Settings.proof_sets, metavar="N",
                       help="prove the optimum first (CP-SAT) where an instance's orbits have at most N window sets in all"
                            f" (default {Settings.proof_sets}, as solve's; 0: the Lagrangian bound only)")
    bound.add_argument("--proof-effort", type=float, default=Settings.proof_effort, metavar="SECONDS",
                       help=f"CP-SAT's deterministic seconds per proof (default {Settings.proof_effort:g}, as solve's)")
    bound.add_argument("--schedules", type=_path, metavar="DIR",
                       help="a solve output folder: its schedules start the prices, and their gap is printed (default: greedy's)")
    bound.add_argument("--devices", type=int, help=RULES["devices"].help + "; the time-indexed steps of agile instances are"
                       " split over them")

    greedy = sub.add_parser("greedy", help="greedy insertion baseline (see jaxsat/baselines/greedy.py)")
    greedy.add_argument("files", nargs="+", type=_path)
    greedy.add_argument("--normalize", action="store_true")
    greedy.add_argument("--out", type=_path, default=Path("results"))

    experiment = sub.add_parser("experiment", help="re-run the paper's tables and figures (see configs/experiments/)")
    experiment.add_argument("config", type=_path, help="experiment TOML file, e.g. configs/experiments/paper.toml")
    experiment.add_argument("--out", type=_path, required=True, help="output folder (tables, figures, schedules)")
    experiment.add_argument("--quick", action="store_true", help="apply the config's [quick] overrides (a short run)")
    experiment.add_argument("--resume", action="store_true",
                            help="continue an interrupted run: keep the cells OUT/cells.csv already holds")
    experiment.add_argument("--devices", type=int, help=RULES["devices"].help)
    experiment.add_argument("--no-cache", action="store_true", help="do not use the persistent compilation cache")

    report = sub.add_parser("report", help="mean value and seconds of solve output folders (summary.csv)")
    report.add_argument("folders", nargs="+", type=_path)

    imp = sub.add_parser("import-eosp", help="ONERA benchmark file (.pb) -> jaxsat.instance.v1 (one-shot requests)")
    imp.add_argument("file", type=_path, help="an EOSP .pb file (format: docs/onera.md)")
    imp.add_argument("--out", type=_path, required=True, help="the instance file to write")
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
    sim.add_argument("schedule", type=_path)
    sim.add_argument("--instance", type=_path, required=True)
    sim.add_argument("--draws", type=int, default=10000)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--plot", type=_path, metavar="PNG", help="also write the histogram of realised profit")
    sim.add_argument("--out", type=_path, metavar="JSON", help="also write every number (per task too) as JSON")
    sim.add_argument("--tasks", type=int, default=20, metavar="N",
                     help="print the N tasks least likely to be seen among those observed (default 20; -1: all)")

    plot = sub.add_parser("plot", help="Gantt chart of a schedule (needs matplotlib)")
    plot.add_argument("schedule", type=_path)
    plot.add_argument("--instance", type=_path, required=True)
    plot.add_argument("--out", type=_path, required=True, metavar="PNG")
    plot.add_argument("--orbits", metavar="A:B", help="only orbits A..B-1 (Python slice, e.g. 0:16)")

    gen = sub.add_parser("generate", help="generate benchmark sets shaped like the paper's")
    gen.add_argument("--set", required=True, dest="set_name", help="orbits-tasks, e.g. 9-10 (see docs/instances.md)")
    gen.add_argument("--count", type=int, default=10)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--out", type=_path, required=True)
    return parser


# Every path a command writes, checked before it does any work (results/files.py): (attribute,
# flag, "file" / "figure" / "folder"); and the paths it reads, which no output may be.
OUTPUTS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "solve": (("out", "--out", "folder"),), "greedy": (("out", "--out", "folder"),),
    "experiment": (("out", "--out", "folder"),), "generate": (("out", "--out", "folder"),),
    "exact": (("out", "--out", "file"),), "import-eosp": (("out", "--out", "file"),),
    "simulate": (("out", "--out", "file"), ("plot", "--plot", "figure")), "plot": (("out", "--out", "figure"),),
    "replan": (("out", "--out", "folder"),), "day": (("out", "--out", "file"),),
}
INPUTS = {"solve": ("files", "config"), "greedy": ("files",), "experiment": ("config",), "exact": ("instance", "hint"),
          "import-eosp": ("file",), "simulate": ("schedule", "instance"), "plot": ("schedule", "instance"), "generate": (),
          "replan": ("instance", "schedule", "outcomes", "forecast", "config"), "day": ("instance", "plan", "config")}


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse a bad output path of this command (OUTPUTS) with one line, before any work: a folder
    or file in the way, a dangling symlink, an unwritable place, a name too long, a figure suffix
    we cannot write, an input file, or another output of the same command."""
    from .results.files import check_output_file, check_output_folder

    inputs: list[Path] = []
    for attr in INPUTS.get(args.command, ()):
        value = getattr(args, attr)
        inputs += value if isinstance(value, list) else [value] if value is not None else []
    for attr, flag, kind in OUTPUTS.get(args.command, ()):
        path = getattr(args, attr)
        if path is None:
            continue
        if kind == "folder":
            names = _generated_names(args) if args.command == "generate" else []
            check_output_folder(path, names, inputs, flag)
        elif kind == "figure":
            from .viz.figures import FIGURE_SUFFIXES

            check_output_file(path, flag, inputs, FIGURE_SUFFIXES)
        else:
            check_output_file(path, flag, inputs)
        inputs.append(path)  # two outputs of one command must differ too


def _generated_names(args: argparse.Namespace) -> list[str]:
    from .generate import SETS, set_file_names

    return set_file_names(args.set_name, args.count, args.seed) if args.set_name in SETS else []


def check_flags(args: argparse.Namespace) -> None:
    """The non-solve commands' numeric flags, by FLAG_RULES (solve's are checked by Settings)."""
    for key, rule in FLAG_RULES.get(args.command, {}).items():
        value = getattr(args, key)
        try:
            setattr(args, key, [rule.check(v) for v in value] if isinstance(value, list) else rule.check(value))
        except ValueError as e:
            raise FlagError(f"jaxsat {args.command}", flag_name(key), str(e)) from None


def main(argv: list[str] | None = None, on_interrupt: Callable[[int], None] | None = None) -> int:
    """Run one command; its exit code. `on_interrupt(code)`, if given, is called after the
    interrupted run's line is printed, while the interrupt's frames are still alive (`run`
    leaves the process there)."""
    args = build_parser().parse_args(argv)
    status = RunStatus()
    if args.command in ("solve", "replan", "day", "bench", "experiment") and not args.no_cache:
        from .compile_cache import enable_compilation_cache

        enable_compilation_cache()
    try:
        check_flags(args)
        check_outputs(args)
        code = COMMANDS[args.command](args, status)
        sys.stdout.flush()  # a full disk or a closed pipe is found here, not in the interpreter's exit
        return code
    except InputError as e:
        error_line(str(e))
        return EXIT_BAD_INPUT
    except Refused:
        return EXIT_REFUSED
    except PeerLost as e:
        error_line(str(e))
        return EXIT_PEER_LOST
    except KeyboardInterrupt:
        print(f"\njaxsat: interrupted; {status.note}", file=sys.stderr)
        if on_interrupt is not None:
            on_interrupt(EXIT_INTERRUPTED)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `jaxsat ... | head`: what was written stays written
        _drop_stdout()
        error_line(f"stdout: the reader closed the pipe; {status.note}")
        return EXIT_BAD_INPUT
    except OSError as e:  # printing to a full disk; file writes are OutputErrors already
        _drop_stdout()
        error_line(f"{e.filename or 'stdout'}: {e.strerror or e}; {status.note}")
        return EXIT_BAD_INPUT


def error_line(message: str) -> None:
    """`jaxsat: error: MESSAGE` on stderr as one line: control characters and lone surrogates in
    the message (a file name, a flag's value) are written as escapes."""
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in message)
    print(f"jaxsat: error: {text}", file=sys.stderr)


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush of a broken stdout does not
    print a second error."""
    try:
        sys.stdout.flush()
    except OSError:
        pass
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a file (tests capture it)
        pass


def require(module: str, command: str, extra: str) -> None:
    """An optional dependency, or one line saying how to install it."""
    try:
        __import__(module)
    except ImportError:
        raise FlagError(f"jaxsat {command}", module, f"needs {module}: pip install 'jaxsat[{extra}]'") from None


class Refused(Exception):
    """A schedule given as input that the checker rejects: its violations were printed; exit 1."""


def feasible(instance_path: Path, schedule_path: Path, value: bool = True) -> tuple[Any, dict, Any]:
    """(instance, schedule, report) of a schedule the checker accepts; Refused after printing why not.
    With `value=False` its expected value is not compared (a re-plan's is given outcomes, not p)."""
    from .check import check_schedule, load_schedule
    from .instance import load_instance

    inst, schedule = load_instance(instance_path), load_schedule(schedule_path)
    report = check_schedule(inst, schedule if value else {k: v for k, v in schedule.items() if k != "expected_value"})
    if report.feasible:
        return inst, schedule, report
    for line in report.violations:
        print(f"violation: {line}")
    print(f"{schedule_path}: INFEASIBLE ({len(report.violations)} violations): refusing to use it")
    raise Refused


def cmd_solve(args, status: RunStatus) -> int:
    from .parallel.processes import ProcessError, parse_group
    from .solve import SolveRequest, solve_files

    settings = Settings.resolve(args.config, vars(args))
    try:
        group = parse_group(args.coordinator, args.num_processes, args.process_id)
    except ProcessError as e:
        raise FlagError("jaxsat solve", e.flag, str(e)) from None
    return solve_files(SolveRequest(args.files, args.out, settings, args.config, args.force, args.quiet, args.max_memory,
                                    group, args.join_timeout), status)


def cmd_check(args, status: RunStatus) -> int:
    from .check import load_checked

    _, _, report = load_checked(args.instance, args.schedule)
    for line in report.violations:
        print(f"violation: {line}")
    verdict = "feasible" if report.feasible else f"INFEASIBLE ({len(report.violations)} violations)"
    print(f"{args.schedule}: {verdict}; {report.observations} observations; expected value {report.value:.6f}")
    return 0 if report.feasible else 1


def cmd_replan(args, status: RunStatus) -> int:
    from .replan import ReplanRequest, replan_file
    from .solve import start_devices

    inst, schedule, _ = feasible(args.instance, args.schedule, value=False)
    settings = Settings.resolve(args.config, vars(args), "replan")
    settings = settings.replace(devices=start_devices("replan", settings.devices))
    inputs = tuple(p for p in (args.instance, args.schedule, args.config) if p is not None)
    print("\n".join(replan_file(ReplanRequest(inst, schedule, args.now, args.out, settings, args.outcomes, args.forecast,
                                               args.orbit_period, args.repair, inputs))))
    return 0


def cmd_day(args, status: RunStatus) -> int:
    from .replan.day import DAY_SETTINGS, DayConfig, closed_loop, day_document, summary_lines
    from .results.files import write_json
    from .solve import start_devices

    inst, plan = _day_inputs(args)
    settings = Settings.resolve(args.config, vars(args), "day", base=DAY_SETTINGS)
    settings = settings.replace(devices=start_devices("day", settings.devices))
    config = DayConfig(args.days, tuple(args.every), args.lead_scale, args.error_floor, args.orbit_period, not args.fresh, settings.seed)
    note = None if args.quiet else (lambda line: print(f"jaxsat day: {line}", file=sys.stderr, flush=True))
    r = closed_loop(inst, settings, config, plan, note)
    print("\n".join(summary_lines(inst, r, args.days)))
    if args.out is not None:
        write_json(args.out, day_document(inst, r, settings, config, None if args.plan is None else str(args.plan)))
        print(f"wrote {args.out}")
    return 0


def _day_inputs(args) -> tuple[Any, list | None]:
    """`jaxsat day`'s instance, and the static plan's windows where --plan gives one (checked)."""
    from .instance import load_instance

    if args.plan is None:
        return load_instance(args.instance), None
    inst, schedule, _ = feasible(args.instance, args.plan, value=False)
    return inst, document_windows(schedule)


def cmd_bench(args, status: RunStatus) -> int:
    from .bench import bench_instances, format_table, run_bench
    from .core.search import SearchConfig
    from .solve import start_devices

    instances = bench_instances(args.files, args.set_name, args.instances)
    config = SearchConfig(variant=args.variant, c=args.c, simulations=args.simulations, batch_rollouts=args.batch_rollouts,
                          rollout_policy=args.rollout_policy)
    result = run_bench(instances, config, repeats=args.repeats, with_mctx=not args.no_mctx,
                       devices=start_devices("bench", args.devices))
    print(format_table(result))
    if args.json:
        print(json.dumps(result))
    return 0


def cmd_exact(args, status: RunStatus) -> int:
    require("ortools", "exact", "exact")
    from .bound.rows import start_bound
    from .instance import load_instance
    from .results.files import write_json

    inst = load_instance(args.instance)
    hint = document_windows(feasible(args.instance, args.hint)[1]) if args.hint else None
    lagrangian = start_bound(inst, hint, args.bound_iterations)
    r = _solve_exact(args, inst, hint, {"lagrangian_bound": lagrangian})
    write_json(args.out, r.document)
    print("\n".join(r.lines(inst.name, args.time_limit, lagrangian) + [f"checked schedule written to {args.out}"]))
    return 0


def _solve_exact(args, inst, hint, details: dict):
    from .baselines.exact import solve_exact

    try:
        return solve_exact(inst, time_limit=args.time_limit, seed=args.seed, workers=args.workers,
                           deterministic=args.deterministic, model_kind=args.model, hint=hint, details=details)
    except ValueError as e:  # --model sets on an orbit too dense to enumerate, flow on agile windows
        raise FlagError(str(args.instance), "--model", str(e)) from None


def cmd_experiment(args, status: RunStatus) -> int:
    require("ortools", "experiment", "exact")
    require("matplotlib", "experiment", "plot")
    from .experiments import load_experiment, load_sets, run_experiment
    from .solve import start_devices

    cfg = load_experiment(args.config, quick=args.quick)
    sets = load_sets(cfg)  # every instance file is validated before any cell runs
    cfg = {**cfg, "devices": start_devices("experiment", args.devices)}  # a layout: the same rows on any number
    status.note = f"{args.out / 'cells.csv'} holds every finished cell; re-run with --resume for the rest"
    failed = run_experiment(cfg, args.out, sets, resume=args.resume)
    if failed:
        print(f"jaxsat: {failed} cell(s) failed; see {args.out / 'errors.csv'}", file=sys.stderr)
    return 1 if failed else 0


def cmd_bound(args, status: RunStatus) -> int:
    from .bound import bound_rows
    from .bound.rows import COLUMNS
    from .instance import load_instance
    from .results import table
    from .solve import start_devices

    devices = start_devices("bound", args.devices)
    instances = [load_instance(f) for f in args.files]
    print(table(bound_rows(instances, args.schedules, args.iterations, args.grid_step, args.memory_labels, devices,
                           args.proof_sets, args.proof_effort), COLUMNS))
    return 0


def cmd_greedy(args, status: RunStatus) -> int:
    from .baselines.greedy import solve_greedy
    from .results import load_all, write_results

    instances = load_all(args.files, args.out, args.normalize, force=True)  # greedy rewrites its files
    write_results([solve_greedy(inst) for inst in instances], args.out, args.normalize, {"solver": "greedy"}, status)
    return 0


def cmd_report(args, status: RunStatus) -> int:
    from .results import summarize_folders, table

    rows = summarize_folders(args.folders)
    print(table(rows, columns=list(rows[0])))
    return 0


def cmd_simulate(args, status: RunStatus) -> int:
    if args.plot is not None:
        require("matplotlib", "simulate", "plot")
    inst, schedule, _ = feasible(args.instance, args.schedule)
    from .clouds import simulate, simulation_document, summary_lines
    from .results.files import write_json
    from .viz import plot_histogram  # (matplotlib itself is imported only when drawing)

    r = simulate(inst, schedule, args.draws, args.seed)
    print("\n".join(summary_lines(inst, args.schedule, r, args.tasks)))
    if args.out is not None:
        write_json(args.out, simulation_document(inst, args.schedule, r))
    if args.plot is not None:
        plot_histogram(r, args.plot, f"{inst.name}: realised profit over {r.draws} cloud draws")
    print("".join(f"wrote {path}\n" for path in (args.out, args.plot) if path is not None), end="")
    return 0


def cmd_plot(args, status: RunStatus) -> int:
    require("matplotlib", "plot", "plot")
    from .viz import plot_gantt

    inst, schedule, report = feasible(args.instance, args.schedule)
    plot_gantt(inst, schedule, report, args.out, orbit_range(args.orbits, inst.num_orbits))
    print(f"wrote {args.out}")
    return 0


def orbit_range(text: str | None, num_orbits: int) -> range | None:
    """--orbits A:B as a range of orbit indices (None: all)."""
    if text is None:
        return None
    try:
        a, b = (int(x) if x else None for x in text.split(":"))
    except ValueError:
        raise FlagError("jaxsat plot", "--orbits", f"expected A:B (e.g. 0:16), got {text!r}") from None
    orbits = range(num_orbits)[slice(a, b)]
    if not orbits:
        raise FlagError("jaxsat plot", "--orbits", f"{text!r} selects no orbit of {num_orbits}")
    return orbits


def cmd_import_eosp(args, status: RunStatus) -> int:
    from .io import AttitudeModel, Budgets, import_eosp

    budget_keys = ("memory_capacity", "memory_rate", "energy_capacity", "energy_rate")
    budgets = Budgets(**{k: getattr(args, k) for k in budget_keys if getattr(args, k) is not None})
    attitude = AttitudeModel(**{field: getattr(args, key) for field, key in (
        ("slew_rate_deg_s", "slew_rate"), ("settle_s", "settle"), ("energy_per_degree", "slew_energy"),
        ("altitude_km", "altitude")) if getattr(args, key) is not None})
    report = import_eosp(args.file, args.out, args.name, profit_option(args.profit), args.period, attitude, budgets,
                         args.keep_zero_score)
    print("\n".join(report.lines() + [f"wrote {args.out}"]))
    return 0


def profit_option(text: str) -> float | str:
    """--profit: a number > 0, or 'duration'."""
    if text == "duration":
        return text
    try:
        return Rule(float, positive=True).check(float(text))
    except ValueError:
        raise FlagError("jaxsat import-eosp", "--profit", f"a number > 0 or 'duration', got {text!r}") from None


def cmd_generate(args, status: RunStatus) -> int:
    from .generate import require_known_set, write_set

    require_known_set(args.set_name)
    write_set(args.set_name, args.count, args.seed, args.out)
    print(f"wrote {args.count} instances of set {args.set_name} (seed {args.seed}) to {args.out}/")
    return 0


COMMANDS = {"solve": cmd_solve, "check": cmd_check, "generate": cmd_generate, "bench": cmd_bench, "report": cmd_report,
            "exact": cmd_exact, "bound": cmd_bound, "greedy": cmd_greedy, "experiment": cmd_experiment, "import-eosp": cmd_import_eosp,
            "simulate": cmd_simulate, "plot": cmd_plot, "replan": cmd_replan, "day": cmd_day}


def run() -> None:
    """The `jaxsat` program: `main`, then exit. An interrupted run leaves at once (`os._exit`, once
    its line is printed and the streams flushed, from inside `main`'s handler): its temporary
    files were removed while the interrupt unwound, and neither the interpreter's teardown nor
    even the release of the interrupted frames may run while XLA still traces, compiles or
    computes on its own threads (the bound's background compile, a dispatched search step):
    releasing them crashed the exit with SIGSEGV instead of 130, in 3 of 13 runs beside a CPU
    load, with the background compile tracing (tests/test_bad_input.py; 0 of 37 since). Ctrl-C is
    never dropped (interrupt.py)."""
    interrupt.install()
    sys.exit(main(on_interrupt=_leave_now))


def _leave_now(code: int) -> None:
    """Flush what was printed and end the process with `code`, running nothing else."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "build_parser", "main", "run"]


if __name__ == "__main__":
    run()
