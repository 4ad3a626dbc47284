"""Pydantic model of the result's ``robust`` report (jobs with an ``uncertainty`` set; README,
"Model error and the robust capacity"): the set, the open-loop bound of each corner plant and,
for the ``hjb-tracking`` family, the robust design's figures on every scenario. Built by
:mod:`app.solver.pipeline` and :func:`app.solver.report.robust_summary`. Units: kg, rad, N m, s.

A bound-only report (other families) has ``uncertainty``, ``corner_bounds`` and an empty
``scenarios``; the design's fields are then absent from the document (not null), which
:meth:`RobustReport.serialize` keeps so.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, SerializerFunctionWrapHandler, model_serializer

from app.schemas.job import UncertaintySpec
from app.schemas.verification import Attempt


class _Closed(BaseModel):
    model_config = ConfigDict(extra="forbid")


class CornerBound(_Closed):
    """The open-loop capacity of one corner plant of the set."""

    case: str = Field(description="Which plant, e.g. 'payload +0.05'.")
    open_loop_dlcc_kg: float | None = Field(description="Its open-loop bound (kg); null if its solve failed.")
    status: str = Field(description="IPOPT status of its solve.")


class ErrorSeries(_Closed):
    time: list[float] = Field(description="Sample times (s).")
    error: list[float] = Field(description="Worst joint's tracking error max_k |q_k - q_d,k| (rad).")


class RobustScenario(_Closed):
    """The robust controller run as deployed on one plant of the set."""

    case: str = Field(description="Which plant, e.g. 'payload +0.05'.")
    payload_kg: float | None = Field(None, description="The plant's real payload (kg).")
    passed: bool | None = None
    max_tracking_error: float | None = Field(None, description="rad")
    max_torque_violation: float | None = Field(None, description="N m")
    max_torque_violation_joint: int | None = Field(None, description="1-based joint.")
    max_torque_violation_time: float | None = Field(None, description="s")
    max_spectral_radius: float | None = Field(None, description="null: the nominal table's radius is the figure.")
    leaves_tolerance_at: float | None = Field(None, description="First time outside the tolerance (s).")
    message: str | None = None
    error_series: ErrorSeries | None = None


_DESIGN_FIELDS = (
    "passed",
    "worst_tracking_error",
    "worst_torque_violation",
    "worst_spectral_radius",
    "torque_sensitivity",
    "design",
    "attempts",
)


class RobustReport(_Closed):
    """The ``robust`` block of a result."""

    uncertainty: UncertaintySpec = Field(description="The job's uncertainty set.")
    corner_bounds: list[CornerBound] = Field(description="Open-loop bound of each corner plant.")
    scenarios: list[RobustScenario] = Field(default_factory=list, description="Every plant of the set, as verified.")
    passed: bool | None = Field(None, description="Design: whether every scenario passed.")
    worst_tracking_error: float | None = Field(None, description="Design: worst over the scenarios (rad).")
    worst_torque_violation: float | None = Field(None, description="Design: worst over the scenarios (N m).")
    worst_spectral_radius: float | None = Field(None, description="Design: worst over the scenarios.")
    torque_sensitivity: list[float] | None = Field(
        None, description="Design: worst-case torque change per joint the margins were sized from (N m)."
    )
    design: str | None = Field(None, description="Design: how the robust controller was designed, in words.")
    attempts: list[Attempt] | None = Field(
        None, description="Design attempts, when no attempt verified on every scenario."
    )

    # no return annotation: pydantic would take it as the schema of the serialised report
    @model_serializer(mode="wrap")
    def serialize(self, handler: SerializerFunctionWrapHandler):  # type: ignore[no-untyped-def]
        """The design's fields only when the report has them (a bound-only report omits them)."""
        out = handler(self)
        for name in _DESIGN_FIELDS:
            if name not in self.model_fields_set:
                out.pop(name, None)
        return out
