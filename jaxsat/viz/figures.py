"""What every picture shares: a headless backend, plain text (no mathtext) and an atomic write
in the format the file name asks for."""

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
    matplotlib.rcParams["text.parse_math"] = False  # names are text: "$" in an instance name is not TeX
    import matplotlib.pyplot as plt

    return plt


FIGURE_SUFFIXES = (".png", ".svg", ".pdf")  # the formats a picture may be written in, by its suffix


def save_figure(fig, out: Path, dpi: int = 110) -> None:
    """Render `fig` in memory in the format of `out`'s suffix (FIGURE_SUFFIXES; PNG otherwise) and
    write it atomically (never a half-written picture); close it."""
    from ..results.files import write_atomic

    suffix = Path(out).suffix.lower()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=suffix[1:] if suffix in FIGURE_SUFFIXES else "png")
    pyplot().close(fig)
    write_atomic(Path(out), buf.getvalue())
