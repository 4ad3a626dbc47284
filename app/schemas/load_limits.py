"""Structural and thermal limits of the job document (docs/payloads.md, "Structural and thermal limits").

* ``tool_limits``: the flange (or wrist) rating, ``{"force": N, "moment": N m}``, either optional:
  the largest magnitude of the wrench the payload body loads the tool link with, along the motion.
  The force is ``m_p (a_c - g)`` (``a_c`` the body's centre-of-mass acceleration, ``g`` gravity,
  base frame); the moment is about the **tool point** (planar arms: the far end of the last link,
  the moment normal to the plane; urdf and library arms: the tool link's origin plus
  ``payload_offset`` / ``tool_offset``, the 3-vector), ``I_c alpha + omega x (I_c omega) + r_c x
  m_p (a_c - g)``. That is the wrench the flange applies to the payload; the payload loads the
  flange with its negative, so the magnitudes are the same.
* ``actuators[i].rated_torque`` (:data:`RatedTorque`, on :class:`~app.schemas.robot.ActuatorSpec`):
  the motor's continuous rating (N m at the motor, like ``stall_torque``, at most it); the RMS of
  the joint torque over a duty cycle must stay at or below ``gear_ratio x rated_torque``.
* ``duty_cycle`` (:data:`DutyCycle`) d in (0, 1], default 1: the motion repeats back to back;
  d < 1: the motion takes a fraction d of each cycle and for the rest the arm holds its final pose,
  with the static torque ``G(q(t_f))``: ``RMS = sqrt(d mean_t tau^2 + (1 - d) G(q(t_f))^2)``.

Every field defaults to no limit, which adds nothing to the NLP.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from app.schemas.fields import Positive
from app.schemas.fields import Strict as _Strict


class ToolLimitsSpec(_Strict):
    """The flange rating: the largest force and moment the tool link may carry (module docstring)."""

    force: Positive | None = Field(
        None, description="Largest |F| (N) the payload may load the tool link with, F = m_p (a_c - g)."
    )
    moment: Positive | None = Field(
        None, description="Largest |M| (N m) about the tool point, M = I_c alpha + omega x I_c omega + r_c x F."
    )


RatedTorque = Annotated[
    Positive | None,
    Field(
        None,
        description="Continuous (thermal) torque rating (N m, at the motor, <= stall_torque): the RMS of the joint "
        "torque over the duty cycle stays <= gear_ratio x rated_torque. Default none (no limit).",
    ),
]

DutyCycle = Annotated[
    float,
    Field(
        1.0,
        gt=0,
        le=1,
        allow_inf_nan=False,
        strict=True,
        description="Fraction of each cycle spent on the motion (0 < d <= 1, default 1 = back to back); for the "
        "rest the arm holds the final pose at its static torque. Only used with rated_torque.",
    ),
]
