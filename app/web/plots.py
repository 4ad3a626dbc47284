"""Plots of a result document (matplotlib, Agg), the figures of the paper and a few more.

Every plot is drawn from the stored result document only (``series``, ``gains``,
``verification``); the arm is drawn with :meth:`app.solver.robots.arms.PlanarArm.link_points`.
:func:`cached_plot` renders a plot once and keeps it under ``<data_dir>/plots/<job id>/``
(results never change once written, so the cache needs no invalidation beyond :data:`VERSION`).
"""

from __future__ import annotations

import io
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.db.summary import result_parts
from app.schemas.verification import Verification, figures_of
from app.services.file_cache import HeavyReads, cached_file
from app.web.plot_tube import draw_tube, tube_data
from app.web.tracking_error import TrackingError, is_point_to_point, tracking_error

RENDERS: dict[str, int] = {}  # renders per plot name in this process (tests, diagnostics)
VERSION = "v3"  # bump when the drawings change: old cache files are then ignored
FORMATS = {"png": "image/png", "svg": "image/svg+xml"}
_RC = {
    "font.size": 12,
    "axes.titlesize": 13,
    "axes.labelsize": 12,
    "legend.fontsize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "svg.hashsalt": "dlcc",  # deterministic SVG ids
}
_LOCK = threading.Lock()  # rcParams are process-global: one drawing at a time


class PlotUnavailable(Exception):
    """The result has no data for this plot (e.g. an infeasible job has no time series)."""


@dataclass(frozen=True)
class PlotSpec:
    """One plot: its title, what the image shows (alt text) and its drawing function."""

    title: str
    alt: str
    needs: str  # "series", "gains", "verification", "spatial" (a urdf arm's 3-D series) or "robust"
    draw: Callable[[Figure, dict[str, Any]], None]


# ---------------------------------------------------------------------------- helpers
def _arr(series: dict[str, Any], key: str) -> np.ndarray | None:
    v = series.get(key)
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    return a if a.size else None


def _series(result: dict[str, Any]) -> dict[str, Any]:
    s = result.get("series")
    if not s or not s.get("time"):
        raise PlotUnavailable("this job has no simulated time series")
    return s


MAX_COLUMNS = 3  # joint panels per row: more joints wrap into rows (small multiples)


def _grid(n: int) -> tuple[int, int]:
    """(rows, columns) of the panels of ``n`` joints."""
    cols = min(max(n, 1), MAX_COLUMNS)
    return -(-max(n, 1) // cols), cols


def _joint_axes(fig: Figure, n: int, sharey: bool = False) -> list[Any]:
    """One panel per joint, in rows of :data:`MAX_COLUMNS`; the grid's spare cells removed."""
    rows, cols = _grid(n)
    axes = list(fig.subplots(rows, cols, squeeze=False, sharey=sharey).ravel())
    for ax in axes[n:]:
        fig.delaxes(ax)
    return axes[:n]


def _joint_legends(fig: Figure, axes: list[Any], loc: str = "best") -> None:
    """A legend in each panel for one row of joints; beyond, one legend for the whole figure
    (every panel draws the same series) below the panels."""
    if len(axes) <= MAX_COLUMNS:
        for ax in axes:
            ax.legend(loc=loc)
        return
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4))


def dof(result: dict[str, Any]) -> int:
    """The joint count of a result (its summary is enough): from the verification, else 2."""
    ver = figures_of(result.get("verification"))
    per_joint = ver.tracking_error_per_joint if ver else None
    if per_joint:
        return len(per_joint)
    q = (result.get("series") or {}).get("q")
    return len(q[0]) if q else 2


def _tolerance(result: dict[str, Any]) -> float | None:
    ver = figures_of(result.get("verification"))
    tol = ver.tolerance if ver else None
    if tol is None:
        tol = (result.get("spec") or {}).get("tolerance")
    return float(tol) if tol is not None else None


def _arm(result: dict[str, Any]) -> Any | None:
    """The planar arm to draw, or None: URDF arms are not drawn (building their model is the
    workers' job, never the API's)."""
    robot = (result.get("gains") or {}).get("robot")
    if robot is None:
        spec_robot = (result.get("spec") or {}).get("robot") or {}
        if spec_robot.get("type") == "preset":
            from app.solver.robots.models import PRESETS

            robot = PRESETS.get(spec_robot.get("name", ""), {}).get("robot")
        elif spec_robot.get("type") == "planar":
            robot = spec_robot
    if robot is None or robot.get("type", "planar") != "planar":
        return None
    from app.solver.robots.models import arm_from_spec

    return arm_from_spec(robot)


# ---------------------------------------------------------------------------- drawings
def _draw_path(fig: Figure, result: dict[str, Any]) -> None:
    s = _series(result)
    ax = fig.subplots()
    tool, tool_d, q = _arr(s, "tool_xy"), _arr(s, "tool_xy_d"), _arr(s, "q")
    t = np.asarray(s["time"], dtype=float)
    arm = _arm(result)
    if arm is not None and q is not None:
        picks = np.unique(np.linspace(0, len(t) - 1, 6).round().astype(int))
        for j, i in enumerate(picks):
            pts = arm.link_points(q[i])
            shade = 0.25 + 0.75 * j / max(1, len(picks) - 1)
            ax.plot(
                pts[:, 0],
                pts[:, 1],
                "-o",
                color=(0.2, 0.2, 0.2, shade),
                lw=3,
                ms=5,
                zorder=3,
                label="arm (t = " + ", ".join(f"{t[k]:.2g}" for k in picks) + " s)" if j == 0 else None,
            )
            ax.annotate(
                f"{t[i]:.2g} s", tuple(pts[-1, :2]), textcoords="offset points", xytext=(6, 6), fontsize=9, color="0.25"
            )
        ax.plot([0], [0], "ks", ms=10, zorder=4, label="base")
    if tool_d is not None:
        label = "initial-guess tool path (not tracked)" if is_point_to_point(result) else "desired tool path"
        ax.plot(tool_d[:, 0], tool_d[:, 1], "--", color="C1", lw=2, label=label)
    if tool is not None:
        ax.plot(tool[:, 0], tool[:, 1], "-", color="C0", lw=2, label="simulated tool path")
        ax.plot(tool[0, 0], tool[0, 1], "o", color="C2", ms=8, label="start")
        ax.plot(tool[-1, 0], tool[-1, 1], "X", color="C3", ms=9, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    spatial, gravity = _gravity(result)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)" if spatial else f"y (m)  ({gravity})")
    drawn = ", arm drawn at six instants" if arm is not None and q is not None else ""
    title = f"Tool path projected on the base x-y plane ({gravity})" if spatial else "Tool path in the plane"
    ax.set_title(title + drawn)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))


def _gravity(result: dict[str, Any]) -> tuple[bool, str]:
    """(spatial arm?, the job's gravity in words): planar arms have it along -y (or none),
    spatial ones (URDF, library) the robot document's vector, -z by default."""
    robot = (result.get("spec") or {}).get("robot") or {}
    spatial = robot.get("type") not in (None, "planar", "preset") or bool((result.get("series") or {}).get("tool_xyz"))
    g = robot.get("gravity")
    if not spatial:
        return False, "gravity along -y" if g is None or float(g) > 0 else "horizontal plane, no gravity"
    v = np.asarray(g if isinstance(g, list | tuple) else (0.0, 0.0, -9.81), dtype=float)
    nonzero = np.flatnonzero(v)
    if nonzero.size == 0:
        return True, "no gravity"
    if nonzero.size == 1:
        k = int(nonzero[0])
        return True, f"gravity along {'-' if v[k] < 0 else '+'}{'xyz'[k]}"
    return True, "gravity (" + ", ".join(f"{x:g}" for x in v) + ") m/s²"


def _draw_pair(
    fig: Figure, result: dict[str, Any], key: str, key_d: str, unit: str, what: str, plural: str
) -> None:
    s = _series(result)
    t = np.asarray(s["time"], dtype=float)
    y, y_d = _arr(s, key), _arr(s, key_d)
    ref = _arr(s, "q_ref") if key == "q" else None
    if y is None:
        raise PlotUnavailable(f"no {key} series")
    n = y.shape[1]
    p2p = is_point_to_point(result)  # its q_d is only the NLP's initial guess: the path is free
    desired = "initial guess (not tracked)" if p2p else "desired"
    tracked = "optimised reference (tracked)" if p2p else "controller reference"
    axes = _joint_axes(fig, n)
    for k, ax in enumerate(axes):
        ax.plot(t, y[:, k], "-", color="C0", lw=2, label="simulated")
        if y_d is not None:
            ax.plot(t, y_d[:, k], "--", color="C1", lw=1.5 if p2p else 2, label=desired)
        if ref is not None:
            ax.plot(t, ref[:, k], ":", color="C2", lw=2, label=tracked)
        ax.set_title(f"joint {k + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{what} {k + 1} ({unit})")
    _joint_legends(fig, axes)
    against = ("the optimised reference" if ref is not None else "the initial guess") if p2p else "desired"
    fig.suptitle(f"Joint {plural}: simulated closed loop vs {against}")


def _draw_angles(fig: Figure, result: dict[str, Any]) -> None:
    _draw_pair(fig, result, "q", "q_d", "rad", "angle", "angles")


def _draw_velocities(fig: Figure, result: dict[str, Any]) -> None:
    _draw_pair(fig, result, "qdot", "qdot_d", "rad/s", "angular velocity", "angular velocities")


def _draw_error(fig: Figure, result: dict[str, Any]) -> None:
    err = tracking_error(result, _series(result))
    if err is None:
        raise PlotUnavailable("no angle series")
    if err.final_only:
        _draw_final_error(fig, err, _tolerance(result))
        return
    t, e = err.time, err.e
    tol = _tolerance(result)
    worst = np.unravel_index(np.argmax(np.abs(e)), e.shape)
    zoom = tol is not None and abs(e[worst]) > 2 * tol  # diverged: add a panel on the band itself
    axes = list(fig.subplots(1, 2 if zoom else 1, squeeze=False)[0])
    for i, ax in enumerate(axes):
        if tol is not None:
            ax.axhspan(-tol, tol, color="C2", alpha=0.12, label=f"tolerance band ±{tol:g} rad")
            ax.axhline(tol, color="C2", lw=1)
            ax.axhline(-tol, color="C2", lw=1)
        for k in range(e.shape[1]):
            ax.plot(t, e[:, k], lw=2, color=f"C{k}", label=f"joint {k + 1}: {err.symbol}")
        if i == 0:
            ax.plot(
                t[worst[0]],
                e[worst],
                "kx",
                ms=10,
                mew=2,
                label=f"worst |error| {abs(e[worst]):.3g} rad at t = {t[worst[0]]:.3g} s",
            )
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"tracking error {err.symbol} (rad)")
    if zoom:
        axes[1].set_ylim(-2 * tol, 2 * tol)
        axes[1].set_title("zoom on the tolerance band")
        axes[0].set_title("whole run")
        fig.suptitle("Joint-angle tracking error and the tolerance band (the error leaves the band)")
        axes[0].legend(loc="best")
    else:
        axes[0].set_title("Joint-angle tracking error and the tolerance band")
        axes[0].legend(loc="center left", bbox_to_anchor=(1.02, 0.5))


def _draw_final_error(fig: Figure, err: TrackingError, tol: float | None) -> None:
    """Point-to-point: the error from the tracked reference over time, and the final-point error
    the verification checks against the tolerance at t_f (an interval there, not a band)."""
    t, e = err.time, err.e
    final = np.abs(e[-1])
    j = int(np.argmax(final))
    ax = fig.subplots()
    for k in range(e.shape[1]):
        ax.plot(t, e[:, k], lw=2, color=f"C{k}", label=f"joint {k + 1}: {err.symbol}")
    ax.plot(t[-1], e[-1, j], "kx", ms=10, mew=2, label=f"final-point error {final[j]:.3g} rad (joint {j + 1})")
    inside = tol is None or final[j] <= tol
    if tol is not None:
        # drawn to scale only when the error is of the tolerance's size; else the limits say it
        span = max(float(np.max(np.abs(e))), 1e-12)
        if span >= tol / 20:
            ax.errorbar([t[-1]], [0.0], yerr=[tol], color="C2", capsize=8, lw=2, label=f"tolerance ±{tol:g} rad at t_f")
        else:
            ax.plot([], [], " ", label=f"tolerance ±{tol:g} rad at t_f ({tol / span:.2g}× the largest error)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{err.symbol} (rad)")
    verdict = "" if inside else " (the final-point error exceeds it)"
    fig.suptitle(f"Joint-angle error from {err.reference}; the tolerance is checked at the goal, t_f{verdict}")
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))


def _draw_torques(fig: Figure, result: dict[str, Any]) -> None:
    s = _series(result)
    t = np.asarray(s["time"], dtype=float)
    u, lo, hi = _arr(s, "torque"), _arr(s, "torque_min"), _arr(s, "torque_max")
    if u is None:
        raise PlotUnavailable("no torque series")
    gains = result.get("gains") or {}
    uff = np.asarray(gains["u_ff"], dtype=float) if gains.get("u_ff") else None
    t_ff = np.asarray(gains["time"], dtype=float) if uff is not None else None
    axes = _joint_axes(fig, u.shape[1])
    for k, ax in enumerate(axes):
        if lo is not None and hi is not None:
            ax.plot(t, hi[:, k], "-", color="C3", lw=1.5, label="envelope u_max(ω)")
            ax.plot(t, lo[:, k], "-", color="C4", lw=1.5, label="envelope u_min(ω)")
            ax.fill_between(t, lo[:, k], hi[:, k], color="0.5", alpha=0.08)
        ax.plot(t, u[:, k], "-", color="C0", lw=2, label="applied torque")
        if uff is not None and t_ff is not None and np.any(uff[:, k]):
            ax.plot(t_ff, uff[:, k], "--", color="C1", lw=1.5, label="feedforward u_ff", zorder=4)
        ax.set_title(f"joint {k + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"torque {k + 1} (N m)")
    if len(axes) > MAX_COLUMNS:  # the feedforward may be drawn in some panels only: every label once
        by_label = {lb: h for ax in axes for h, lb in zip(*ax.get_legend_handles_labels(), strict=True)}
        fig.legend(list(by_label.values()), list(by_label), loc="outside lower center", ncols=len(by_label))
    else:
        _joint_legends(fig, axes)
    fig.suptitle("Joint torques within the speed-dependent motor envelope")


def _draw_coefficients(fig: Figure, result: dict[str, Any]) -> None:
    g = result.get("gains")
    if not g or not g.get("coefficients"):
        raise PlotUnavailable("this job has no gain table")
    t = np.asarray(g["time"], dtype=float)
    c = np.asarray(g["coefficients"], dtype=float)
    basis = [tuple(e) for e in g["basis"]]
    names = g.get("basis_names") or [f"phi{j + 1}" for j in range(len(basis))]
    reach = g.get("reaches_torque") or [True] * len(basis)
    n = int(g.get("dof") or len(basis[0]) // 2)
    groups: dict[int, list[int]] = {0: [], 1: [], 2: []}
    for j, e in enumerate(basis):
        groups[min(2, sum(p for i, p in enumerate(e) if i >= n))].append(j)
    labels = {0: "position × position", 1: "position × velocity", 2: "velocity × velocity"}
    sym = "z" if g.get("coordinates") == "error" else "x"
    if n > MAX_COLUMNS:
        _draw_coefficient_norms(fig, g, t, c, basis, reach, n, groups, sym)
        return
    used = [k for k in (0, 1, 2) if groups[k]]
    axes = fig.subplots(1, len(used), squeeze=False)[0]
    for ax, k in zip(axes, used, strict=True):
        for j in groups[k]:
            if reach[j]:
                ax.plot(t, c[:, j], lw=2, label=f"c{j + 1}: {names[j]}")
            else:
                ax.plot(t, c[:, j], ":", color="0.55", lw=2, label=f"c{j + 1}: {names[j]} (unused)")
        unused = not any(reach[j] for j in groups[k])
        ax.set_title(labels[k] + ("\nunused: never reach the torque" if unused else ""))
        ax.set_xlabel("time (s)")
        ax.set_ylabel("coefficient c_j(t)")
        ax.legend(loc="best", fontsize=9)
    fig.suptitle(
        f"Galerkin coefficients over {sym} ({g.get('coordinates', 'state')} coordinates, {g.get('controller', '')});"
        " dotted grey = monomials without a velocity (g(x)^T removes them)",
        fontsize=11,
    )


def _draw_coefficient_norms(
    fig: Figure,
    g: dict[str, Any],
    t: np.ndarray,
    c: np.ndarray,
    basis: list[tuple[int, ...]],
    reach: list[bool],
    n: int,
    groups: dict[int, list[int]],
    sym: str,
) -> None:
    """Many joints: one line per joint, the 2-norm over the used monomials of a group that
    contain that joint's velocity (the coefficients that shape joint j's feedback)."""
    labels = {1: "position × velocity", 2: "velocity × velocity"}
    used = [k for k in (1, 2) if any(reach[j] for j in groups[k])]
    if not used:
        raise PlotUnavailable("no coefficient reaches the torque")
    axes = fig.subplots(1, len(used), squeeze=False)[0]
    for ax, k in zip(axes, used, strict=True):
        for joint in range(n):
            cols = [j for j in groups[k] if reach[j] and basis[j][n + joint] > 0]
            if cols:
                ax.plot(t, np.linalg.norm(c[:, cols], axis=1), lw=2, color=f"C{joint}", label=f"joint {joint + 1}")
        if all(line.get_ydata().min() > 0 for line in ax.get_lines()):
            ax.set_yscale("log")
        ax.set_title(f"{labels[k]} monomials")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("‖c‖₂ over that joint's monomials")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside right center")
    n_used, n_pos = sum(bool(r) for r in reach), len(groups[0])
    fig.suptitle(
        f"Galerkin coefficients over {sym} ({g.get('coordinates', 'state')} coordinates), per joint: {n_used} of "
        f"{len(basis)} monomials reach the torque; the {n_pos} position × position ones never do",
        fontsize=11,
    )


def _draw_robustness(fig: Figure, result: dict[str, Any]) -> None:
    ver = figures_of(result.get("verification"))
    if ver is None or ver.max_tracking_error is None:
        raise PlotUnavailable("this job has no verification figures")
    if not ver.robustness:
        raise PlotUnavailable("perturbed-plant runs were not requested for this job")
    cases: list[Verification] = [ver, *ver.robustness]
    names = ["nominal", *(c.case for c in ver.robustness)]
    err = [c.max_tracking_error or 0.0 for c in cases]
    viol = [c.max_torque_violation or 0.0 for c in cases]
    colors = ["C2" if c.passed else "C3" for c in cases]
    ax1, ax2 = fig.subplots(1, 2)
    y = np.arange(len(cases))
    ax1.barh(y, err, color=colors)
    tol = _tolerance(result)
    if tol is not None:
        ax1.axvline(tol, color="k", ls="--", lw=1.5, label=f"tolerance {tol:g} rad")
        ax1.legend(loc="lower right")
    ax1.set_yticks(y, names)
    ax1.invert_yaxis()
    ax1.set_xlabel("worst tracking error (rad)")
    ax1.set_title("tracking error")
    ax2.barh(y, viol, color=colors)
    limit = ver.torque_limit
    if limit is not None:
        ax2.axvline(limit, color="k", ls="--", lw=1.5, label=f"allowed {limit:.3g} N m")
        ax2.legend(loc="lower right")
    ax2.set_yticks(y, [""] * len(cases))
    ax2.invert_yaxis()
    ax2.set_xlabel("worst torque-envelope violation (N m)")
    ax2.set_title("torque envelope")
    fig.suptitle("Independent simulation: nominal and perturbed plants (green = passed, red = failed)", fontsize=12)


def _draw_tube(fig: Figure, result: dict[str, Any]) -> None:
    tube = tube_data(result)
    if tube is None:
        raise PlotUnavailable("this job has no uncertainty scenarios")
    draw_tube(fig, tube, _tolerance(result))


def _draw_arm_3d(fig: Figure, result: dict[str, Any]) -> None:
    """A spatial (urdf or library) arm in two orthographic views of the base frame: top (x-y)
    and side (x-z), drawn at six instants, with the simulated and desired tool paths (m)."""
    s = _series(result)
    tool, tool_d = _arr(s, "tool_xyz"), _arr(s, "tool_xyz_d")
    arm = s.get("arm_frames") or {}
    if tool is None or not arm.get("points"):
        raise PlotUnavailable("this job has no spatial arm")
    times = [float(v) for v in arm["time"]]
    frames = [np.asarray(pts, dtype=float) for pts in arm["points"]]  # drawn by the worker's model
    views = (((0, 1), "top view (x-y)"), ((0, 2), "side view (x-z)"))
    for ax, ((a, b), name) in zip(fig.subplots(1, 2), views, strict=True):
        for j, pts in enumerate(frames):
            shade = 0.25 + 0.75 * j / max(1, len(frames) - 1)
            label = "arm (t = " + ", ".join(f"{v:.2g}" for v in times) + " s)" if j == 0 else None
            ax.plot(pts[:, a], pts[:, b], "-o", color=(0.2, 0.2, 0.2, shade), lw=2.5, ms=4, zorder=3, label=label)
        if tool_d is not None:
            ax.plot(tool_d[:, a], tool_d[:, b], "--", color="C1", lw=2, label="desired tool path")
        ax.plot(tool[:, a], tool[:, b], "-", color="C0", lw=2, label="simulated tool path")
        ax.plot(tool[0, a], tool[0, b], "o", color="C2", ms=7, label="start")
        ax.plot(tool[-1, a], tool[-1, b], "X", color="C3", ms=8, label="end")
        ax.plot([0], [0], "ks", ms=9, zorder=4, label="base")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)" if b == 1 else "z (m)")
        ax.set_title(name)
    ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle("The arm in 3-D: two projections of the base frame, six instants", fontsize=12)


PLOTS: dict[str, PlotSpec] = {
    "path": PlotSpec(
        "Tool path",
        "Tool path in the x-y plane: simulated and desired, with the arm drawn at six instants",
        "series",
        _draw_path,
    ),
    "spatial": PlotSpec(
        "Arm in 3-D",
        "The spatial arm seen from above (x-y) and from the side (x-z) at six instants, with the tool paths",
        "spatial",
        _draw_arm_3d,
    ),
    "angles": PlotSpec(
        "Joint angles",
        "Joint angles over time, simulated closed loop against the desired path, one panel per joint",
        "series",
        _draw_angles,
    ),
    "velocities": PlotSpec(
        "Joint velocities",
        "Joint angular velocities over time, simulated against desired, one panel per joint",
        "series",
        _draw_velocities,
    ),
    "error": PlotSpec(
        "Tracking error",
        "Joint-angle tracking error over time (from the desired path, or for a point-to-point move from the"
        " optimised reference with the tolerance at the goal) and the worst point marked",
        "series",
        _draw_error,
    ),
    "torques": PlotSpec(
        "Joint torques",
        "Applied joint torques over time inside the speed-dependent torque envelope, one panel per joint",
        "series",
        _draw_torques,
    ),
    "coefficients": PlotSpec(
        "Controller coefficients",
        "Time-varying Galerkin coefficients grouped by monomial type; unused ones dotted",
        "gains",
        _draw_coefficients,
    ),
    "robustness": PlotSpec(
        "Robustness",
        "Worst tracking error and torque violation of the nominal and perturbed-plant simulations",
        "verification",
        _draw_robustness,
    ),
    "tube": PlotSpec(
        "Error tube",
        "Tracking error over time of the nominal plant and the band spanned by the uncertainty set, with the tolerance",
        "robust",
        _draw_tube,
    ),
}


# ---------------------------------------------------------------------------- API
DPI = 110
_WIDE = {"angles", "velocities", "torques", "coefficients", "robustness", "spatial"}


_PER_JOINT = {"angles", "velocities", "torques"}


def _size(name: str, joints: int = 2) -> tuple[float, float]:
    """Figure size (in) of plot ``name`` for an arm of ``joints`` joints: the per-joint plots
    grow a row of panels (and a figure legend) per :data:`MAX_COLUMNS` joints."""
    rows, _ = _grid(joints)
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
    :class:`PlotUnavailable`."""
    spec = PLOTS[name]
    if fmt not in FORMATS:
        raise KeyError(fmt)
    with _LOCK, matplotlib.rc_context(_RC):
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
