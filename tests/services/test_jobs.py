"""The jobs service without HTTP: a real SQLite file and the real SQLite queue.

Submission checks the document (schema, the model checks of ``build_problem``, the service's
limits), stores it, then queues it; a rejected document leaves no trace; an idempotency key
replays the same job; cancellation and the result follow the job's state."""

from __future__ import annotations

import copy

import pytest

from app.db.repo import JobStore
from app.schemas import JobDocument
from app.services import jobs, validation
from app.services.errors import Conflict, DocumentRejected, NotFound
from app.services.queue import JobQueue
from app.settings import Settings
from tests.api.harness import small_job
from tests.services.conftest import finished_job


def test_submit_stores_then_queues_the_document(store: JobStore, queue: JobQueue, settings: Settings) -> None:
    document = small_job("stored and queued")
    submitted = jobs.submit(store, queue, settings, document)
    assert submitted.created
    row = store.get(submitted.job.id)
    assert row is not None and row.status == "queued" and row.name == "stored and queued"
    assert row.document == document  # exactly what was sent (no defaults written in)
    assert row.enqueued_at is not None
    assert queue.depth() == 1 and queue.dequeue() == row.id


def test_a_parsed_document_is_stored_as_sent(store: JobStore, queue: JobQueue, settings: Settings) -> None:
    document = small_job("parsed first")
    submitted = jobs.submit(store, queue, settings, JobDocument.model_validate(document))
    assert store.get(submitted.job.id).document == document


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda d: d.update(tolerance=-0.1), "tolerance", "greater than 0"),  # the schema
        (lambda d: d["weights"].update(R=[1.0, 1.0, 1.0]), "weights.R", "expected 2"),  # build_problem
        (lambda d: d.update(discretization={"elements": 501, "degree": 3}), "discretization.elements", "at most 500"),
    ],
)
def test_a_rejected_document_leaves_no_trace(
    store: JobStore, queue: JobQueue, settings: Settings, change, field: str, words: str
) -> None:
    document = copy.deepcopy(small_job())
    change(document)
    with pytest.raises(DocumentRejected) as exc:
        jobs.submit(store, queue, settings, document)
    assert [f for f, _ in exc.value.problems] == [field], exc.value.problems
    assert words in exc.value.problems[0][1]
    assert validation.check_document(document, settings) == exc.value.problems
    assert store.list() == ([], 0) and queue.depth() == 0


def test_a_checked_document_is_submitted_without_a_second_check(
    store: JobStore, queue: JobQueue, settings: Settings
) -> None:
    checked = validation.check(small_job("checked once"), settings)
    assert checked.ok and checked.problems == []
    submitted = jobs.submit(store, queue, settings, checked)
    assert store.get(submitted.job.id).name == "checked once"
    refused = validation.check([1, 2], settings)
    assert not refused.ok and refused.job is None
    with pytest.raises(DocumentRejected):
        jobs.submit(store, queue, settings, refused)


def test_idempotency_key_replays_the_job_and_refuses_another_body(
    store: JobStore, queue: JobQueue, settings: Settings
) -> None:
    first = jobs.submit(store, queue, settings, small_job("once"), idempotency_key="key-1")
    again = jobs.submit(store, queue, settings, small_job("once"), idempotency_key="key-1")
    assert first.created and not again.created and again.job.id == first.job.id
    with pytest.raises(Conflict, match="Idempotency-Key already used"):
        jobs.submit(store, queue, settings, small_job("other"), idempotency_key="key-1")
    assert queue.depth() == 1  # the replay queued nothing


def test_a_job_whose_message_is_lost_waits_for_the_sweeper(store: JobStore, settings: Settings) -> None:
    unreachable = JobQueue(settings.model_copy(update={"queue_url": "redis://127.0.0.1:1/0"}))
    submitted = jobs.submit(store, unreachable, settings, small_job("not queued"))
    row = store.get(submitted.job.id)
    assert row is not None and row.status == "queued" and row.enqueued_at is None
    assert store.orphaned_queued(older_than=0.0) == [row.id]


def test_cancel_follows_the_state(store: JobStore, queue: JobQueue, settings: Settings) -> None:
    queued = jobs.submit(store, queue, settings, small_job()).job
    assert jobs.cancel(store, queued.id).status == "cancelled"
    assert jobs.cancel(store, queued.id).status == "cancelled"  # cancelling twice is fine
    done = finished_job(store, "succeeded", {"status": "succeeded"})
    with pytest.raises(Conflict, match="job already succeeded"):
        jobs.cancel(store, done.id)
    with pytest.raises(NotFound, match="no job nope"):
        jobs.cancel(store, "nope")


def test_result_and_gains_follow_the_state(store: JobStore, queue: JobQueue, settings: Settings) -> None:
    queued = jobs.submit(store, queue, settings, small_job()).job
    with pytest.raises(Conflict, match="job is queued; no result yet"):
        jobs.result(store, queued.id)
    failed = finished_job(store, "failed", None, error="worker lost")
    with pytest.raises(Conflict, match="job failed without a result: worker lost"):
        jobs.result(store, failed.id)
    result = {"status": "succeeded", "gains": {"format": "dlcc-gain-table/1", "dof": 2}}
    done = finished_job(store, "succeeded", result)
    assert jobs.result(store, done.id) == result
    assert jobs.gains(store, done.id) == result["gains"]
    no_table = finished_job(store, "succeeded", {"status": "succeeded", "gains": None})
    with pytest.raises(Conflict, match="no gain table"):
        jobs.gains(store, no_table.id)


def test_listing_pairs_each_job_with_its_document(store: JobStore, queue: JobQueue, settings: Settings) -> None:
    names = ["a", "b", "c"]
    for name in names:
        jobs.submit(store, queue, settings, small_job(name))
    listed, total = jobs.listing(store, limit=2, offset=0)
    assert total == 3 and [item.document["name"] for item in listed] == ["c", "b"]  # newest first
    assert all(item.job.name == item.document["name"] for item in listed)
    rest, _ = jobs.listing(store, limit=2, offset=2)
    assert [item.document["name"] for item in rest] == ["a"]
