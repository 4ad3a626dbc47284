"""The figures' common ground: matplotlib's Agg backend and style, the output formats and
resolution, the lock around drawing, and the joint panels (rows of :data:`MAX_COLUMNS`)."""

from __future__ import annotations

import threading
from typing import Any

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure

DPI = 110
FORMATS = {"png": "image/png", "svg": "image/svg+xml"}
RC = {
    "font.size": 12,
    "axes.titlesize": 13,
    "axes.labelsize": 12,
    "legend.fontsize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "svg.hashsalt": "dlcc",  # deterministic SVG ids
}
LOCK = threading.Lock()  # rcParams are process-global: one drawing at a time
MAX_COLUMNS = 3  # joint panels per row: more joints wrap into rows (small multiples)


def grid(n: int) -> tuple[int, int]:
    """(rows, columns) of the panels of ``n`` joints."""
    cols = min(max(n, 1), MAX_COLUMNS)
    return -(-max(n, 1) // cols), cols


def joint_axes(fig: Figure, n: int, sharey: bool = False) -> list[Any]:
    """One panel per joint, in rows of :data:`MAX_COLUMNS`; the grid's spare cells removed."""
    rows, cols = grid(n)
    axes = list(fig.subplots(rows, cols, squeeze=False, sharey=sharey).ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    return axes[:n]


def joint_legends(fig: Figure, axes: list[Any], loc: str = "best") -> None:
    """A legend in each panel for one row of joints; beyond, one legend for the whole figure
    (every panel draws the same series) below the panels."""
    if len(axes) <= MAX_COLUMNS:
        for ax in axes:
            ax.legend(loc=loc)
        return
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4))
