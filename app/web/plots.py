"""Plots of a result document (matplotlib, Agg), the figures of the paper and a few more.

Every plot is drawn from the stored result document only (``series``, ``gains``,
``verification``); the arm is drawn with :meth:`app.solver.robots.arms.PlanarArm.link_points`.
:data:`PLOTS` names them (the drawings: :mod:`app.web.plot_arm`, :mod:`app.web.plot_joints`,
:mod:`app.web.plot_error`, :mod:`app.web.plot_gains`); :func:`available` says which a result
can draw and :func:`render` draws one. :func:`cached_plot` renders a plot once and keeps it under
``<data_dir>/plots/<job id>/`` (results never change once written, so the cache needs no
invalidation beyond :data:`VERSION`).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.db.summary import result_parts
from app.schemas.verification import figures_of
from app.services.file_cache import HeavyReads, cached_file
from app.web.plot_arm import draw_arm_3d, draw_path
from app.web.plot_data import dof
from app.web.plot_error import draw_error, draw_error_tube, draw_robustness
from app.web.plot_gains import draw_coefficients
from app.web.plot_joints import draw_angles, draw_torques, draw_velocities
from app.web.plot_layout import DPI, FORMATS, LOCK, RC, grid

RENDERS: dict[str, int] = {}  # renders per plot name in this process (tests, diagnostics)
VERSION = "v3"  # bump when the drawings change: old cache files are then ignored


@dataclass(frozen=True)
class PlotSpec:
    """One plot: its title, what the image shows (alt text) and its drawing function."""

    title: str
    alt: str
    needs: str  # "series", "gains", "verification", "spatial" (a urdf arm's 3-D series) or "robust"
    draw: Callable[[Figure, dict[str, Any]], None]


PLOTS: dict[str, PlotSpec] = {
    "path": PlotSpec(
        "Tool path",
        "Tool path in the x-y plane: simulated and desired, with the arm drawn at six instants",
        "series",
        draw_path,
    ),
    "spatial": PlotSpec(
        "Arm in 3-D",
        "The spatial arm seen from above (x-y) and from the side (x-z) at six instants, with the tool paths",
        "spatial",
        draw_arm_3d,
    ),
    "angles": PlotSpec(
        "Joint angles",
        "Joint angles over time, simulated closed loop against the desired path, one panel per joint",
        "series",
        draw_angles,
    ),
    "velocities": PlotSpec(
        "Joint velocities",
        "Joint angular velocities over time, simulated against desired, one panel per joint",
        "series",
        draw_velocities,
    ),
    "error": PlotSpec(
        "Tracking error",
        "Joint-angle tracking error over time (from the desired path, or for a point-to-point move from the"
        " optimised reference with the tolerance at the goal) and the worst point marked",
        "series",
        draw_error,
    ),
    "torques": PlotSpec(
        "Joint torques",
        "Applied joint torques over time inside the speed-dependent torque envelope, one panel per joint",
        "series",
        draw_torques,
    ),
    "coefficients": PlotSpec(
        "Controller coefficients",
        "Time-varying Galerkin coefficients grouped by monomial type; unused ones dotted",
        "gains",
        draw_coefficients,
    ),
    "robustness": PlotSpec(
        "Robustness",
        "Worst tracking error and torque violation of the nominal and perturbed-plant simulations",
        "verification",
        draw_robustness,
    ),
    "tube": PlotSpec(
        "Error tube",
        "Tracking error over time of the nominal plant and the band spanned by the uncertainty set, with the tolerance",
        "robust",
        draw_error_tube,
    ),
}

_WIDE = {"angles", "velocities", "torques", "coefficients", "robustness", "spatial"}
_PER_JOINT = {"angles", "velocities", "torques"}


def _size(name: str, joints: int = 2) -> tuple[float, float]:
    """Figure size (in) of plot ``name`` for an arm of ``joints`` joints: the per-joint plots
    grow a row of panels (and a figure legend) per :data:`app.web.plot_layout.MAX_COLUMNS` joints."""
    rows, _ = grid(joints)
    if name in _PER_JOINT and rows > 1:
        return (11.0, 3.3 * rows + 1.3)
    return (11.0, 4.6) if name in _WIDE else (10.0, 5.6)


def pixel_size(name: str, joints: int = 2) -> tuple[int, int]:
    """Width and height (px) of the PNG of plot ``name`` (for the img tag's layout)."""
    w, h = _size(name, joints)
    return round(w * DPI), round(h * DPI)


def has_robustness_runs(verification: dict[str, Any] | None) -> bool:
    """Whether a result's verification has figures and perturbed-plant runs (what the robustness
    chart compares: without any it would be one nominal bar)."""
    ver = figures_of(verification)
    return ver is not None and ver.max_tracking_error is not None and bool(ver.robustness)


def available(result: dict[str, Any] | None, parts: dict[str, Any] | None = None) -> list[str]:
    """Names of the plots this result can draw, in page order. With ``parts`` (the row's
    ``result_parts``), ``result`` may be the result summary: nothing large is read."""
    if not result:
        return []
    parts = result_parts(result) if parts is None else parts
    series = parts.get("series") or {}
    have = {
        "series": int(series.get("samples") or 0) > 0,
        "gains": bool((parts.get("gains") or {}).get("coefficients")),
        "verification": has_robustness_runs(result.get("verification")),
        "spatial": bool(series.get("spatial")),
        "robust": bool((result.get("robust") or {}).get("scenarios")),
    }
    return [name for name, spec in PLOTS.items() if have[spec.needs]]


def render(result: dict[str, Any], name: str, fmt: str = "png") -> bytes:
    """One plot as PNG or SVG bytes. Raises ``KeyError`` (unknown name or format) or
    :class:`app.web.plot_data.PlotUnavailable`."""
    spec = PLOTS[name]
    if fmt not in FORMATS:
        raise KeyError(fmt)
    with LOCK, matplotlib.rc_context(RC):
        fig = Figure(figsize=_size(name, dof(result)), dpi=DPI, layout="constrained")
        FigureCanvasAgg(fig)
        spec.draw(fig, result)
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, metadata={"Date": None} if fmt == "svg" else None)
    return buf.getvalue()


def cache_path(data_dir: Path, job_id: str, name: str, fmt: str) -> Path:
    return Path(data_dir) / "plots" / job_id / f"{VERSION}-{name}.{fmt}"


def cached_plot(
    data_dir: Path, job_id: str, result: dict[str, Any], name: str, fmt: str, heavy: HeavyReads | None = None
) -> Path:
    """The plot file, rendered once on first request (:func:`app.services.file_cache.cached_file`:
    atomic write, concurrent first requests render it once; in a ``heavy`` slot when given)."""

    def draw() -> bytes:
        data = render(result, name, fmt)
        RENDERS[name] = RENDERS.get(name, 0) + 1
        return data

    return cached_file(cache_path(data_dir, job_id, name, fmt), draw, heavy)
