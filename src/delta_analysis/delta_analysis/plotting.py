"""Shared style of the project's figures: a bare ``matplotlib.figure.Figure`` (no pyplot state,
so it works headless and in worker processes), log axes labelled 0.5, 1, 2 rather than
5 x 10^-1, numbers in labels to three significant digits, and one way to save.

Used by ``delta_analysis.study_figures`` (the studies' drawings); ``delta_analysis.figures``
(the run report) draws on the same Figure API.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")  # before anything draws; a no-op when a backend is already in use

from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

DPI = 110
"""Resolution of the studies' PNG figures [dots per inch]."""


def subplots(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] | None = None,
    constrained_layout: bool = False,
    **subplot_kw: Any,
) -> tuple[Figure, Any]:
    """A new bare Figure and its grid of axes, as ``pyplot.subplots`` returns them (one axes,
    or an array of them), without registering the figure with pyplot."""
    fig = Figure(figsize=figsize, layout="constrained" if constrained_layout else None)
    return fig, fig.subplots(nrows, ncols, **subplot_kw)


def save(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` (PNG by its suffix); returns the path."""
    fig.savefig(path, dpi=dpi)
    return Path(path)


def plain_format() -> FuncFormatter:
    """Tick labels as ``%g`` (0.5, 1, 2, 100)."""
    return FuncFormatter(lambda v, _: f"{v:g}")


def null_format() -> NullFormatter:
    """No tick labels (for minor ticks)."""
    return NullFormatter()


def plain_ticks(ax: Any, axes: str = "xy") -> None:
    """Log axes of ``ax`` (those named in ``axes``) ticked at 1, 2, 5 per decade and labelled
    0.5, 1, 2 rather than 5 x 10^-1; linear axes are left alone."""
    for name in axes:
        axis = ax.xaxis if name == "x" else ax.yaxis
        if (ax.get_xscale() if name == "x" else ax.get_yscale()) != "log":
            continue
        axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(plain_format())
        axis.set_minor_formatter(null_format())


def fmt(value: float | str, digits: int = 3) -> str:
    """``value`` to ``digits`` significant digits for a label or a table ('inf' for +inf; a
    string as it is)."""
    if isinstance(value, str):
        return value
    if not math.isfinite(value):
        return "inf" if value > 0 else str(value)
    return f"{value:.{digits}g}"
