"""Repository functions over ``studies`` and ``study_points``.

A study and the jobs of all its points are inserted in one transaction (no half-written study:
either every point has its queued job, or nothing was stored). Progress and the table are read
in one query that joins the points with the jobs' summary columns (``status``, ``dlcc_kg``,
``open_loop_dlcc_kg``, ``verified``) and two small parts of the result summary extracted by the
database (``binding`` and ``infeasibility.binding``: what limits the payload), never the results
themselves.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select, update

from app.db.jsonsafe import jsonable
from app.db.models import Job, Study, StudyPoint, utcnow
from app.db.repo import JobStore, new_job


@dataclass(frozen=True)
class PointRow:
    """One point as read back: its axis values, its job and the job's summary columns."""

    index: int
    values: dict[str, Any]
    job_id: str
    status: str
    dlcc_kg: float | None
    open_loop_dlcc_kg: float | None
    verified: bool | None
    error: str | None
    binding: Any = None  # the result's binding list (constraints active at the bound), as stored
    infeasible_binding: Any = None  # the result's infeasibility.binding, as stored


class StudyStore:
    """Studies over the engine of a :class:`JobStore` (same database, same sessions)."""

    def __init__(self, jobs: JobStore) -> None:
        self.jobs = jobs

    def create(
        self, name: str, spec: dict[str, Any], points: list[tuple[dict[str, Any], dict[str, Any], str]]
    ) -> Study:
        """Insert the study, one queued job per point and the point rows, in one transaction.

        ``points``: ``(axis values, job document, job name)`` per point, in table order."""
        now = utcnow()
        study = Study(
            id=str(uuid.uuid4()),
            name=name.replace("\x00", "")[:200],
            spec=jsonable(spec),
            total=len(points),
            cancel_requested=False,
            created_at=now,
            updated_at=now,
        )
        with self.jobs.write.begin() as s:
            s.add(study)
            s.flush()
            for index, (values, document, job_name) in enumerate(points):
                job = new_job(document, job_name)
                s.add(job)
                s.flush()
                s.add(StudyPoint(study_id=study.id, index=index, values=jsonable(values), job_id=job.id))
        return study

    def get(self, study_id: str) -> Study | None:
        with self.jobs.session() as s:
            return s.get(Study, study_id)

    def list(self, limit: int = 20, offset: int = 0) -> tuple[list[Study], int]:
        """Newest first; returns ``(page, total)``."""
        with self.jobs.session() as s:
            total = int(s.scalar(select(func.count()).select_from(Study)) or 0)
            q = select(Study).order_by(Study.created_at.desc(), Study.id.desc()).limit(limit).offset(offset)
            return list(s.scalars(q)), total

    def points(self, study_id: str) -> list[PointRow]:
        """Every point with its job's summary columns, in table order (one query)."""
        q = (
            select(
                StudyPoint.index,
                StudyPoint.values,
                StudyPoint.job_id,
                Job.status,
                Job.dlcc_kg,
                Job.open_loop_dlcc_kg,
                Job.verified,
                Job.error,
                Job.result_summary["binding"],
                Job.result_summary[("infeasibility", "binding")],
            )
            .join(Job, Job.id == StudyPoint.job_id)
            .where(StudyPoint.study_id == study_id)
            .order_by(StudyPoint.index)
        )
        with self.jobs.session() as s:
            return [PointRow(*row) for row in s.execute(q).all()]

    def job_ids(self, study_id: str) -> list[str]:
        with self.jobs.session() as s:
            q = select(StudyPoint.job_id).where(StudyPoint.study_id == study_id).order_by(StudyPoint.index)
            return list(s.scalars(q))

    def mark_cancel(self, study_id: str) -> None:
        with self.jobs.write.begin() as s:
            s.execute(update(Study).where(Study.id == study_id).values(cancel_requested=True, updated_at=utcnow()))
