"""What every picture shares: a headless backend and an atomic PNG write."""

from __future__ import annotations

import io
from pathlib import Path


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed); a clear error without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        raise RuntimeError("plots need matplotlib: pip install 'jaxsat[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, out: Path, dpi: int = 110) -> None:
    """Render `fig` to PNG in memory and write it atomically (never a half-written picture); close it."""
    from ..results.files import write_atomic

    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png")
    pyplot().close(fig)
    write_atomic(Path(out), buf.getvalue())
