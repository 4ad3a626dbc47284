"""What the plots read from a result document: its series as arrays, its joint count, its
tolerance (rad) and the planar arm to draw; :class:`PlotUnavailable` when the data is missing.

Shared by the job page's plots (:mod:`app.web.plots`), the compare page's overlays
(:mod:`app.web.plot_overlay`) and the study maps (:mod:`app.web.study_plots`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.schemas.verification import figures_of


class PlotUnavailable(Exception):
    """The result has no data for this plot (e.g. an infeasible job has no time series)."""


def series_array(series: dict[str, Any], key: str) -> np.ndarray | None:
    """Series ``key`` as a float array, or None when it is absent or empty."""
    v = series.get(key)
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    return a if a.size else None


def time_series(result: dict[str, Any]) -> dict[str, Any]:
    """The result's ``series``; :class:`PlotUnavailable` without a simulated time axis."""
    s = result.get("series")
    if not s or not s.get("time"):
        raise PlotUnavailable("this job has no simulated time series")
    return s


def dof(result: dict[str, Any]) -> int:
    """The joint count of a result (its summary is enough): from the verification, else 2."""
    ver = figures_of(result.get("verification"))
    per_joint = ver.tracking_error_per_joint if ver else None
    if per_joint:
        return len(per_joint)
    q = (result.get("series") or {}).get("q")
    return len(q[0]) if q else 2


def tolerance(result: dict[str, Any]) -> float | None:
    """The tracking tolerance (rad) the verification used, else the job's, else None."""
    ver = figures_of(result.get("verification"))
    tol = ver.tolerance if ver else None
    if tol is None:
        tol = (result.get("spec") or {}).get("tolerance")
    return float(tol) if tol is not None else None


def planar_arm(result: dict[str, Any]) -> Any | None:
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
