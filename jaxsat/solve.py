"""`jaxsat solve` as a library call: files in, a folder of checked schedules out. It only composes
parts: load and validate (results.folder) -> join the process group (parallel.processes) -> start
the devices (parallel.devices) -> reuse what is already solved -> the memory guard (memory.py) ->
the pipeline (pipeline.py) -> write, summarise, print.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .errors import FlagError
from .memory import check_memory
from .parallel.devices import DeviceError, configure
from .parallel.processes import Connection, ProcessError, ProcessGroup, close, finish, join, run_digest, share
from .pipeline import solve_instances
from .results import Progress, RunStatus, load_all, rebuild_summary, remove_stale_temporaries, reusable, write_results
from .settings import LAYOUT_ONLY, Settings


@dataclass(frozen=True)
class SolveRequest:
    files: Sequence[Path]
    out: Path
    settings: Settings
    config_file: Path | None = None
    force: bool = False  # re-solve instances already in `out`
    quiet: bool = False  # no progress line
    max_memory_gib: float | None = None  # None: 75 % of RAM (memory.py)
    group: ProcessGroup = ProcessGroup(None)
    join_timeout_s: float = 60.0


def start_devices(command: str, requested: int | None) -> int:
    """Fix the XLA device count before JAX's backend starts (parallel/devices.py)."""
    try:
        return configure(requested)
    except DeviceError as e:
        raise FlagError(f"jaxsat {command}", "--devices", str(e)) from None


def solve_files(request: SolveRequest, status: RunStatus) -> int:
    """Solve `request.files` into `request.out` (this process' share of them, with a group)."""
    instances = load_all(request.files, request.out, request.settings.normalize, request.force)
    group = request.group
    agreed = {k: v for k, v in request.settings.as_dict().items() if k not in LAYOUT_ONLY}
    try:
        conn = join(group, run_digest([inst.digest for inst in instances], agreed), request.join_timeout_s)
    except ProcessError as e:
        raise FlagError("jaxsat solve", e.flag, str(e)) from None
    settings = request.settings.replace(devices=start_devices("solve", request.settings.devices))
    try:
        return _solve_share(request, settings, share(instances, group), status, conn)
    finally:
        close(conn)


def _solve_share(request: SolveRequest, settings: Settings, instances, status: RunStatus, conn: Connection) -> int:
    out, group = request.out, request.group
    todo, reused, changed = reusable(instances, out, settings, request.force)
    check_memory(todo, settings, request.max_memory_gib)
    removed = remove_stale_temporaries(out)  # only once the run is accepted: a refused run deletes nothing
    status.note = (f"{reused} schedule(s) in {out}/ were already finished; none written by this run"
                   if reused else "no schedule was written")
    progress = Progress(enabled=not request.quiet and sys.stderr.isatty())
    try:
        results = solve_instances(todo, settings, progress) if todo else []
    finally:
        progress.close()
    extra = {"config_file": str(request.config_file) if request.config_file else None}
    if group.distributed:
        extra["processes"] = {"count": group.count, "index": group.index}
    write_results(results, out, settings.normalize, settings.as_dict(), status, reused, summary=not group.distributed, extra=extra)
    try:
        finish(conn, len(results))  # process 0: every peer has written its share
    finally:
        if group.distributed and group.index == 0:
            rebuild_summary(out)  # of what is in the folder, even when a peer was lost
    compile_s = sum({r.bucket: r.compile_seconds for r in results}.values())
    total = sum(r.seconds for r in results)
    limit = f" of {settings.time_limit:g} s allowed" if settings.time_limit is not None else ""
    notes = [f"{reused} already solved with these settings, skipped"] if reused else []
    notes += [f"{changed} re-solved: their instance changed since (SHA-256)"] if changed else []
    notes += [f"{removed} stale temporary file(s) removed"] if removed else []
    print(f"\n{len(results)} schedules checked and written to {out}/ "
          f"(search {total:.2f} s{limit}, compile {compile_s:.2f} s, {settings.devices} device(s))"
          + "".join(f"; {n}" for n in notes))
    return 0
