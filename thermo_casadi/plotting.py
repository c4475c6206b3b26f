"""Figure helpers shared by every command that writes a PNG.

Figures are built with :class:`matplotlib.figure.Figure` and an Agg canvas,
never through ``pyplot``, so writing a report works on a machine without a
display and never touches the GUI's backend. Matplotlib is imported when a
figure is made, not with this module: a process that only computes (a Dask
worker running robustness chunks imports the report modules through the
study's) does not pay its ~0.4 s import.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

from .safepath import write_atomic

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def new_figure(
    rows: int = 1, cols: int = 1, *, width: float = 9.0, height: float = 6.0, sharex: bool = True
) -> tuple[Figure, list]:
    """A figure with a grid of axes, ready for :func:`save_figure`.

    Parameters
    ----------
    rows, cols
        Grid of axes.
    width, height
        Size in inches.
    sharex
        Share the x axis between the axes.

    Returns
    -------
    tuple
        ``(figure, axes)`` with the axes as a flat list.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False).ravel().tolist()
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, axes


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG (parent folders are created) and return the path."""
    path = Path(path)
    buf = io.BytesIO()  # rendered first, then written atomically: never through a planted link
    fig.savefig(buf, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return write_atomic(path, buf.getvalue())


def ensure_span(ax: Axes, span: float) -> None:
    """Widen ``ax``'s y range to at least ``span`` around its centre.

    Matplotlib fits the axis to the data, so a quantity that barely moves
    (a phase margin from 70.65 to 70.95 deg) fills the panel and a flat line
    looks steep. Call it after plotting, with the smallest change worth seeing.

    Parameters
    ----------
    ax
        The axes.
    span
        Smallest y range shown, in data units.
    """
    lo, hi = ax.get_ylim()
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - 0.5 * span, mid + 0.5 * span)
