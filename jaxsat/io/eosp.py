"""ONERA's earth-observation benchmark files (`.pb`, plain text) → `jaxsat.instance.v1`.

Two steps, each its own function: `read_eosp` parses the file strictly (every error names the file and
the line, as `InstanceError`), `eosp_instance` turns its one-shot requests into an instance:

- each ONE_SHOT_MONO request is a task (profit `profit`, 1 by default, or its duration in seconds);
  VIDEO (LONG_MONO), STEREO and PERIODIC requests are skipped and counted;
- each satellite's day is cut into revolutions of `period` seconds (see `revolution_of`), and every
  revolution of every satellite that has a window becomes one orbit, labelled "sat S rev R";
- an observation opportunity is an agile window: SCORE is p, [WINDOW_START, WINDOW_END] the window,
  DURATION the observation; where one request has two windows in one revolution the better one is
  kept (higher score, then the longer window) and the merge counted; windows whose SCORE is 0 (the
  target is forecast covered) can add nothing to the expected profit and are dropped unless
  `keep_zero_score` (a request left without a window stays a task: it counts in the total profit);
- setup time and slew energy come from `jaxsat.io.attitude`; memory and energy budgets per
  revolution are `Budgets` (the files have no energy figures, and their download windows are not
  modelled: memory is a per-revolution capacity, as if every revolution ended with a download).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..instance import FORMAT, InstanceError, read_text
from .attitude import AttitudeModel, altitude_km, setup_and_energy

ONE_SHOT = "ONE_SHOT_MONO"
# Request types of the benchmark, and how many leading fields come before SATELLITE_ID-based data.
_PREFIX = {"ONE_SHOT_MONO": 0, "LONG_MONO": 0, "VIDEO": 0, "ONE_SHOT_STEREO": 1, "STEREO": 1, "PERIODIC": 1}
_OBS_FIELDS = 9  # OBSERVATION_ID,SATELLITE_ID,WINDOW_START,WINDOW_END,DURATION,LATITUDE,LONGITUDE,ALTITUDE,SCORE
_DOWNLOAD_FIELDS = 7
PASS_GAP_S = 1200.0  # a gap longer than this with no window open separates two passes (period estimate)


@dataclass(frozen=True)
class Observation:
    """One observation opportunity of a request (one line of the file)."""

    obs_id: int
    satellite: int
    start: float
    end: float
    duration: float
    lat: float
    lon: float
    score: float
    line: int  # where it was read, for messages


@dataclass(frozen=True)
class Request:
    request_id: int
    kind: str  # ONE_SHOT_MONO, LONG_MONO, ONE_SHOT_STEREO, PERIODIC
    observations: tuple[Observation, ...]


@dataclass(frozen=True)
class EospFile:
    path: str
    requests: tuple[Request, ...]
    downloads: int  # download opportunities listed (not modelled)


@dataclass(frozen=True)
class Budgets:
    """Per-revolution budgets (not in the files; chosen so that the denser files make them bind):
    memory holds 600 s of imaging per revolution; energy pays 1 unit per observed second plus the
    attitude model's slew energy, 500 units per revolution."""

    memory_capacity: float = 600.0
    memory_rate: float = 1.0
    energy_capacity: float = 500.0
    energy_rate: float = 1.0


@dataclass
class ImportReport:
    """What the import did, for the printed summary."""

    period_s: float = 0.0
    period_estimated: bool = False
    attitude: AttitudeModel = field(default_factory=AttitudeModel)  # as used, altitude filled in
    tasks: int = 0
    orbits: int = 0
    windows: int = 0
    max_windows: int = 0
    skipped: Counter = field(default_factory=Counter)  # request type -> count
    merged: int = 0  # windows dropped because their request had a better one in the revolution
    zero_score: int = 0  # windows dropped for SCORE 0
    without_window: int = 0  # tasks left with no window
    downloads: int = 0

    def lines(self) -> list[str]:
        how = "estimated from the gaps between passes; --period overrides" if self.period_estimated else "given"
        out = [
            f"{self.tasks} tasks (one-shot requests), {self.orbits} orbits (satellite revolutions), "
            f"{self.windows} windows (at most {self.max_windows} in one orbit)",
            f"orbital period {self.period_s:.0f} s ({how}); altitude {self.attitude.altitude_km:.0f} km for the attitude model",
        ]
        for kind, count in sorted(self.skipped.items()):
            out.append(f"skipped {count} {kind} request(s): only one-shot requests are imported")
        out.append(f"merged {self.merged} window(s): a request seen twice in one revolution keeps its better window")
        if self.zero_score:
            out.append(f"dropped {self.zero_score} window(s) with SCORE 0 (forecast covered; --keep-zero-score keeps them)")
        if self.without_window:
            out.append(f"{self.without_window} task(s) have no window left (they still count in the total profit)")
        if self.downloads:
            out.append(f"{self.downloads} download opportunities not modelled (memory is a per-revolution capacity)")
        return out


class _Lines:
    """The file's lines with their numbers, failing with the file and line number."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.lines = text.splitlines()
        self.pos = 0

    def fail(self, line: int, message: str):
        raise InstanceError(self.path, f"line {line}", message)

    def next(self, what: str) -> tuple[int, list[str]]:
        while self.pos < len(self.lines) and not self.lines[self.pos].strip():
            self.pos += 1
        if self.pos >= len(self.lines):
            self.fail(len(self.lines) + 1, f"file ends where {what} was expected (truncated?)")
        self.pos += 1
        return self.pos, [f.strip() for f in self.lines[self.pos - 1].split(",")]

    def rest_is_blank(self) -> None:
        for i in range(self.pos, len(self.lines)):
            if self.lines[i].strip():
                self.fail(i + 1, f"unexpected text after the last download opportunity: {self.lines[i][:60]!r}")

    def integer(self, text: str, line: int, name: str) -> int:
        try:
            return int(text)
        except ValueError:
            self.fail(line, f"{name}: expected an integer, got {text!r}")

    def number(self, text: str, line: int, name: str) -> float:
        try:
            x = float(text)  # accepts 1.05E-4
        except ValueError:
            self.fail(line, f"{name}: expected a number, got {text!r}")
        if not np.isfinite(x):
            self.fail(line, f"{name}: must be finite, got {text!r}")
        return x


def read_eosp(path: str | Path, text: str | None = None) -> EospFile:
    """Parse an EOSP `.pb` file (`text`: its content, where the caller has read it already, e.g.
    from a pipe); raises InstanceError(file, "line N", reason) on any malformed line."""
    file = str(path)
    src = _Lines(file, read_text(path) if text is None else text)
    line, fields = src.next("NUMBER_OF_REQUESTS")
    if len(fields) != 1:
        src.fail(line, f"NUMBER_OF_REQUESTS: expected one integer, got {len(fields)} fields")
    count = src.integer(fields[0], line, "NUMBER_OF_REQUESTS")
    if count < 0:
        src.fail(line, f"NUMBER_OF_REQUESTS: must be >= 0, got {count}")
    requests = []
    seen_ids: set[int] = set()
    seen_obs: dict[int, int] = {}  # observation id -> the line it was first read on
    for _ in range(count):
        line, fields = src.next(f"request {len(requests) + 1} of {count}")
        if len(fields) != 3:
            src.fail(line, f"expected REQUEST_ID,NUMBER_OF_OBSERVATIONS,REQUEST_TYPE, got {len(fields)} fields")
        rid = src.integer(fields[0], line, "REQUEST_ID")
        n_obs = src.integer(fields[1], line, "NUMBER_OF_OBSERVATIONS")
        kind = fields[2]
        if kind not in _PREFIX:
            src.fail(line, f"REQUEST_TYPE: unknown {kind!r} (known: {', '.join(sorted(_PREFIX))})")
        if rid in seen_ids:
            src.fail(line, f"REQUEST_ID {rid} appears twice")
        if n_obs < 0:
            src.fail(line, f"NUMBER_OF_OBSERVATIONS: must be >= 0, got {n_obs}")
        seen_ids.add(rid)
        obs = tuple(_observation(src, kind, rid, i, n_obs) for i in range(n_obs))
        for o in obs:
            if o.obs_id in seen_obs:
                src.fail(o.line, f"OBSERVATION_ID {o.obs_id} appears twice (first on line {seen_obs[o.obs_id]})")
            seen_obs[o.obs_id] = o.line
        requests.append(Request(rid, kind, obs))
    line, fields = src.next("NUMBER_OF_DOWNLOAD_OPPORTUNITIES")
    if len(fields) != 1:
        src.fail(line, f"NUMBER_OF_DOWNLOAD_OPPORTUNITIES: expected one integer, got {len(fields)} fields")
    downloads = src.integer(fields[0], line, "NUMBER_OF_DOWNLOAD_OPPORTUNITIES")
    if downloads < 0:
        src.fail(line, f"NUMBER_OF_DOWNLOAD_OPPORTUNITIES: must be >= 0, got {downloads}")
    seen_downloads: set[int] = set()
    for i in range(downloads):
        line, fields = src.next(f"download opportunity {i + 1} of {downloads}")
        _download(src, line, fields, seen_downloads)
    src.rest_is_blank()
    return EospFile(file, tuple(requests), downloads)


def _download(src: _Lines, line: int, fields: list[str], seen: set[int]) -> None:
    """A download opportunity: DOWNLOAD_ID,SATELLITE_ID,WINDOW_START,WINDOW_END,LATITUDE,LONGITUDE,ALTITUDE.
    Not modelled (module doc), but validated like every other line."""
    if len(fields) != _DOWNLOAD_FIELDS:
        src.fail(line, f"download opportunity: expected {_DOWNLOAD_FIELDS} fields, got {len(fields)}")
    did = src.integer(fields[0], line, "DOWNLOAD_ID")
    if did in seen:
        src.fail(line, f"DOWNLOAD_ID {did} appears twice")
    seen.add(did)
    if src.integer(fields[1], line, "SATELLITE_ID") < 0:
        src.fail(line, f"SATELLITE_ID: must be >= 0, got {fields[1]}")
    start, end = src.number(fields[2], line, "WINDOW_START"), src.number(fields[3], line, "WINDOW_END")
    if end < start:
        src.fail(line, f"WINDOW_END {fields[3]} is before WINDOW_START {fields[2]}")
    if not -90 <= src.number(fields[4], line, "LATITUDE") <= 90:
        src.fail(line, f"LATITUDE {fields[4]} is outside [-90, 90]")
    if not -360 <= src.number(fields[5], line, "LONGITUDE") <= 360:
        src.fail(line, f"LONGITUDE {fields[5]} is outside [-360, 360]")
    src.number(fields[6], line, "ALTITUDE")


def _observation(src: _Lines, kind: str, rid: int, i: int, n_obs: int) -> Observation:
    line, fields = src.next(f"observation {i + 1} of {n_obs} of request {rid}")
    expected = _PREFIX[kind] + _OBS_FIELDS
    if len(fields) != expected:
        src.fail(line, f"observation of a {kind} request: expected {expected} fields, got {len(fields)}")
    f = fields[_PREFIX[kind]:]
    start = src.number(f[2], line, "WINDOW_START")
    end = src.number(f[3], line, "WINDOW_END")
    duration = src.number(f[4], line, "DURATION")
    lat = src.number(f[5], line, "LATITUDE")
    lon = src.number(f[6], line, "LONGITUDE")
    score = src.number(f[8], line, "SCORE")
    if end < start:
        src.fail(line, f"WINDOW_END {f[3]} is before WINDOW_START {f[2]}")
    if not 0 <= duration <= end - start:
        src.fail(line, f"DURATION {f[4]} does not fit in the window [{f[2]}, {f[3]}]")
    if not -90 <= lat <= 90:
        src.fail(line, f"LATITUDE {f[5]} is outside [-90, 90]")
    if not -360 <= lon <= 360:
        src.fail(line, f"LONGITUDE {f[6]} is outside [-360, 360]")
    if not 0 <= score <= 1:
        src.fail(line, f"SCORE {f[8]} is outside [0, 1]")
    src.number(f[7], line, "ALTITUDE")
    return Observation(
        obs_id=src.integer(f[0], line, "OBSERVATION_ID"),
        satellite=src.integer(f[1], line, "SATELLITE_ID"),
        start=start, end=end, duration=duration, lat=lat, lon=lon, score=score, line=line,
    )


def estimate_period(observations: list[Observation]) -> float | None:
    """The orbital period as the median time between the starts of a satellite's consecutive passes
    over the targets (a pass ends where no window opens for PASS_GAP_S); None with fewer than two
    passes on every satellite (targets all round the globe: give the period)."""
    spacings = []
    for sat in sorted({o.satellite for o in observations}):
        windows = sorted((o.start, o.end) for o in observations if o.satellite == sat)
        starts, latest_end = [windows[0][0]], windows[0][1]
        for s, e in windows[1:]:
            if s > latest_end + PASS_GAP_S:
                starts.append(s)
            latest_end = max(latest_end, e)
        spacings += list(np.diff(starts))
    return float(np.median(spacings)) if spacings else None


def revolution_of(start: float, first_start: float, period: float) -> int:
    """Revolution index of a window: revolutions are `period` long and centred on the satellite's
    first window start plus whole periods, so a pass (minutes long, its start drifting by a few
    minutes from one revolution to the next) never straddles a boundary."""
    return int(np.floor((start - first_start) / period + 0.5))


def eosp_instance(
    eosp: EospFile,
    name: str,
    profit: float | str = 1.0,
    period: float | None = None,
    attitude: AttitudeModel | None = None,
    budgets: Budgets = Budgets(),
    keep_zero_score: bool = False,
) -> tuple[dict, ImportReport]:
    """The `jaxsat.instance.v1` dict of the file's one-shot requests, and what was done.
    `profit`: a number > 0 for every task, or "duration" (the request's observation seconds).
    `attitude`: None → the defaults; an altitude of None is the one Kepler gives for the period."""
    report = ImportReport(downloads=eosp.downloads)
    tasks = [r for r in eosp.requests if r.kind == ONE_SHOT]
    report.skipped.update(r.kind for r in eosp.requests if r.kind != ONE_SHOT)
    if not tasks:
        raise InstanceError(eosp.path, "$", "no ONE_SHOT_MONO request to import")
    all_obs = [o for r in tasks for o in r.observations]
    if period is None:
        period = estimate_period(all_obs) if all_obs else None
        if period is None:
            raise InstanceError(eosp.path, "$", "cannot estimate the orbital period (no gaps between passes): give --period")
        report.period_estimated = True
    report.period_s = period
    attitude = attitude or AttitudeModel()
    if attitude.altitude_km is None:
        attitude = dataclasses.replace(attitude, altitude_km=altitude_km(period))
    report.attitude = attitude

    first_start = {}
    for o in all_obs:
        first_start[o.satellite] = min(first_start.get(o.satellite, np.inf), o.start)
    # (satellite, revolution) -> task index -> the best observation so far
    best: dict[tuple[int, int], dict[int, Observation]] = {}
    for i, req in enumerate(tasks):
        for o in req.observations:
            if o.score <= 0.0 and not keep_zero_score:
                report.zero_score += 1
                continue
            key = (o.satellite, revolution_of(o.start, first_start[o.satellite], period))
            slot = best.setdefault(key, {})
            if i in slot:
                report.merged += 1
                old = slot[i]
                if (o.score, o.end - o.start) <= (old.score, old.end - old.start):
                    continue
            slot[i] = o

    orbits = []
    for (sat, rev) in sorted(best):
        chosen = sorted(best[(sat, rev)].items(), key=lambda item: (item[1].start, item[1].end, item[0]))
        obs = [o for _, o in chosen]
        setup, energy = setup_and_energy(np.array([o.lat for o in obs]), np.array([o.lon for o in obs]), attitude)
        windows = []
        for i, o in chosen:
            w = {"task": i, "start": o.start, "end": o.end, "p": o.score}
            if o.duration != o.end - o.start:
                w["duration"] = o.duration
            windows.append(w)
        orbits.append(
            {
                "label": f"sat {sat} rev {rev}",
                "memory_capacity": budgets.memory_capacity,
                "memory_rate": budgets.memory_rate,
                "energy_capacity": budgets.energy_capacity,
                "energy_rate": budgets.energy_rate,
                "windows": windows,
                "setup_time": setup.tolist(),
                "slew_energy": energy.tolist(),
            }
        )
    if not orbits:
        raise InstanceError(eosp.path, "$", "no observation window left to import (every SCORE is 0? --keep-zero-score)")
    if profit == "duration":
        profits = [float(max((o.duration for o in r.observations), default=1.0)) or 1.0 for r in tasks]
    else:
        profits = [float(profit)] * len(tasks)
    observed = {w["task"] for o in orbits for w in o["windows"]}
    report.tasks = len(tasks)
    report.orbits = len(orbits)
    report.windows = sum(len(o["windows"]) for o in orbits)
    report.max_windows = max(len(o["windows"]) for o in orbits)
    report.without_window = len(tasks) - len(observed)
    data = {
        "format": FORMAT,
        "name": name,
        "profit": profits,
        "task_labels": [f"request {r.request_id}" for r in tasks],
        "orbits": orbits,
    }
    return data, report
