"""Several jobs on one chart per plot (the compare page): tool path, joint angles, joint
velocities, tracking error and joint torques, one colour per job and a legend naming each job.

Drawn from the stored result documents only, like :mod:`app.web.plots`. Every line of job ``k``
carries the SVG id ``job-<k>-...`` (``set_gid``) and text is kept as text in SVG, so a reader
(or a test) can tell the series apart. Angles in rad, velocities in rad/s, torques in N m, time
in s; the tracking error is the one each job's verification measures (:mod:`app.web.tracking_error`:
q - q_d on paths, q - q_ref for point-to-point moves; rad).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.web import plots
from app.web.tracking_error import tracking_error

MAX_JOBS = 6
_RC = {**plots._RC, "svg.fonttype": "none"}


def _series(result: dict[str, Any]) -> dict[str, Any] | None:
    s = result.get("series")
    return s if s and s.get("time") else None


def _joint_count(runs: list[tuple[str, dict[str, Any]]], key: str) -> int:
    n = 0
    for _label, s in runs:
        y = plots._arr(s, key)
        if y is not None:
            n = max(n, y.shape[1])
    return n


def _per_joint(
    fig: Figure, runs: list[tuple[str, dict[str, Any]]], key: str, key_d: str | None, unit: str, what: str, title: str
) -> None:
    """One panel per joint; in each, every job's ``key`` (solid) and ``key_d`` (dashed, thin)."""
    n = _joint_count(runs, key)
    if n == 0:
        raise plots.PlotUnavailable(f"no {key} series in these jobs")
    axes = list(fig.subplots(1, n, squeeze=False)[0])
    for k, (label, s) in enumerate(runs):
        t = np.asarray(s["time"], dtype=float)
        y = plots._arr(s, key)
        y_d = plots._arr(s, key_d) if key_d else None
        if y is None:
            continue
        for j in range(min(n, y.shape[1])):
            (line,) = axes[j].plot(t, y[:, j], "-", color=f"C{k}", lw=2, label=label)
            line.set_gid(f"job-{k}-joint-{j}")
            if y_d is not None:
                axes[j].plot(t, y_d[:, j], "--", color=f"C{k}", lw=1, alpha=0.7, label=f"{label} (desired)")
    for j, ax in enumerate(axes):
        ax.set_title(f"joint {j + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{what} {j + 1} ({unit})")
    axes[0].legend(loc="best", fontsize=9)
    fig.suptitle(title)


def _angles(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> None:
    title = "Joint angles of each job (dashed: desired; point-to-point: initial guess)"
    _per_joint(fig, runs, "q", "q_d", "rad", "angle", title)


def _velocities(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> None:
    title = "Joint angular velocities of each job (dashed: desired)"
    _per_joint(fig, runs, "qdot", "qdot_d", "rad/s", "angular velocity", title)


def _torques(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> None:
    _per_joint(fig, runs, "torque", None, "N m", "torque", "Applied joint torques of each job")
    for k, (_label, s) in enumerate(runs):  # each job's envelope, thin and in its colour
        t = np.asarray(s["time"], dtype=float)
        lo, hi = plots._arr(s, "torque_min"), plots._arr(s, "torque_max")
        if lo is None or hi is None:
            continue
        for j, ax in enumerate(fig.axes[: lo.shape[1]]):
            ax.plot(t, hi[:, j], ":", color=f"C{k}", lw=1)
            ax.plot(t, lo[:, j], ":", color=f"C{k}", lw=1)
    fig.suptitle("Applied joint torques of each job (dotted: its speed-dependent envelope)")


def _error(fig: Figure, runs: list[tuple[str, dict[str, Any]]], results: list[dict[str, Any]]) -> None:
    errors, measured = [], []
    for (label, s), result in zip(runs, results, strict=True):
        err = tracking_error(result, s)
        if err is not None:
            errors.append((label, {"time": s["time"], "e": err.e.tolist()}))
            measured.append((result, err))
    if not errors:
        raise plots.PlotUnavailable("no angle series in these jobs")
    symbols = " / ".join(dict.fromkeys(err.symbol for _r, err in measured))
    _per_joint(fig, errors, "e", None, "rad", "tracking error", f"Tracking error {symbols} of each job")
    for k, (result, err) in enumerate(measured):
        tol = plots._tolerance(result)
        if tol is None:
            continue
        for ax in fig.axes:
            if err.final_only:  # checked at the goal only: an interval at t_f, not a band
                ax.errorbar([err.time[-1]], [0.0], yerr=[tol], color=f"C{k}", capsize=6, lw=1)
            else:
                ax.axhline(tol, color=f"C{k}", ls=":", lw=1)
                ax.axhline(-tol, color=f"C{k}", ls=":", lw=1)
    notes = []
    if any(not err.final_only for _r, err in measured):
        notes.append("paths: q - q_d, dotted ±ε")
    if any(err.final_only for _r, err in measured):
        notes.append("point-to-point: q - q_ref, ±ε at t_f")
    fig.suptitle(f"Tracking error of each job ({'; '.join(notes)})")


def _path(fig: Figure, runs: list[tuple[str, dict[str, Any]]], _results: list[dict[str, Any]]) -> None:
    ax = fig.subplots()
    drawn = False
    for k, (label, s) in enumerate(runs):
        tool, tool_d = plots._arr(s, "tool_xy"), plots._arr(s, "tool_xy_d")
        if tool is None:
            continue
        (line,) = ax.plot(tool[:, 0], tool[:, 1], "-", color=f"C{k}", lw=2, label=label)
        line.set_gid(f"job-{k}-tool")
        if tool_d is not None:
            ax.plot(tool_d[:, 0], tool_d[:, 1], "--", color=f"C{k}", lw=1, alpha=0.7, label=f"{label} (desired)")
        drawn = True
    if not drawn:
        raise plots.PlotUnavailable("no tool path in these jobs")
    ax.plot([0], [0], "ks", ms=9, label="base")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Simulated tool path of each job (dashed: desired)")
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=9)


OVERLAYS: dict[str, Callable[[Figure, list[tuple[str, dict[str, Any]]], list[dict[str, Any]]], None]] = {
    "path": _path,
    "angles": _angles,
    "velocities": _velocities,
    "error": _error,
    "torques": _torques,
}


def labels(names: list[str], ids: list[str]) -> list[str]:
    """One legend label per job: its name, with the short id when names repeat or are empty."""
    out = []
    for name, job_id in zip(names, ids, strict=True):
        dup = not name or names.count(name) > 1
        out.append(f"{name} ({job_id[:8]})" if dup and name else name or job_id[:8])
    return out


def render_overlay(jobs: list[tuple[str, dict[str, Any]]], name: str, fmt: str = "png") -> bytes:
    """Plot ``name`` with every job of ``jobs`` (``(label, result)``) on the same axes, PNG or SVG.
    Raises ``KeyError`` (unknown plot or format) or :class:`app.web.plots.PlotUnavailable`."""
    draw = OVERLAYS[name]
    if fmt not in plots.FORMATS:
        raise KeyError(fmt)
    runs = [(label, s) for label, r in jobs if (s := _series(r)) is not None]
    if not runs:
        raise plots.PlotUnavailable("none of these jobs has a simulated time series")
    with plots._LOCK, plots.matplotlib.rc_context(_RC):
        fig = Figure(figsize=plots._size(name), dpi=plots.DPI, layout="constrained")
        FigureCanvasAgg(fig)
        draw(fig, runs, [r for _label, r in jobs if _series(r) is not None])
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, metadata={"Date": None} if fmt == "svg" else None)
    return buf.getvalue()
