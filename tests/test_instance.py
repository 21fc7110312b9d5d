"""Instance files: the loader's round trip, and bad files rejected with exit 2 naming the field."""

import copy
import json

import numpy as np
import pytest
from jaxsat.cli import main
from jaxsat.instance import InstanceError, instance_to_json, load_instance, parse_instance

from conftest import FIXTURES

BASE = json.loads((FIXTURES / "hand-2x3.instance.json").read_text())


def test_load_hand_instance(hand_instance):
    assert hand_instance.num_orbits == 2 and hand_instance.num_tasks == 3
    o0, o1 = hand_instance.orbits
    # Fixed window: duration = end - start and the start cannot move.
    assert o0.duration[0] == 10 and o0.latest_start[0] == 10
    # Agile window: may start anywhere in [start, end - duration].
    assert o0.duration[2] == 5 and o0.latest_start[2] == 35
    assert o1.energy_rate == 1.5


def test_round_trip(hand_instance):
    again = parse_instance(json.loads(json.dumps(instance_to_json(hand_instance))))
    for a, b in zip(hand_instance.orbits, again.orbits):
        for f in ("task", "start", "end", "duration", "latest_start", "p", "setup_time", "slew_energy"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def _mutated(edit):
    data = copy.deepcopy(BASE)
    edit(data)
    return data


def _win(data, k=0, j=0):
    return data["orbits"][k]["windows"][j]


BAD = [
    ("format", lambda d: d.update(format="jaxsat.instance.v0"), "$.format"),
    ("name", lambda d: d.update(name=""), "$.name"),
    ("profit non-positive", lambda d: d["profit"].__setitem__(1, 0), "$.profit[1]"),
    ("profit not number", lambda d: d["profit"].__setitem__(0, "4"), "$.profit[0]"),
    ("orbits empty", lambda d: d.update(orbits=[]), "$.orbits"),
    ("missing budget", lambda d: d["orbits"][1].pop("memory_capacity"), "$.orbits[1].memory_capacity"),
    ("negative budget", lambda d: d["orbits"][0].update(energy_capacity=-1), "$.orbits[0].energy_capacity"),
    ("unknown field", lambda d: d["orbits"][0].update(memory_capasity=3), "$.orbits[0].memory_capasity"),
    ("p above 1", lambda d: _win(d, 0, 1).update(p=1.2), "$.orbits[0].windows[1].p"),
    ("p negative", lambda d: _win(d, 1, 0).update(p=-0.1), "$.orbits[1].windows[0].p"),
    ("start after end", lambda d: _win(d, 0, 0).update(start=25), "$.orbits[0].windows[0].end"),
    ("duration too long", lambda d: _win(d, 0, 2).update(duration=26), "$.orbits[0].windows[2].duration"),
    ("task out of range", lambda d: _win(d, 1, 1).update(task=3), "$.orbits[1].windows[1].task"),
    ("task not integer", lambda d: _win(d, 1, 1).update(task=0.5), "$.orbits[1].windows[1].task"),
    ("duplicate task", lambda d: _win(d, 0, 1).update(task=0), "$.orbits[0].windows[1].task"),
    ("setup not square", lambda d: d["orbits"][0]["setup_time"].pop(), "$.orbits[0].setup_time"),
    ("setup row short", lambda d: d["orbits"][1]["setup_time"][1].pop(), "$.orbits[1].setup_time[1]"),
    ("slew negative", lambda d: d["orbits"][0]["slew_energy"][0].__setitem__(2, -1), "$.orbits[0].slew_energy[0][2]"),
    ("boolean number", lambda d: _win(d, 0, 0).update(end=True), "$.orbits[0].windows[0].end"),
    ("window not object", lambda d: d["orbits"][0]["windows"].__setitem__(0, [0, 10, 20]), "$.orbits[0].windows[0]"),
    # Epoch-second times: 26.5 s does not fit a 25 s window, whatever the timestamp's magnitude.
    ("duration too long at epoch", lambda d: _win(d, 0, 2).update(start=1.7e9, end=1.7e9 + 25, duration=26.5),
     "$.orbits[0].windows[2].duration"),
    ("time beyond float64 resolution", lambda d: _win(d, 0, 2).update(start=1e300, end=1e300, duration=5),
     "$.orbits[0].windows[2].start"),
    ("total profit overflows", lambda d: d.update(profit=[1e308, 1e308, 1e308]), "$.profit"),
    ("integer with 400 digits", lambda d: d["orbits"][0].update(memory_capacity=10**400), "$.orbits[0].memory_capacity"),
    ("energy need overflows", lambda d: d["orbits"][0].update(energy_rate=1e307), "$.orbits[0].energy_rate"),
]


@pytest.mark.parametrize("label, edit, field", BAD, ids=[b[0] for b in BAD])
def test_bad_instance_exit_2_names_field_writes_nothing(tmp_path, capsys, label, edit, field):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(BASE))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_mutated(edit)))
    out = tmp_path / "out"
    # The good file comes first: nothing may be solved or written before every file is validated.
    assert main(["solve", str(good), str(bad), "--out", str(out), "--simulations", "2", "--batch-rollouts", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(bad) in err[0] and f"{field}:" in err[0]
    assert not out.exists()


@pytest.mark.parametrize(
    "text, message",
    [("{not json", "not valid JSON"), ('{"a": NaN}', "non-finite literal NaN"), ("[1, 2]", "expected an object")],
)
def test_unparseable_files(tmp_path, text, message):
    f = tmp_path / "x.json"
    f.write_text(text)
    with pytest.raises(InstanceError) as e:
        load_instance(f)
    assert str(f) in str(e.value) and message in str(e.value)


def test_missing_file(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.json"), str(tmp_path / "nope2.json")]) == 2
    assert "nope.json: $: cannot read" in capsys.readouterr().err


def test_duplicate_names_rejected(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps(BASE))
    b.write_text(json.dumps(BASE))
    assert main(["solve", str(a), str(b), "--out", str(tmp_path / "out")]) == 2
    assert "duplicate instance name" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
