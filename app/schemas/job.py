"""Pydantic models of the job document (README, "The job document"): the same JSON is accepted by
``POST /api/v1/jobs`` and by ``dlcc solve FILE``.

:class:`JobDocument` and the solve options (discretization, verification, uncertainty) are here;
its parts have their own modules: the robot and actuators (:mod:`app.schemas.robot`), the
trajectory (:mod:`app.schemas.trajectory`), the weights and controller
(:mod:`app.schemas.controller`), the payload (:mod:`app.schemas.payload`) and the limits
(:mod:`app.schemas.limits`, :mod:`app.schemas.load_limits`).

Field names are the public contract. Validation here only checks shape, types and ranges;
checks that need the model (joint counts against the robot, reachability of tool targets,
expression syntax) are done by :func:`app.solver.problem.build.build_problem`, which raises
:class:`app.solver.errors.SpecError` naming the field. :func:`validate_job` runs both, so
callers get every error as ``(field path, reason)`` pairs.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, model_validator

from app.schemas.controller import ControllerSpec, HjbTrackingController, WeightsSpec
from app.schemas.fields import NonNegative, Positive, StrictInt
from app.schemas.fields import Strict as _Strict
from app.schemas.limits import MotionLimitsSpec
from app.schemas.load_limits import DutyCycle, ToolLimitsSpec
from app.schemas.payload import MaximizePayload, PayloadSpec
from app.schemas.robot import ActuatorSpec, RobotSpec
from app.schemas.trajectory import ExpressionTrajectory, TrajectorySpec


class DiscretizationSpec(_Strict):
    elements: StrictInt = Field(40, ge=2, le=2000, description="Finite elements N.")
    degree: StrictInt = Field(3, ge=1, le=9, description="Collocation points per element K.")
    scheme: Literal["radau", "legendre"] = "radau"


class VerificationSpec(_Strict):
    rtol: Positive = Field(1e-8, le=1e-8, description="solve_ivp relative tolerance (RK45).")
    torque_tolerance: NonNegative = Field(
        1e-6,
        le=0.1,
        description="Allowed envelope violation as a fraction of the largest joint stall torque"
        " (default: numerical noise, the one envelope rule shared with the gateway).",
    )
    robustness: Annotated[bool, Field(strict=True)] = Field(True, description="Also simulate perturbed plants.")


class UncertaintySpec(_Strict):
    """Model error the rated controller must survive (README, "Model error and the robust
    capacity"). With any non-zero entry the job also designs and rates a robust controller."""

    payload: NonNegative = Field(0.0, lt=0.5, description="Real payload anywhere in [1 - p, 1 + p] x rated.")
    link_mass: NonNegative = Field(
        0.0, lt=0.5, description="Every link mass and rotational inertia x [1 - f, 1 + f]."
    )
    com: NonNegative = Field(0.0, le=0.5, description="Every link's centre of mass moved up to this far along it (m).")
    initial_angle: NonNegative = Field(0.0, le=0.5, description="Start up to this far off q_d(0), every joint (rad).")
    viscous_friction: NonNegative = Field(
        0.0,
        le=1000.0,
        description="Unmodelled joint friction b qdot with b in [0, this] (N m s/rad), on top of the actuators' "
        "nominal viscous and coulomb friction (which the model already carries).",
    )
    samples: StrictInt = Field(0, ge=0, le=200, description="Random plants inside the box besides the corners.")
    seed: StrictInt = Field(0, ge=0, le=2**31 - 1, description="Seed of the random plants.")


class JobDocument(_Strict):
    name: str = Field("", max_length=200)
    robot: RobotSpec
    actuators: list[ActuatorSpec] | None = Field(
        None,
        min_length=1,
        max_length=12,
        description="One per joint; presets supply their own; urdf and library robots default to actuators derived "
        "from the URDF effort/velocity limits (stall torque = effort, no-load speed = 2 x velocity limit).",
    )
    trajectory: TrajectorySpec
    tolerance: Positive = Field(0.1, description="Allowed joint-angle tracking error (rad).")
    final_state: Literal["free", "desired"] | None = Field(
        None,
        description="free (default for paths) or desired (x(tf) = x_d(tf)); point-to-point is always desired.",
    )
    weights: WeightsSpec = Field(default_factory=WeightsSpec)
    controller: ControllerSpec = Field(default_factory=HjbTrackingController)
    payload: PayloadSpec = Field(default_factory=MaximizePayload)
    discretization: DiscretizationSpec = Field(default_factory=DiscretizationSpec)
    verification: VerificationSpec = Field(default_factory=VerificationSpec)
    time_limit: Positive = Field(600.0, le=86400, description="IPOPT wall-time limit per solve (s).")
    uncertainty: UncertaintySpec | None = Field(
        None, description="Model error; when given, robust_dlcc_kg and robust_bound_kg are computed."
    )
    tool_limits: ToolLimitsSpec | None = Field(
        None, description="Flange rating: largest force (N) and moment (N m) at the tool point."
    )
    duty_cycle: DutyCycle
    motion_limits: MotionLimitsSpec | None = Field(
        None, description="Joint acceleration, jerk and torque-rate limits (docs/motion-limits.md); absent: none."
    )

    @model_validator(mode="after")
    def _finite_everywhere(self) -> JobDocument:
        # pydantic already refuses inf/nan on typed floats; this catches dict values too.
        params = self.trajectory.parameters if isinstance(self.trajectory, ExpressionTrajectory) else {}
        for k, v in params.items():
            if not math.isfinite(v):
                raise ValueError(f"trajectory.parameters.{k} is not finite")
        return self
