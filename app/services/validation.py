"""Is a job document acceptable? One path: the schema (:class:`JobDocument`), then the solver's
model checks by building the problem once (:func:`app.solver.problem.build_problem`: joint
counts, expression syntax, reachability, joint limits), then the service's request limits.

Every problem comes back as ``(dotted field path, reason)``; nothing here raises.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from app.schemas import JobDocument, format_validation_errors
from app.settings import Settings
from app.solver.errors import SpecError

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


def check(document: Any, settings: Settings) -> CheckedDocument:
    """Check ``document`` (a JSON object, or an already parsed :class:`JobDocument`)."""
    if isinstance(document, JobDocument):
        job = document
    elif not isinstance(document, dict):
        return CheckedDocument(None, [("(document)", "the job document must be a JSON object")])
    else:
        try:
            job = JobDocument.model_validate(document)
        except ValidationError as exc:
            return CheckedDocument(None, format_validation_errors(exc.errors()))
    # Imported on the first check, not at API start-up: the solver modules load CasADi.
    from app.solver.problem import build_problem

    try:
        build_problem(job)
    except SpecError as exc:
        return CheckedDocument(job, [(exc.field, exc.reason)])
    except Exception as exc:  # a solver check crashed: still the caller's document we could not use
        log.exception("build_problem raised %s", type(exc).__name__)
        return CheckedDocument(
            job, [("(document)", f"the document could not be checked ({type(exc).__name__}: {exc})")]
        )
    return CheckedDocument(job, check_limits(job, settings))


def check_document(document: Any, settings: Settings) -> list[tuple[str, str]]:
    """All problems with ``document`` as ``[(field, reason)]``; empty when it can be queued."""
    return check(document, settings).problems


def check_limits(job: JobDocument, settings: Settings) -> list[tuple[str, str]]:
    """The service's request limits (links, finite elements, duration in s)."""
    problems: list[tuple[str, str]] = []
    links = getattr(job.robot, "links", None)
    if links is not None and len(links) > settings.max_links:
        problems.append(("robot.links", f"{len(links)} links; this service accepts at most {settings.max_links}"))
    if job.discretization.elements > settings.max_elements:
        problems.append(
            (
                "discretization.elements",
                f"{job.discretization.elements} elements; the service allows at most {settings.max_elements}",
            )
        )
    duration = float(job.trajectory.duration)
    if duration > settings.max_duration:
        field_name = "trajectory.times" if job.trajectory.type == "waypoints" else "trajectory.duration"
        problems.append((field_name, f"{duration:g} s; this service accepts at most {settings.max_duration:g} s"))
    return problems
