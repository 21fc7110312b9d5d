"""What `jaxsat bound` reports per instance: a schedule's value (greedy's, or one from a solve
folder), the bound, the gap 1 - value / bound, how it was bounded (a proof of the optimum where
the instance is small enough, bound/proof.py, else the Lagrangian bound) and the seconds it took."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from ..baselines.greedy import greedy_windows, solve_greedy
from ..check import check_schedule, document_windows, expected_value, load_schedule
from ..errors import InstanceError
from ..instance import Instance
from ..parallel.devices import available_cores
from .gap import lower_bound, relative_gap
from .lagrange import lagrangian_bounds
from .proof import prove_all

COLUMNS = ("instance", "value", "bound", "gap", "method", "source", "iterations", "seconds")


def reference_schedules(instances: Sequence[Instance], folder: Path | None) -> list[tuple[float, list[list[int]], str]]:
    """(value, window sequences, where from) per instance: `folder`/<name>.schedule.json, checked
    against the instance (a missing or infeasible one is an error naming it), or greedy's."""
    out = []
    for inst in instances:
        if folder is None:
            r = solve_greedy(inst)
            out.append((r.report.value, document_windows(r.document), "greedy"))
            continue
        path = folder / f"{inst.name}.schedule.json"
        if not path.is_file():
            raise InstanceError(str(path), "--schedules", f"no schedule for {inst.name!r} in {folder}")
        doc = load_schedule(path)
        report = check_schedule(inst, doc)
        if not report.feasible:
            raise InstanceError(str(path), "$", f"infeasible ({len(report.violations)} violations): {report.violations[0]}")
        out.append((report.value, document_windows(doc), str(path)))
    return out


def bound_rows(instances: Sequence[Instance], folder: Path | None = None, iterations: int = 300,
               grid_step: float | None = None, labels: int | None = None, devices: int | None = None,
               proof_sets: int = 0, proof_effort: float = 2.0) -> list[dict]:
    """One row per instance. `proof_sets` > 0: instances with at most that many window sets are
    first proven (CP-SAT, `proof_effort` deterministic seconds each, hinted with the schedule);
    a proven optimum is their bound, and the Lagrangian bound runs for the others only."""
    refs = reference_schedules(instances, folder)
    attempts = prove_all(instances, [s for _, s, _ in refs], proof_sets, effort=proof_effort, lanes=available_cores()) if proof_sets else [None] * len(instances)
    proofs = [a if a is not None and a.proven else None for a in attempts]
    left = [i for i, p in enumerate(proofs) if p is None]
    found = lagrangian_bounds([instances[i] for i in left], [refs[i][0] for i in left], iterations,
                              starts=[refs[i][1] for i in left], grid_step=grid_step, labels=labels, devices=devices) if left else []
    lagrange = dict(zip(left, found))
    rows = []
    for i, (inst, (value, _, source)) in enumerate(zip(instances, refs)):
        p = proofs[i]
        bound, method, steps, seconds = ((p.bound, "proof", 0, p.seconds) if p is not None else
                                         (lagrange[i].bound, "lagrange", lagrange[i].iterations, lagrange[i].seconds))
        if p is None and attempts[i] is not None:  # an unproven attempt's CP-SAT bound, where it is the lower
            bound, method = lower_bound(bound, attempts[i].solver_bound)
        rows.append({"instance": inst.name, "value": f"{value:.6f}", "bound": f"{bound:.6f}",
                     "gap": f"{100 * relative_gap(value, bound):.3f}%", "method": method, "source": source,
                     "iterations": steps, "seconds": f"{seconds:.3f}"})
    return rows


def start_bound(inst: Instance, start: list[list[int]] | None, iterations: int) -> dict | None:
    """The Lagrangian bound `jaxsat exact` prints beside its solver's: {method, value, iterations,
    seconds}, its steps aimed at `start`'s value (greedy's where None); None for 0 iterations."""
    if iterations == 0:
        return None
    if start is None:
        start = greedy_windows(inst)
    b = lagrangian_bounds([inst], [expected_value(inst, start)], iterations, starts=[start])[0]
    return {"method": "lagrangian", "value": b.bound, "iterations": b.iterations, "seconds": b.seconds}
