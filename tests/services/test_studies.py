"""Issue 14, item 1: a study expands a base document over its axes into ordinary queued jobs;
bad axes and bad points are refused with the axis or the point named, and nothing is stored;
progress, the table (JSON and CSV) and cancellation read and act on the points' jobs."""

from __future__ import annotations

import csv
import io

import pytest

from app.db.repo import JobStore
from app.db.studies import StudyStore
from app.schemas.study import StudyRequest
from app.services import studies
from app.services.errors import DocumentRejected
from app.services.queue import JobQueue
from app.settings import Settings
from tests.api.harness import small_job
from tests.services.conftest import finished_job


def request(axes: list[dict], base: dict | None = None) -> StudyRequest:
    return StudyRequest.model_validate({"name": "s", "base": base or small_job(), "axes": axes})


def test_a_range_axis_gives_evenly_spaced_values_with_both_ends(settings: Settings) -> None:
    points = studies.expand(request([{"path": "trajectory.duration", "start": 0.5, "stop": 2.0, "num": 4}]), settings)
    assert [p.values["trajectory.duration"] for p in points] == [0.5, 1, 1.5, 2]
    assert [p.document["trajectory"]["duration"] for p in points] == [0.5, 1, 1.5, 2]
    assert all(p.document["robot"] == small_job()["robot"] for p in points)  # the rest untouched


def test_a_star_sets_every_element_and_an_index_one_element(settings: Settings) -> None:
    axes = [{"path": "actuators.*.stall_torque", "values": [30, 60]}, {"path": "robot.links.1.mass", "values": [1.5]}]
    points = studies.expand(request(axes), settings)
    assert [[a["stall_torque"] for a in p.document["actuators"]] for p in points] == [[30, 30], [60, 60]]
    assert [[link["mass"] for link in p.document["robot"]["links"]] for p in points] == [[2.0, 1.5]] * 2
    assert points[1].values == {"actuators.*.stall_torque": 60, "robot.links.1.mass": 1.5}


def test_a_field_left_to_its_default_can_be_an_axis(settings: Settings) -> None:
    base = small_job()
    del base["tolerance"]
    points = studies.expand(request([{"path": "tolerance", "values": [0.05, 0.2]}], base), settings)
    assert [p.document["tolerance"] for p in points] == [0.05, 0.2]


def test_two_axes_give_every_combination_first_axis_slowest(settings: Settings) -> None:
    axes = [{"path": "trajectory.duration", "values": [1, 2]}, {"path": "tolerance", "values": [0.1, 0.2, 0.3]}]
    points = studies.expand(request(axes), settings)
    assert [(p.values["trajectory.duration"], p.values["tolerance"]) for p in points] == [
        (1, 0.1), (1, 0.2), (1, 0.3), (2, 0.1), (2, 0.2), (2, 0.3)]  # fmt: skip


@pytest.mark.parametrize(
    ("axis", "field", "words"),
    [
        ({"path": "trajectory.durration", "values": [1]}, "axes.0.path", "no field 'trajectory.durration'"),
        ({"path": "actuators.5.stall_torque", "values": [1]}, "axes.0.path", "no element 'actuators.5'"),
        ({"path": "tolerance.x", "values": [1]}, "axes.0.path", "'tolerance' is a value"),
    ],
)
def test_a_bad_path_names_the_axis(settings: Settings, axis: dict, field: str, words: str) -> None:
    with pytest.raises(DocumentRejected) as exc:
        studies.expand(request([axis]), settings)
    assert [f for f, _ in exc.value.problems] == [field]
    assert words in exc.value.problems[0][1]


def test_an_invalid_point_names_the_point_its_values_and_the_field(settings: Settings) -> None:
    with pytest.raises(DocumentRejected) as exc:
        studies.expand(request([{"path": "tolerance", "values": [0.1, -0.2, 0.3]}]), settings)
    ((field, reason),) = exc.value.problems
    assert field == "points.1.tolerance" and reason.startswith("at tolerance = -0.2: ")


def test_too_many_points_are_refused(settings: Settings) -> None:
    small = settings.model_copy(update={"max_study_points": 10})
    axes = [{"path": "trajectory.duration", "start": 1, "stop": 2, "num": 4},
            {"path": "tolerance", "values": [0.1, 0.2, 0.3]}]
    with pytest.raises(DocumentRejected) as exc:
        studies.expand(request(axes), small)
    assert exc.value.problems == [("axes", "12 points; this service accepts at most 10 per study")]


def test_a_study_stores_queued_jobs_reads_progress_and_cancels(
    settings: Settings, store: JobStore, queue: JobQueue
) -> None:
    study_store = StudyStore(store)
    axes = [{"path": "trajectory.duration", "values": [0.5, 1.0, 1.5]}]
    study = studies.create(study_store, queue, settings, request(axes))
    view = studies.view(study_store, study.id)
    assert (view.status, view.done, view.total) == ("queued", 0, 3)
    ids = [p.job_id for p in view.points]
    assert sorted(queue.dequeue() for _ in range(3)) == sorted(ids)  # on the ordinary queue
    assert store.documents(ids)[ids[2]]["trajectory"]["duration"] == 1.5

    claim = store.claim(ids[0], "w")
    binds = [{"constraint": "torque upper limit", "joint": 2, "from": 0.0, "to": 0.25},
             {"constraint": "torque lower limit", "joint": 1, "from": 0.5, "to": 1.0}]  # fmt: skip
    result = {"status": "succeeded", "dlcc_kg": 1.5, "bounds": {"open_loop_dlcc_kg": 1.75}, "binding": binds}
    assert store.finish(claim, "succeeded", result)
    store.claim(ids[1], "w")  # running
    view = studies.view(study_store, study.id)
    assert (view.status, view.done) == ("running", 1)
    assert (view.points[0].dlcc_kg, view.points[0].open_loop_dlcc_kg) == (1.5, 1.75)

    rows = list(csv.DictReader(io.StringIO(studies.table_csv(view))))
    assert rows[0] == {"index": "0", "trajectory.duration": "0.5", "job_id": ids[0], "status": "succeeded",
                       "dlcc_kg": "1.5", "open_loop_dlcc_kg": "1.75", "verified": "",
                       "binding": "torque lower limit joint 1; torque upper limit joint 2"}  # fmt: skip
    assert view.points[0].binding == ["torque lower limit joint 1", "torque upper limit joint 2"]  # longest first
    assert view.points[1].binding == []

    view = studies.cancel(study_store, study.id)
    assert view.status == "cancelled"
    assert [p.status for p in view.points] == ["succeeded", "running", "cancelled"]
    assert store.get(ids[1]).cancel_requested  # the running point is stopped by its supervisor


def test_a_refused_study_stores_nothing(settings: Settings, store: JobStore, queue: JobQueue) -> None:
    finished_job(store, "succeeded", {"status": "succeeded", "dlcc_kg": 1.0})
    with pytest.raises(DocumentRejected):
        studies.create(StudyStore(store), queue, settings, request([{"path": "tolerance", "values": [0.1, -1]}]))
    assert store.list()[1] == 1 and StudyStore(store).list()[1] == 0
