"""Issue 13, item 2: pages and listings read a result summary without ``series`` and ``gains``;
the large parts are read alone, by the routes that serve them; the migration fills the summary
of results stored before it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from app.db.migrate import upgrade
from app.db.repo import JobStore
from tests.api.harness import small_job

RESULT = {
    "status": "succeeded",
    "dlcc_kg": 1.25,
    "bounds": {"open_loop_dlcc_kg": 1.5},
    "message": "ok",
    "series": {"time": [0.0, 0.5, 1.0], "q": [[0.0, 1.0], [0.1, 0.9], [0.2, 0.8]]},
    "gains": {"rate_hz": 2.0, "time": [0.0, 0.5, 1.0], "u_ff": [[1.0, 2.0]] * 3},
}


def test_the_summary_leaves_out_series_and_gains_which_are_read_alone(each_store: JobStore) -> None:
    store = each_store  # SQLite, then PostgreSQL
    job, _ = store.create(small_job())
    claim = store.claim(job.id, "w")
    assert store.finish(claim, "succeeded", RESULT)
    page = store.get_summary(job.id)
    assert page.result_summary == {k: v for k, v in RESULT.items() if k not in ("series", "gains")}
    assert "result" not in page.__dict__ and "document" not in page.__dict__  # never loaded
    assert store.result_part(job.id, "gains") == RESULT["gains"]
    assert store.result_part(job.id, "series") == RESULT["series"]
    assert json.loads(store.result_text(job.id)) == RESULT  # the stored text, unparsed by the store
    assert page.result_parts == {
        "series": {"samples": 3, "spatial": False, "planar": True},
        "gains": {"coefficients": False, "coordinates": None, "link_lengths": None},
    }
    listed, _ = store.list()
    assert "result_summary" not in listed[0].__dict__ and "result" not in listed[0].__dict__
    with pytest.raises(ValueError):
        store.result_part(job.id, "document")


def test_the_migration_fills_the_summary_of_earlier_results(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'old.db'}"
    upgrade(url, "0002_deployments")
    engine = create_engine(url)
    with engine.begin() as c:
        c.execute(
            text(
                "INSERT INTO jobs (id, name, status, document, result, progress, stage, iteration, message, "
                "attempts, cancel_requested, created_at, updated_at) VALUES ('old', '', 'succeeded', '{}', "
                ":result, 1, 'succeeded', 0, '', 1, 0, '2026-01-01 00:00:00', '2026-01-01 00:00:00')"
            ),
            {"result": __import__("json").dumps(RESULT)},
        )
    engine.dispose()
    upgrade(url)
    store = JobStore.from_url(url)
    assert store.get_summary("old").result_summary == {"status": "succeeded", "dlcc_kg": 1.25, **{
        "bounds": {"open_loop_dlcc_kg": 1.5}, "message": "ok"}}
    assert store.get_summary("old").result_parts["series"] == {"samples": 3, "spatial": False, "planar": True}
    store.dispose()
