"""Solver settings from TOML files (`configs/*.toml`, read with the standard library's tomllib).

Precedence: built-in defaults < `--config FILE` < command-line flags. A bad file is reported with
the file and the dotted key, like instance errors.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .instance import InstanceError
from .rollout import POLICIES
from .search import VARIANTS, SearchConfig

DEFAULTS: dict = {
    "variant": "max",
    "c": 10.0,
    "simulations": 256,
    "batch_rollouts": 512,
    "rollout_policy": "density",
    "commit_every": 0,
    "warm_start": "greedy",
    "improve": "orbits",
    # 1: each one-orbit search is the best of its improve_batch_rollouts rollouts. Measured better
    # than 512 on all six shapes tried at 10 s per instance (docs/RESULTS.md, ablation): cheap
    # responses leave the ascent more sweeps and restarts.
    "improve_simulations": 1,
    "improve_batch_rollouts": 128,
    "improve_sweeps": 8,
    "time_limit": None,
    "devices": None,  # XLA devices: None = one host device per CPU core (jaxsat/parallel/devices.py)
    "seed": 0,
    "normalize": False,
}

WARM_STARTS = ("greedy", "none")
IMPROVERS = ("orbits", "none")

_TYPES = {
    "variant": str,
    "c": (int, float),
    "simulations": int,
    "batch_rollouts": int,
    "rollout_policy": str,
    "commit_every": int,
    "warm_start": str,
    "improve": str,
    "improve_simulations": int,
    "improve_batch_rollouts": int,
    "improve_sweeps": int,
    "time_limit": (int, float),
    "devices": int,
    "seed": int,
    "normalize": bool,
}

_CHOICES = {"variant": VARIANTS, "rollout_policy": POLICIES, "warm_start": WARM_STARTS, "improve": IMPROVERS}
_AT_LEAST_ONE = ("simulations", "batch_rollouts", "improve_simulations", "improve_batch_rollouts", "devices")


class ConfigError(InstanceError):
    """A bad config file (same shape as an instance error: file, key, message)."""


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


def load_config(path: str | Path) -> dict:
    """The `[solve]` table of a config file, validated; keys are those of DEFAULTS."""
    file = str(path)
    data = read_toml(path)
    unknown = set(data) - {"solve"}
    if unknown:
        raise ConfigError(file, sorted(unknown)[0], "unknown table (only [solve] is read)")
    table = data.get("solve", {})
    out = {}
    for key, value in table.items():
        if key not in _TYPES:
            raise ConfigError(file, f"solve.{key}", f"unknown key (allowed: {', '.join(_TYPES)})")
        out[key] = validate_setting(key, value, lambda msg, k=key: ConfigError(file, f"solve.{k}", msg))
    return out


def validate_setting(key: str, value, error):
    """Check one setting's type and range; `error(msg)` builds the exception to raise."""
    want = _TYPES[key]
    if isinstance(value, bool) and want is not bool or not isinstance(value, want):
        raise error(f"expected {want.__name__ if isinstance(want, type) else 'a number'}, got {value!r}")
    if key in _CHOICES and value not in _CHOICES[key]:
        raise error(f"must be one of {', '.join(_CHOICES[key])}, got {value!r}")
    if key in _AT_LEAST_ONE and value < 1:
        raise error(f"must be >= 1, got {value}")
    if key in ("commit_every", "improve_sweeps") and value < 0:
        raise error(f"must be >= 0, got {value}")
    if key == "c" and not 0 <= value < float("inf"):
        raise error(f"must be a finite number >= 0, got {value}")
    if key == "time_limit" and not 0 < value < float("inf"):
        raise error(f"must be a finite number of seconds > 0, got {value}")
    if key == "seed" and not 0 <= value < 2**32:
        raise error(f"must be an integer in 0..2^32-1, got {value}")
    return float(value) if key in ("c", "time_limit") else value


def search_config(settings: dict):
    """The main search's `SearchConfig` from resolved settings."""
    return SearchConfig(
        variant=settings["variant"],
        c=settings["c"],
        simulations=settings["simulations"],
        batch_rollouts=settings["batch_rollouts"],
        rollout_policy=settings["rollout_policy"],
        commit_every=settings["commit_every"],
    )
