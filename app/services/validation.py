"""Is a job document acceptable? One path: numbers of a physical size
(:func:`app.services.numbers.out_of_range`), the schema (:class:`JobDocument`), then the solver's
service's request limits (cheap estimates of the work and memory a job implies: gain-table rows,
NLP variables, result size, IK work, planned solves), then the solver's model checks by building
the problem once (:func:`app.solver.problem.build.build_problem`: joint counts, expression syntax,
reachability, joint limits).

Every problem comes back as ``(dotted field path, reason)``; nothing here raises.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from app.schemas import (
    ExpressionTrajectory,
    JobDocument,
    PlanarRobotSpec,
    PointToPointTrajectory,
    PresetRobotSpec,
    UrdfRobotSpec,
    WaypointsTrajectory,
    format_validation_errors,
)
from app.services import numbers
from app.services.local_checks import local_problems, merge
from app.services.work import Work, hours, job_work, planned_solves
from app.settings import Settings
from app.solver.errors import SpecError

PRESET_JOINTS = 2
PRESET_LINKS = 2
BYTES_PER_NUMBER = 20
SERIES_SAMPLES = 400
CRASH_REASON = "the document could not be checked (an internal error, logged on the server)"

log = logging.getLogger("dlcc.services")


@dataclass(frozen=True)
class CheckedDocument:
    """The outcome of :func:`check`: the parsed job (None if the schema refused it) and every
    problem found; ``ok`` when it can be queued."""

    job: JobDocument | None
    problems: list[tuple[str, str]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.job is not None and not self.problems


def check(document: Any, settings: Settings | None) -> CheckedDocument:
    """Check ``document`` (a JSON object, or an already parsed :class:`JobDocument`).

    Every problem at once where they do not depend on each other: the schema's errors together
    with the single-field checks (:func:`app.services.local_checks.local_problems`), then the
    service's limits together with them; the whole-model checks (``build_problem``) run on a
    document without any of those. ``settings=None`` (the CLI): no service limits."""
    big = numbers.out_of_range(document.model_dump(mode="python") if isinstance(document, JobDocument) else document)
    if big:  # before the schema: a JobDocument's own ranges leave many fields unbounded above
        return CheckedDocument(None, big)
    if isinstance(document, JobDocument):
        job = document
        local = local_problems(document.model_dump(mode="json"))
    elif not isinstance(document, dict):
        return CheckedDocument(None, [("(document)", "the job document must be a JSON object")])
    else:
        local = local_problems(document)
        try:
            job = JobDocument.model_validate(document)
        except ValidationError as exc:
            return CheckedDocument(None, merge(format_validation_errors(exc.errors(), JobDocument), local))
    # The limits first: they are cheap, and they bound the work the model checks may do.
    problems = merge(check_limits(job, settings) if settings is not None else [], local)
    if problems:
        return CheckedDocument(job, problems)
    # Imported on the first check, not at API start-up: the solver modules load CasADi.
    from app.solver.problem.build import build_problem

    try:
        build_problem(job)
    except SpecError as exc:
        return CheckedDocument(job, [(exc.field, exc.reason)])
    except Exception as exc:  # a solver check crashed: still the caller's document we could not use
        log.exception("build_problem raised %s", type(exc).__name__)  # its words here, never in the answer
        return CheckedDocument(job, [("(document)", CRASH_REASON)])
    return CheckedDocument(job, [])


def check_document(document: Any, settings: Settings) -> list[tuple[str, str]]:
    """All problems with ``document`` as ``[(field, reason)]``; empty when it can be queued."""
    return check(document, settings).problems


def check_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """The service's request limits: robot size, mesh, duration, table rows, NLP variables,
    result size, IK work, solve plan. Each refusal names the field to change."""
    problems = _robot_limits(job, settings) + _mesh_limits(job, settings) + _table_limits(job, settings)
    problems += _plan_limits(job, settings)
    return problems or _work_limits(job, settings)


def _work_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """The estimated solver time (:mod:`app.services.work`) against ``DLCC_MAX_JOB_WORK``."""
    work = estimated_work(job)
    if work.seconds <= settings.max_job_work:
        return []
    return [
        (
            work.biggest_field,
            f"this job would take about {hours(work.seconds)} of solver time ({work.solves} solves, "
            f"{hours(work.solve_seconds)}; {work.runs} verification runs, {hours(work.verify_seconds)}); "
            f"this service accepts at most {hours(settings.max_job_work)} per job",
        )
    ]


def estimated_work(job: JobDocument) -> Work:
    """The job's estimated solver time (:func:`app.services.work.job_work`)."""
    return job_work(job, _joint_count(job), table_rows(float(job.trajectory.duration), float(job.controller.rate_hz)))


def _over(field_name: str, what: str, most: object) -> tuple[str, str]:
    return (field_name, f"{what}; this service accepts at most {most}")


def _joint_count(job: JobDocument) -> int:
    """Joints of the robot as the document states it (presets are 2-joint arms)."""
    robot = job.robot
    if isinstance(robot, PlanarRobotSpec):
        return len(robot.links)
    if isinstance(robot, UrdfRobotSpec):
        return len(robot.joints)
    return PRESET_JOINTS


URDF_LINKS_PER_JOINT = 4  # <link> elements a URDF may declare per allowed moving link


def _robot_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    robot = job.robot
    most = settings.max_links
    if isinstance(robot, PlanarRobotSpec) and len(robot.links) > most:
        return [("robot.links", f"{len(robot.links)} links; this service accepts at most {most}")]
    if isinstance(robot, PresetRobotSpec) and PRESET_LINKS > most:
        return [("robot.name", f"preset arms have {PRESET_LINKS} links; this service accepts at most {most}")]
    if isinstance(robot, UrdfRobotSpec):
        from app.solver.robots.urdf_parse import count_links

        try:
            links = count_links(robot.urdf)
        except SpecError:
            return []  # the model check names the defect
        if len(robot.joints) > most:
            return [("robot.joints", f"{len(robot.joints)} moving joints; this service accepts at most {most}")]
        if links > URDF_LINKS_PER_JOINT * most:  # fixed frames (base, flange, tool) are links too
            most_links = URDF_LINKS_PER_JOINT * most
            return [("robot.urdf", f"the URDF declares {links} links; this service accepts at most {most_links}")]
    return []


def _mesh_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """Elements, degree, elements x degree and the NLP size they imply."""
    d = job.discretization
    problems: list[tuple[str, str]] = []
    if d.elements > settings.max_elements:
        problems.append(
            ("discretization.elements", f"{d.elements} elements; the service allows at most {settings.max_elements}")
        )
    if d.degree > settings.max_degree:
        problems.append(_over("discretization.degree", f"degree {d.degree}", settings.max_degree))
    points = d.elements * d.degree
    if points > settings.max_collocation_points:
        problems.append(
            (
                "discretization.elements",
                f"{d.elements} elements x degree {d.degree} = {points} collocation points; "
                f"this service accepts at most {settings.max_collocation_points}",
            )
        )
    variables = nlp_variables(d.elements, d.degree, _joint_count(job))
    if variables > settings.max_nlp_variables:
        problems.append(
            (
                "discretization.elements",
                f"about {variables} NLP variables ({d.elements} elements x degree {d.degree} x "
                f"{_joint_count(job)} joints); this service accepts at most {settings.max_nlp_variables}",
            )
        )
    return problems


def nlp_variables(elements: int, degree: int, joints: int) -> int:
    """Decision variables of one transcription, about: the state (2n) at every element start and
    collocation point, the torque (n) at every collocation point, the payload."""
    return elements * (degree + 1) * 2 * joints + elements * degree * joints + 1


def table_rows(duration: float, rate_hz: float) -> int:
    """Rows of the exported gain table: samples of [0, duration] s at ``rate_hz``, both ends."""
    return int(round(duration * rate_hz)) + 1


def result_bytes(rows: int, joints: int) -> int:
    """JSON size of a result, about: per gain-table row the time, the linear-and-quadratic basis
    coefficients of the 2n-state error (the largest family), u_ff (n), x_ref (2n) and q_d (n), at
    ~20 bytes a number; plus the ~400-sample series of the verification run."""
    states = 2 * joints
    per_row = 1 + states * (states + 3) // 2 + 4 * joints
    series = SERIES_SAMPLES * (1 + 14 * joints)
    return (rows * per_row + series) * BYTES_PER_NUMBER


def _table_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """Duration, rate_hz, gain-table rows and result size."""
    duration = float(job.trajectory.duration)
    rate = float(job.controller.rate_hz)
    time_field = "trajectory.times" if job.trajectory.type == "waypoints" else "trajectory.duration"
    problems: list[tuple[str, str]] = []
    if duration > settings.max_duration:
        problems.append((time_field, f"{duration:g} s; this service accepts at most {settings.max_duration:g} s"))
    if rate > settings.max_rate_hz:
        problems.append(_over("controller.rate_hz", f"{rate:g} Hz", f"{settings.max_rate_hz:g} Hz"))
    rows = table_rows(duration, rate)
    if rows > settings.max_table_rows:
        problems.append(
            (
                "controller.rate_hz",
                f"{rate:g} Hz x {duration:g} s = {rows} gain-table rows; "
                f"this service accepts at most {settings.max_table_rows} (lower rate_hz or the duration)",
            )
        )
    size = result_bytes(rows, _joint_count(job))
    if size > settings.max_result_bytes:
        problems.append(
            (
                "controller.rate_hz",
                f"the result would be about {size / 2**20:.0f} MiB ({rows} rows, {_joint_count(job)} joints); "
                f"this service accepts at most {settings.max_result_bytes / 2**20:.0f} MiB",
            )
        )
    return problems


def _ik_work(job: JobDocument) -> int:
    from app.solver.robots.spatial_ik import ik_work

    traj = job.trajectory
    if not isinstance(job.robot, UrdfRobotSpec):
        return 0  # planar IK is closed-form
    if isinstance(traj, WaypointsTrajectory) and traj.space == "tool":
        return ik_work(len(job.robot.joints), len(traj.points))
    if isinstance(traj, PointToPointTrajectory):
        return ik_work(len(job.robot.joints), 2, point_to_point=True)
    return 0


def _plan_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """Per-stage time limit, attempts x stages, trajectory parameters, IK work."""
    problems: list[tuple[str, str]] = []
    if job.time_limit > settings.max_stage_time_limit:
        limit = f"{settings.max_stage_time_limit:g} s"
        problems.append(_over("time_limit", f"{job.time_limit:g} s per solve", limit))
    solves = planned_solves(job)
    if solves > settings.max_solves:
        where = "controller.max_attempts" if solves <= 3 * 10 else "payload.method"
        problems.append(_over(where, f"up to {solves} NLP solves (attempts x stages)", settings.max_solves))
    params = job.trajectory.parameters if isinstance(job.trajectory, ExpressionTrajectory) else {}
    if len(params) > settings.max_parameters:
        problems.append(_over("trajectory.parameters", f"{len(params)} parameters", settings.max_parameters))
    work = _ik_work(job)
    if work > settings.max_ik_work:
        field_name = "trajectory.points" if job.trajectory.type == "waypoints" else "trajectory"
        problems.append(
            (
                field_name,
                f"inverse kinematics of up to {work} units (tool targets x joints x iterations); "
                f"this service accepts at most {settings.max_ik_work}: use fewer tool waypoints or joint space",
            )
        )
    return problems
