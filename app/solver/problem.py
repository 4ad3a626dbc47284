"""A validated job document turned into the numerical problem the pipeline solves.

Units: rad, rad/s, N m, s, kg. Torques are joint torques (after the gear).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from app.schemas import JobDocument, PlanarRobotSpec, UrdfRobotSpec
from app.solver.actuators import Actuator, envelope
from app.solver.collocation import Collocation, Grid
from app.solver.errors import SpecError
from app.solver.models import actuators_from_spec, arm_from_spec, resolve_robot
from app.solver.robots import ArmFunctions
from app.solver.trajectories import Reference, build_reference


@dataclass
class Problem:
    """The robot model, actuators, reference, tolerance, weights and mesh of one job."""

    spec: JobDocument
    robot_spec: PlanarRobotSpec | UrdfRobotSpec
    robot_note: str
    arm: ArmFunctions  # a PlanarArm or a UrdfArm
    actuators: list[Actuator]
    reference: Reference
    tolerance: float  # rad
    final_state: str  # "free" or "desired"
    Q: np.ndarray  # (2n,) diagonal of the state weight
    R: np.ndarray  # (n,) diagonal of the torque weight
    grid: Grid

    @property
    def dof(self) -> int:
        return self.arm.dof

    @property
    def stall(self) -> np.ndarray:
        """Joint stall torque per joint (N m)."""
        return np.array([a.joint_stall_torque for a in self.actuators])

    @property
    def slope(self) -> np.ndarray:
        """Envelope slope per joint, (N m)/(rad/s), positive."""
        return np.array([a.slope for a in self.actuators])

    def envelope(self, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u_min, u_max) joint torque envelope (N m) at joint speeds ``qdot`` of shape (..., n)."""
        return envelope(self.actuators, qdot)

    def robot_document(self) -> dict[str, Any]:
        return self.robot_spec.model_dump(mode="json", exclude_none=True)

    def actuator_documents(self) -> list[dict[str, Any]]:
        return [
            {"stall_torque": a.stall_torque, "no_load_speed": a.no_load_speed, "gear_ratio": a.gear_ratio}
            for a in self.actuators
        ]


def _diag(value: float | list[float], size: int, field: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != size:
            raise SpecError(field, f"{len(value)} entries given; expected {size} (or one number)")
        return np.asarray(value, dtype=float)
    return np.full(size, float(value))


def build_problem(spec: JobDocument) -> Problem:
    planar, act_specs, note = resolve_robot(spec.robot, spec.actuators)
    arm = arm_from_spec(planar)
    n = arm.dof
    actuators = actuators_from_spec(act_specs)
    reference = build_reference(spec.trajectory, arm)
    final_state = spec.final_state or ("desired" if reference.kind == "point-to-point" else "free")
    if reference.kind == "point-to-point" and final_state != "desired":
        raise SpecError("final_state", "point-to-point motions always end at the goal: use 'desired' or omit")
    Q = _diag(spec.weights.Q, 2 * n, "weights.Q")
    R = _diag(spec.weights.R, n, "weights.R")
    if np.any(R <= 0):
        raise SpecError("weights.R", "every torque weight must be > 0")
    d = spec.discretization
    grid = Grid(d.elements, reference.duration, Collocation(d.degree, d.scheme))
    if spec.actuators is None:  # derived from the model: shown in the result's spec
        spec = spec.model_copy(update={"actuators": act_specs})
    problem = Problem(spec, planar, note, arm, actuators, reference, spec.tolerance, final_state, Q, R, grid)
    _check_limits(problem)
    return problem


def _check_limits(p: Problem) -> None:
    """The desired start must lie inside the joint limits, or nothing can be feasible."""
    if not p.arm.limits:
        return
    x0 = p.reference.x0
    for i, lim in enumerate(p.arm.limits):
        if lim.position is not None and not (lim.position[0] <= x0[i] <= lim.position[1]):
            raise SpecError(
                f"robot.joint_limits.{i}.position",
                f"the trajectory starts at q{i + 1} = {x0[i]:.4g} rad, outside [{lim.position[0]}, {lim.position[1]}]",
            )


def validate_job(document: dict[str, Any] | JobDocument) -> JobDocument:
    """Full validation: schema (pydantic) and model-dependent checks.

    Raises :class:`pydantic.ValidationError` or :class:`SpecError`.
    """
    spec = document if isinstance(document, JobDocument) else JobDocument.model_validate(document)
    build_problem(spec)
    return spec


def job_errors(document: Any) -> list[tuple[str, str]]:
    """All errors of a document as (field, reason) pairs; empty if it is valid."""
    from app.schemas import format_validation_errors

    try:
        validate_job(document)
    except ValidationError as exc:
        return format_validation_errors(exc.errors())
    except SpecError as exc:
        return [(exc.field, exc.reason)]
    return []
