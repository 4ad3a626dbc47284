"""The job document's ``motion_limits`` block: joint acceleration, jerk and torque-rate limits.

Each limit is ``None`` (no limit: nothing is added to the NLP and the capacity is unchanged), one
positive number for every joint, or one positive number per joint (the count is checked against
the robot's joints by :func:`app.solver.problem.build.build_problem`, naming the field). Units: rad/s^2,
rad/s^3 and N m/s at the joint (after the gear: the drive's current slew times its torque
constant and gear ratio). Velocity and position limits stay where they were: ``robot.joint_limits``
(planar) and the URDF's ``<limit>`` (URDF and library robots). See docs/motion-limits.md.
"""

from __future__ import annotations

import math
from typing import Any

from pydantic import Field, field_validator

from app.schemas.fields import Strict as _Strict

PerJoint = float | list[float]


class MotionLimitsSpec(_Strict):
    acceleration: PerJoint | None = Field(
        None, description="Maximum |qddot| per joint (rad/s^2): one number for every joint, or one per joint."
    )
    jerk: PerJoint | None = Field(
        None, description="Maximum |d qddot / dt| per joint (rad/s^3): one number, or one per joint."
    )
    torque_rate: PerJoint | None = Field(
        None, description="Maximum |d tau / dt| of the commanded joint torque (N m/s): one number, or one per joint."
    )

    @field_validator("acceleration", "jerk", "torque_rate", mode="before")
    @classmethod
    def _positive(cls, v: Any) -> Any:
        """One reason in words (not pydantic's per-union-member messages)."""
        if v is None:
            return v
        values = v if isinstance(v, list) else [v]
        if not values:
            raise ValueError("give one positive number, or one per joint")
        for x in values:
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ValueError(f"{x!r} is not a finite number")
            if x <= 0:
                raise ValueError(f"every limit must be > 0 (got {x:g}); omit the field for no limit")
        return [float(x) for x in v] if isinstance(v, list) else float(v)

    def is_empty(self) -> bool:
        return self.acceleration is None and self.jerk is None and self.torque_rate is None
