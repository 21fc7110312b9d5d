"""The typed settings (jaxsat/settings.py): one set of defaults, one validation, read from TOML and
flags alike, and the same rules behind the CLI's choices and the experiment's MCTS entries."""

from pathlib import Path

import pytest
from jaxsat.cli import build_parser
from jaxsat.core.rollout import POLICIES
from jaxsat.core.variants import VARIANTS
from jaxsat.errors import ConfigError, FlagError, InputError
from jaxsat.settings import DEFAULTS, IMPROVERS, RULES, WARM_STARTS, Settings

ROOT = Path(__file__).parent.parent


def test_shipped_default_config_equals_the_built_in_defaults():
    assert Settings.from_file(ROOT / "configs" / "default.toml") == Settings()
    from jaxsat.replan.day import DAY_SETTINGS

    assert Settings.from_file(ROOT / "configs" / "replan.toml") == DAY_SETTINGS  # jaxsat day's defaults, written out
    assert Settings().as_dict() == DEFAULTS and set(DEFAULTS) == set(RULES)


def test_precedence_defaults_file_flags(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[solve]\nvariant = "avg"\nc = 1\nseed = 4\n')
    s = Settings.resolve(cfg, {"c": 5.0, "seed": None, "quiet": True})  # None: flag not given; unknown names ignored
    assert (s.variant, s.c, s.seed, s.simulations) == ("avg", 5.0, 4, Settings().simulations)
    assert isinstance(s.c, float)  # an int in TOML is stored as a float, as the flag gives it


def test_a_boolean_setting_on_by_default_can_be_turned_off_by_a_flag(tmp_path):
    """Every boolean setting has --name and --no-name; neither given leaves the file's value (or
    the default) in place: recreate_every_orbit is on by default, off with its --no- flag."""
    parse = build_parser().parse_args
    off, on, unset = (parse(["solve", "f.json", *flags]) for flags in (["--no-recreate-every-orbit"], ["--recreate-every-orbit"], []))
    assert (off.recreate_every_orbit, on.recreate_every_orbit, unset.recreate_every_orbit) == (False, True, None)
    assert Settings().recreate_every_orbit
    assert not Settings.resolve(None, {"recreate_every_orbit": off.recreate_every_orbit}).recreate_every_orbit
    cfg = tmp_path / "c.toml"
    cfg.write_text("[solve]\nrecreate_every_orbit = false\n")
    assert not Settings.resolve(cfg, {"recreate_every_orbit": unset.recreate_every_orbit}).recreate_every_orbit
    assert Settings.resolve(cfg, {"recreate_every_orbit": on.recreate_every_orbit}).recreate_every_orbit


@pytest.mark.parametrize("key, value, needle", [
    ("variant", "best", "must be one of avg, max, rollout"),
    ("c", -1.0, "must be >= 0"),
    ("c", float("nan"), "finite"),
    ("simulations", 0, "must be >= 1"),
    ("simulations", 2.5, "expected int"),
    ("time_limit", 0.0, "> 0"),
    ("seed", 2**32, r"0\.\.2\^32-1"),
    ("normalize", 1, "expected bool"),
])
def test_one_rule_per_setting_whatever_the_source(tmp_path, key, value, needle):
    with pytest.raises(FlagError, match=needle) as flag:
        Settings.resolve(None, {key: value})
    assert flag.value.file == "jaxsat solve" and flag.value.path == "--" + key.replace("_", "-")
    if value == value:  # TOML has no NaN literal worth testing here
        cfg = tmp_path / "c.toml"
        cfg.write_text(f"[solve]\n{key} = {_toml(value)}\n")
        with pytest.raises(ConfigError, match=needle) as conf:
            Settings.from_file(cfg)
        assert conf.value.file == str(cfg) and conf.value.path == f"solve.{key}"
    with pytest.raises(InputError, match=needle):
        Settings(**{key: value})


def _toml(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    return f'"{value}"' if isinstance(value, str) else repr(value)


def test_unknown_keys_are_refused(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[solve]\nsimulation = 3\n")
    with pytest.raises(ConfigError, match="solve.simulation: unknown key"):
        Settings.from_file(cfg)
    cfg.write_text("[search]\n")
    with pytest.raises(ConfigError, match="only \\[solve\\] is read"):
        Settings.from_file(cfg)


def test_cli_choices_come_from_the_same_constants():
    solve = build_parser()._subparsers._group_actions[0].choices["solve"]
    by_dest = {a.dest: a for a in solve._actions}
    assert tuple(by_dest["variant"].choices) == tuple(VARIANTS)
    assert tuple(by_dest["rollout_policy"].choices) == POLICIES
    assert tuple(by_dest["warm_start"].choices) == WARM_STARTS and tuple(by_dest["improve"].choices) == IMPROVERS
    assert set(RULES) <= set(by_dest)  # every setting has its flag


def test_experiment_entries_use_the_solve_rules(tmp_path):
    from jaxsat.experiments import load_experiment

    text = (ROOT / "configs" / "experiments" / "paper.toml").read_text()
    bad = tmp_path / "e.toml"
    bad.write_text(text.replace("batch_rollouts = 512", "batch_rollouts = 0", 1))
    with pytest.raises(ConfigError, match="experiment.batch_rollouts: must be >= 1"):
        load_experiment(bad)


def test_search_config_is_the_algorithm_part():
    s = Settings(variant="avg", c=2.0, simulations=7, batch_rollouts=3, rollout_policy="uniform", commit_every=2)
    cfg = s.search_config()
    assert (cfg.variant, cfg.c, cfg.simulations, cfg.batch_rollouts, cfg.rollout_policy, cfg.commit_every) == (
        "avg", 2.0, 7, 3, "uniform", 2)
    imp = s.replace(improve_simulations=5, improve_batch_rollouts=9).improve_config()
    assert (imp.simulations, imp.batch_rollouts, imp.commit_every, imp.variant) == (5, 9, 0, "avg")
