"""What `jaxsat simulate` says about a schedule's cloud draws: the printed lines and the JSON file."""

from __future__ import annotations

from pathlib import Path

from ..instance import Instance
from ..provenance import runtime_info
from .monte_carlo import Realisations


def _label(inst: Instance, i: int) -> str:
    return inst.task_labels[i] if inst.task_labels else f"task {i}"


def summary_lines(inst: Instance, schedule_path: Path, r: Realisations, tasks: int = 20) -> list[str]:
    """The realised-profit summary, then P(seen) of the `tasks` least likely observed tasks (-1: all)."""
    q = r.quantiles()
    z = (r.mean - r.expected_value) / r.standard_error if r.standard_error > 0 else 0.0
    lines = [
        f"{schedule_path}: {int(r.observations.sum())} observations of {int((r.observations > 0).sum())} tasks; "
        f"expected value {r.expected_value:.6f}",
        f"{r.draws} cloud draws (seed {r.seed}): mean realised profit {r.mean:.6f} "
        f"(standard error {r.standard_error:.6f}; {z:+.2f} standard errors from the expected value)",
        f"standard deviation {r.std:.6f}; quantiles 5% {q[0.05]:g}, 50% {q[0.5]:g}, 95% {q[0.95]:g}",
    ]
    observed = sorted((i for i in range(inst.num_tasks) if r.observations[i] > 0), key=lambda i: (r.seen_probability[i], i))
    shown = observed if tasks < 0 else observed[:tasks]
    if shown:
        which = "all" if len(shown) == len(observed) else f"the {len(shown)} least likely of {len(observed)}"
        lines.append(f"P(seen) per task ({which} observed tasks; {inst.num_tasks - len(observed)} tasks not observed):")
        width = max(len(_label(inst, i)) for i in shown)
        lines.append(f"  {'task':<{width}}  {'profit':>8}  {'obs':>3}  {'drawn':>7}  {'exact':>7}")
        lines += [f"  {_label(inst, i):<{width}}  {inst.profit[i]:>8g}  {r.observations[i]:>3d}  {r.seen_rate[i]:>7.4f}  "
                  f"{r.seen_probability[i]:>7.4f}" for i in shown]
    return lines


def simulation_document(inst: Instance, schedule_path: Path, r: Realisations) -> dict:
    """The `jaxsat.simulation.v1` JSON: every number, per task too, with versions."""
    return {
        "format": "jaxsat.simulation.v1",
        "instance": inst.name,
        "schedule": str(schedule_path),
        "draws": r.draws,
        "seed": r.seed,
        "expected_value": r.expected_value,
        "mean": r.mean,
        "std": r.std,
        "standard_error": r.standard_error,
        "quantiles": {f"{k:g}": v for k, v in r.quantiles().items()},
        "tasks": [
            {"task": i, "label": _label(inst, i), "profit": float(inst.profit[i]), "observations": int(r.observations[i]),
             "seen_rate": float(r.seen_rate[i]), "seen_probability": float(r.seen_probability[i])}
            for i in range(inst.num_tasks)
        ],
        "runtime": runtime_info(),
    }
