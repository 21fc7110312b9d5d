"""An output folder of schedules: what may be reused, what is written, and what the user is told.

A folder holds `<name>.schedule.json` per instance (each one passed the checker) and `summary.csv`
rebuilt from all of them. A re-run into the folder skips every instance whose schedule was made
with the same settings and still passes the checker, refuses one made with other settings (naming
the setting; `force` re-solves), and removes the temporary files a killed run left.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..check import check_schedule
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


def load_all(files: Sequence[Path], out: Path) -> list[Instance]:
    """Every instance file loaded and validated, and the output folder checked, before any work."""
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
    check_output_folder(out, [inst.name for inst in instances])
    return instances


def reusable(instances: Sequence[Instance], out: Path, settings: Settings, force: bool) -> tuple[list[Instance], int]:
    """(instances still to solve, number reused): an instance whose schedule in `out` was made with
    these settings and still passes the checker against it is skipped; one made with other settings
    is an error naming the setting, unless `force`."""
    wanted = settings.as_dict()
    todo, reused = [], 0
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
        # normalize only adds a field; the device layout never changes a schedule
        changed = sorted(k for k in wanted if k not in ("normalize", *LAYOUT_ONLY) and before.get(k) != wanted[k])
        if changed:
            k = changed[0]
            raise OutputError(str(path), f"solver.config.{k}",
                              f"made with {k} = {before.get(k)!r}, this run has {wanted[k]!r}; use --force to re-solve")
        if check_schedule(inst, doc).feasible:
            reused += 1
        else:
            todo.append(inst)
    return todo, reused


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
