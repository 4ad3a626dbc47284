"""Per-joint time series, one panel per joint: angles (rad) and angular velocities (rad/s)
against the desired path or the tracked reference, torques (N m) inside the motor envelope."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from app.web.plot_data import PlotUnavailable, series_array, time_series
from app.web.plot_layout import MAX_COLUMNS, joint_axes, joint_legends
from app.web.tracking_error import is_point_to_point


def _draw_pair(fig: Figure, result: dict[str, Any], key: str, key_d: str, unit: str, what: str, plural: str) -> None:
    s = time_series(result)
    t = np.asarray(s["time"], dtype=float)
    y, y_d = series_array(s, key), series_array(s, key_d)
    ref = series_array(s, "q_ref") if key == "q" else None
    if y is None:
        raise PlotUnavailable(f"no {key} series")
    n = y.shape[1]
    p2p = is_point_to_point(result)  # its q_d is only the NLP's initial guess: the path is free
    desired = "initial guess (not tracked)" if p2p else "desired"
    tracked = "optimised reference (tracked)" if p2p else "controller reference"
    axes = joint_axes(fig, n)
    for k, ax in enumerate(axes):
        ax.plot(t, y[:, k], "-", color="C0", lw=2, label="simulated")
        if y_d is not None:
            ax.plot(t, y_d[:, k], "--", color="C1", lw=1.5 if p2p else 2, label=desired)
        if ref is not None:
            ax.plot(t, ref[:, k], ":", color="C2", lw=2, label=tracked)
        ax.set_title(f"joint {k + 1}")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{what} {k + 1} ({unit})")
    joint_legends(fig, axes)
    against = ("the optimised reference" if ref is not None else "the initial guess") if p2p else "desired"
    fig.suptitle(f"Joint {plural}: simulated closed loop vs {against}")


def draw_angles(fig: Figure, result: dict[str, Any]) -> None:
    _draw_pair(fig, result, "q", "q_d", "rad", "angle", "angles")


def draw_velocities(fig: Figure, result: dict[str, Any]) -> None:
    _draw_pair(fig, result, "qdot", "qdot_d", "rad/s", "angular velocity", "angular velocities")


def draw_torques(fig: Figure, result: dict[str, Any]) -> None:
    s = time_series(result)
    t = np.asarray(s["time"], dtype=float)
    u, lo, hi = series_array(s, "torque"), series_array(s, "torque_min"), series_array(s, "torque_max")
    if u is None:
        raise PlotUnavailable("no torque series")
    gains = result.get("gains") or {}
    uff = np.asarray(gains["u_ff"], dtype=float) if gains.get("u_ff") else None
    t_ff = np.asarray(gains["time"], dtype=float) if uff is not None else None
    axes = joint_axes(fig, u.shape[1])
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
        joint_legends(fig, axes)
    fig.suptitle("Joint torques within the speed-dependent motor envelope")
