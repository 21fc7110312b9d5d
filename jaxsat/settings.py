"""The settings of a solve: one frozen dataclass with the defaults, the TOML reader, the flags and
the validation, so each is written once.

Precedence: the defaults below < `--config FILE` (its `[solve]` table, see `configs/`) < flags. A
bad value names its source: the file and the dotted key, or the flag. The stored keys
(`Settings.as_dict`) are exactly the schedule file's `solver.config`, which is also what a re-run
compares before reusing a schedule. The choices the CLI offers come from the same constants.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from .core.recreate import COMPLETIONS, EVERY_WINDOW, LONG_EVERY, LONG_SPAN
from .core.rollout import POLICIES
from .core.search import SearchConfig
from .core.variants import VARIANTS
from .errors import ConfigError, FlagError, InputError

WARM_STARTS = ("greedy", "none")
IMPROVERS = ("recreate", "orbits", "none")
SEED_LIMIT = 2**32
INT_MAX = 2**31 - 1  # the largest count a setting may hold


@dataclass(frozen=True)
class Rule:
    """What one setting accepts."""

    kind: type | tuple[type, ...]  # int, float (an int is accepted and stored as float), str, bool
    choices: tuple[str, ...] = ()
    minimum: float | None = None  # inclusive
    maximum: float | None = None  # inclusive
    positive: bool = False  # > 0 (and finite)
    nullable: bool = False  # None allowed (e.g. no time limit)
    limit: float | None = None  # exclusive upper bound
    limit_text: str = ""  # how the largest allowed value is written in messages
    help: str = ""

    def check(self, value: Any) -> Any:
        """The value as stored; raises ValueError with the reason."""
        if value is None and self.nullable:
            return None
        numeric = self.kind is float
        want = (int, float) if numeric else self.kind
        if isinstance(value, bool) and self.kind is not bool or not isinstance(value, want):
            name = "a number" if numeric else getattr(self.kind, "__name__", "a value")
            raise ValueError(f"expected {name}, got {value!r}")
        if self.choices and value not in self.choices:
            raise ValueError(f"must be one of {', '.join(self.choices)}, got {value!r}")
        if numeric and not math.isfinite(value):
            raise ValueError(f"must be a finite number, got {value}")
        if self.positive and not value > 0:
            raise ValueError(f"must be a finite number > 0, got {value}")
        if self.limit is not None and not (self.minimum or 0) <= value < self.limit:
            what = "a number" if numeric else "an integer"
            raise ValueError(f"must be {what} in {self.minimum or 0:g}..{self.limit_text}, got {value}")
        if self.maximum is not None and value > self.maximum:
            raise ValueError(f"must be <= {self.maximum:g}, got {value}")
        if self.kind is int and self.limit is None and value > INT_MAX:  # counts reach compiled code as int32
            raise ValueError(f"must be <= 2^31-1, got {value}")
        if self.minimum is not None and value < self.minimum:
            raise ValueError(f"must be >= {self.minimum:g}, got {value}")
        return float(value) if numeric else value


def _setting(default, rule: Rule):
    return dataclasses.field(default=default, metadata={"rule": rule})


@dataclass(frozen=True)
class Settings:
    """Everything `jaxsat solve` needs besides the files. Values are validated on construction."""

    variant: str = _setting("max", Rule(str, tuple(VARIANTS), help="rollout: best random rollout, no tree"))
    c: float = _setting(10.0, Rule(float, minimum=0, help="UCT exploration coefficient"))
    simulations: int = _setting(256, Rule(int, minimum=1, help="tree expansions per instance"))
    batch_rollouts: int = _setting(512, Rule(int, minimum=1, help="rollouts per expansion"))
    rollout_policy: str = _setting("density", Rule(str, POLICIES, help="uniform: the paper's; density (default): see jaxsat/core/rollout.py"))
    commit_every: int = _setting(0, Rule(int, minimum=0, help="progressive commitment: re-root the main tree after this many simulations (0: one tree)"))
    warm_start: str = _setting("greedy", Rule(str, WARM_STARTS, help="greedy (default): the greedy schedule is a candidate and may start the ascent"))
    improve: str = _setting("recreate", Rule(str, IMPROVERS, help=(
        "recreate (default): batched ruin and recreate in JAX after the search (jaxsat/core/recreate.py); "
        "orbits: the NumPy orbit-by-orbit ascent (configs/ascent.toml); none")))
    search_share: float = _setting(0.1, Rule(float, minimum=0, maximum=1, help=(
        "share of --time-limit the main tree search gets when an improvement pass follows (0: one simulation, "
        "so the greedy schedule starts the pass)")))
    recreate_lanes: int = _setting(0, Rule(int, minimum=0, help=(
        "candidate moves per chain and step in the recreate pass (one batch); 0, the default: 256 on instances of "
        "15 orbits or more, 128 below")))
    recreate_chains: int = _setting(2, Rule(int, minimum=1, help=(
        "independent recreate chains per instance (the best is kept); with several devices and one instance, "
        "chains keep every device busy without a collective per step")))
    recreate_steps: int = _setting(2000, Rule(int, minimum=0, help="recreate steps per instance without --time-limit (with it: the most)"))
    recreate_completion: str = _setting("random", Rule(str, COMPLETIONS, help=(
        "random (default): each gap refilled by a randomised density completion; greedy: its deterministic counterpart")))
    recreate_orbits: int = _setting(1, Rule(int, minimum=1, maximum=2, help=(
        "orbits each recreate move rebuilds: 1, or 2 (the second sees the first's new observations, so a task can "
        "move between orbits in one move)")))
    recreate_every_orbit: bool = _setting(True, Rule(bool, help=(
        "recreate pass: where lanes improve several orbits in one step, apply the best move of each at once "
        "(kept when the combination, re-valued, beats the best single move); the default, "
        "--no-recreate-every-orbit: one move per step")))
    recreate_orbit_walk: bool = _setting(True, Rule(bool, help=(
        "recreate pass, with --recreate-every-orbit: every orbit takes its own step of the walk in one step (its best "
        "improving lane, else a random lane within 1/M of the tolerance), all applied together while the re-valued "
        "schedule stays within the tolerance of the best (the default); --no-recreate-orbit-walk: only improving "
        "orbits combine and the walk moves one lane")))
    recreate_reach: int = _setting(0, Rule(int, minimum=0, maximum=EVERY_WINDOW, help=(
        "recreate pass: candidate windows per gap, the ones that can open first after it (fewer: cheaper "
        "lanes, shorter ruins; at least the orbit's windows: every window; 0, the default: 1.25 times the most "
        "windows an orbit has open at once, in steps of 32, where that is at most a quarter of the widest orbit, else "
        "every window)")))
    recreate_span: int = _setting(LONG_SPAN, Rule(int, minimum=0, help=(
        "recreate pass: the most observations a long move ruins (half the moves ruin at most 3, half at most "
        "this; 0: any slice of the orbit)")))
    recreate_long_every: int = _setting(LONG_EVERY, Rule(int, minimum=0, help=(
        "recreate pass: on every N-th step the long moves may ruin any slice, whatever --recreate-span says "
        "(0: never)")))
    recreate_pair_every: int = _setting(0, Rule(int, minimum=0, help=(
        "recreate pass: every N-th step rebuilds two orbits per move, one move applied, so a task can change "
        "orbits where each orbit's half alone loses (0: never; with --recreate-orbits 2 every step does)")))
    recreate_tolerance: float = _setting(0.01, Rule(float, minimum=0, limit=1, limit_text="1 (exclusive)", help=(
        "the recreate pass may walk to schedules within this share of its best value to leave a local optimum "
        "(times sqrt(16 / M) on an instance of M > 16 orbits, 16 / M with --no-recreate-orbit-walk: a move rebuilds one orbit); "
        "the share cools linearly to 0 over the pass")))
    # 1: each one-orbit search is the best of its improve_batch_rollouts rollouts. Measured better
    # than 512 on all six shapes tried at 10 s per instance (docs/RESULTS.md, ablation): cheap
    # responses leave the ascent more sweeps and restarts.
    bound_iterations: int = _setting(300, Rule(int, minimum=0, help=(
        "price iterations of the Lagrangian upper bound written with every schedule (its gap 1 - value / bound); "
        "0: no bound. With --time-limit the bound gets 10 %% of it and runs on while that lasts (up to 10 times "
        "these steps), and an agile batch's knapsack warm-up (up to 200 steps) comes on top")))
    proof_sets: int = _setting(150_000, Rule(int, minimum=0, help=(
        "prove small instances first: where every orbit's window sets number at most this many in all, CP-SAT "
        "solves the instance exactly after the warm start; a proven optimum is the schedule and its bound, and "
        "the search is skipped (0: never). With --time-limit the proofs get at most 30 %% of it, what they leave "
        "going to the search")))
    proof_effort: float = _setting(2.0, Rule(float, positive=True, help=(
        "CP-SAT's deterministic seconds per proof without --time-limit (reproducible on any machine)")))
    improve_simulations: int = _setting(1, Rule(int, minimum=1, help="simulations of each one-orbit search in the ascent (its tree capacity)"))
    improve_batch_rollouts: int = _setting(128, Rule(int, minimum=1, help="rollouts per expansion in the one-orbit searches"))
    improve_sweeps: int = _setting(8, Rule(int, minimum=0, help="most ascent sweeps without --time-limit (with it: until the time is spent)"))
    time_limit: float | None = _setting(None, Rule(float, positive=True, nullable=True, help=(
        "search time for the whole call (all files, all stages; compile excluded): the search runs in chunks "
        "and the best checked schedule so far is kept; --simulations is then the main tree's capacity")))
    gap_limit: float | None = _setting(None, Rule(float, positive=True, nullable=True, maximum=100.0, help=(
        "percent: stop improving once every instance's value is within this gap of its upper bound "
        "(the bound is then computed first, from greedy's schedule; needs --bound-iterations > 0)")))
    devices: int | None = _setting(None, Rule(int, minimum=1, nullable=True, help=(
        "XLA devices (default: one host device per CPU core, or every local GPU); the same seed gives the same "
        "schedules on any number")))
    seed: int = _setting(0, Rule(int, minimum=0, limit=SEED_LIMIT, limit_text="2^32-1",
                                 help="random seed: the same seed and inputs give the same schedules"))
    normalize: bool = _setting(False, Rule(bool, help="report value / total profit"))

    def __post_init__(self):
        for f in fields(self):
            try:
                object.__setattr__(self, f.name, f.metadata["rule"].check(getattr(self, f.name)))
            except ValueError as e:
                raise InputError("settings", f.name, str(e)) from None
        if self.gap_limit is not None and self.bound_iterations == 0:
            raise InputError("settings", "gap_limit", "needs a bound: bound_iterations must be > 0")

    # -- building ------------------------------------------------------------------------------

    @classmethod
    def from_values(cls, values: Mapping[str, Any], error: Callable[[str, str], InputError], base: Settings | None = None) -> Settings:
        """`base` (default: the defaults) with `values` applied; `error(key, message)` builds the
        exception for an unknown key or a bad value."""
        out = {}
        for key, value in values.items():
            if key not in RULES:
                raise error(key, f"unknown key (allowed: {', '.join(RULES)})")
            try:
                out[key] = RULES[key].check(value)
            except ValueError as e:
                raise error(key, str(e)) from None
        try:
            return dataclasses.replace(base or cls(), **out)
        except InputError as e:  # a rule between settings (__post_init__): named where it came from
            raise error(e.path, e.message) from None

    @classmethod
    def from_file(cls, path: str | Path, base: Settings | None = None) -> Settings:
        """The `[solve]` table of a TOML file over `base`; a bad file names the file and the key."""
        file = str(path)
        data = read_toml(path)
        unknown = set(data) - {"solve"}
        if unknown:
            raise ConfigError(file, sorted(unknown)[0], "unknown table (only [solve] is read)")
        table = data.get("solve", {})
        if not isinstance(table, dict):
            raise ConfigError(file, "solve", "must be a table")
        return cls.from_values(table, lambda key, msg: ConfigError(file, f"solve.{key}", msg), base)

    @classmethod
    def resolve(cls, config_file: Path | None, flags: Mapping[str, Any], command: str = "solve",
                base: Settings | None = None) -> Settings:
        """Defaults (or `base`) < `config_file` < `flags` (those not None), each validated where it
        came from."""
        settings = cls.from_file(config_file, base) if config_file is not None else (base or cls())
        given = {key: value for key, value in flags.items() if key in RULES and value is not None}
        return cls.from_values(given, lambda key, msg: FlagError(f"jaxsat {command}", flag_name(key), msg), settings)

    def replace(self, **changes) -> Settings:
        return dataclasses.replace(self, **changes)

    # -- reading -------------------------------------------------------------------------------

    def as_dict(self) -> dict:
        """The stored keys: the schedule's `solver.config`."""
        return dataclasses.asdict(self)

    def search_config(self) -> SearchConfig:
        """The main search's algorithm."""
        return SearchConfig(variant=self.variant, c=self.c, simulations=self.simulations, batch_rollouts=self.batch_rollouts,
                            rollout_policy=self.rollout_policy, commit_every=self.commit_every)

    def improve_config(self) -> SearchConfig:
        """The orbit ascent's one-orbit search: the main algorithm at the ascent's budgets, one tree."""
        return dataclasses.replace(self.search_config(), simulations=self.improve_simulations,
                                   batch_rollouts=self.improve_batch_rollouts, commit_every=0)


RULES: dict[str, Rule] = {f.name: f.metadata["rule"] for f in fields(Settings)}
DEFAULTS: dict[str, Any] = Settings().as_dict()
# Settings that never change a written value: a re-run may reuse a schedule made with others.
LAYOUT_ONLY = ("devices",)


def flag_name(key: str) -> str:
    return "--" + key.replace("_", "-")


def check_value(key: str, value: Any, error: Callable[[str], InputError]) -> Any:
    """One value checked by the rule of setting `key` (for other files that hold these keys, e.g.
    an experiment's MCTS entries); `error(message)` builds the exception."""
    try:
        return RULES[key].check(value)
    except ValueError as e:
        raise error(str(e)) from None


def read_toml(path: str | Path) -> dict:
    """A TOML file's contents; an unreadable or malformed file is a ConfigError naming it."""
    try:
        return tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise ConfigError(str(path), "$", f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise ConfigError(str(path), "$", "not UTF-8 text") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(path), "$", f"not valid TOML: {e}") from None
    except RecursionError:
        raise ConfigError(str(path), "$", "nested too deeply to be a settings file") from None
