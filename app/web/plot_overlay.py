"""Several jobs on one chart per plot (the compare page): tool path, joint angles, joint
velocities, tracking error and joint torques, one colour per job and one legend per figure,
below the panels (never over the data), naming each job in at most :data:`LABEL_CHARS`
characters (longer names end in an ellipsis; the page shows them whole). Its columns are chosen
from the names' lengths so that it fits the figure's width; the figure grows by its rows.

Drawn from the stored result documents only, like :mod:`app.web.plots`. Every line of job ``k``
carries the SVG id ``job-<k>-...`` (``set_gid``) and text is kept as text in SVG, so a reader
(or a test) can tell the series apart. Angles in rad, velocities in rad/s, torques in N m, time
in s; the tracking error is the one each job's verification measures (:mod:`app.web.tracking_error`:
q - q_d on paths, q - q_ref for point-to-point moves; rad).
"""

from __future__ import annotations

import io
import re
from collections.abc import Callable
from typing import Any

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from app.web.explain import name_parts
from app.web.plot_data import PlotUnavailable, series_array, tolerance
from app.web.plot_layout import DPI, FORMATS, LOCK, RC, grid, joint_axes
from app.web.tracking_error import tracking_error

MAX_JOBS = 6
VERSION = "o2"  # bump when these drawings change: old cached overlays are then ignored
LABEL_CHARS = 36  # a job's legend label at most (three such columns fit the 11 in figure)
_RC = {**RC, "svg.fonttype": "none"}
_LEGEND_PT = float(_RC["legend.fontsize"])
# Legend geometry in font sizes (em), matplotlib's defaults: handle, pad to the text, gap between
# columns, the frame's padding and its gap to the figure's edge; one row of text and its spacing.
_HANDLE_EM, _COLUMN_GAP_EM, _FRAME_EM, _ROW_EM = 2.0 + 0.8, 2.0, 2 * (0.4 + 0.5), 1.0 + 0.5
_KEY_PREFIX = re.compile(r"(?<=[\[ ])[\w.]+\.(?=\w+=)")
_CHAR_EM = 0.6  # above DejaVu Sans's mean width over the letters, digits and spaces of names (~0.55 em)


def _series(result: dict[str, Any]) -> dict[str, Any] | None:
    s = result.get("series")
    return s if s and s.get("time") else None


def _joint_count(runs: list[tuple[str, dict[str, Any]]], key: str) -> int:
    n = 0
    for _label, s in runs:
        y = series_array(s, key)
        if y is not None:
            n = max(n, y.shape[1])
    return n


def short_label(name: str, limit: int = LABEL_CHARS) -> str:
    """``name`` in at most ``limit`` characters: cut with an ellipsis, keeping a study point's
    trailing ``[path=value, ...]`` (it tells the points apart), its paths cut to their last
    field when that is needed to fit."""
    if len(name) <= limit:
        return name
    head, point = name_parts(name)
    if point:
        compact = _KEY_PREFIX.sub("", point)  # trajectory.duration=1.2 -> duration=1.2
        for values in (point, compact):
            room = limit - len(values) - 2
            if room >= 8:  # a shorter head says nothing
                return head[:room].rstrip(" ,;") + "… " + values
        if len(compact) < limit:
            return "…" + compact
    return name[: limit - 1].rstrip(" ,;") + "…"


def legend_columns(entries: list[str], width_in: float) -> int:
    """Columns of a legend of ``entries`` that fit a figure ``width_in`` (in) wide, from the
    longest entry's length; rows are balanced (5 entries in 3 columns: 3 + 2, not 4 + 1)."""
    em_across = width_in * 72.0 / _LEGEND_PT - _FRAME_EM
    entry = _HANDLE_EM + _CHAR_EM * max((len(e) for e in entries), default=1)
    fits = max(1, int((em_across + _COLUMN_GAP_EM) // (entry + _COLUMN_GAP_EM)))
    rows = -(-len(entries) // fits)
    return max(1, -(-len(entries) // max(rows, 1)))


def figure_size(name: str, job_labels: list[str], joints: int = 2) -> tuple[float, float]:
    """Figure size (in) of overlay ``name`` for jobs labelled ``job_labels`` and arms of up to
    ``joints`` joints: the joint panels in rows of :data:`app.web.plot_layout.MAX_COLUMNS`, plus the
    legend's rows below them."""
    entries = [*job_labels, "base"] if name == "path" else job_labels
    if name == "path":
        w, h = 10.0, 5.6
    else:
        rows, _ = grid(joints)
        w, h = 11.0, (4.6 if rows == 1 else 3.3 * rows + 0.6)
    legend_rows = -(-len(entries) // legend_columns(entries, w))
    return w, h + (legend_rows * _ROW_EM + _FRAME_EM) * _LEGEND_PT / 72.0


def pixel_size(name: str, job_labels: list[str], joints: int = 2) -> tuple[int, int]:
    """Width and height (px) of the PNG of overlay ``name`` (for the img tag's layout)."""
    w, h = figure_size(name, job_labels, joints)
    return round(w * DPI), round(h * DPI)


def _legend(fig: Figure, name: str, drawn: list[tuple[int, str]]) -> None:
    """The figure's one legend, below its panels: a line in each drawn job's colour. Columns by
    :func:`legend_columns`, fewer if the drawn text is still wider than the figure (names of
    wide letters only)."""
    handles: list[Any] = [Line2D([], [], color=f"C{k}", lw=2) for k, _label in drawn]
    names = [label for _k, label in drawn]
    if name == "path":
        handles.append(Line2D([], [], color="k", marker="s", ms=9, ls="none"))
        names.append("base")
    renderer = fig.canvas.get_renderer()
    for ncols in range(legend_columns(names, fig.get_figwidth()), 0, -1):
        legend = fig.legend(handles, names, loc="outside lower center", ncols=ncols)
        if ncols == 1 or legend.get_window_extent(renderer).width <= fig.bbox.width:
            return
        legend.remove()


def _per_joint(
    fig: Figure,
    runs: list[tuple[str, dict[str, Any]]],
    key: str,
    key_d: str | None,
    unit: str,
    what: str,
    title: str,
    colours: list[int] | None = None,
) -> list[tuple[int, str]]:
    """One panel per joint (rows of :data:`app.web.plot_layout.MAX_COLUMNS`); in each, every job's
    ``key`` (solid) and ``key_d`` (dashed, thin), job ``i`` in colour ``C<colours[i]>`` (default
    ``C<i>``). Returns the ``(colour index, label)`` of each job drawn."""
    n = _joint_count(runs, key)
    if n == 0:
        raise PlotUnavailable(f"no {key} series in these jobs")
    axes = joint_axes(fig, n)
    drawn = []
    for k, (label, s) in zip(colours or range(len(runs)), runs, strict=True):
        t = np.asarray(s["time"], dtype=float)
        y = series_array(s, key)
        y_d = series_array(s, key_d) if key_d else None
        if y is None:
            continue
        drawn.append((k, label))
        for j in range(min(n, y.shape[1])):
            (line,) = axes[j].plot(t, y[:, j], "-", color=f"C{k}", lw=2)
            line.set_gid(f"job-{k}-joint-{j}")
            if y_d is not None:
                axes[j].plot(t, y_d[:, j], "--", color=f"C{k}", lw=1, alpha=0.7)
    for j, ax in enumerate(axes):
        ax.set_title(f"joint {j + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{what} {j + 1} ({unit})")
    fig.suptitle(title)
    return drawn


Drawn = list[tuple[int, str]]  # (colour index, legend label) of each job a figure draws


def _angles(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> Drawn:
    title = "Joint angles of each job (dashed: desired; point-to-point: initial guess)"
    return _per_joint(fig, runs, "q", "q_d", "rad", "angle", title)


def _velocities(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> Drawn:
    title = "Joint angular velocities of each job (dashed: desired)"
    return _per_joint(fig, runs, "qdot", "qdot_d", "rad/s", "angular velocity", title)


def _torques(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> Drawn:
    drawn = _per_joint(fig, runs, "torque", None, "N m", "torque", "Applied joint torques of each job")
    for k, (_label, s) in enumerate(runs):  # each job's envelope, thin and in its colour
        t = np.asarray(s["time"], dtype=float)
        lo, hi = series_array(s, "torque_min"), series_array(s, "torque_max")
        if lo is None or hi is None:
            continue
        for j, ax in enumerate(fig.axes[: lo.shape[1]]):
            ax.plot(t, hi[:, j], ":", color=f"C{k}", lw=1)
            ax.plot(t, lo[:, j], ":", color=f"C{k}", lw=1)
    fig.suptitle("Applied joint torques of each job (dotted: its speed-dependent envelope)")
    return drawn


def _error(fig: Figure, runs: list[tuple[str, dict[str, Any]]], results: list[dict[str, Any]]) -> Drawn:
    errors, measured = [], []
    for k, ((label, s), result) in enumerate(zip(runs, results, strict=True)):
        err = tracking_error(result, s)
        if err is not None:
            errors.append((label, {"time": s["time"], "e": err.e.tolist()}))
            measured.append((k, result, err))
    if not errors:
        raise PlotUnavailable("no angle series in these jobs")
    symbols = " / ".join(dict.fromkeys(err.symbol for _k, _r, err in measured))
    title = f"Tracking error {symbols} of each job"
    colours = [k for k, _r, _e in measured]  # a job without an error keeps the others' colours
    drawn = _per_joint(fig, errors, "e", None, "rad", "tracking error", title, colours)
    for k, result, err in measured:
        tol = tolerance(result)
        if tol is None:
            continue
        for ax in fig.axes:
            if err.final_only:  # checked at the goal only: an interval at t_f, not a band
                ax.errorbar([err.time[-1]], [0.0], yerr=[tol], color=f"C{k}", capsize=6, lw=1)
            else:
                ax.axhline(tol, color=f"C{k}", ls=":", lw=1)
                ax.axhline(-tol, color=f"C{k}", ls=":", lw=1)
    notes = []
    if any(not err.final_only for _k, _r, err in measured):
        notes.append("paths: q - q_d, dotted ±ε")
    if any(err.final_only for _k, _r, err in measured):
        notes.append("point-to-point: q - q_ref, ±ε at t_f")
    fig.suptitle(f"Tracking error of each job ({'; '.join(notes)})")
    return drawn


def _path(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> Drawn:
    ax = fig.subplots()
    drawn = []
    for k, (label, s) in enumerate(runs):
        tool, tool_d = series_array(s, "tool_xy"), series_array(s, "tool_xy_d")
        if tool is None:
            continue
        (line,) = ax.plot(tool[:, 0], tool[:, 1], "-", color=f"C{k}", lw=2)
        line.set_gid(f"job-{k}-tool")
        if tool_d is not None:
            ax.plot(tool_d[:, 0], tool_d[:, 1], "--", color=f"C{k}", lw=1, alpha=0.7)
        drawn.append((k, label))
    if not drawn:
        raise PlotUnavailable("no tool path in these jobs")
    ax.plot([0], [0], "ks", ms=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Simulated tool path of each job (dashed: desired)")
    return drawn


OVERLAYS: dict[str, Callable[[Figure, list[tuple[str, dict[str, Any]]], list[dict[str, Any]]], Drawn]] = {
    "path": _path,
    "angles": _angles,
    "velocities": _velocities,
    "error": _error,
    "torques": _torques,
}


def labels(names: list[str], ids: list[str]) -> list[str]:
    """One legend label per job: its name (:func:`short_label`), with the short id when the
    shortened names repeat, or the short id alone for an unnamed job."""
    shorts = [short_label(n) for n in names]
    out = []
    for name, short, job_id in zip(names, shorts, ids, strict=True):
        if not name:
            out.append(job_id[:8])
        elif shorts.count(short) > 1:
            out.append(f"{short_label(name, LABEL_CHARS - 11)} ({job_id[:8]})")
        else:
            out.append(short)
    return out


def _figure(jobs: list[tuple[str, dict[str, Any]]], name: str) -> Figure:
    """The figure of overlay ``name`` (drawn under :data:`app.web.plot_layout.LOCK` and :data:`_RC`)."""
    draw = OVERLAYS[name]
    runs = [(label, s) for label, r in jobs if (s := _series(r)) is not None]
    if not runs:
        raise PlotUnavailable("none of these jobs has a simulated time series")
    size = figure_size(name, [label for label, _s in runs], _joint_count(runs, "q"))
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    _legend(fig, name, draw(fig, runs, [r for _label, r in jobs if _series(r) is not None]))
    return fig


def overlay_figure(jobs: list[tuple[str, dict[str, Any]]], name: str) -> Figure:
    """The laid-out figure of :func:`render_overlay` (for reading its artists' extents)."""
    with LOCK, matplotlib.rc_context(_RC):
        fig = _figure(jobs, name)
        fig.canvas.draw()
    return fig


def render_overlay(jobs: list[tuple[str, dict[str, Any]]], name: str, fmt: str = "png") -> bytes:
    """Plot ``name`` with every job of ``jobs`` (``(label, result)``) on the same axes, PNG or SVG.
    Raises ``KeyError`` (unknown plot or format) or :class:`app.web.plot_data.PlotUnavailable`."""
    if name not in OVERLAYS or fmt not in FORMATS:
        raise KeyError(name if name not in OVERLAYS else fmt)
    with LOCK, matplotlib.rc_context(_RC):
        fig = _figure(jobs, name)
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, metadata={"Date": None} if fmt == "svg" else None)
    return buf.getvalue()
