"""Repository functions over the ``deployments`` table (one row per attempt to push a job's
controller to an arm gateway, successful or not). They use a :class:`~app.db.repo.JobStore`'s
sessions, so they share its engine (and its ``BEGIN IMMEDIATE`` writes on SQLite)."""

from __future__ import annotations

from typing import Any

from sqlalchemy import delete, func, select

from app.db.models import Deployment, utcnow
from app.db.repo import JobStore

_FIELDS = frozenset(c.name for c in Deployment.__table__.columns) - {"id"}


def record_deployment(store: JobStore, **fields: Any) -> Deployment:
    """Insert one attempt; ``fields`` are :class:`Deployment` columns (``created_at`` defaults to now).

    Unknown keys raise ``TypeError``; text fields are cut to sane lengths."""
    unknown = set(fields) - _FIELDS
    if unknown:
        raise TypeError(f"unknown deployment fields: {sorted(unknown)}")
    values = dict(fields)
    values.setdefault("created_at", utcnow())
    values.setdefault("forced", False)
    for key, limit in (("reason", 2000), ("error", 4000), ("error_type", 64), ("port", 1024)):
        if isinstance(values.get(key), str):
            values[key] = values[key].replace("\x00", "")[:limit]
    row = Deployment(**values)
    with store.write.begin() as s:
        s.add(row)
    return row


def list_deployments(
    store: JobStore, job_id: str, limit: int = 50, offset: int = 0
) -> tuple[list[Deployment], int]:
    """A job's attempts, newest first; returns ``(page, total)``."""
    with store.session() as s:
        total = int(s.scalar(select(func.count()).select_from(Deployment).where(Deployment.job_id == job_id)) or 0)
        rows = list(
            s.scalars(
                select(Deployment)
                .where(Deployment.job_id == job_id)
                .order_by(Deployment.created_at.desc(), Deployment.id.desc())
                .limit(limit)
                .offset(offset)
            )
        )
    return rows, total


def get_deployment(store: JobStore, deployment_id: int) -> Deployment | None:
    with store.session() as s:
        return s.get(Deployment, deployment_id)


def prune_deployments(store: JobStore, job_id: str, keep: int) -> int:
    """Delete all but the ``keep`` newest attempts of a job; returns how many were deleted."""
    with store.write.begin() as s:
        newest = (
            select(Deployment.id)
            .where(Deployment.job_id == job_id)
            .order_by(Deployment.created_at.desc(), Deployment.id.desc())
            .limit(keep)
        )
        gone = s.execute(delete(Deployment).where(Deployment.job_id == job_id, Deployment.id.not_in(newest)))
    return int(gone.rowcount or 0)
