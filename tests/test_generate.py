"""The generator: deterministic by seed, valid files, the documented structure (docs/instances.md)."""

import json

import numpy as np
import pytest
from jaxsat.cli import main
from jaxsat.generate import SETS, generate_instance
from jaxsat.instance import load_instance


def test_cli_is_deterministic_by_seed(tmp_path):
    for out, seed in ((tmp_path / "a", "0"), (tmp_path / "b", "0"), (tmp_path / "c", "1")):
        assert main(["generate", "--set", "9-10", "--count", "3", "--seed", seed, "--out", str(out)]) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["9-10_s0_00.json", "9-10_s0_01.json", "9-10_s0_02.json"]
    for n in names:
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes()
        load_instance(tmp_path / "a" / n)  # a valid instance file
    other = json.loads((tmp_path / "c" / "9-10_s1_00.json").read_text())
    assert other["orbits"] != json.loads((tmp_path / "a" / names[0]).read_text())["orbits"]


def test_unknown_set_exit_2(tmp_path, capsys):
    assert main(["generate", "--set", "9-11", "--out", str(tmp_path / "x")]) == 2
    assert "unknown set" in capsys.readouterr().err and not (tmp_path / "x").exists()


@pytest.mark.parametrize("set_name", ["9-10", "9-60", "21-40", "15-300"])
def test_structure(set_name):
    inst = generate_instance(set_name, 0, 0)
    orbits, tasks, family = SETS[set_name]
    assert (inst.num_orbits, inst.num_tasks) == (orbits, tasks)
    seen = np.zeros(tasks, bool)
    agile = family.slack != (0.0, 0.0)
    for o in inst.orbits:
        seen[o.task] = True
        assert np.all(np.diff(o.start) >= 0)  # windows listed in time order
        assert np.all((o.p > 0) & (o.p < 1))
        assert np.all(o.latest_start > o.start) if agile else np.all(o.latest_start == o.start)
        st = o.setup_time
        # Triangle inequality of the attitude model: going through b never beats going direct.
        assert np.all(st[:, None, :] <= st[:, :, None] + st[None, :, :] + 1e-6)
        # Budgets bind: observing every window would overrun memory and energy...
        if o.num_windows >= 3:
            assert o.memory_rate * o.duration.sum() > o.memory_capacity
            assert o.energy_rate * o.duration.sum() > o.energy_capacity
        # ...but any single window fits on its own.
        assert np.all(o.memory_rate * o.duration <= o.memory_capacity + 1e-9)
        assert np.all(o.energy_rate * o.duration <= o.energy_capacity + 1e-9)
    assert seen.all()  # every task can be observed somewhere
