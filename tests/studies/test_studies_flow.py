"""Issue 14, "Done when": a 40-point duration study of the seed harmonic case and a 10 x 10 goal
grid of the seed point-to-point case run through the API on 2 real worker processes (SQLite data
directory); a sample of their points (every 5th duration, the grid's diagonal: 18 points) equals
a separate solve of the same document within 0.5 %; the CSV table has one row per point."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pytest

from app.db.repo import JobStore
from tests.api.harness import Service
from tests.studies.cases import (
    assert_points_match_separate_solves,
    duration_study,
    goal_grid_study,
    submit,
    wait_finished,
)

pytestmark = [pytest.mark.full, pytest.mark.slow, pytest.mark.timeout(2400)]  # make test-all only: studies flows


@pytest.fixture
def service(tmp_path: Path):
    svc = Service(tmp_path / "svc", max_elements=500)
    svc.start_api()
    for _ in range(2):
        svc.start_worker()
    yield svc
    svc.stop()


def test_duration_study_and_goal_grid_on_two_workers_equal_separate_solves(service: Service) -> None:
    with service.client() as c:
        durations = submit(c, duration_study())
        grid = submit(c, goal_grid_study())
        assert (durations["total"], grid["total"]) == (40, 100)
        assert durations["status"] in ("queued", "running") and len({p["job_id"] for p in grid["points"]}) == 100
        durations = wait_finished(c, durations["id"], timeout=1500)
        grid = wait_finished(c, grid["id"], timeout=1500)
        table = c.get(f"/studies/{grid['id']}/table", params={"format": "csv"})
        listing = c.get("/studies").json()
    assert durations["done"] == 40 and grid["done"] == 100
    assert durations["counts"]["succeeded"] == 40, durations["counts"]
    bound = [p["open_loop_dlcc_kg"] for p in durations["points"]]
    assert bound[0] > 2 * bound[-1]  # the 0.4 s arc of the harmonic path carries far more than 2 s of it
    assert all(p["dlcc_kg"] is None or p["dlcc_kg"] <= p["open_loop_dlcc_kg"] * (1 + 1e-6) for p in grid["points"])
    rows = list(csv.DictReader(io.StringIO(table.text)))
    assert len(rows) == 100 and rows[13]["trajectory.goal.0"] == str(grid["points"][13]["values"]["trajectory.goal.0"])
    assert {s["id"] for s in listing["items"]} == {durations["id"], grid["id"]}

    store = JobStore.from_url(f"sqlite:///{service.data_dir / 'dlcc.db'}")
    sample = durations["points"][::5] + grid["points"][::11]
    documents = store.documents([p["job_id"] for p in sample])
    store.dispose()
    assert documents[sample[1]["job_id"]]["trajectory"]["duration"] == sample[1]["values"]["trajectory.duration"]
    assert_points_match_separate_solves(sample, documents)
