"""Instance files (`jaxsat.instance.v1`): load, validate, and hold as plain NumPy.

This is the first stage of the data flow: a JSON file becomes an `Instance` of float64 NumPy arrays.
Every later stage (padding for JAX, the NumPy checker, the generator's writer) reads this one class.

Validation is strict on purpose: a scheduling tool that silently accepts a typo in a budget field
produces schedules that are "feasible" for a problem nobody posed. Every failure raises
`InstanceError` naming the file and the JSON path of the bad field.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InstanceError
from .numerics import MAX_ABS_TIME, TIME_TOL

FORMAT = "jaxsat.instance.v1"
MAX_NAME_BYTES = 240  # a file name's limit is 255 bytes; room for the longest suffix written beside it

_TOP_KEYS = {"format", "name", "profit", "orbits"}
# task_labels: the tasks' names in the source (e.g. "request 17"), for reports; provenance: where an
# imported instance came from and with which options (an object, kept but not interpreted).
_TOP_OPTIONAL = {"task_labels", "provenance"}
_ORBIT_OPTIONAL = {"label"}  # e.g. "sat 3 rev 2" for an imported revolution, for plots
_ORBIT_KEYS = {
    "memory_capacity",
    "memory_rate",
    "energy_capacity",
    "energy_rate",
    "windows",
    "setup_time",
    "slew_energy",
}
_WINDOW_KEYS = {"task", "start", "end", "p", "duration"}


@dataclass(frozen=True)
class Orbit:
    """One orbit's windows and budgets. W = number of windows in this orbit."""

    memory_capacity: float
    memory_rate: float
    energy_capacity: float
    energy_rate: float
    task: np.ndarray  # [W] int64, task observed by each window
    start: np.ndarray  # [W] float64, earliest start of the observation
    end: np.ndarray  # [W] float64, the observation must be over by then
    duration: np.ndarray  # [W] float64, observation length (end - start for fixed windows)
    latest_start: np.ndarray  # [W] float64, start + slack; equals `start` exactly for fixed windows
    p: np.ndarray  # [W] float64, probability the observation succeeds (cloud free)
    setup_time: np.ndarray  # [W, W] float64, seconds from end of a to start of b
    slew_energy: np.ndarray  # [W, W] float64, energy of the a -> b slew
    label: str | None = None  # a name for plots (imported revolutions: "sat 3 rev 2")

    @property
    def num_windows(self) -> int:
        return int(self.task.shape[0])

    @cached_property
    def origin(self) -> float:
        """The orbit's time origin (its earliest window start; 0 without windows): every time
        comparison subtracts it first (see numerics.py)."""
        return float(self.start.min()) if self.num_windows else 0.0


@dataclass(frozen=True)
class Instance:
    """A whole m-SatCSP instance. n = number of tasks, M = number of orbits."""

    name: str
    profit: np.ndarray  # [n] float64, > 0
    orbits: tuple[Orbit, ...]  # M orbits in time order
    source: str = "<memory>"  # where it was read from, for messages
    task_labels: tuple[str, ...] | None = None  # [n] the tasks' names in the source, if it had any

    @property
    def num_tasks(self) -> int:
        return int(self.profit.shape[0])

    @property
    def num_orbits(self) -> int:
        return len(self.orbits)

    @property
    def max_windows(self) -> int:
        return max((o.num_windows for o in self.orbits), default=0)

    @cached_property
    def digest(self) -> str:
        """SHA-256 of the content (name, profits, labels, every orbit's numbers), not of the file's
        bytes: a schedule records it, and a re-run reuses a schedule only for the same content."""
        h = hashlib.sha256()

        def add(*parts) -> None:
            for part in parts:
                data = np.ascontiguousarray(part, dtype=np.float64).tobytes() if isinstance(part, (np.ndarray, float, int)) \
                    else json.dumps(part).encode()
                h.update(len(data).to_bytes(8, "little") + data)  # length-prefixed: no two contents share a stream

        add(self.name, self.profit, list(self.task_labels) if self.task_labels is not None else None)
        for o in self.orbits:
            add(o.label, o.memory_capacity, o.memory_rate, o.energy_capacity, o.energy_rate, o.task, o.start, o.end,
                o.duration, o.latest_start, o.p, o.setup_time, o.slew_energy)
        return h.hexdigest()


class _Reader:
    """Walks the parsed JSON, tracking the JSON path for error messages."""

    def __init__(self, file: str):
        self.file = file

    def fail(self, path: str, message: str):
        raise InstanceError(self.file, path, message)

    def obj(self, value: Any, path: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(value, dict):
            self.fail(path, f"expected an object, got {_kind(value)}")
        for key in sorted(required - value.keys()):
            self.fail(f"{path}.{key}", "missing")
        for key in sorted(value.keys() - allowed):
            self.fail(f"{path}.{key}", f"unknown field (allowed: {', '.join(sorted(allowed))})")
        return value

    def number(self, value: Any, path: str, minimum: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(path, f"expected a number, got {_kind(value)}")
        try:
            x = float(value)
        except OverflowError:  # an integer with hundreds of digits
            x = math.inf
        if not math.isfinite(x):
            self.fail(path, f"must be finite, got {short_repr(value)}")
        if minimum is not None and x < minimum:
            self.fail(path, f"must be >= {minimum:g}, got {short_repr(value)}")
        return x

    def time(self, value: Any, path: str) -> float:
        """A time in seconds, small enough that float64 resolves TIME_TOL at it."""
        x = self.number(value, path)
        if abs(x) > MAX_ABS_TIME:
            self.fail(path, f"time {value!r} is beyond ±{MAX_ABS_TIME:.0f} s, where float64 no longer resolves {TIME_TOL:g} s")
        return x

    def integer(self, value: Any, path: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            self.fail(path, f"expected an integer, got {_kind(value)} {short_repr(value)}")
        return int(value)

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str):
            self.fail(path, f"expected a string, got {_kind(value)}")
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:  # JSON allows "\ud800"; no file name, CSV or plot can hold it
            self.fail(path, f"not valid Unicode (a lone surrogate) in {value!r}")
        return value

    def strings(self, value: Any, path: str) -> list[str]:
        return [self.string(x, f"{path}[{i}]") for i, x in enumerate(self.array(value, path))]

    def array(self, value: Any, path: str) -> list:
        if not isinstance(value, list):
            self.fail(path, f"expected an array, got {_kind(value)}")
        return value

    def matrix(self, value: Any, path: str, size: int) -> np.ndarray:
        rows = self.array(value, path)
        if len(rows) != size:
            self.fail(path, f"must be {size} x {size} (one row per window), got {len(rows)} rows")
        if all(isinstance(row, list) and len(row) == size for row in rows) and not any(
            type(x) not in (int, float) for row in rows for x in row
        ):
            try:
                out = np.array(rows, dtype=np.float64).reshape(size, size)
            except OverflowError:  # an integer with hundreds of digits: the walk below names it
                out = np.full((size, size), np.inf)
            if np.all(np.isfinite(out)) and np.all(out >= 0):
                return out  # fast path; otherwise the walk below names the bad entry
        out = np.zeros((size, size))
        for a, row in enumerate(rows):
            row = self.array(row, f"{path}[{a}]")
            if len(row) != size:
                self.fail(f"{path}[{a}]", f"must have {size} entries (one per window), got {len(row)}")
            for b, x in enumerate(row):
                out[a, b] = self.number(x, f"{path}[{a}][{b}]", minimum=0.0)
        return out


def short_repr(value: Any, limit: int = 40) -> str:
    """`repr(value)`, cut to `limit` characters for messages (an integer may have 400 digits)."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit - 12]}...({len(text)} chars)"


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array", dict: "object"}.get(
        type(value), type(value).__name__
    )


def parse_instance(data: Any, file: str = "<memory>") -> Instance:
    """Validate parsed JSON `data` and build an `Instance`; raises `InstanceError`."""
    r = _Reader(file)
    top = r.obj(data, "$", _TOP_KEYS | _TOP_OPTIONAL, _TOP_KEYS)
    if top["format"] != FORMAT:
        r.fail("$.format", f"expected {FORMAT!r}, got {top['format']!r}")
    name = top["name"]
    if not isinstance(name, str) or not name.strip():
        r.fail("$.name", f"expected a non-empty string, got {_kind(name)}")
    r.string(name, "$.name")
    if any(ch in name for ch in '/\\\0') or name in {".", ".."}:
        r.fail("$.name", f"must be usable as a file name, got {name!r}")
    if len((name + ".schedule.json").encode()) > MAX_NAME_BYTES:  # every output file is named after it
        r.fail("$.name", f"{len(name.encode())} bytes: at most {MAX_NAME_BYTES - len('.schedule.json')} (output files are named after it)")

    profit_list = r.array(top["profit"], "$.profit")
    if not profit_list:
        r.fail("$.profit", "needs at least one task")
    profit = np.array([r.number(w, f"$.profit[{i}]") for i, w in enumerate(profit_list)])
    for i, w in enumerate(profit):
        if w <= 0:
            r.fail(f"$.profit[{i}]", f"must be > 0, got {w:g}")
    with np.errstate(over="ignore"):
        total_profit = float(profit.sum())
    if not math.isfinite(total_profit):
        r.fail("$.profit", "the total profit is not a finite float64 number")
    n = len(profit)

    orbit_list = r.array(top["orbits"], "$.orbits")
    if not orbit_list:
        r.fail("$.orbits", "needs at least one orbit")
    orbits = tuple(_parse_orbit(r, o, f"$.orbits[{k}]", n) for k, o in enumerate(orbit_list))
    if "provenance" in top and not isinstance(top["provenance"], dict):
        r.fail("$.provenance", f"expected an object, got {_kind(top['provenance'])}")
    labels = None
    if "task_labels" in top:
        labels = tuple(r.strings(top["task_labels"], "$.task_labels"))
        if len(labels) != n:
            r.fail("$.task_labels", f"must have one label per task ({n}), got {len(labels)}")
    return Instance(name=name, profit=profit, orbits=orbits, source=file, task_labels=labels)


def _parse_orbit(r: _Reader, value: Any, path: str, n: int) -> Orbit:
    o = r.obj(value, path, _ORBIT_KEYS | _ORBIT_OPTIONAL, _ORBIT_KEYS)
    label = r.string(o["label"], f"{path}.label") if "label" in o else None
    budgets = {k: r.number(o[k], f"{path}.{k}", minimum=0.0) for k in sorted(_ORBIT_KEYS - {"windows", "setup_time", "slew_energy"})}
    windows = r.array(o["windows"], f"{path}.windows")
    size = len(windows)
    task = np.zeros(size, dtype=np.int64)
    start, end, duration, latest, p = (np.zeros(size) for _ in range(5))
    seen: dict[int, int] = {}
    for j, w in enumerate(windows):
        wp = f"{path}.windows[{j}]"
        w = r.obj(w, wp, _WINDOW_KEYS, _WINDOW_KEYS - {"duration"})
        i = r.integer(w["task"], f"{wp}.task")
        if not 0 <= i < n:
            r.fail(f"{wp}.task", f"task index {i} out of range 0..{n - 1}")
        if i in seen:
            r.fail(f"{wp}.task", f"task {i} already has window {seen[i]} in this orbit (at most one per orbit)")
        seen[i] = j
        ws = r.time(w["start"], f"{wp}.start")
        we = r.time(w["end"], f"{wp}.end")
        if ws > we:
            r.fail(f"{wp}.end", f"end {we:g} is before start {ws:g}")
        prob = r.number(w["p"], f"{wp}.p", minimum=0.0)
        if prob > 1.0:
            r.fail(f"{wp}.p", f"must be <= 1, got {prob:g}")
        if "duration" in w:
            d = r.number(w["duration"], f"{wp}.duration", minimum=0.0)
            if d > (we - ws) + TIME_TOL:  # the checker's slack for decimal rounding of the bounds
                r.fail(f"{wp}.duration", f"{d:g} does not fit in the window [{ws:g}, {we:g}]")
            # max(): `we - d` can round below `ws` when d == we - ws.
            ls = max(ws, we - d)
        else:
            d, ls = we - ws, ws
        task[j], start[j], end[j], duration[j], latest[j], p[j] = i, ws, we, d, ls, prob
    setup_time = r.matrix(o["setup_time"], f"{path}.setup_time", size)
    slew_energy = r.matrix(o["slew_energy"], f"{path}.slew_energy", size)
    with np.errstate(over="ignore"):
        seconds = float(duration.sum())
        most_slew = float(slew_energy.max(initial=0.0)) * size
        totals = {"memory_rate": budgets["memory_rate"] * seconds, "energy_rate": budgets["energy_rate"] * seconds + most_slew}
    for key, total in totals.items():
        if not math.isfinite(total):
            r.fail(f"{path}.{key}", "the orbit's total need is not a finite float64 number")
    return Orbit(
        task=task,
        start=start,
        end=end,
        duration=duration,
        latest_start=latest,
        p=p,
        setup_time=setup_time,
        slew_energy=slew_energy,
        label=label,
        **budgets,
    )


def read_bytes(path: str | Path) -> bytes:
    """An input file's bytes, read once (a pipe or FIFO can be read only once); an unreadable one
    is an InstanceError naming it."""
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise InstanceError(str(path), "$", f"cannot read: {e.strerror or e}") from None


def decode_text(path: str | Path, data: bytes) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InstanceError(str(path), "$", "not UTF-8 text") from None


def read_text(path: str | Path) -> str:
    """An input file's UTF-8 text; an unreadable or non-UTF-8 file is an InstanceError naming it."""
    return decode_text(path, read_bytes(path))


def read_strict_json(path: str | Path, what: str, data: bytes | None = None) -> Any:
    """A JSON file read strictly: UTF-8, no NaN / Infinity literals, no duplicate keys; anything
    else is an InstanceError naming the file (`what`: "a schedule", for the messages). `data`: the
    file's bytes, where the caller has read them already (a pipe can be read only once)."""
    file = str(path)

    def pairs(items):
        out = {}
        for key, value in items:
            if key in out:
                raise InstanceError(file, "$", f"duplicate key {key!r}")
            out[key] = value
        return out

    def constant(name):
        raise InstanceError(file, "$", f"non-finite literal {name} is not allowed")

    text = read_text(path) if data is None else decode_text(path, data)
    try:
        return json.loads(text, object_pairs_hook=pairs, parse_constant=constant)
    except RecursionError:
        raise InstanceError(file, "$", f"nested too deeply to be {what}") from None
    except ValueError as e:
        raise InstanceError(file, "$", f"not valid JSON: {e}") from None


def load_instance(path: str | Path) -> Instance:
    """Read and validate one instance file; raises `InstanceError` naming the file and field."""
    file = str(path)
    text = read_text(path)
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise InstanceError(file, "$", f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None
    except ValueError as e:  # NaN / Infinity literals
        raise InstanceError(file, "$", str(e)) from None
    except RecursionError:
        raise InstanceError(file, "$", "nested too deeply to be an instance") from None
    return parse_instance(data, file)


def _reject_constant(name: str):
    raise ValueError(f"non-finite literal {name} is not allowed")


def instance_to_json(inst: Instance) -> dict:
    """The `jaxsat.instance.v1` dict of an instance (fixed windows omit `duration`)."""
    orbits = []
    for o in inst.orbits:
        windows = []
        for j in range(o.num_windows):
            w = {"task": int(o.task[j]), "start": float(o.start[j]), "end": float(o.end[j]), "p": float(o.p[j])}
            if o.latest_start[j] != o.start[j] or o.duration[j] != o.end[j] - o.start[j]:
                w["duration"] = float(o.duration[j])
            windows.append(w)
        orbits.append(
            ({"label": o.label} if o.label is not None else {})
            | {
                "memory_capacity": o.memory_capacity,
                "memory_rate": o.memory_rate,
                "energy_capacity": o.energy_capacity,
                "energy_rate": o.energy_rate,
                "windows": windows,
                "setup_time": o.setup_time.tolist(),
                "slew_energy": o.slew_energy.tolist(),
            }
        )
    out = {"format": FORMAT, "name": inst.name, "profit": inst.profit.tolist()}
    if inst.task_labels is not None:
        out["task_labels"] = list(inst.task_labels)
    return out | {"orbits": orbits}
