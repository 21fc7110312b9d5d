"""An experiment config (configs/experiments/*.toml): its schema, validation and the sets it names.

Sections: [experiment] (seeds, B, where the sets are), [exploration] (Table 2), [budgets]
(Tables 3-4), [comparison] (Tables 5-6, Figures 4-5) and [quick] (overrides for `--quick`). A bad
file names the file and the dotted key. The values an MCTS entry shares with `jaxsat solve`
(variant, c, simulations, rollout policy) are checked by the same rules (settings.py).
"""

from __future__ import annotations

import copy
from pathlib import Path

from ..errors import ConfigError
from ..generate import SETS, generate_instance
from ..instance import Instance, load_instance
from ..settings import check_value, read_toml

SECTIONS = ("experiment", "exploration", "budgets", "comparison", "quick")

# Every key a config may hold, with its type and default (None: required).
_SCHEMA: dict[str, dict[str, tuple[type | tuple, object]]] = {
    "experiment": {
        "seeds": (list, [0, 1, 2]),
        "batch_rollouts": (int, 512),
        "data": (str, "data/sets"),
        "instances": (int, 10),
        "generated_instances": (int, 2),
        "generated_seed": (int, 0),
    },
    "exploration": {
        "sets": (list, None),
        "variants": (list, ["avg", "max"]),
        "c": (list, [1.5, 5.0, 10.0]),
        "simulations": (int, 64),
        "rollout_policy": (str, "uniform"),
    },
    "budgets": {
        "sets": (list, None),
        "nine_orbit_sets": (list, None),
        "variants": (list, ["avg", "max"]),
        "c": ((int, float), 10.0),
        "simulations": (list, [16, 64, 256]),
        "simulations_by_set": (dict, {}),
        "rollout_policy": (str, "uniform"),
    },
    "comparison": {
        "sets": (list, None),
        "mcts": (list, None),
        "simulations_by_set": (dict, {}),
        "rollout_only": (bool, True),
        "greedy": (bool, True),
        "cpsat_workers": (int, 1),
        "cpsat_min_seconds": ((int, float), 0.1),
        "optimum_sets": (list, []),
        "optimum_time_limit": ((int, float), 30.0),
        "figure4_sets": (list, []),
        "figure5_sets": (list, []),
    },
}
_MCTS_KEYS = ("name", "variant", "c", "simulations", "rollout_policy")


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def load_experiment(path: Path, quick: bool = False) -> dict:
    """The validated config (defaults filled in; `[quick]` merged when `quick`)."""
    file = str(path)
    raw = read_toml(path)
    for section in raw:
        if section not in SECTIONS:
            raise ConfigError(file, section, f"unknown table (allowed: {', '.join(SECTIONS)})")
    quick_over = raw.pop("quick", {})
    if quick:
        for section in quick_over:
            if section not in _SCHEMA:
                raise ConfigError(file, f"quick.{section}", f"unknown table (allowed: {', '.join(_SCHEMA)})")
        raw = _merge(raw, quick_over)
    cfg = {}
    for section, schema in _SCHEMA.items():
        table = raw.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(file, section, "must be a table")
        for key in table:
            if key not in schema:
                raise ConfigError(file, f"{section}.{key}", f"unknown key (allowed: {', '.join(schema)})")
        cfg[section] = {}
        for key, (want, default) in schema.items():
            if key not in table:
                if default is None:
                    raise ConfigError(file, f"{section}.{key}", "missing")
                cfg[section][key] = copy.deepcopy(default)
                continue
            value = table[key]
            if isinstance(value, bool) and want is not bool or not isinstance(value, want):
                raise ConfigError(file, f"{section}.{key}", f"expected {getattr(want, '__name__', 'a number')}, got {value!r}")
            cfg[section][key] = value
    _validate(cfg, file)
    cfg["experiment"]["data"] = str((Path(path).parent / cfg["experiment"]["data"]).resolve())
    cfg["config_file"] = file
    cfg["quick"] = quick
    return cfg


TREE_VARIANTS = ("avg", "max")  # the experiment's MCTS cells; rollout-only is its own column


def _validate(cfg: dict, file: str) -> None:
    def fail(key, msg):
        raise ConfigError(file, key, msg)

    def setting(key, name, value):
        """A value shared with `jaxsat solve`, checked by the solve setting's rule."""
        return check_value(name, value, lambda msg: ConfigError(file, key, msg))

    def tree_variant(key, value):
        if value not in TREE_VARIANTS:
            fail(key, f"must be 'avg' or 'max', got {value!r}")

    def positive_ints(key, values):
        if not values:
            fail(key, f"must be a non-empty list of integers >= 1, got {values!r}")
        for v in values:
            setting(key, "simulations", v)

    ex = cfg["experiment"]
    if not ex["seeds"]:
        fail("experiment.seeds", "must be a non-empty list of integers")
    for s in ex["seeds"]:
        setting("experiment.seeds", "seed", s)
    setting("experiment.batch_rollouts", "batch_rollouts", ex["batch_rollouts"])
    for key in ("instances", "generated_instances"):
        if ex[key] < 1:
            fail(f"experiment.{key}", f"must be >= 1, got {ex[key]}")
    for section in ("exploration", "budgets"):
        for v in cfg[section]["variants"]:
            tree_variant(f"{section}.variants", v)
        setting(f"{section}.rollout_policy", "rollout_policy", cfg[section]["rollout_policy"])
    for c in cfg["exploration"]["c"]:
        setting("exploration.c", "c", c)
    setting("exploration.simulations", "simulations", cfg["exploration"]["simulations"])
    setting("budgets.c", "c", cfg["budgets"]["c"])
    positive_ints("budgets.simulations", cfg["budgets"]["simulations"])
    for section in ("budgets", "comparison"):
        for name, sims in cfg[section]["simulations_by_set"].items():
            if section == "budgets":
                positive_ints(f"budgets.simulations_by_set.{name}", sims)
                if len(sims) != len(cfg["budgets"]["simulations"]):
                    fail(f"budgets.simulations_by_set.{name}", "needs as many budgets as budgets.simulations")
            else:
                setting(f"comparison.simulations_by_set.{name}", "simulations", sims)
    if not set(cfg["budgets"]["nine_orbit_sets"]) <= set(cfg["budgets"]["sets"]):
        fail("budgets.nine_orbit_sets", "must be a subset of budgets.sets")
    comp = cfg["comparison"]
    if not comp["mcts"]:
        fail("comparison.mcts", "needs at least one MCTS configuration")
    names = set()
    for n, entry in enumerate(comp["mcts"]):
        key = f"comparison.mcts[{n}]"
        if not isinstance(entry, dict):
            fail(key, "must be a table {name, variant, c, simulations, rollout_policy}")
        for k in entry:
            if k not in _MCTS_KEYS:
                fail(f"{key}.{k}", f"unknown key (allowed: {', '.join(_MCTS_KEYS)})")
        for k in _MCTS_KEYS:
            if k not in entry:
                fail(f"{key}.{k}", "missing")
        if not isinstance(entry["name"], str):
            fail(f"{key}.name", f"expected str, got {entry['name']!r}")
        tree_variant(f"{key}.variant", entry["variant"])
        for k in ("c", "simulations", "rollout_policy"):
            setting(f"{key}.{k}", k, entry[k])
        if entry["name"] in names:
            fail(f"{key}.name", f"duplicate name {entry['name']!r}")
        names.add(entry["name"])
    for key in ("optimum_sets", "figure4_sets", "figure5_sets"):
        if not set(comp[key]) <= set(comp["sets"]):
            fail(f"comparison.{key}", "must be a subset of comparison.sets")
    if comp["cpsat_workers"] < 1 or comp["optimum_time_limit"] <= 0 or comp["cpsat_min_seconds"] <= 0:
        fail("comparison", "cpsat_workers >= 1, optimum_time_limit > 0 and cpsat_min_seconds > 0 are required")


def load_sets(cfg: dict) -> dict[str, list[Instance]]:
    """Every set the config names: the first `instances` files of DATA/NAME/ if that folder exists,
    else `generated_instances` instances generated in memory (a set shape of docs/instances.md)."""

    ex = cfg["experiment"]
    names: list[str] = []
    for key in (("exploration", "sets"), ("budgets", "sets"), ("comparison", "sets")):
        names += [n for n in cfg[key[0]][key[1]] if n not in names]
    if not Path(ex["data"]).is_dir():  # a typo here must not silently turn into generated instances
        raise ConfigError(cfg["config_file"], "experiment.data", f"folder {ex['data']} does not exist")
    sets = {}
    for name in names:
        folder = Path(ex["data"]) / name
        if folder.is_dir():
            files = sorted(folder.glob("*.json"))[: ex["instances"]]
            if not files:
                raise ConfigError(str(folder), "experiment.data", f"set {name!r}: no .json instance files")
            sets[name] = [load_instance(f) for f in files]
        elif name in SETS:
            sets[name] = [generate_instance(name, i, ex["generated_seed"]) for i in range(ex["generated_instances"])]
        else:
            raise ConfigError(cfg["config_file"], "sets", f"{name!r} is neither a folder in {ex['data']} nor a known set shape")
    return sets
