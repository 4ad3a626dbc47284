"""The robot and its actuators in a job document (``robot``, ``actuators``): a planar arm given
link by link, a preset of the paper, a URDF text or an arm of the robot library, each told apart
by ``robot.type``; one DC-motor envelope per joint."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, ValidationInfo, field_validator, model_validator

from app.schemas.fields import Finite, NonNegative, Positive, Vec3
from app.schemas.fields import Strict as _Strict
from app.schemas.load_limits import RatedTorque
from app.schemas.payload import PayloadBodySpec

# rad/s: the speed smoothing an actuator's Coulomb friction fc tanh(qdot / w) (ActuatorSpec.coulomb_width)
DEFAULT_COULOMB_WIDTH = 0.01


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
