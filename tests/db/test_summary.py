"""Summary columns written with a result, and the listing's documents, on a real SQLite file.

The verified column follows the one rule of :attr:`app.schemas.ResultDocument.verified`: the
pipeline succeeded and its independent verification passed."""

from __future__ import annotations

from typing import Any

import pytest

from app.db.repo import JobStore, summarize
from tests.api.harness import small_job


def _result(status: str, passed: bool | None, dlcc_kg: float | None = 1.25) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "status": status,
        "controller": "hjb-tracking",
        "payload_mode": "maximize",
        "dlcc_kg": dlcc_kg,
        "solve_seconds": 3.5,
        "bounds": {"open_loop_dlcc_kg": 1.5, "static_dlcc_kg": 2.0},
        "message": f"{status} run",
    }
    if passed is not None:
        doc["verification"] = {"max_tracking_error": 0.02, "tolerance": 0.1, "passed": passed}
    return doc


@pytest.mark.parametrize(
    ("status", "passed", "verified"),
    [
        ("succeeded", True, True),
        ("succeeded", False, False),
        ("failed", True, False),  # a verification figure alone does not make a failed run verified
        ("infeasible", None, None),  # no verification at all: unknown, not "failed"
    ],
)
def test_verified_column_follows_the_result_document(
    store: JobStore, status: str, passed: bool | None, verified: bool | None
) -> None:
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w1")
    assert claim is not None
    assert store.finish(claim, status, _result(status, passed)) is True
    row = store.get(job.id, full=False)
    assert row.verified is verified
    assert (row.dlcc_kg, row.open_loop_dlcc_kg, row.solve_seconds) == (1.25, 1.5, 3.5)
    assert row.message == f"{status} run"


def test_summary_of_a_partial_document_keeps_the_numbers() -> None:
    summary = summarize({"status": "succeeded", "dlcc_kg": "2", "verification": {"passed": True}})
    assert summary["dlcc_kg"] == 2.0 and summary["open_loop_dlcc_kg"] is None
    assert summary["verified"] is None  # not a well-formed result document: no claim either way


def test_documents_of_a_page_in_one_query(store: JobStore) -> None:
    first, _ = store.create(small_job("first"))
    second, _ = store.create(small_job("second"))
    store.create(small_job("third"))
    docs = store.documents([second.id, first.id, "no-such-job"])
    assert set(docs) == {first.id, second.id}
    assert docs[first.id]["name"] == "first" and docs[second.id]["name"] == "second"
    assert docs[first.id]["robot"] == small_job()["robot"]
    assert store.documents([]) == {}
