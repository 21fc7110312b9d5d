"""What `jaxsat bound` reports per instance: a schedule's value (greedy's, or one from a solve
folder), the bound, the gap 1 - value / bound, and the seconds the bound took."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..baselines.greedy import greedy_windows, solve_greedy
from ..check import check_schedule, expected_value, load_schedule
from ..errors import InstanceError
from ..instance import Instance
from .lagrange import lagrangian_bounds

COLUMNS = ("instance", "value", "bound", "gap", "source", "iterations", "seconds")


def reference_schedules(instances: Sequence[Instance], folder: Path | None) -> list[tuple[float, list[list[int]], str]]:
    """(value, window sequences, where from) per instance: `folder`/<name>.schedule.json, checked
    against the instance (a missing or infeasible one is an error naming it), or greedy's."""
    out = []
    for inst in instances:
        if folder is None:
            r = solve_greedy(inst)
            out.append((r.report.value, [[o["window"] for o in seq] for seq in r.document["orbits"]], "greedy"))
            continue
        path = folder / f"{inst.name}.schedule.json"
        if not path.is_file():
            raise InstanceError(str(path), "--schedules", f"no schedule for {inst.name!r} in {folder}")
        doc = load_schedule(path)
        report = check_schedule(inst, doc)
        if not report.feasible:
            raise InstanceError(str(path), "$", f"infeasible ({len(report.violations)} violations): {report.violations[0]}")
        out.append((report.value, [[o["window"] for o in seq] for seq in doc["orbits"]], str(path)))
    return out


def bound_rows(instances: Sequence[Instance], folder: Path | None = None, iterations: int = 300,
               grid_step: float | None = None, labels: int | None = None, devices: int | None = None) -> list[dict]:
    refs = reference_schedules(instances, folder)
    bounds = lagrangian_bounds(instances, [v for v, _, _ in refs], iterations, starts=[s for _, s, _ in refs], grid_step=grid_step,
                               labels=labels, devices=devices)
    return [
        {"instance": inst.name, "value": f"{value:.6f}", "bound": f"{b.bound:.6f}",
         "gap": f"{100 * (1 - value / b.bound) if b.bound > 0 else 0.0:.3f}%", "source": source,
         "iterations": b.iterations, "seconds": f"{b.seconds:.3f}"}
        for inst, (value, _, source), b in zip(instances, refs, bounds)
    ]


def start_bound(inst: Instance, start: list[list[int]] | None, iterations: int) -> dict | None:
    """The Lagrangian bound `jaxsat exact` prints beside its solver's: {method, value, iterations,
    seconds}, its steps aimed at `start`'s value (greedy's where None); None for 0 iterations."""
    if iterations == 0:
        return None
    if start is None:
        start = greedy_windows(inst)
    b = lagrangian_bounds([inst], [expected_value(inst, start)], iterations, starts=[start])[0]
    return {"method": "lagrangian", "value": b.bound, "iterations": b.iterations, "seconds": b.seconds}
