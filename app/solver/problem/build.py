"""A validated job document turned into the numerical problem the pipeline solves.

Units: rad, rad/s, N m, s, kg. Torques are joint torques (after the gear).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from app.schemas import JobDocument, PayloadBodySpec, PlanarRobotSpec, UrdfRobotSpec
from app.solver.errors import SpecError
from app.solver.problem.collocation import Collocation, Grid
from app.solver.problem.inertia_path import MAX_CONDITION, worst_on_path
from app.solver.problem.load_limits import check_limits
from app.solver.problem.motion_limits import MotionLimits, check_start, motion_limits_of
from app.solver.problem.trajectories import Reference, build_reference
from app.solver.robots.actuators import Actuator, envelope
from app.solver.robots.arms import ArmFunctions
from app.solver.robots.models import actuators_from_spec, arm_from_spec, payload_body, resolve_robot

log = logging.getLogger("dlcc.solver")

MIN_INERTIA_RATIO = 1e-12  # smallest eigenvalue of D(q) accepted, relative to its largest entry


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
    motion_limits: MotionLimits = MotionLimits()  # acceleration, jerk, torque rate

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
        """The resolved robot as the gain table carries it (presets and library arms as planar and
        urdf documents), with the payload body per kg as ``payload_body`` when the job gives one
        (absent for a point payload at the tool point), so every model rebuilt from it (the
        verification plant, the law's ``D(q)``, the device) carries the body."""
        return self.robot_spec.model_dump(mode="json", exclude_none=True)

    def actuator_documents(self) -> list[dict[str, Any]]:
        """The actuators as the gain table carries them: the envelope's parameters and, for a
        joint with friction, its ``viscous`` (N m s/rad), ``coulomb`` (N m) and ``coulomb_width``
        (rad/s), from which the verification plant and the device's arm rebuild it."""
        out = []
        for a in self.actuators:
            doc: dict[str, Any] = {"stall_torque": a.stall_torque, "no_load_speed": a.no_load_speed,
                                   "gear_ratio": a.gear_ratio}  # fmt: skip
            if a.has_friction:
                doc.update(viscous=a.viscous, coulomb=a.coulomb, coulomb_width=a.coulomb_width)
            out.append(doc)
        return out


def _diag(value: float | list[float], size: int, field: str) -> np.ndarray:
    if isinstance(value, list):
        if len(value) != size:
            raise SpecError(field, f"{len(value)} entries given; expected {size} (or one number)")
        return np.asarray(value, dtype=float)
    return np.full(size, float(value))


def build_problem(spec: JobDocument) -> Problem:
    if isinstance(spec.robot, PlanarRobotSpec | UrdfRobotSpec) and spec.robot.payload_body is not None:
        raise SpecError(
            "robot.payload_body",
            "is filled in from the job's payload (com, inertia or shape) for the gain table; give the body there",
        )
    planar, act_specs, note = resolve_robot(spec.robot, spec.actuators)
    body = payload_body(spec.payload, isinstance(planar, PlanarRobotSpec))
    if not body.is_point:
        doc = body.document(isinstance(planar, PlanarRobotSpec))
        planar = planar.model_copy(update={"payload_body": PayloadBodySpec.model_validate(doc)})
    arm = arm_from_spec(planar, act_specs)
    n = arm.dof
    if isinstance(planar, UrdfRobotSpec):
        _check_dynamics(arm, np.zeros(n))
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
    motion = motion_limits_of(spec.motion_limits, n)
    problem = Problem(spec, planar, note, arm, actuators, reference, spec.tolerance, final_state, Q, R, grid, motion)
    _check_limits(problem)
    check_limits(problem.spec, problem.arm, problem.reference)
    check_start(motion, reference, spec.tolerance)
    if isinstance(planar, UrdfRobotSpec):
        _check_dynamics(arm, np.asarray(reference.x0[:n], dtype=float), "at the start of the trajectory")
        _check_inertia_along(arm, reference, planar.joints)
    return problem


def _check_inertia_along(arm: ArmFunctions, reference: Reference, joints: list[str]) -> None:
    """D(q) must be well conditioned along the whole path (:mod:`app.solver.problem.inertia_path`), or
    the job would fail inverting it mid-solve; refused naming ``robot.urdf`` and the joint."""
    worst = worst_on_path(arm, reference)
    if worst.condition <= MAX_CONDITION:
        return
    i = worst.joint
    q = ", ".join(f"{v:.3g}" for v in worst.q)
    raise SpecError(
        "robot.urdf",
        f"the joint-space inertia D(q) is singular or nearly so at t = {worst.t:.3g} s of the path (q = [{q}] rad; "
        f"smallest eigenvalue {worst.smallest:.3g} kg m^2, condition number {worst.condition:.3g} > "
        f"{MAX_CONDITION:.0e}), along joint {i + 1} ('{joints[i]}', robot.joints.{i}): no link it moves has inertia "
        f"about its axis there. Check that joint's <axis> (URDF's default is 1 0 0) and the links' inertias",
    )


def backend_refusal(backend: str) -> str:
    """Why a dynamics library could not use a URDF our parser accepted, in words (its exception
    text names Python internals, not the document)."""
    other = "; or try robot.dynamics 'rnea'" if backend != "rnea" else ""
    return (
        f"the dynamics model could not be built: the '{backend}' dynamics library could not read this URDF. It "
        "reads plain URDF only: the <robot> element near the start (no long comment or prolog before it), "
        f"<link>, <joint> and <inertial> elements, no xacro macros{other}"
    )


def _check_dynamics(arm: ArmFunctions, q: np.ndarray, where: str = "") -> None:
    """Build a URDF arm's dynamics model and evaluate it at ``q`` (rad), payload 0: D(q) must be
    finite, symmetric positive definite; C and G finite. A backend that cannot build or evaluate
    the model (adam on unusual XML), moving links without mass or inertia, or numbers that
    overflow are refused here, naming ``robot.urdf``, instead of failing the job later."""
    field = "robot.urdf"
    at = f" {where}" if where else " at q = 0"
    try:
        D = np.asarray(arm.mass_matrix(q, 0.0), dtype=float)
        G = np.asarray(arm.gravity_torque(q, 0.0), dtype=float)
        C = np.asarray(arm.coriolis(q, np.zeros_like(q), 0.0), dtype=float)
    except SpecError:
        raise
    except Exception as exc:  # the backend's own failure, whatever its type: logged, answered in words
        backend = str(getattr(arm, "backend", "urdf"))
        log.warning("the %s dynamics backend refused a URDF: %s: %s", backend, type(exc).__name__, exc)
        raise SpecError(field, backend_refusal(backend)) from None
    if not (np.all(np.isfinite(D)) and np.all(np.isfinite(G)) and np.all(np.isfinite(C))):
        raise SpecError(field, f"the dynamics are not finite{at} (masses, inertias or lengths too large)")
    eig, vec = np.linalg.eigh(0.5 * (D + D.T))
    scale = max(1.0, float(np.abs(D).max()))
    if eig[0] <= MIN_INERTIA_RATIO * scale:
        joint = int(np.argmax(np.abs(vec[:, 0])))
        raise SpecError(
            field,
            f"the joint-space inertia D(q) is singular{at} (smallest eigenvalue {eig[0]:.3g} kg m^2, along "
            f"joint {joint + 1}): a moving link without mass or inertia? Give every moving link an inertia",
        )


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
    from app.schemas import JobDocument, format_validation_errors

    try:
        validate_job(document)
    except ValidationError as exc:
        return format_validation_errors(exc.errors(), JobDocument)
    except SpecError as exc:
        return [(exc.field, exc.reason)]
    return []
