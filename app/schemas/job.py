"""Pydantic models of the job document (README, "The job document"): the same JSON is accepted by
``POST /api/v1/jobs`` and by ``dlcc solve FILE``.

Field names are the public contract. Validation here only checks shape, types and ranges;
checks that need the model (joint counts against the robot, reachability of tool targets,
expression syntax) are done by :func:`app.solver.problem.build.build_problem`, which raises
:class:`app.solver.errors.SpecError` naming the field. :func:`validate_job` runs both, so
callers get every error as ``(field path, reason)`` pairs.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, ValidationInfo, field_validator, model_validator

from app.schemas.fields import Finite, NonNegative, Positive, StrictInt
from app.schemas.fields import Strict as _Strict
from app.schemas.limits import MotionLimitsSpec
from app.schemas.load_limits import DutyCycle, RatedTorque, ToolLimitsSpec
from app.schemas.payload import PayloadBodyFields as _PayloadBodyFields
from app.schemas.payload import PayloadBodySpec
from app.schemas.suggest import suggestion

__all__ = ["Finite", "NonNegative", "Positive", "StrictInt"]

# rad/s: the speed smoothing an actuator's Coulomb friction fc tanh(qdot / w) (ActuatorSpec.coulomb_width)
DEFAULT_COULOMB_WIDTH = 0.01


# ----------------------------------------------------------------------------- robot
class LinkSpec(_Strict):
    length: Positive = Field(description="Link length, joint to next joint (m).")
    com: NonNegative = Field(description="Centre of mass measured from the link's own joint (m).")
    mass: NonNegative = Field(description="Link mass (kg).")
    inertia: NonNegative = Field(description="Moment of inertia about the centre of mass (kg m^2).")

    @field_validator("com")
    @classmethod
    def _com_on_link(cls, v: float, info: ValidationInfo) -> float:
        length = info.data.get("length")
        if length is not None and v > length:
            raise ValueError(f"com ({v} m) lies beyond the link's length ({length} m)")
        return v


class JointLimitSpec(_Strict):
    position: tuple[Finite, Finite] | None = Field(None, description="[min, max] joint angle (rad).")
    velocity: Positive | None = Field(None, description="Maximum joint speed |qdot| (rad/s).")

    @field_validator("position")
    @classmethod
    def _ordered(cls, v: tuple[float, float] | None) -> tuple[float, float] | None:
        if v is not None and not v[0] < v[1]:
            raise ValueError("position limits must be [min, max] with min < max")
        return v


class PlanarRobotSpec(_Strict):
    type: Literal["planar"] = "planar"
    links: list[LinkSpec] = Field(min_length=1, max_length=12)
    gravity: NonNegative = Field(9.81, description="Gravity along -y (m/s^2); 0 = horizontal plane.")
    joint_limits: list[JointLimitSpec] | None = Field(None, description="Optional, one entry per joint.")
    payload_body: PayloadBodySpec | None = Field(
        None,
        description="The payload body per kg as the model carries it (com [x, y], inertia izz): filled in from the "
        "job's payload (com, inertia, shape) in the gain table's robot; a job document gives the body under payload.",
    )

    @model_validator(mode="after")
    def _limits_count(self) -> PlanarRobotSpec:
        if self.joint_limits is not None and len(self.joint_limits) != len(self.links):
            raise ValueError(
                f"joint_limits has {len(self.joint_limits)} entries but the arm has {len(self.links)} links"
            )
        return self


class PresetRobotSpec(_Strict):
    type: Literal["preset"]
    name: Literal["seed-2r", "seed-experimental-2r", "seed-experimental-2r-datasheet"] = Field(
        description="seed-2r: Table I; seed-experimental-2r: Table IV as printed; "
        "...-datasheet: Table IV geometry with AX-12A datasheet actuators."
    )


Vec3 = tuple[Finite, Finite, Finite]


class UrdfRobotSpec(_Strict):
    type: Literal["urdf"]
    urdf: str = Field(min_length=1, max_length=1_000_000, description="URDF XML text (not a path or URL).")
    urdf_file: str | None = Field(
        None,
        description="dlcc solve / dlcc study only: the URDF file, relative to the job document, read into robot.urdf "
        "before the document is checked. The service never reads a path: upload the file instead (multipart part "
        "`urdf` of POST /api/v1/jobs, or the submit form's URDF file).",
    )
    joints: list[Annotated[str, Field(min_length=1, max_length=200)]] = Field(
        min_length=1, max_length=12, description="Movable joints of the serial chain, base to tool."
    )
    tool: str = Field(min_length=1, max_length=200, description="Link carrying the payload (at its origin).")
    gravity: Vec3 = Field((0.0, 0.0, -9.81), description="Gravity acceleration in the URDF root frame (m/s^2).")
    payload_offset: Vec3 | None = Field(
        None,
        description="The tool point in the tool link frame (m); default origin. The payload's com is measured from it.",
    )
    armature: list[NonNegative] | None = Field(
        None,
        description="Reflected rotor inertia per joint (kg m^2, joint side) added to D's diagonal; filled from the "
        "actuators' gear_ratio^2 x rotor_inertia when omitted.",
    )

    payload_body: PayloadBodySpec | None = Field(
        None,
        description="The payload body per kg as the model carries it (com [x, y, z] from the tool point, inertia "
        "[ixx, iyy, izz, ixy, ixz, iyz], tool link frame): filled in from the job's payload (com, inertia, shape) in "
        "the gain table's robot; a job document gives the body under payload.",
    )
    dynamics: Literal["rnea", "adam"] = Field(
        "rnea",
        description="rnea: our recursive Newton-Euler from the parsed URDF (about 3x fewer operations); "
        "adam: adam-robotics' CasADi backend. Both agree with pinocchio to 1e-12.",
    )

    @field_validator("urdf_file")
    @classmethod
    def _no_server_paths(cls, v: str | None) -> str | None:
        if v is not None:
            raise ValueError(
                "a file path is never read here: put the URDF text in robot.urdf, or upload the file (multipart "
                "part `urdf` of POST /api/v1/jobs, or the submit form's URDF file); dlcc solve reads urdf_file itself"
            )
        return v

    @model_validator(mode="after")
    def _armature_count(self) -> UrdfRobotSpec:
        if self.armature is not None and len(self.armature) != len(self.joints):
            raise ValueError(f"armature has {len(self.armature)} entries but {len(self.joints)} joints are listed")
        return self


class LibraryRobotSpec(_Strict):
    """An arm by name from the example-robot-data package (``pip install 'dlcc[robots]'``);
    ``GET /api/v1/robots`` lists the names, joints and default tool links."""

    type: Literal["library"]
    name: str = Field(
        min_length=1, max_length=64, description="Robot name: ur3, ur5, ur10, panda, kinova, xarm7, z1, so101."
    )
    tool_link: str | None = Field(
        None, min_length=1, max_length=200, description="Link carrying the payload; default: the arm's flange or hand."
    )
    tool_offset: Vec3 | None = Field(
        None,
        description="The tool point in the tool link frame (m); default its origin. payload.com is measured from it.",
    )
    gravity: Vec3 = Field((0.0, 0.0, -9.81), description="Gravity acceleration in the robot's root frame (m/s^2).")
    armature: list[NonNegative] | None = Field(
        None, max_length=12, description="Reflected rotor inertia per joint (kg m^2, joint side), as for urdf robots."
    )
    dynamics: Literal["rnea", "adam"] = Field("rnea", description="As for urdf robots.")


RobotSpec = Annotated[
    PlanarRobotSpec | PresetRobotSpec | UrdfRobotSpec | LibraryRobotSpec, Field(discriminator="type")
]


class ActuatorSpec(_Strict):
    stall_torque: Positive = Field(description="Motor stall torque tau_s (N m, at the motor).")
    no_load_speed: Positive = Field(description="Motor no-load speed omega_s (rad/s, at the motor).")
    gear_ratio: Positive = Field(1.0, description="Motor speed / joint speed; joint torque = ratio x motor.")
    rotor_inertia: NonNegative = Field(
        0.0, description="Rotor inertia at the motor (kg m^2); gear_ratio^2 x this is added to the joint (urdf robots)."
    )
    viscous: NonNegative = Field(
        0.0,
        description="Viscous friction b at the joint (N m s/rad, joint side of the gear). The friction torque "
        "b qdot opposes the joint speed qdot: the motor must deliver tau = D(q) qdd + C(q, qdot) + G(q) + b qdot "
        "+ coulomb tanh(qdot / coulomb_width), and the torque envelope bounds that tau. In the NLP's model, the "
        "verification plant and the exported feedforward alike; default 0 (no friction).",
    )
    coulomb: NonNegative = Field(
        0.0,
        description="Coulomb friction fc at the joint (N m, joint side of the gear), smoothed as "
        "fc tanh(qdot / coulomb_width) (opposing the motion, 0 at rest) in the NLP's model, the verification "
        "plant and the exported feedforward alike; default 0.",
    )
    coulomb_width: Positive = Field(
        DEFAULT_COULOMB_WIDTH,
        description="Joint speed w (rad/s) smoothing the Coulomb term fc tanh(qdot / w): the friction torque is "
        "76% of fc at |qdot| = w and above 99.5% from 3 w; below w it acts like a viscous friction of slope "
        f"fc / w. Default {DEFAULT_COULOMB_WIDTH} rad/s.",
    )
    rated_torque: RatedTorque

    @model_validator(mode="after")
    def _rated_within_stall(self) -> ActuatorSpec:
        if self.rated_torque is not None and self.rated_torque > self.stall_torque:
            raise ValueError(
                f"rated_torque {self.rated_torque:g} N m exceeds stall_torque {self.stall_torque:g} N m "
                "(both at the motor): a continuous rating is at most the stall torque"
            )
        return self


# ----------------------------------------------------------------------------- trajectory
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


# ----------------------------------------------------------------------------- options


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


class MaximizePayload(_PayloadBodyFields):
    mode: Literal["maximize"] = "maximize"
    method: Literal["nlp", "bisection"] = Field("nlp", description="nlp: m_p a decision variable.")
    max_mass: Positive = Field(1000.0, description="Upper bound on the payload searched (kg).")


class FixedPayload(_PayloadBodyFields):
    mode: Literal["fixed"]
    mass: NonNegative = Field(le=1e5, description="Payload (kg).")


PayloadSpec = Annotated[MaximizePayload | FixedPayload, Field(discriminator="mode")]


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
        for k, v in getattr(self.trajectory, "parameters", {}).items():
            if not math.isfinite(v):
                raise ValueError(f"trajectory.parameters.{k} is not finite")
        return self


def format_validation_errors(
    errors: list[dict[str, Any]], model: type[BaseModel] | None = None
) -> list[tuple[str, str]]:
    """pydantic ``errors()`` -> ``[(dotted field path, reason)]`` with union tags removed. With the
    ``model`` the errors are of, an unknown field is answered with the closest known one at its
    place (:mod:`app.schemas.suggest`)."""
    out = []
    for e in errors:
        raw = tuple(e.get("loc", ()))
        loc = _field_path(raw)
        msg = str(e.get("msg", "invalid"))
        for prefix in ("Value error, ", "Assertion failed, "):
            if msg.startswith(prefix):
                msg = msg[len(prefix) :]
        if e.get("type") == "extra_forbidden":
            meant = suggestion(model, raw) if model is not None else None
            msg = f"unknown field; did you mean `{meant}`?" if meant else "unknown field"
        out.append((".".join(loc) or "(document)", msg))
    return out


_UNION_TAGS = {
    "planar",
    "preset",
    "urdf",
    "library",
    "expression",
    "polynomial",
    "harmonic",
    "point-to-point",
    "waypoints",
    "hjb-tracking",
    "hjb-galerkin",
    "open-loop",
    "maximize",
    "fixed",
    "box",
    "cylinder",
    "sphere",
    "function-after",
}


def _field_path(raw: tuple[Any, ...]) -> list[str]:
    """The field names of a pydantic location: union tags dropped, but a field spelt like a tag
    right after one kept (``robot.urdf`` of a urdf robot: location ``robot, urdf, urdf``), and so is
    a first part (a tag follows the field of its union)."""
    out: list[str] = []
    after_tag = True
    for p in raw:
        if isinstance(p, str) and p.startswith("function-"):
            continue
        if _is_union_tag(p) and not after_tag:
            after_tag = True
            continue
        out.append(str(p))
        after_tag = False
    return out


def _is_union_tag(p: Any) -> bool:
    return isinstance(p, str) and (p in _UNION_TAGS or p.startswith("function-"))
