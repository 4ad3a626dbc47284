"""The desired trajectory of a job document (``trajectory``): joint expressions, polynomials,
harmonics, a point-to-point move of the tool, or joint/tool waypoints, told apart by
``trajectory.type``."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator, model_validator

from app.schemas.fields import Finite, Positive, Vec3
from app.schemas.fields import Strict as _Strict


class _TrajectoryBase(_Strict):
    duration: Positive = Field(1.0, le=3600, description="Final time t_f (s).")


class ExpressionTrajectory(_TrajectoryBase):
    type: Literal["expression"]
    joints: list[Annotated[str, Field(min_length=1, max_length=2000)]] = Field(min_length=1, max_length=12)
    parameters: dict[str, Finite] = Field(default_factory=dict, description="Named constants.")


class PolynomialTrajectory(_TrajectoryBase):
    type: Literal["polynomial"]
    coefficients: list[list[Finite]] = Field(
        min_length=1, max_length=12, description="Per joint, lowest power first (rad, rad/s, ...)."
    )

    @field_validator("coefficients")
    @classmethod
    def _non_empty(cls, v: list[list[float]]) -> list[list[float]]:
        for i, c in enumerate(v):
            if not c:
                raise ValueError(f"joint {i} has no coefficients")
            if len(c) > 20:
                raise ValueError(f"joint {i} has {len(c)} coefficients; at most 20")
        return v


class HarmonicJoint(_Strict):
    amplitude: Finite = 1.0
    frequency: Finite = Field(1.0, description="Angular frequency w (rad/s).")
    phase: Finite = Field(0.0, description="Phase (rad): q = offset + amplitude*sin(w t + phase).")
    offset: Finite = 0.0


class HarmonicTrajectory(_TrajectoryBase):
    type: Literal["harmonic"]
    joints: list[HarmonicJoint] = Field(min_length=1, max_length=12)


class PointToPointTrajectory(_TrajectoryBase):
    type: Literal["point-to-point"]
    start: tuple[Finite, Finite] | Vec3 = Field(description="Tool start (x, y), or (x, y, z) for urdf robots, in m.")
    goal: tuple[Finite, Finite] | Vec3 = Field(description="Tool goal, same form as start, at rest, met exactly.")
    elbow: Literal["positive", "negative"] = Field(
        "positive", description="Sign of the relative elbow angle q[1] of the IK branch (planar arms)."
    )
    start_rpy: Vec3 | None = Field(None, description="urdf robots: tool orientation at the start (roll, pitch, yaw).")
    goal_rpy: Vec3 | None = Field(None, description="urdf robots: tool orientation at the goal (roll, pitch, yaw).")
    branch: list[Finite] | None = Field(
        None, max_length=12, description="urdf robots: joint angles seeding the IK; picks the branch (rad)."
    )


class WaypointsTrajectory(_Strict):
    type: Literal["waypoints"]
    space: Literal["joint", "tool"] = "joint"
    times: list[Finite] = Field(min_length=2, max_length=200, description="Strictly increasing, from 0 (s).")
    points: list[list[Finite]] = Field(min_length=2, max_length=200)
    elbow: Literal["positive", "negative"] = "positive"
    rpy: list[Vec3] | None = Field(None, description="urdf robots, tool space: tool orientation per point.")
    branch: list[Finite] | None = Field(
        None, max_length=12, description="urdf robots: joint angles seeding the IK of the first point (rad)."
    )

    @field_validator("times")
    @classmethod
    def _times(cls, v: list[float]) -> list[float]:
        if v[0] != 0:
            raise ValueError("times must start at 0")
        if any(b <= a for a, b in zip(v, v[1:], strict=False)):
            raise ValueError("times must be strictly increasing")
        if v[-1] > 3600:
            raise ValueError("the last time must be at most 3600 s")
        return v

    @model_validator(mode="after")
    def _shape(self) -> WaypointsTrajectory:
        if len(self.points) != len(self.times):
            raise ValueError(f"{len(self.points)} points but {len(self.times)} times")
        width = {len(p) for p in self.points}
        if len(width) != 1:
            raise ValueError("every point must have the same number of coordinates")
        if self.space == "tool" and width not in ({2}, {3}):
            raise ValueError("tool waypoints are (x, y) pairs, or (x, y, z) for urdf robots")
        if self.rpy is not None and len(self.rpy) != len(self.points):
            raise ValueError(f"{len(self.rpy)} orientations but {len(self.points)} points")
        return self

    @property
    def duration(self) -> float:
        return float(self.times[-1])


TrajectorySpec = Annotated[
    ExpressionTrajectory | PolynomialTrajectory | HarmonicTrajectory | PointToPointTrajectory | WaypointsTrajectory,
    Field(discriminator="type"),
]
