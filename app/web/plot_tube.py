"""The error tube over the uncertainty set: data and drawing (registered as plot ``tube`` in
:mod:`app.web.plots`).

The tracking error of a run is its worst joint's ``max_k |q_k(t) - q_d,k(t)|`` (rad), the quantity
each scenario's ``error_series`` carries (:mod:`app.solver.robust.robust`). The tube at time t (s) spans
the smallest to the largest error over the plants of the set: the nominal plant (the centre of
the set, the result's ``series``) and every scenario (corners and samples), each scenario's series
linearly interpolated onto the nominal time grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from matplotlib.figure import Figure
from pydantic import BaseModel, ValidationError

from app.schemas.robust import RobustReport
from app.schemas.series import Series

M = TypeVar("M", bound=BaseModel)


@dataclass(frozen=True)
class Tube:
    """The error tube on a common time grid: ``time`` (s, shape (T,)), the nominal error, the
    band's ``low`` and ``high`` (rad, (T,)) and each scenario's interpolated error ((S, T))."""

    time: np.ndarray
    nominal: np.ndarray
    low: np.ndarray
    high: np.ndarray
    scenarios: np.ndarray
    cases: list[str]


def nominal_error(series: Series) -> tuple[np.ndarray, np.ndarray] | None:
    """``(time, max_k |q_k - q_d,k|)`` of the nominal run (s, rad), or None without samples."""
    if not series.time or not series.q or not series.q_d:
        return None
    e = np.abs(np.asarray(series.q, dtype=float) - np.asarray(series.q_d, dtype=float))
    return np.asarray(series.time, dtype=float), e.max(axis=1)


def _typed(model: type[M], data: Any) -> M | None:
    try:
        return model.model_validate(data) if data else None
    except ValidationError:
        return None


def tube_data(result: dict[str, Any]) -> Tube | None:
    """The tube of a robust result; None when it has no scenarios or no nominal series."""
    series, robust = _typed(Series, result.get("series")), _typed(RobustReport, result.get("robust"))
    nominal = nominal_error(series) if series is not None else None
    scenarios = [s for s in robust.scenarios if s.error_series and s.error_series.time] if robust else []
    if nominal is None or not scenarios:
        return None
    t, e_nom = nominal
    rows = np.array([np.interp(t, s.error_series.time, s.error_series.error) for s in scenarios if s.error_series])
    every = np.vstack([e_nom[None, :], rows])
    return Tube(t, e_nom, every.min(axis=0), every.max(axis=0), rows, [s.case for s in scenarios])


def draw_tube(fig: Figure, tube: Tube, tolerance: float | None) -> None:
    """The band over the set (shaded), the nominal error, the worst scenario and the tolerance."""
    ax = fig.subplots()
    ax.fill_between(
        tube.time, tube.low, tube.high, color="C0", alpha=0.25, lw=0, label=f"spread over {len(tube.cases) + 1} plants"
    )
    worst = int(np.argmax(tube.scenarios.max(axis=1)))
    ax.plot(tube.time, tube.scenarios[worst], "-", color="C3", lw=1.2, label=f"worst scenario: {tube.cases[worst]}")
    ax.plot(tube.time, tube.nominal, "-", color="C0", lw=2, label="nominal plant")
    if tolerance is not None:
        ax.axhline(tolerance, color="k", ls="--", lw=1.5, label=f"tolerance {tolerance:g} rad")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("worst joint |q - q_d| (rad)")
    ax.set_title("Tracking-error tube over the uncertainty set, every plant run as deployed")
    ax.legend(loc="lower right")
