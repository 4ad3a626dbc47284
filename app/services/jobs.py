"""Jobs: submit (check, store, queue), look up, cancel, the result document, listings.

A job is stored before it is queued: a message lost between the two is recovered by a worker's
sweeper (:meth:`app.db.repo.JobStore.orphaned_queued`), so submission never fails after the
commit.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from app.db.models import TERMINAL_STATUSES, Job, JobStatus
from app.db.repo import IdempotencyConflict, JobStore, body_hash
from app.schemas import JobDocument, ResultDocument
from app.services import validation
from app.services.errors import Conflict, DocumentRejected, NotFound, public_error
from app.services.queue import JobQueue
from app.settings import Settings

log = logging.getLogger("dlcc.services")


@dataclass(frozen=True)
class Submission:
    """A stored job; ``created`` is False when an idempotent replay returned an earlier job."""

    job: Job
    created: bool


@dataclass(frozen=True)
class ListedJob:
    """One row of a listing: the job (without its result) and its job document."""

    job: Job
    document: dict[str, Any]


def submit(
    store: JobStore,
    queue: JobQueue,
    settings: Settings,
    document: dict[str, Any] | JobDocument | validation.CheckedDocument,
    *,
    idempotency_key: str | None = None,
) -> Submission:
    """Check the document (unless already checked), store it and queue it.

    Raises :class:`DocumentRejected` with every problem, or :class:`Conflict` when the
    ``idempotency_key`` was used before with a different body."""
    checked = document if isinstance(document, validation.CheckedDocument) else validation.check(document, settings)
    if not checked.ok or checked.job is None:
        raise DocumentRejected(checked.problems)
    job = checked.job
    stored = stored_form(job)
    try:
        row, created = store.create(stored, name=job.name, idempotency_key=idempotency_key)
    except IdempotencyConflict as exc:
        raise Conflict(f"Idempotency-Key already used for job {exc.job_id} with a different body") from exc
    if not created:
        return Submission(get(store, row.id), False)
    try:
        queue.enqueue(row.id)
        store.mark_enqueued(row.id)
    except Exception:
        log.exception("job %s stored but not enqueued; a worker's sweeper will pick it up", row.id)
    return Submission(row, True)


def stored_form(job: JobDocument) -> dict[str, Any]:
    """The job document as stored (and hashed for ``Idempotency-Key`` replays)."""
    return job.model_dump(mode="json", exclude_unset=True)


def replay(store: JobStore, job: JobDocument, idempotency_key: str | None) -> Submission | None:
    """The earlier job of ``idempotency_key`` for the same body, looked up before any check;
    None when the key is new (or absent). Raises :class:`Conflict` for a different body."""
    if idempotency_key is None:
        return None
    existing = store.by_idempotency_key(idempotency_key)
    if existing is None:
        return None
    if existing.body_hash != body_hash(stored_form(job)):
        raise Conflict(f"Idempotency-Key already used for job {existing.id} with a different body")
    return Submission(get(store, existing.id), False)


def get(store: JobStore, job_id: str, *, full: bool = False) -> Job:
    """One job (``full``: with its document and result). Raises :class:`NotFound`."""
    job = store.get(job_id, full=full)
    if job is None:
        raise NotFound(f"no job {job_id}")
    return job


def cancel(store: JobStore, job_id: str) -> Job:
    """Queued jobs are cancelled at once; running ones are flagged (the supervisor stops them).

    Raises :class:`NotFound`, or :class:`Conflict` for a job already finished otherwise."""
    job = get(store, job_id)
    if job.status in TERMINAL_STATUSES and job.status != JobStatus.cancelled:
        raise Conflict(f"job already {job.status}")
    return store.request_cancel(job_id) or job


def finished(store: JobStore, job_id: str) -> Job:
    """The job (its result summary, not its result); :class:`NotFound`, or :class:`Conflict`
    while there is no result."""
    job = store.get_summary(job_id)
    if job is None:
        raise NotFound(f"no job {job_id}")
    if job.result_summary is None:
        if job.status in TERMINAL_STATUSES:
            raise Conflict(f"job {job.status} without a result: {public_error(job.error) or ''}".strip())
        raise Conflict(f"job is {job.status}; no result yet")
    return job


def result_text(store: JobStore, job_id: str) -> str:
    """The stored result document as JSON text (as written by the worker, never parsed here);
    a message carrying exception text is replaced by its reason (then the document is parsed).

    Raises :class:`NotFound`, or :class:`Conflict` while there is no result."""
    job = finished(store, job_id)
    message = job.result_summary.get("message") if isinstance(job.result_summary, dict) else None
    if isinstance(message, str) and public_error(message) != message:
        return json.dumps(result(store, job_id), allow_nan=False)
    text = store.result_text(job_id)
    if text is None:  # the result went away in between (never, today): answer as if not there
        raise Conflict(f"job is {job.status}; no result yet")
    return text


def result(store: JobStore, job_id: str) -> dict[str, Any]:
    """The stored result document, parsed (with a message carrying exception text replaced).

    Raises :class:`NotFound`, or :class:`Conflict` while there is no result."""
    job = get(store, job_id, full=True)
    if job.result is None:
        finished(store, job_id)
        raise Conflict(f"job is {job.status}; no result yet")
    message = job.result.get("message") if isinstance(job.result, dict) else None
    if isinstance(message, str) and public_error(message) != message:
        return {**job.result, "message": public_error(message)}
    return job.result


def gains(store: JobStore, job_id: str) -> dict[str, Any]:
    """The gain-table document of a finished job, read alone (not the rest of the result).
    Raises :class:`NotFound` or :class:`Conflict`."""
    finished(store, job_id)
    table = store.result_part(job_id, "gains")
    if not table:
        raise Conflict("this job has no gain table")
    return table


def result_document(job: Job) -> ResultDocument | None:
    """The job's result summary (its result without ``series`` and ``gains``) as a
    :class:`ResultDocument`, or None (no result, or not a well-formed one). ``job`` is one read
    by :meth:`JobStore.get_summary` (or in full)."""
    if not isinstance(job.result_summary, dict):
        return None
    try:
        return ResultDocument.from_json(job.result_summary)
    except ValidationError:
        log.warning("job %s has a result that is not a well-formed result document", job.id)
        return None


def verified(job: Job) -> bool:
    """Whether the job's controller passed its independent verification (:attr:`ResultDocument.verified`)."""
    document = result_document(job)
    return document is not None and document.verified


def listing(
    store: JobStore, *, limit: int, offset: int, status: JobStatus | None = None
) -> tuple[list[ListedJob], int]:
    """A page of jobs, newest first, each with its job document; returns ``(page, total)``."""
    items, total = store.list(status.value if status else None, limit, offset)
    documents = store.documents([j.id for j in items])
    return [ListedJob(j, documents.get(j.id, {})) for j in items], total


def page(store: JobStore, *, limit: int, offset: int, status: JobStatus | None = None) -> tuple[list[Job], int]:
    """A page of jobs (without documents or results), newest first; returns ``(page, total)``."""
    return store.list(status.value if status else None, limit, offset)
