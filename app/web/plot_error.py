"""Plots of the tracking error (rad): over time against the tolerance band (or, for a
point-to-point move, at the goal), the nominal and perturbed plants' worst figures, and the
error tube over the uncertainty set (:mod:`app.web.plot_tube`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure

from app.schemas.verification import Verification, figures_of
from app.web.plot_data import PlotUnavailable, time_series, tolerance
from app.web.plot_tube import draw_tube, tube_data
from app.web.tracking_error import TrackingError, tracking_error


def draw_error(fig: Figure, result: dict[str, Any]) -> None:
    err = tracking_error(result, time_series(result))
    if err is None:
        raise PlotUnavailable("no angle series")
    if err.final_only:
        _draw_final_error(fig, err, tolerance(result))
        return
    t, e = err.time, err.e
    tol = tolerance(result)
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


def draw_robustness(fig: Figure, result: dict[str, Any]) -> None:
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
    tol = tolerance(result)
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


def draw_error_tube(fig: Figure, result: dict[str, Any]) -> None:
    tube = tube_data(result)
    if tube is None:
        raise PlotUnavailable("this job has no uncertainty scenarios")
    draw_tube(fig, tube, tolerance(result))
