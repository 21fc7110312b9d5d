"""An output folder of schedules: what may be reused, what is written, and what the user is told.

A folder holds `<name>.schedule.json` per instance (each one passed the checker) and `summary.csv`
rebuilt from all of them. Before any work, every schedule file already there must be one of ours
(a foreign `*.schedule.json` is refused, naming it) on this run's scale (normalized values or
raw, never both: summary.csv would mix them). A re-run into the folder skips every instance whose
schedule was made for the same instance content (its SHA-256) with the same settings and still
passes the checker, re-solves one whose instance changed, refuses one made with other settings
(naming the setting; `force` re-solves), and removes the temporary files a killed run left.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..check import SCHEDULE_FORMAT, check_schedule, load_schedule
from ..errors import InstanceError, OutputError
from ..instance import Instance, load_instance
from ..problem import BUCKET_STEP, MAX_ACTIONS, bucket_shape
from ..settings import LAYOUT_ONLY, Settings
from .files import check_output_folder, write_json
from .summary import folder_summary_rows, rebuild_summary, table


@dataclass
class RunStatus:
    """What a command has finished so far, said in its one line when it is interrupted (Ctrl-C)."""

    note: str = "nothing was written"


def load_all(files: Sequence[Path], out: Path, normalize: bool, force: bool = False) -> list[Instance]:
    """Every instance file loaded and validated, and the output folder and the schedules already in
    it checked (`check_folder_files`), before any work."""
    instances = [load_instance(f) for f in files]
    seen: dict[str, Path] = {}
    for f, inst in zip(files, instances):
        if inst.name in seen:
            raise InstanceError(str(f), "$.name", f"duplicate instance name {inst.name!r} (also in {seen[inst.name]})")
        seen[inst.name] = f
        windows = bucket_shape(inst)[1]
        if windows + 1 > MAX_ACTIONS:
            raise InstanceError(str(f), "$.orbits", f"an orbit has {inst.max_windows} windows (padded to {windows}); "
                                f"at most {MAX_ACTIONS - BUCKET_STEP} per orbit are supported")
    names = [f"{inst.name}.schedule.json" for inst in instances]
    check_output_folder(out, names + ["summary.csv"], files)
    check_folder_files(out, normalize, set(names) if force else set())
    return instances


def check_folder_files(out: Path, normalize: bool, replaced: set[str]) -> None:
    """Refuse, before any work, a folder whose `*.schedule.json` files (other than `replaced`,
    which this run rewrites) are not all jaxsat schedules, or hold values on the other scale
    (normalized where this run writes raw values, or the reverse)."""
    if not Path(out).is_dir():
        return
    this_run = "normalized" if normalize else "raw (not normalized)"
    for path in sorted(Path(out).glob("*.schedule.json")):
        if path.name in replaced:
            continue
        try:
            doc = load_schedule(path)
            ours = doc["format"] == SCHEDULE_FORMAT and isinstance(doc.get("solver"), dict) and "expected_value" in doc
        except InstanceError as e:
            raise OutputError(str(path), "--out", f"not a jaxsat schedule ({e.path}: {e.message}); "
                              "move it away or choose another folder") from None
        if not ours:
            raise OutputError(str(path), "--out", "not a jaxsat schedule (format, solver or expected_value); "
                              "move it away or choose another folder")
        if ("normalized_value" in doc) != normalize:
            held = "normalized" if "normalized_value" in doc else "raw (not normalized)"
            raise OutputError(str(path), "--out", f"holds {held} values and this run writes {this_run} ones: "
                              "summary.csv would mix them; choose another folder")


def reusable(instances: Sequence[Instance], out: Path, settings: Settings, force: bool) -> tuple[list[Instance], int, int]:
    """(instances still to solve, number reused, number re-solved because their instance changed):
    an instance whose schedule in `out` was made for this content with these settings and still
    passes the checker against it is skipped; one made for other content (or before schedules
    recorded it) is solved again; one made with other settings is an error naming the setting,
    unless `force`."""
    wanted = settings.as_dict()
    todo, reused, changed = [], 0, 0
    for inst in instances:
        path = out / f"{inst.name}.schedule.json"
        if force or not path.is_file():
            todo.append(inst)
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            before = doc["solver"]["config"]
        except (OSError, ValueError, KeyError, TypeError):
            todo.append(inst)  # not one of ours, or damaged: solve again and replace it
            continue
        # the device layout never changes a schedule; everything else may (normalize: the value written)
        differ = sorted(k for k in wanted if k not in LAYOUT_ONLY and before.get(k) != wanted[k])
        if differ:
            k = differ[0]
            raise OutputError(str(path), f"solver.config.{k}",
                              f"made with {k} = {before.get(k)!r}, this run has {wanted[k]!r}; use --force to re-solve")
        if doc.get("instance_sha256") != inst.digest:
            changed += 1
            todo.append(inst)
        elif check_schedule(inst, doc).feasible:
            reused += 1
        else:
            todo.append(inst)
    return todo, reused, changed


def write_results(results, out: Path, normalize: bool, config: dict, status: RunStatus, reused: int = 0,
                  summary: bool = True, extra: dict | None = None) -> None:
    """Write every checked schedule (its `solver.config` = `config`, plus `extra` fields in the
    solver block), then (with `summary`) summary.csv rebuilt from all the schedule files in `out`
    (earlier runs' included), and print this run's table."""
    for number, r in enumerate(results, 1):
        r.document["solver"]["config"] = config
        r.document["solver"].update(extra or {})
        if normalize:
            r.document["normalized_value"] = r.report.value / float(r.instance.profit.sum())
        write_json(out / f"{r.instance.name}.schedule.json", r.document)
        status.note = f"{reused + number} schedule(s) in {out}/ are finished; re-run the same command for the rest"
    rows = rebuild_summary(out) if summary else folder_summary_rows(out)
    if results:  # this run's rows, in input order, read back from the files just written
        by_name = {row["instance"]: row for row in rows}
        print(table([by_name[r.instance.name] for r in results]))
