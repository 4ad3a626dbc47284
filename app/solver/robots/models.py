"""Job-document robot and actuator entries -> model objects, including the paper's presets."""

from __future__ import annotations

from typing import Any

from app.schemas import (
    ActuatorSpec,
    FixedPayload,
    LibraryRobotSpec,
    MaximizePayload,
    PlanarRobotSpec,
    PresetRobotSpec,
    UrdfRobotSpec,
)
from app.solver.errors import SpecError
from app.solver.robots.actuators import Actuator
from app.solver.robots.arms import ArmFunctions, JointFriction, JointLimits, Link, PayloadBody, PlanarArm

# Table I of the paper: the simulated arm.
_SEED_2R = {
    "robot": {
        "type": "planar",
        "links": [
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
        ],
        "gravity": 9.81,
    },
    "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}, {"stall_torque": 50.0, "no_load_speed": 5.6}],
    "note": "Table I of the paper.",
}

# Table IV as printed. I, tau_s and omega_s repeat Table I and do not fit 0.4 kg links driven by
# AX-12A servos; shipped as given and flagged.
_SEED_EXP = {
    "robot": {
        "type": "planar",
        "links": [
            {"length": 0.21, "com": 0.105, "mass": 0.42, "inertia": 0.166},
            {"length": 0.18, "com": 0.09, "mass": 0.36, "inertia": 0.166},
        ],
        "gravity": 9.81,
    },
    "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}, {"stall_torque": 50.0, "no_load_speed": 5.6}],
    "note": "Table IV of the paper as printed. Flag: I1 = I2 = 0.166 kg m^2, tau_s = 50 N m and "
    "omega_s = 5.6 rad/s repeat Table I and do not fit 0.4 kg links driven by AX-12A servos.",
}

# Table IV geometry and masses; inertias of uniform rods (m L^2 / 12); ROBOTIS AX-12A datasheet
# actuators: stall torque 1.5 N m (12 V), no-load speed 59 rpm = 6.18 rad/s.
_SEED_EXP_DATASHEET = {
    "robot": {
        "type": "planar",
        "links": [
            {"length": 0.21, "com": 0.105, "mass": 0.42, "inertia": 0.42 * 0.21**2 / 12},
            {"length": 0.18, "com": 0.09, "mass": 0.36, "inertia": 0.36 * 0.18**2 / 12},
        ],
        "gravity": 9.81,
    },
    "actuators": [{"stall_torque": 1.5, "no_load_speed": 6.18}, {"stall_torque": 1.5, "no_load_speed": 6.18}],
    "note": "Table IV geometry and masses, uniform-rod inertias, AX-12A datasheet actuators "
    "(1.5 N m stall, 59 rpm no-load).",
}

PRESETS: dict[str, dict[str, Any]] = {
    "seed-2r": _SEED_2R,
    "seed-experimental-2r": _SEED_EXP,
    "seed-experimental-2r-datasheet": _SEED_EXP_DATASHEET,
}


# Derived actuators: the no-load speed is this multiple of the URDF velocity limit (see
# derived_actuator).
NO_LOAD_PER_VELOCITY_LIMIT = 2.0


def resolve_robot(
    robot: PlanarRobotSpec | PresetRobotSpec | UrdfRobotSpec | LibraryRobotSpec, actuators: list[ActuatorSpec] | None
) -> tuple[PlanarRobotSpec | UrdfRobotSpec, list[ActuatorSpec], str]:
    """Presets expand to their planar document, library robots to their urdf document; returns
    (planar or urdf spec, actuators, note)."""
    note = ""
    if isinstance(robot, LibraryRobotSpec):
        urdf, library_note = library_robot(robot)
        urdf, actuators, note = _resolve_urdf(urdf, actuators)
        return urdf, actuators, " ".join(n for n in (library_note, note) if n)
    if isinstance(robot, UrdfRobotSpec):
        return _resolve_urdf(robot, actuators)
    for i, a in enumerate(actuators or []):
        if a.rotor_inertia > 0:
            raise SpecError(
                f"actuators.{i}.rotor_inertia",
                "reflected rotor inertia is supported for urdf robots; planar arms take 0",
            )
    if isinstance(robot, PresetRobotSpec):
        preset = PRESETS[robot.name]
        planar = PlanarRobotSpec.model_validate(preset["robot"])
        note = preset["note"]
        if actuators is None:
            actuators = [ActuatorSpec.model_validate(a) for a in preset["actuators"]]
    else:
        planar = robot
    if actuators is None:
        raise SpecError("actuators", "required for this robot: one entry per joint")
    if len(actuators) != len(planar.links):
        raise SpecError("actuators", f"{len(actuators)} actuators given but the robot has {len(planar.links)} joints")
    return planar, list(actuators), note


def library_robot(robot: LibraryRobotSpec) -> tuple[UrdfRobotSpec, str]:
    """The urdf robot document of a library arm (:mod:`app.solver.robots.library`) and a note naming
    its source."""
    from app.solver.robots.library import DISTRIBUTION, arm, library_urdf

    text, joints, tool = library_urdf(robot.name, robot.tool_link)
    if not joints:
        raise SpecError("robot.tool_link", f"no movable joint between the root and '{tool}'")
    if robot.armature is not None and len(robot.armature) != len(joints):
        raise SpecError("robot.armature", f"{len(robot.armature)} entries; the arm has {len(joints)} joints")
    urdf = UrdfRobotSpec(
        type="urdf",
        urdf=text,
        joints=list(joints),
        tool=tool,
        gravity=robot.gravity,
        payload_offset=robot.tool_offset,
        armature=robot.armature,
        dynamics=robot.dynamics,
    )
    note = (
        f"{arm(robot.name).title} from {DISTRIBUTION} ({arm(robot.name).file}): {len(joints)} joints, "
        f"payload at '{tool}'; meshes ignored."
    )
    return urdf, note


def derived_actuator(effort: float, velocity: float) -> ActuatorSpec:
    """The DC actuator of a joint from its URDF ``<limit effort velocity>`` (N m, rad/s), at the
    joint (gear ratio 1, no rotor inertia): stall torque = ``effort``, no-load speed =
    :data:`NO_LOAD_PER_VELOCITY_LIMIT` x ``velocity``.

    Why not no-load speed = velocity: the envelope ``tau_s (1 - |qdot| / omega_s)`` is zero at
    the no-load speed, so that reading would leave no torque at the joint's rated speed, and the
    velocity limit (enforced separately as ``|qdot| <= velocity``) would never be usable; a URDF
    velocity limit is a speed the joint reaches under load. With ``omega_s = 2 x velocity`` the
    joint keeps the full effort at rest and half of it at its velocity limit, the DC motor's
    maximum-power point: the envelope never exceeds the URDF effort, and at every allowed speed
    it leaves at least half of it.
    """
    return ActuatorSpec(stall_torque=effort, no_load_speed=NO_LOAD_PER_VELOCITY_LIMIT * velocity)


def _resolve_urdf(
    robot: UrdfRobotSpec, actuators: list[ActuatorSpec] | None
) -> tuple[UrdfRobotSpec, list[ActuatorSpec], str]:
    """URDF robots: actuators default to :func:`derived_actuator` of each joint's URDF limits;
    rotor inertias become the robot's ``armature``. Massless links (zero inertia) are noted."""
    from app.solver.robots.urdf_parse import massless_links, parse_chain

    chain = parse_chain(robot.urdf, robot.joints, robot.tool)
    notes = []
    if actuators is None:
        actuators = []
        for i, j in enumerate(chain.joints):
            if not j.effort or not j.velocity:
                raise SpecError(
                    "actuators",
                    f"joint '{j.name}' (robot.joints.{i}) has no effort and velocity limit in the URDF: "
                    "give one actuator entry per joint",
                )
            actuators.append(derived_actuator(j.effort, j.velocity))
        notes.append(
            "Actuators from the URDF <limit>: stall torque = effort, no-load speed = "
            f"{NO_LOAD_PER_VELOCITY_LIMIT:g} x velocity limit, gear ratio 1 (full effort at rest, half of it at the "
            "velocity limit); listed in spec.actuators."
        )
    massless = massless_links(robot.urdf, chain.chain_links)
    if massless:
        notes.append(f"Massless links (no mass, no inertia; frames only): {', '.join(massless)}.")
    if len(actuators) != len(chain.joints):
        raise SpecError("actuators", f"{len(actuators)} actuators given but the robot has {len(chain.joints)} joints")
    reflected = [a.gear_ratio**2 * a.rotor_inertia for a in actuators]
    if any(r > 0 for r in reflected):
        if robot.armature is not None and any(a > 0 for a in robot.armature):
            raise SpecError(
                "robot.armature",
                "give the reflected rotor inertia either as robot.armature or as actuators' rotor_inertia, not both",
            )
        robot = robot.model_copy(update={"armature": reflected})
    return robot, list(actuators), " ".join(notes)


def arm_from_spec(
    spec: PlanarRobotSpec | UrdfRobotSpec | LibraryRobotSpec | dict[str, Any],
    actuators: list[ActuatorSpec] | list[dict[str, Any]] | list[Actuator] | None = None,
) -> ArmFunctions:
    """The arm model of a robot document: a :class:`PlanarArm` or a (cached) ``UrdfArm``, with the
    joint friction of ``actuators`` (:func:`joint_friction`; none without actuators) and the
    payload body of the document's ``payload_body`` (per kg; absent: a point mass at the tool
    point)."""
    friction = joint_friction(actuators)
    if isinstance(spec, dict):
        kinds = {"urdf": UrdfRobotSpec, "library": LibraryRobotSpec}
        spec = kinds.get(spec.get("type"), PlanarRobotSpec).model_validate(spec)
    if isinstance(spec, LibraryRobotSpec):
        spec = library_robot(spec)[0]
    if isinstance(spec, UrdfRobotSpec):
        from app.solver.robots.urdf import urdf_arm

        return urdf_arm(
            spec.urdf,
            tuple(spec.joints),
            spec.tool,
            tuple(spec.gravity),
            tuple(spec.payload_offset or (0.0, 0.0, 0.0)),
            tuple(spec.armature or ()),
            backend=spec.dynamics,
            friction=friction,
            payload=_body(spec, planar=False),
        )
    links = tuple(Link(lk.length, lk.com, lk.mass, lk.inertia) for lk in spec.links)
    limits: tuple[JointLimits, ...] = ()
    if spec.joint_limits:
        limits = tuple(JointLimits(jl.position, jl.velocity) for jl in spec.joint_limits)
    return PlanarArm(links=links, gravity=spec.gravity, limits=limits, friction=friction, payload=_body(spec, True))


def _body(spec: PlanarRobotSpec | UrdfRobotSpec, planar: bool) -> PayloadBody:
    doc = spec.payload_body.model_dump() if spec.payload_body is not None else None
    return PayloadBody.from_document(doc, planar)


def payload_body(payload: MaximizePayload | FixedPayload, planar: bool) -> PayloadBody:
    """The job's payload body per kg (:class:`PayloadBody`) from ``payload.com`` and
    ``payload.inertia`` or ``payload.shape`` (whose uniform-density inertia per kg follows in
    closed form, centred on ``com``). Planar arms (``planar``) take ``com`` ``[x, y]`` and a scalar
    ``inertia`` (izz); urdf and library arms ``[x, y, z]`` and six values. The shapes' axes are the
    tool frame's: for a planar arm only their izz (about the axis normal to the plane, the tool
    frame's z) acts. Raises :class:`SpecError` naming the field for a form that does not fit the
    robot."""
    com = payload.com
    if com is not None and len(com) != (2 if planar else 3):
        want = "[x, y] in the last link's frame for planar robots" if planar else "[x, y, z] in the tool link's frame"
        raise SpecError("payload.com", f"{len(com)} values given; expected {want} (m)")
    inertia = payload.inertia
    if planar and isinstance(inertia, list):
        raise SpecError("payload.inertia", "planar robots take one number: izz per kg about the centre of mass (m^2)")
    if not planar and inertia is not None and not isinstance(inertia, list):
        raise SpecError(
            "payload.inertia", "urdf and library robots take six values [ixx, iyy, izz, ixy, ixz, iyz] per kg (m^2)"
        )
    if payload.shape is not None:
        six = payload.shape.inertia_per_kg()
    elif isinstance(inertia, list):
        six = tuple(float(v) for v in inertia)
    else:
        six = (0.0, 0.0, float(inertia or 0.0), 0.0, 0.0, 0.0)
    c = [float(v) for v in com or ()]
    if planar:
        c = (c + [0.0, 0.0])[:2]
        return PayloadBody.planar(c[0], c[1], six[2])
    return PayloadBody(tuple((c + [0.0, 0.0, 0.0])[:3]), six)  # type: ignore[arg-type]



def actuators_from_spec(specs: list[ActuatorSpec] | list[dict[str, Any]]) -> list[Actuator]:
    out = []
    for s in specs:
        if isinstance(s, dict):
            s = ActuatorSpec.model_validate(s)
        out.append(Actuator(s.stall_torque, s.no_load_speed, s.gear_ratio, s.viscous, s.coulomb, s.coulomb_width))
    return out


def joint_friction(actuators: list[ActuatorSpec] | list[dict[str, Any]] | list[Actuator] | None) -> JointFriction:
    """The joints' friction of the NLP's model (:class:`JointFriction`) from the actuators' ``viscous``,
    ``coulomb`` and ``coulomb_width``; no actuators or none with friction: no friction term."""
    if not actuators:
        return JointFriction()
    acts = [a if isinstance(a, Actuator) else actuators_from_spec([a])[0] for a in actuators]
    if not any(a.has_friction for a in acts):
        return JointFriction()
    return JointFriction(
        tuple(float(a.viscous) for a in acts),
        tuple(float(a.coulomb) for a in acts),
        tuple(float(a.coulomb_width) for a in acts),
    )
