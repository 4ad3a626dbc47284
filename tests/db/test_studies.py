"""Issue 14: the ``studies`` migration on SQLite and PostgreSQL; a study, its jobs and its points
are stored in one transaction, and its table is read from the jobs' summary columns."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import create_engine, inspect, text

from app.db.migrate import upgrade
from app.db.repo import JobStore
from app.db.studies import StudyStore
from tests.api.harness import small_job


def test_the_study_tables_hold_a_study_its_jobs_and_points(each_store: JobStore) -> None:
    store = each_store  # SQLite, then PostgreSQL
    studies = StudyStore(store)
    docs = [small_job(f"p{i}") for i in range(3)]
    study = studies.create("s", {"axes": []}, [({"tolerance": 0.1 * (i + 1)}, d, f"p{i}") for i, d in enumerate(docs)])
    ids = studies.job_ids(study.id)
    claim = store.claim(ids[1], "w")
    binds = [{"constraint": "torque upper limit", "joint": 2, "from": 0.0, "to": 1.0}]
    store.finish(claim, "succeeded", {"status": "succeeded", "dlcc_kg": 2.5, "bounds": {"open_loop_dlcc_kg": 3.0},
                                      "binding": binds, "infeasibility": None})  # fmt: skip
    claim = store.claim(ids[2], "w")
    diagnosis = {"reason": "r", "binding": [{"constraint": "c", "joint": 1}]}
    store.finish(claim, "infeasible", {"status": "infeasible", "binding": [], "infeasibility": diagnosis})
    rows = studies.points(study.id)
    assert [r.index for r in rows] == [0, 1, 2] and [r.job_id for r in rows] == ids
    assert [r.status for r in rows] == ["queued", "succeeded", "infeasible"]
    assert (rows[1].dlcc_kg, rows[1].open_loop_dlcc_kg, rows[1].values) == (2.5, 3.0, {"tolerance": 0.2})
    # what binds, extracted from the result summary by the database (no result document read)
    assert (rows[0].binding, rows[1].binding, rows[1].infeasible_binding) == (None, binds, None)
    assert (rows[2].binding, rows[2].infeasible_binding) == ([], diagnosis["binding"])
    assert store.get(ids[2]).name == "p2" and studies.get(study.id).total == 3


def test_a_failing_point_leaves_no_study_and_no_job(store: JobStore) -> None:
    studies = StudyStore(store)
    with pytest.raises(TypeError):  # the third document cannot be stored as JSON
        studies.create("s", {}, [({}, small_job(), "a"), ({}, small_job(), "b"), ({}, {"x": object()}, "c")])
    assert store.list()[1] == 0 and studies.list()[1] == 0


def test_the_migration_upgrades_and_downgrades_on_sqlite(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade(url, "0003_result_summary")
    engine = create_engine(url)
    assert "studies" not in inspect(engine).get_table_names()
    upgrade(url)
    assert {"studies", "study_points"} <= set(inspect(engine).get_table_names())
    from alembic import command
    from app.db.migrate import alembic_config

    command.downgrade(alembic_config(url), "0003_result_summary")
    assert "studies" not in inspect(create_engine(url)).get_table_names()
    with engine.connect() as c:
        assert c.execute(text("SELECT version_num FROM alembic_version")).scalar() == "0003_result_summary"
