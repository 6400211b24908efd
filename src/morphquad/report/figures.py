"""Shared figure helpers: figures drawn without pyplot (no backend is selected and no global
state is changed, so importing this module leaves a notebook's matplotlib setup alone), one
style applied inside :func:`styled` only, atomic PNG output."""

from __future__ import annotations

import functools
import io
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from morphquad.io_utils import atomic_write

STYLE = {
    "figure.dpi": 110,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "font.size": 9,
    "legend.fontsize": 8,
    "axes.titlesize": 10,
}
"""The rcParams the report's figures are drawn with (applied in a context, never globally)."""

F = TypeVar("F", bound=Callable[..., Any])


def styled(fn: F) -> F:
    """Run a plotting function inside ``matplotlib.rc_context(STYLE)``, with missing-glyph
    warnings (scenario names in scripts the font lacks) silenced."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        import matplotlib

        with matplotlib.rc_context(STYLE), warnings.catch_warnings():  # type: ignore[arg-type]
            warnings.filterwarnings("ignore", message=".*[Gg]lyph.*missing.*")
            return fn(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


def save_figure(fig: Any, path: str | Path) -> Path:
    """Render ``fig`` to PNG and write it atomically.

    A figure with a layout engine (every figure of :func:`new_figure`, :func:`new_3d_figure`) is
    rendered once at its own size; a figure without one is written with ``bbox_inches="tight"``,
    which renders it twice (once to find its extent)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*[Gg]lyph.*missing.*")
        fig.savefig(buf, format="png", bbox_inches=None if fig.get_layout_engine() is not None else "tight")
    return atomic_write(path, lambda fh: fh.write(buf.getvalue()))


def new_figure(rows: int = 1, cols: int = 1, *, width_in: float = 7.0, height_in: float = 4.5, **kw: Any):
    """A figure (not registered with pyplot) and its axes array (always 2-D)."""
    from matplotlib.figure import Figure

    kw.setdefault("layout", "constrained")
    sharex = kw.pop("sharex", False)
    fig = Figure(figsize=(width_in, height_in), **kw)
    axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex)
    return fig, axes


def new_3d_figure(*, width_in: float = 8.0, height_in: float = 6.5):
    """A figure with one 3-D axes."""
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the projection)

    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    return fig, fig.add_subplot(111, projection="3d")
