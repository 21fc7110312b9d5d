"""A schedule as a picture: one row per orbit, with its memory and energy use beside it.

Left panel, orbit-local time (seconds since the orbit's first window opens, so revolutions of
different satellites line up): every window of the orbit as a light bar; each chosen observation as
a bar from its start over its duration, coloured by its p; the setup time that must follow it
before the next observation as a thin dark bar (a gap between that bar and the next observation is
idle time). Right panel: memory and energy used / capacity for each orbit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..check import CheckReport
from ..instance import Instance
from .figures import pyplot, save_figure

ROW_HEIGHT_IN = 0.32  # figure inches per orbit row


def _orbit_rows(inst: Instance, orbits: range) -> list[str]:
    return [inst.orbits[k].label or f"orbit {k}" for k in orbits]


def plot_gantt(inst: Instance, schedule: dict, report: CheckReport, out: Path, orbits: range | None = None,
               title: str | None = None) -> None:
    """Write the Gantt chart of `schedule` for `orbits` (default: all) as PNG; `report` is the
    checker's verdict on it (feasible: its per-orbit memory and energy are drawn)."""
    plt = pyplot()
    import matplotlib
    from matplotlib import cm, colors

    orbits = orbits if orbits is not None else range(inst.num_orbits)
    rows = len(orbits)
    fig, (ax, usage) = plt.subplots(
        1, 2, figsize=(12, 1.6 + ROW_HEIGHT_IN * rows), gridspec_kw={"width_ratios": [5, 1]}, sharey=True,
        layout="constrained",
    )
    cmap = matplotlib.colormaps["viridis"]
    norm = colors.Normalize(0.0, 1.0)
    for row, k in enumerate(orbits):
        o = inst.orbits[k]
        y = rows - 1 - row
        origin = o.origin
        ax.barh(np.full(o.num_windows, y), o.end - o.start, left=o.start - origin, height=0.8,
                color="0.88", edgecolor="0.75", linewidth=0.3)
        seq = schedule["orbits"][k]
        for pos, obs in enumerate(seq):
            j = obs["window"]
            start = obs["start"] - origin
            ax.barh(y, o.duration[j], left=start, height=0.6, color=cmap(norm(o.p[j])), edgecolor="black", linewidth=0.3)
            if pos + 1 < len(seq):
                nxt = seq[pos + 1]["window"]
                ax.barh(y, o.setup_time[j, nxt], left=start + o.duration[j], height=0.18, color="firebrick")
        mem = report.memory_used[k] / o.memory_capacity if o.memory_capacity > 0 else 0.0
        energy = report.energy_used[k] / o.energy_capacity if o.energy_capacity > 0 else 0.0
        usage.barh(y + 0.2, mem, height=0.36, color="tab:blue")
        usage.barh(y - 0.2, energy, height=0.36, color="tab:orange")
    labels = _orbit_rows(inst, orbits)
    ax.set_yticks(range(rows), labels[::-1], fontsize=7 if rows > 30 else 9)
    ax.set_ylim(-0.7, rows - 0.3)
    ax.set_xlabel("seconds since the orbit's first window opens")
    ax.set_title(title or f"{inst.name}: expected value {report.value:.3f}, {report.observations} observations", fontsize=10)
    usage.axvline(1.0, color="black", linewidth=0.8)
    usage.set_xlim(0, 1.15)
    usage.set_xlabel("used / capacity")
    usage.legend(handles=[plt.Rectangle((0, 0), 1, 1, color="tab:blue"), plt.Rectangle((0, 0), 1, 1, color="tab:orange")],
                 labels=["memory", "energy"], loc="upper right", fontsize=7, framealpha=0.9)
    from matplotlib.patches import Patch

    ax.legend(handles=[Patch(facecolor="0.88", edgecolor="0.75", label="window"),
                       Patch(facecolor="firebrick", label="setup to the next observation")],
              loc="lower right", fontsize=7, framealpha=0.9)
    bar = fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=[ax, usage], pad=0.01, fraction=0.02)
    bar.set_label("p of a chosen observation (cloud-free probability)")
    save_figure(fig, out)
