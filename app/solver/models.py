"""Job-document robot and actuator entries -> model objects, including the paper's presets."""

from __future__ import annotations

from typing import Any

from app.schemas import ActuatorSpec, PlanarRobotSpec, PresetRobotSpec, UrdfRobotSpec
from app.solver.actuators import Actuator
from app.solver.errors import SpecError
from app.solver.robots import ArmFunctions, JointLimits, Link, PlanarArm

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


def resolve_robot(
    robot: PlanarRobotSpec | PresetRobotSpec | UrdfRobotSpec, actuators: list[ActuatorSpec] | None
) -> tuple[PlanarRobotSpec | UrdfRobotSpec, list[ActuatorSpec], str]:
    """Presets expand to their planar document; returns (planar or urdf spec, actuators, note)."""
    note = ""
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


def _resolve_urdf(
    robot: UrdfRobotSpec, actuators: list[ActuatorSpec] | None
) -> tuple[UrdfRobotSpec, list[ActuatorSpec], str]:
    """URDF robots: actuators default to the URDF's effort/velocity limits (stall torque = effort,
    no-load speed = velocity, gear ratio 1); rotor inertias become the robot's ``armature``."""
    from app.solver.urdf_parse import parse_chain

    chain = parse_chain(robot.urdf, robot.joints, robot.tool)
    note = ""
    if actuators is None:
        actuators = []
        for i, j in enumerate(chain.joints):
            if not j.effort or not j.velocity:
                raise SpecError(
                    "actuators",
                    f"joint '{j.name}' (robot.joints.{i}) has no effort and velocity limit in the URDF: "
                    "give one actuator entry per joint",
                )
            actuators.append(ActuatorSpec(stall_torque=j.effort, no_load_speed=j.velocity))
        note = (
            "Actuators from the URDF <limit>: stall torque = effort, no-load speed = velocity, gear ratio 1 "
            "(full effort at rest, none left at the velocity limit)."
        )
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
    return robot, list(actuators), note


def arm_from_spec(spec: PlanarRobotSpec | UrdfRobotSpec | dict[str, Any]) -> ArmFunctions:
    """The arm model of a robot document: a :class:`PlanarArm` or a (cached) ``UrdfArm``."""
    if isinstance(spec, dict):
        cls = UrdfRobotSpec if spec.get("type") == "urdf" else PlanarRobotSpec
        spec = cls.model_validate(spec)
    if isinstance(spec, UrdfRobotSpec):
        from app.solver.urdf import urdf_arm

        return urdf_arm(
            spec.urdf,
            tuple(spec.joints),
            spec.tool,
            tuple(spec.gravity),
            tuple(spec.payload_offset or (0.0, 0.0, 0.0)),
            tuple(spec.armature or ()),
            backend=spec.dynamics,
        )
    links = tuple(Link(lk.length, lk.com, lk.mass, lk.inertia) for lk in spec.links)
    limits: tuple[JointLimits, ...] = ()
    if spec.joint_limits:
        limits = tuple(JointLimits(jl.position, jl.velocity) for jl in spec.joint_limits)
    return PlanarArm(links=links, gravity=spec.gravity, limits=limits)


def actuators_from_spec(specs: list[ActuatorSpec] | list[dict[str, Any]]) -> list[Actuator]:
    out = []
    for s in specs:
        if isinstance(s, dict):
            s = ActuatorSpec.model_validate(s)
        out.append(Actuator(s.stall_torque, s.no_load_speed, s.gear_ratio))
    return out
