"""The control design of a job document: the cost weights of the optimal control problem
(``weights``) and the controller rated and exported (``controller``, told apart by
``controller.type``), sampled as the arm runs it."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator

from app.schemas.fields import NonNegative, Positive, StrictInt
from app.schemas.fields import Strict as _Strict


def _weight(v: Any, positive: bool) -> Any:
    """A number, or a list of numbers, each finite and >= 0 (> 0 for R): one clear error."""
    kind = "> 0" if positive else ">= 0"

    def ok(x: Any) -> bool:
        return (
            isinstance(x, int | float)
            and not isinstance(x, bool)
            and math.isfinite(x)
            and (x > 0 if positive else x >= 0)
        )

    if isinstance(v, list):
        if not v or not all(ok(x) for x in v):
            raise ValueError(f"must be a number {kind} or a non-empty list of numbers {kind}")
        return [float(x) for x in v]
    if not ok(v):
        raise ValueError(f"must be a number {kind} or a list of numbers {kind}")
    return float(v)


class WeightsSpec(_Strict):
    Q: Any = Field(0.1, description="State weight: scalar (x I_2n) or 2n diagonal, each >= 0.")
    R: Any = Field(1.0, description="Torque weight: scalar (x I_n) or n diagonal, each > 0.")

    @field_validator("Q", mode="before")
    @classmethod
    def _q(cls, v: Any) -> Any:
        return _weight(v, positive=False)

    @field_validator("R", mode="before")
    @classmethod
    def _r(cls, v: Any) -> Any:
        return _weight(v, positive=True)


class FeedbackWeights(_Strict):
    """Weights of the error-coordinate HJB (Riccati) design, in normalised units:
    state error divided by the tolerance, torque divided by the joint stall torque."""

    position: Positive = Field(1.0, description="Weight on (position error / tolerance)^2.")
    velocity: Positive = Field(0.01, description="Weight on (velocity error / tolerance x 1 s)^2.")
    torque: Positive = Field(4.0, description="Weight on (feedback torque / stall torque)^2.")
    terminal: NonNegative = Field(
        1.0, description="Terminal value S_f as a multiple of the algebraic Riccati solution at t_f."
    )


class _SampledController(_Strict):
    """How the arm runs the exported table: sampled at ``rate_hz``, the torque computed once per
    tick and held (``zoh``), ``delay`` ticks after the state was read. Verification runs it so."""

    rate_hz: Positive = Field(1000.0, le=100000, description="Controller rate = gain-table sample rate (Hz).")
    hold: Literal["zoh", "continuous"] = Field(
        "zoh",
        description="zoh: the torque computed at each tick is held until the next (as deployed);"
        " continuous: the law evaluated at every instant (a diagnostic).",
    )
    delay: Literal[0, 1] = Field(
        0, description="Computation delay in ticks: 1 applies the torque computed at t_k on [t_k+1, t_k+2)."
    )


class HjbTrackingController(_SampledController):
    type: Literal["hjb-tracking"] = "hjb-tracking"
    feedback: FeedbackWeights = Field(default_factory=FeedbackWeights)
    torque_margin: NonNegative = Field(
        0.002, lt=0.5, description="Fraction of the torque envelope kept free for feedback."
    )
    tolerance_margin: NonNegative = Field(
        0.01, lt=0.9, description="Fraction of the tracking tolerance kept free for feedback."
    )
    payload_backoff: NonNegative = Field(
        0.002, lt=0.5, description="Design payload = (1 - backoff) x capacity of the margin-shrunk problem."
    )
    max_attempts: StrictInt = Field(4, ge=1, le=10, description="Design attempts, backing off the payload each time.")


class HjbGalerkinController(_SampledController):
    type: Literal["hjb-galerkin"]


class OpenLoopController(_SampledController):
    type: Literal["open-loop"]


ControllerSpec = Annotated[
    HjbTrackingController | HjbGalerkinController | OpenLoopController, Field(discriminator="type")
]
