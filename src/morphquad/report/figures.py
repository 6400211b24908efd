"""Shared figure helpers: headless backend, consistent style, atomic PNG output."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from morphquad.io_utils import atomic_write  # noqa: E402

plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9,
                     "legend.fontsize": 8, "axes.titlesize": 10})


def save_figure(fig, path: str | Path) -> Path:
    """Render ``fig`` to PNG and write it atomically; closes the figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return atomic_write(path, lambda fh: fh.write(buf.getvalue()))


def new_figure(rows: int = 1, cols: int = 1, *, width_in: float = 7.0, height_in: float = 4.5, **kw):
    """A figure and its axes array (always 2-D)."""
    kw.setdefault("layout", "constrained")
    fig, axes = plt.subplots(rows, cols, figsize=(width_in, height_in), squeeze=False, **kw)
    return fig, axes
