"""Repository functions over the ``jobs`` table.

Every state change is a conditional ``UPDATE`` (compare-and-set on status, worker id and
attempt number), so concurrent API processes, workers and sweepers never double-apply a
transition, and a result is written at most once, in the same transaction as its status.
On SQLite the write transactions start with ``BEGIN IMMEDIATE``.
"""

from __future__ import annotations

import hashlib
import json
import uuid
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import Engine, Text, case, cast, func, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, defer, sessionmaker

from app.db.engine import immediate, make_engine, make_sessionmaker
from app.db.jsonsafe import jsonable
from app.db.models import Job, JobStatus, utcnow
from app.db.summary import LARGE_PARTS, result_parts, result_summary, summarize

__all__ = ["LARGE_PARTS", "Claim", "IdempotencyConflict", "JobStore", "result_parts", "result_summary", "summarize"]

SOLVE_SECONDS_BUCKETS = (1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)


def body_hash(document: Any) -> str:
    """Canonical hash of a request body, for idempotency checks."""
    raw = json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(raw.encode()).hexdigest()


_LIGHT = (defer(Job.document), defer(Job.result), defer(Job.result_summary), defer(Job.result_parts))


def _progress_at(stage: str) -> dict[str, Any]:
    """A job's progress columns at the start of ``stage``: fraction 0, no IPOPT iteration and
    no message (a new job, and a job a worker has just claimed)."""
    return {"progress": 0.0, "stage": stage, "iteration": 0, "message": ""}


def new_job(document: dict[str, Any], name: str = "", idempotency_key: str | None = None,
            digest: str | None = None) -> Job:
    """A queued job row (not yet added to a session): what :meth:`JobStore.create` inserts, and
    what a study inserts per point in its own transaction (:mod:`app.db.studies`)."""
    now = utcnow()
    return Job(
        id=str(uuid.uuid4()),
        name=name.replace("\x00", "")[:200],
        status=JobStatus.queued,
        document=jsonable(document),
        idempotency_key=idempotency_key,
        body_hash=digest if digest is not None else body_hash(document),
        created_at=now,
        updated_at=now,
        **_progress_at("queued"),
        attempts=0,
        cancel_requested=False,
    )


class IdempotencyConflict(Exception):
    """The Idempotency-Key was used before with a different body."""

    def __init__(self, job_id: str) -> None:
        super().__init__(job_id)
        self.job_id = job_id


@dataclass(frozen=True)
class Claim:
    """A job claimed by a worker: the fencing token is (worker_id, attempt)."""

    job_id: str
    worker_id: str
    attempt: int
    document: dict[str, Any]


class JobStore:
    """All reads and writes of jobs, over one engine.

    Clock: the worker-side stamps (``heartbeat_at``, ``started_at``, ``enqueued_at``,
    ``finished_at``) and the sweeper's cutoffs use the database server's clock on a networked
    database (``now()``, one clock for every host), and this host's clock on SQLite (a local
    file: one host)."""

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self.session: sessionmaker[Session] = make_sessionmaker(engine)
        self.write: sessionmaker[Session] = make_sessionmaker(immediate(engine))
        self._server_clock = engine.dialect.name != "sqlite"

    def _now(self) -> Any:
        """The current time as a value to write: ``now()`` evaluated by the database server, or
        this host's UTC time on SQLite."""
        return func.now() if self._server_clock else utcnow()

    def _ago(self, seconds: float) -> Any:
        """``now - seconds`` on the same clock as :meth:`_now`, for comparisons."""
        if self._server_clock:
            return func.now() - timedelta(seconds=seconds)
        return utcnow() - timedelta(seconds=seconds)

    @classmethod
    def from_url(cls, url: str) -> JobStore:
        return cls(make_engine(url))

    def dispose(self) -> None:
        self.engine.dispose()

    # ------------------------------------------------------------------ API side
    def create(
        self, document: dict[str, Any], name: str = "", idempotency_key: str | None = None
    ) -> tuple[Job, bool]:
        """Insert a queued job; with an idempotency key, return the earlier job for the same body.

        Returns ``(job, created)``. Raises :class:`IdempotencyConflict` for a reused key with a
        different body.
        """
        digest = body_hash(document)
        if idempotency_key is not None:
            existing = self.by_idempotency_key(idempotency_key)
            if existing is not None:
                return self._replay(existing, digest), False
        job = new_job(document, name, idempotency_key, digest)
        try:
            with self.write.begin() as s:
                s.add(job)
        except IntegrityError:
            if idempotency_key is None:
                raise
            existing = self.by_idempotency_key(idempotency_key)
            if existing is None:
                raise
            return self._replay(existing, digest), False
        return job, True

    def by_idempotency_key(self, key: str) -> Job | None:
        """The job submitted with ``Idempotency-Key: key``, or None."""
        with self.session() as s:
            return s.scalars(select(Job).where(Job.idempotency_key == key)).first()

    @staticmethod
    def _replay(existing: Job, digest: str) -> Job:
        if existing.body_hash != digest:
            raise IdempotencyConflict(existing.id)
        return existing

    def mark_enqueued(self, job_id: str) -> None:
        with self.write.begin() as s:
            s.execute(update(Job).where(Job.id == job_id).values(enqueued_at=self._now()))

    def get(self, job_id: str, full: bool = True) -> Job | None:
        """One job; ``full=False`` leaves the (large) document and result unloaded."""
        with self.session() as s:
            if full:
                return s.get(Job, job_id)
            return s.scalars(select(Job).options(*_LIGHT).where(Job.id == job_id)).first()

    def get_summary(self, job_id: str, *, document: bool = False) -> Job | None:
        """One job with its result summary (``result_summary``, ``result_parts``) loaded, the
        full result left unloaded (and the job document too, unless ``document``): what a job
        page needs."""
        with self.session() as s:
            opts = (defer(Job.result),) if document else (defer(Job.document), defer(Job.result))
            return s.scalars(select(Job).options(*opts).where(Job.id == job_id)).first()

    def result_text(self, job_id: str) -> str | None:
        """The stored result document as its JSON text, not parsed (for downloads), or None."""
        with self.session() as s:
            return s.scalar(select(cast(Job.result, Text)).where(Job.id == job_id, Job.result.is_not(None)))

    def result_part(self, job_id: str, part: str) -> Any:
        """One large part of a job's result (``series`` or ``gains``), read alone by the database
        (``result -> part``), or None."""
        if part not in LARGE_PARTS:
            raise ValueError(f"not a large result part: {part!r}")
        with self.session() as s:
            return s.scalar(select(Job.result[part]).where(Job.id == job_id))

    def list(self, status: str | None = None, limit: int = 20, offset: int = 0) -> tuple[list[Job], int]:
        """Newest first, optionally one status; returns ``(page, total)``."""
        with self.session() as s:
            q = select(Job).options(*_LIGHT).order_by(Job.created_at.desc(), Job.id.desc())
            count = select(func.count()).select_from(Job)
            if status is not None:
                q = q.where(Job.status == status)
                count = count.where(Job.status == status)
            total = int(s.scalar(count) or 0)
            items = list(s.scalars(q.limit(limit).offset(offset)))
            # Summaries only: the full document/result are fetched per job.
            return items, total

    def documents(self, ids: list[str]) -> dict[str, dict[str, Any]]:
        """The job documents (not the results) of the given jobs, in one query; ``{id: document}``."""
        if not ids:
            return {}
        with self.session() as s:
            rows = s.execute(select(Job.id, Job.document).where(Job.id.in_(ids))).all()
        return {r[0]: r[1] or {} for r in rows}

    def robust_capacities(self, ids: list[str]) -> dict[str, float]:
        """``robust_dlcc_kg`` (kg) of the given jobs' results, where present, in one query that
        reads that one field of the result summary (not the result); ``{id: kg}``."""
        if not ids:
            return {}
        field = Job.result_summary["robust_dlcc_kg"].as_float()
        with self.session() as s:
            rows = s.execute(select(Job.id, field).where(Job.id.in_(ids), field.is_not(None))).all()
        return {r[0]: float(r[1]) for r in rows}

    def request_cancel(self, job_id: str) -> Job | None:
        """Queued -> cancelled now; running -> cancel_requested (the supervisor stops it).

        One ``UPDATE``: a sweeper moving the job between running and queued at the same moment
        cannot make the cancel miss (the row is re-checked under its lock)."""
        now = self._now()
        queued = Job.status == JobStatus.queued
        with self.write.begin() as s:
            s.execute(
                update(Job)
                .where(Job.id == job_id, Job.status.in_([JobStatus.queued, JobStatus.running]))
                .values(
                    status=case((queued, JobStatus.cancelled.value), else_=Job.status),
                    cancel_requested=True,
                    finished_at=case((queued, now), else_=Job.finished_at),
                    updated_at=now,
                    stage=case((queued, "cancelled"), else_=Job.stage),
                    message=case((queued, "cancelled before it started"), else_=Job.message),
                )
            )
        return self.get(job_id, full=False)

    # ------------------------------------------------------------------ worker side
    def claim(self, job_id: str, worker_id: str) -> Claim | None:
        """queued -> running for this worker (BEGIN IMMEDIATE on SQLite). None if not claimable."""
        now = self._now()
        with self.write.begin() as s:
            res = s.execute(
                update(Job)
                .where(Job.id == job_id, Job.status == JobStatus.queued, Job.cancel_requested.is_(False))
                .values(
                    status=JobStatus.running,
                    worker_id=worker_id,
                    attempts=Job.attempts + 1,
                    heartbeat_at=now,
                    started_at=now,
                    updated_at=now,
                    **_progress_at("starting"),
                )
            )
            if res.rowcount != 1:
                return None
            row = s.execute(select(Job.attempts, Job.document).where(Job.id == job_id)).one()
            return Claim(job_id, worker_id, int(row.attempts), row.document)

    def _owned(self, claim: Claim) -> Any:
        return (
            (Job.id == claim.job_id)
            & (Job.status == JobStatus.running)
            & (Job.worker_id == claim.worker_id)
            & (Job.attempts == claim.attempt)
        )

    def heartbeat(
        self,
        claim: Claim,
        progress: float | None = None,
        stage: str | None = None,
        iteration: int | None = None,
        message: str | None = None,
    ) -> bool | None:
        """Refresh the heartbeat (and progress). Returns cancel_requested, or None if the job
        is no longer ours (requeued by a sweeper, or finished elsewhere)."""
        values: dict[str, Any] = {"heartbeat_at": self._now()}
        if progress is not None:
            values["progress"] = max(0.0, min(1.0, float(progress)))
        if stage is not None:
            values["stage"] = stage[:64]
        if iteration is not None:
            values["iteration"] = int(iteration)
        if message is not None:
            values["message"] = message[:2000]
        with self.write.begin() as s:
            res = s.execute(update(Job).where(self._owned(claim)).values(**values))
            if res.rowcount != 1:
                return None
            return bool(s.scalar(select(Job.cancel_requested).where(Job.id == claim.job_id)))

    def finish(
        self,
        claim: Claim,
        status: str,
        result: dict[str, Any] | None = None,
        error: str | None = None,
    ) -> bool:
        """Write the final status and the result in one transaction, only if still ours (the row
        is locked by a heartbeat before the result is serialised into the statement)."""
        now = self._now()
        values: dict[str, Any] = {
            "status": status,
            "finished_at": now,
            "updated_at": now,
            "heartbeat_at": now,
            "error": error,
            "stage": status,
        }
        if status == JobStatus.succeeded:
            values["progress"] = 1.0
        if result is not None:
            result = jsonable(result)
            values["result"] = result
            values["result_summary"] = result_summary(result)
            values["result_parts"] = result_parts(result)
            values.update(summarize(result))
        with self.write.begin() as s:
            # take the row first (a heartbeat): the sweeper cannot requeue it while the large
            # result is serialised below, however long that holds this process's GIL
            owned = s.execute(update(Job).where(self._owned(claim)).values(heartbeat_at=now))
            if owned.rowcount != 1:
                return False
            res = s.execute(update(Job).where(self._owned(claim), Job.result.is_(None)).values(**values))
            return res.rowcount == 1

    def release(self, claim: Claim, reason: str) -> str | None:
        """running -> queued (worker shutting down now); the job will be picked up again, unless
        a cancel was asked for meanwhile: then running -> cancelled (a queued job with a cancel
        request would never be claimed). Returns the new status, or None if no longer ours."""
        now = self._now()
        cancelled = Job.cancel_requested.is_(True)
        with self.write.begin() as s:
            res = s.execute(
                update(Job)
                .where(self._owned(claim))
                .values(
                    status=case((cancelled, JobStatus.cancelled.value), else_=JobStatus.queued.value),
                    worker_id=None,
                    updated_at=now,
                    finished_at=case((cancelled, now), else_=None),
                    stage=case((cancelled, "cancelled"), else_="queued"),
                    message=case((cancelled, "cancelled while its worker stopped"), else_=reason),
                )
            )
            if res.rowcount != 1:
                return None
            return str(s.scalar(select(Job.status).where(Job.id == claim.job_id)))

    def set_message(self, job_id: str, message: str) -> None:
        with self.write.begin() as s:
            s.execute(update(Job).where(Job.id == job_id).values(message=message[:2000]))

    # ------------------------------------------------------------------ sweeper
    def sweep_stale(self, heartbeat_timeout: float, max_attempts: int) -> tuple[list[str], list[str]]:
        """Running jobs whose heartbeat is older than the timeout: requeue (attempts left) or fail.

        Returns ``(requeued ids, failed ids)``.
        """
        now = self._now()
        cutoff = self._ago(heartbeat_timeout)
        requeued: list[str] = []
        failed: list[str] = []
        with self.write.begin() as s:
            s.execute(  # queued with a cancel request (never claimable): finish the cancel
                update(Job)
                .where(Job.status == JobStatus.queued, Job.cancel_requested.is_(True))
                .values(status=JobStatus.cancelled, finished_at=now, updated_at=now, stage="cancelled")
            )
            stale = s.execute(
                select(Job.id, Job.attempts, Job.worker_id, Job.cancel_requested).where(
                    Job.status == JobStatus.running, Job.heartbeat_at < cutoff
                )
            ).all()
            for row in stale:
                guard = (
                    (Job.id == row.id)
                    & (Job.status == JobStatus.running)
                    & (Job.attempts == row.attempts)
                    & (Job.heartbeat_at < cutoff)
                )
                if row.cancel_requested:
                    s.execute(
                        update(Job)
                        .where(guard)
                        .values(
                            status=JobStatus.cancelled, finished_at=now, updated_at=now, stage="cancelled"
                        )
                    )
                elif row.attempts < max_attempts:
                    r = s.execute(
                        update(Job)
                        .where(guard, Job.cancel_requested.is_(False))
                        .values(
                            status=JobStatus.queued,
                            worker_id=None,
                            updated_at=now,
                            enqueued_at=now,
                            stage="queued",
                            message=f"worker {row.worker_id} lost (silent {heartbeat_timeout:g} s); requeued",
                        )
                    )
                    if r.rowcount == 1:
                        requeued.append(row.id)
                else:
                    r = s.execute(
                        update(Job)
                        .where(guard)
                        .values(
                            status=JobStatus.failed,
                            finished_at=now,
                            updated_at=now,
                            stage="failed",
                            error=f"worker lost on each of {row.attempts} attempts (max {max_attempts})",
                        )
                    )
                    if r.rowcount == 1:
                        failed.append(row.id)
        return requeued, failed

    def orphaned_queued(self, older_than: float, limit: int = 100) -> list[str]:
        """Queued jobs enqueued (or created) longer ago than ``older_than`` seconds, oldest first."""
        cutoff = self._ago(older_than)
        with self.session() as s:
            stamp = func.coalesce(Job.enqueued_at, Job.created_at)
            return list(
                s.scalars(
                    select(Job.id)
                    .where(Job.status == JobStatus.queued, stamp < cutoff)
                    .order_by(Job.created_at)
                    .limit(limit)
                )
            )

    # ------------------------------------------------------------------ metrics / health
    def ping(self) -> None:
        with self.engine.connect() as c:
            c.execute(text("SELECT 1"))

    def status_counts(self) -> dict[str, int]:
        with self.session() as s:
            rows = s.execute(select(Job.status, func.count()).group_by(Job.status)).all()
        counts = {st.value: 0 for st in JobStatus}
        counts.update({r[0]: int(r[1]) for r in rows})
        return counts

    def solve_seconds_histogram(self) -> tuple[list[tuple[float, int]], int, float]:
        """Cumulative bucket counts, total count and sum of solve_seconds of finished jobs."""
        cols = [func.sum(case((Job.solve_seconds <= b, 1), else_=0)) for b in SOLVE_SECONDS_BUCKETS]
        with self.session() as s:
            row = s.execute(
                select(func.count(Job.solve_seconds), func.coalesce(func.sum(Job.solve_seconds), 0.0), *cols)
            ).one()
        total, ssum, *buckets = row
        return (
            [(b, int(c or 0)) for b, c in zip(SOLVE_SECONDS_BUCKETS, buckets, strict=True)],
            int(total),
            float(ssum),
        )


def parse_time(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None
