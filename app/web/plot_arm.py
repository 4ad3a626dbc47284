"""Plots of the arm and its tool in space: the tool path in the plane with a planar arm drawn
at six instants, and a spatial (urdf or library) arm in two projections of the base frame (m)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from app.web.plot_data import PlotUnavailable, planar_arm, series_array, time_series
from app.web.tracking_error import is_point_to_point


def draw_path(fig: Figure, result: dict[str, Any]) -> None:
    s = time_series(result)
    ax = fig.subplots()
    tool, tool_d, q = series_array(s, "tool_xy"), series_array(s, "tool_xy_d"), series_array(s, "q")
    t = np.asarray(s["time"], dtype=float)
    arm = planar_arm(result)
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


def draw_arm_3d(fig: Figure, result: dict[str, Any]) -> None:
    """A spatial (urdf or library) arm in two orthographic views of the base frame: top (x-y)
    and side (x-z), drawn at six instants, with the simulated and desired tool paths (m)."""
    s = time_series(result)
    tool, tool_d = series_array(s, "tool_xyz"), series_array(s, "tool_xyz_d")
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
