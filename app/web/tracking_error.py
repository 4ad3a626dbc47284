"""The joint-angle error a result's verification measures, from its stored series (rad).

Paths: ``q - q_d(t)``, checked against the tolerance at every instant. Point-to-point moves:
the path between start and goal is free, so ``q_d`` there is only the NLP's initial guess;
the controller tracks the optimised reference ``q_ref`` (the position part of the gain table's
``x_ref``, equal to the goal at t_f) and the verification checks the final-point error
``|q(t_f) - q_goal|`` against the tolerance. The error over time is then ``q - q_ref``, or
``q - q_goal`` for a table without a reference (state-coordinate tables).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TrackingError:
    """``e`` (samples x joints, rad) over ``time`` (s) and what it is measured from."""

    time: np.ndarray
    e: np.ndarray
    symbol: str  # "q - q_d", "q - q_ref" or "q - q_goal"
    reference: str  # the reference in words, for titles and legends
    final_only: bool  # point-to-point: the tolerance is checked at t_f only


def is_point_to_point(result: dict[str, Any]) -> bool:
    spec_kind = ((result.get("spec") or {}).get("trajectory") or {}).get("type")
    return spec_kind == "point-to-point" or (result.get("gains") or {}).get("tracking") == "final"


def tracking_error(result: dict[str, Any], series: dict[str, Any]) -> TrackingError | None:
    """The error of ``series`` (a result's ``series``), or None without angle series."""
    q, q_d = series.get("q"), series.get("q_d")
    if not series.get("time") or not q or not q_d:
        return None
    t = np.asarray(series["time"], dtype=float)
    q, q_d = np.asarray(q, dtype=float), np.asarray(q_d, dtype=float)
    if not is_point_to_point(result):
        return TrackingError(t, q - q_d, "q - q_d", "the desired path q_d", False)
    q_ref = series.get("q_ref")
    if q_ref:
        return TrackingError(t, q - np.asarray(q_ref, dtype=float), "q - q_ref", "the optimised reference q_ref", True)
    return TrackingError(t, q - q_d[-1], "q - q_goal", "the goal q_goal", True)
