"""Pydantic model of the result's ``series``: about 400 samples of the verification simulation
(always with its last point), built by :func:`app.solver.report.series`; the job pages plot it.

Every array has one row per entry of ``time`` (s); ``n`` is the number of joints. Units: rad,
rad/s, N m, m (``units`` repeats them).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

Rows = list[list[float]]


class ArmFrames(BaseModel):
    """A spatial arm's joint and tool positions at a few instants (the pages' 3-D drawing)."""

    model_config = ConfigDict(extra="forbid")

    time: list[float] = Field(description="The instants (s).")
    points: list[Rows] = Field(description="Per instant: base, each joint and the tool point (x, y, z in m).")


class Series(BaseModel):
    """Time series of the verification simulation."""

    model_config = ConfigDict(extra="forbid")

    time: list[float] = Field(description="Sample times (s).")
    q: Rows = Field(description="Joint angles (rad), n per row.")
    qdot: Rows = Field(description="Joint speeds (rad/s).")
    q_d: Rows = Field(description="Desired joint angles (rad).")
    qdot_d: Rows = Field(description="Desired joint speeds (rad/s).")
    q_ref: Rows | None = Field(
        None, description="The table's reference angles (rad): error-coordinate and open-loop tables, else null."
    )
    torque: Rows = Field(description="Applied (held) torque (N m).")
    torque_min: Rows = Field(description="Lower torque envelope at the actual speed (N m).")
    torque_max: Rows = Field(description="Upper torque envelope at the actual speed (N m).")
    tool_xy: Rows = Field(description="Tool point x, y (m, base frame).")
    tool_xy_d: Rows = Field(description="Desired tool point x, y (m).")
    tool_xyz: Rows | None = Field(None, description="Tool point x, y, z (m) of a spatial arm; null for planar arms.")
    tool_xyz_d: Rows | None = Field(None, description="Desired tool point x, y, z (m); null for planar arms.")
    arm_frames: ArmFrames | None = Field(None, description="A spatial arm's positions at a few instants.")
    units: dict[str, str] = Field(description="Unit of each quantity, e.g. {'q': 'rad'}.")
