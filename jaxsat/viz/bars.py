"""Grouped bars of "% of best known value" per set: the experiment's Figures 4 and 5."""

from __future__ import annotations

from pathlib import Path

from .figures import pyplot, save_figure


def plot_percent_bars(out: Path, title: str, set_names: list[str], series: dict[str, list[float | None]]) -> None:
    """One group of bars per set, one bar per solver label (a missing value draws as 0)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(set_names) + 2) + 1.8, 4.2))
    width = 0.8 / max(1, len(series))
    for n, (label, values) in enumerate(series.items()):
        xs = [i + (n - (len(series) - 1) / 2) * width for i in range(len(set_names))]
        ax.bar(xs, [v if v is not None else 0.0 for v in values], width, label=label)
    lows = [v for vs in series.values() for v in vs if v is not None]
    ax.set_ylim(max(0.0, min(lows, default=0.0) - 5.0), 100.5)
    ax.set_xticks(range(len(set_names)), set_names)
    ax.set_ylabel("% of best known value")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    save_figure(fig, out)
