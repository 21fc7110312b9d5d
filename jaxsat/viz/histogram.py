"""The distribution of realised profit over cloud draws (`jaxsat simulate --plot`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..clouds import Realisations
from .figures import pyplot, save_figure


def plot_histogram(r: Realisations, out: Path, title: str) -> None:
    """Histogram of `r.profits` with the expected value and the 5 / 50 / 95 % quantiles marked."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    values = np.unique(r.profits)
    # integer-valued profits over a short range (the usual case) get one bar per value; others 60 bins
    one_per_value = np.all(values == np.round(values)) and values.max() - values.min() < 200
    bins = np.arange(values.min() - 0.5, values.max() + 1.5) if one_per_value else 60
    ax.hist(r.profits, bins=bins, color="tab:blue", alpha=0.75)
    ax.axvline(r.expected_value, color="black", linewidth=1.5, label=f"expected value {r.expected_value:.3f}")
    for q, v in r.quantiles().items():
        ax.axvline(v, color="firebrick", linestyle="--", linewidth=1, label=f"{q:.0%} quantile {v:g}")
    ax.set_xlabel("realised profit")
    ax.set_ylabel(f"draws (of {r.draws}, seed {r.seed})")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out)
