"""What a re-plan reads besides the instance and the schedule: outcomes and forecasts (docs/replan.md).

`jaxsat.outcomes.v1`: per executed observation, whether it was clear:
    {"format": "jaxsat.outcomes.v1", "instance": NAME,
     "observations": [{"orbit": K, "window": J, "clear": true}, ...]}
`jaxsat.forecast.v1`: new success probabilities for windows that can still start:
    {"format": "jaxsat.forecast.v1", "instance": NAME,
     "windows": [{"orbit": K, "window": J, "p": 0.7}, ...]}
Each entry is checked against the instance, the schedule and T; a bad one is an InstanceError
naming the file and the entry (exit 2, nothing written).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..instance import Instance, _Reader, read_bytes, read_strict_json
from ..numerics import TIME_TOL
from .residual import DayClock, Fixed

OUTCOMES_FORMAT = "jaxsat.outcomes.v1"
FORECAST_FORMAT = "jaxsat.forecast.v1"


def _entries(path: Path, inst: Instance, fmt: str, key: str, fields: set[str]):
    """(reader, [(JSON path, orbit, window, entry)], SHA-256 of the bytes parsed) of a file of
    `fmt` listing `key` entries; the file is read once."""
    r = _Reader(str(path))
    data = read_bytes(path)
    top = r.obj(read_strict_json(path, f"a {fmt} file", data), "$", {"format", "instance", key}, {"format", "instance", key})
    if top["format"] != fmt:
        r.fail("$.format", f"expected {fmt!r}, got {top['format']!r}")
    if top["instance"] != inst.name:
        r.fail("$.instance", f"is for {top['instance']!r}, the instance is {inst.name!r}")
    out, seen = [], {}
    for i, entry in enumerate(r.array(top[key], f"$.{key}")):
        where = f"$.{key}[{i}]"
        entry = r.obj(entry, where, fields, fields)
        k = r.integer(entry["orbit"], f"{where}.orbit")
        if not 0 <= k < inst.num_orbits:
            r.fail(f"{where}.orbit", f"no orbit {k} (the instance has 0..{inst.num_orbits - 1})")
        j = r.integer(entry["window"], f"{where}.window")
        if not 0 <= j < inst.orbits[k].num_windows:
            r.fail(f"{where}.window", f"orbit {k} has no window {j} (0..{inst.orbits[k].num_windows - 1})")
        if (k, j) in seen:
            r.fail(where, f"orbit {k} window {j} is already given at {seen[(k, j)]}")
        seen[(k, j)] = where
        out.append((where, k, j, entry))
    return r, out, hashlib.sha256(data).hexdigest()


def _source(path: Path, sha256: str, entries: dict) -> dict:
    """Where outcomes or a forecast came from, for the schedule's solver block."""
    return {"file": str(path), "sha256": sha256, "entries": len(entries)}


def load_outcomes(path: Path | None, inst: Instance, fixed: Fixed, clock: DayClock,
                  now: float) -> tuple[dict[tuple[int, int], bool], dict | None]:
    """{(orbit, window): clear} of the observations that are over at `now`. An entry must name an
    observation of the schedule that started before T and ended by T (one in progress has no
    outcome yet). Executed observations without an entry stay uncertain (their p counts). Also
    returns where they came from (file, SHA-256, entries; None without a file)."""
    if path is None:
        return {}, None
    r, entries, sha256 = _entries(path, inst, OUTCOMES_FORMAT, "observations", {"orbit", "window", "clear"})
    out = {}
    for where, k, j, entry in entries:
        if not isinstance(entry["clear"], bool):
            r.fail(f"{where}.clear", "expected true (clear) or false (clouded)")
        start = dict(fixed[k]).get(j)
        if start is None:
            r.fail(where, f"orbit {k} window {j} was not executed: the schedule does not observe it before --now {now:g}")
        end = start + inst.orbits[k].duration[j]
        if end > clock.local(k, now) + TIME_TOL:
            r.fail(where, f"orbit {k} window {j} is still in progress at --now {now:g} (it ends at {clock.offsets[k] + end:g}): "
                          "its outcome is not known yet")
        out[(k, j)] = entry["clear"]
    return out, _source(path, sha256, out)


def load_forecast(path: Path | None, inst: Instance, clock: DayClock,
                  now: float) -> tuple[dict[tuple[int, int], float], dict | None]:
    """{(orbit, window): p} for windows that can still start at or after `now`, and where they came
    from (as load_outcomes)."""
    if path is None:
        return {}, None
    r, entries, sha256 = _entries(path, inst, FORECAST_FORMAT, "windows", {"orbit", "window", "p"})
    out = {}
    for where, k, j, entry in entries:
        p = r.number(entry["p"], f"{where}.p", minimum=0.0)
        if p > 1.0:
            r.fail(f"{where}.p", f"must be <= 1, got {p:g}")
        latest = inst.orbits[k].latest_start[j]
        if latest < clock.local(k, now) - TIME_TOL:
            r.fail(where, f"orbit {k} window {j} can no longer start at --now {now:g} (its latest start is "
                          f"{clock.offsets[k] + latest:g}): a forecast is for windows still ahead")
        out[(k, j)] = p
    return out, _source(path, sha256, out)
