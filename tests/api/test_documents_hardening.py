"""Hostile documents and what clients get to read (issue 13, items 11, 12, 14, 18): every one is
refused with the field named, or answered without the server's internals."""

from __future__ import annotations

import contextlib
import copy
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from app.web import plots
from bench._attack_docs import slow_document
from tests.api.harness import AUTH, REPO, TOKEN, quick_job, small_job
from tests.api.security_app import app_client, submit_form
from tests.services.conftest import finished_job


def _expression_job() -> dict[str, Any]:
    doc = json.loads((REPO / "examples" / "seed-expression.json").read_text())
    doc["trajectory"]["joints"][0] = "1" * 400 + " * t**2"
    return doc


def _geared_job() -> dict[str, Any]:
    doc = small_job("geared")
    doc["actuators"][0]["gear_ratio"] = 1e300
    return doc


# ---------------------------------------------------------------------------- item 11
@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[" * 50_000 + "]" * 50_000, "nested deeper"),
        ('{"name": ' + "[" * 100 + "]" * 100 + "}", "nested deeper"),
        ('{"name": ' + "9" * 5000 + "}", "4300 digits"),
        (json.dumps(_expression_job()), "trajectory.joints.0: the number 111111111111... (400 digits) is too large"),
        (json.dumps(_geared_job()), "actuators.0.gear_ratio: 1e+300 is out of range"),
    ],
    ids=["deep-array", "deep-field", "huge-integer", "formula-integer", "gear-ratio"],
)
def test_hostile_json_on_the_form_is_a_field_error_not_a_500(tmp_path: Path, text: str, words: str) -> None:
    with app_client(tmp_path) as c:
        r = submit_form(c, {"mode": "json", "document": text, "token": TOKEN})
        assert r.status_code == 422, r.text[:300]
        assert words in r.text
        assert c.get("/api/v1/jobs").json()["total"] == 0


def test_overflowing_numbers_on_the_api_name_their_field(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        for doc, field in ((_geared_job(), "actuators.0.gear_ratio"), (_expression_job(), "trajectory.joints.0")):
            r = c.post("/api/v1/jobs", json=doc, headers=AUTH)
            assert r.status_code == 422, r.text
            assert [d["field"] for d in r.json()["detail"]] == [field]
        deep = c.post(
            "/api/v1/jobs", content="[" * 50_000 + "]" * 50_000, headers={**AUTH, "content-type": "application/json"}
        )
        assert deep.status_code in (400, 422)


@pytest.mark.parametrize(
    ("doc", "field"), [(_geared_job(), "actuators.0.gear_ratio"), (_expression_job(), "trajectory.joints.0")]
)
def test_dlcc_solve_exits_2_with_the_field_named(tmp_path: Path, doc: dict[str, Any], field: str) -> None:
    path = tmp_path / "job.json"
    path.write_text(json.dumps(doc))
    r = subprocess.run(
        [sys.executable, "-c", "from app.cli import main; main()", "solve", str(path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"error: {field}: ") and "Traceback" not in r.stderr


# ---------------------------------------------------------------------------- item 12
def test_exception_text_reaches_neither_the_api_nor_the_pages(tmp_path: Path) -> None:
    leak = "AttributeError: 'NoneType' object has no attribute 'shape'"
    with app_client(tmp_path) as c:
        store = c.app.state.store
        failed = finished_job(store, "failed", {"status": "failed", "controller": "x", "message": leak}, error=leak)
        view = c.get(f"/api/v1/jobs/{failed.id}").json()
        assert "NoneType" not in view["error"] and "AttributeError" in view["error"]
        assert "NoneType" not in c.get(f"/api/v1/jobs/{failed.id}/result").json()["message"]
        page = c.get(f"/jobs/{failed.id}").text
        assert "NoneType" not in page and "internal error" in page


# ---------------------------------------------------------------------------- item 14
@pytest.fixture(scope="module")
def solved() -> dict[str, Any]:
    from app.solver.pipeline import solve_job

    result = solve_job(quick_job("plots"))
    assert result["status"] == "succeeded", result.get("message")
    return result


def test_concurrent_first_requests_render_a_plot_once(tmp_path: Path, solved: dict[str, Any]) -> None:
    name = plots.available(solved)[0]
    with app_client(tmp_path) as c:
        job = finished_job(c.app.state.store, "succeeded", solved)
        before = plots.RENDERS.get(name, 0)
        barrier, codes = threading.Barrier(8), []

        def fetch() -> None:
            barrier.wait()
            codes.append(c.get(f"/api/v1/jobs/{job.id}/plots/{name}.png").status_code)

        threads = [threading.Thread(target=fetch) for _ in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    assert codes == [200] * 8
    assert plots.RENDERS[name] - before == 1


def test_plots_of_protected_jobs_are_not_publicly_cacheable(tmp_path: Path, solved: dict[str, Any]) -> None:
    name = plots.available(solved)[0]
    for protect, cache in ((False, "public"), (True, "private")):
        with app_client(tmp_path / str(protect), protect_reads=protect) as c:
            job = finished_job(c.app.state.store, "succeeded", solved)
            r = c.get(f"/api/v1/jobs/{job.id}/plots/{name}.png", headers=AUTH)
            assert r.status_code == 200 and r.headers["cache-control"].startswith(cache)


def test_a_urdf_path_plot_builds_no_model_in_the_api_process(tmp_path: Path, solved: dict[str, Any]) -> None:
    result = copy.deepcopy(solved)
    robot = {
        "type": "urdf",
        "urdf": (REPO / "examples/urdf/seed2r.urdf").read_text(),
        "joints": ["joint1", "joint2"],
        "tool": "tool0",
        "gravity": [0, -9.81, 0],
    }
    result["gains"]["robot"] = robot
    result.setdefault("spec", {})["robot"] = robot
    (tmp_path / "result.json").write_text(json.dumps(result))
    code = (
        "import json, sys; from app.web import plots; r = json.load(open(sys.argv[1]));"
        "png = plots.render(r, 'path', 'png');"
        "print(len(png), 'app.solver.robots.urdf' in sys.modules, 'casadi' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "result.json")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout.split()
    assert int(out[0]) > 10_000 and out[1:] == ["False", "False"]


# ---------------------------------------------------------------------------- item 18
def test_an_idempotent_replay_is_answered_before_the_document_is_checked(tmp_path: Path) -> None:
    doc = small_job("replayed")  # 10 elements
    key = {"Idempotency-Key": "order-42"}
    with app_client(tmp_path) as c:
        first = c.post("/api/v1/jobs", json=doc, headers={**AUTH, **key})
        assert first.status_code == 202
    with app_client(tmp_path, max_elements=5) as c:  # the same document would now be refused...
        assert c.post("/api/v1/jobs", json=doc, headers=AUTH).status_code == 422
        again = c.post("/api/v1/jobs", json=doc, headers={**AUTH, **key})  # ...but its replay is not checked
        assert again.status_code == 202 and again.headers["idempotent-replayed"] == "true"
        assert again.json()["id"] == first.json()["id"]
        other = c.post("/api/v1/jobs", json=small_job("different"), headers={**AUTH, **key})
        assert other.status_code == 409 and first.json()["id"] in other.json()["detail"]


def test_compare_echoes_no_ids_of_the_callers_choosing(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        r = c.get("/compare", params={"ids": "INJECTED-TEXT,00000000-0000-0000-0000-000000000000"})
        assert r.status_code == 404
        assert "INJECTED" not in r.text and "00000000-0000" not in r.text and "2 of the requested jobs" in r.text


# ---------------------------------------------------------------------------- issue 28, items 3 and 8
def _study(axes: list[dict[str, Any]], base: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"name": "hardening", "base": base or small_job("study"), "axes": axes}


def test_a_study_axis_of_no_physical_size_is_refused_naming_the_point(tmp_path: Path) -> None:
    with app_client(tmp_path) as c:
        r = c.post("/api/v1/studies", json=_study([{"path": "tolerance", "values": [0.1, 1e300]}]), headers=AUTH)
        assert r.status_code == 422, r.text
        (problem,) = r.json()["detail"]
        assert problem["field"] == "points.1.tolerance"
        assert "at tolerance = 1e+300" in problem["reason"] and "out of range" in problem["reason"]
        assert c.get("/api/v1/jobs").json()["total"] == 0


def _warm_up(c: Any, name: str) -> None:
    """Submit a light job until the checker's processes are up (their imports take seconds)."""
    deadline = time.monotonic() + 180
    while c.post("/api/v1/jobs", json=small_job(name), headers=AUTH).status_code != 202:
        assert time.monotonic() < deadline, "the checker never came up"


def _health_probe(c: Any, stop: threading.Event, times: list[float]) -> None:
    while not stop.is_set():
        t0 = time.perf_counter()
        assert c.get("/health").status_code == 200
        times.append(time.perf_counter() - t0)
        time.sleep(0.05)


def test_a_study_too_heavy_to_check_is_refused_within_the_cap_off_the_event_loop(tmp_path: Path) -> None:
    """30 points of a 20-waypoint IK document (about 2 s of checking each on an idle machine, a
    minute for the study): refused once its checker computed the 2 s cap, within the 30 s wall
    cap even on a loaded machine, and /health is served meanwhile."""
    axes = [{"path": "tolerance", "start": 0.1, "stop": 0.4, "num": 30}]
    limits = {"validation_timeout": 2.0, "validation_load_factor": 15.0, "max_ik_work": 100_000_000}
    with app_client(tmp_path, **limits) as c:
        _warm_up(c, "warm")
        stop, times = threading.Event(), []
        probe = threading.Thread(target=_health_probe, args=(c, stop, times))
        probe.start()
        t0 = time.perf_counter()
        r = c.post("/api/v1/studies", json=_study(axes, slow_document(waypoints=20)), headers=AUTH)
        took = time.perf_counter() - t0
        stop.set()
        probe.join()
        assert r.status_code == 422, r.text
        (problem,) = r.json()["detail"]
        assert problem["field"] == "axes" and "takes more than 2 s of computing" in problem["reason"]
        assert took < 30.0, took
        assert len(times) >= 5 and sorted(times)[int(0.95 * len(times))] < 0.5, times
        assert c.get("/api/v1/jobs").json()["total"] == 1  # the warm-up job only
        light = c.post("/api/v1/studies", json=_study(axes), headers=AUTH)  # 30 light points pass the cap
        assert light.status_code == 201 and light.json()["total"] == 30


def _stop_checkers(c: Any) -> list[int]:
    pids = [p.pid for p in c.app.state.checker._pool._processes.values()]
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    return pids


def _resume(pids: list[int]) -> None:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGCONT)


def test_a_check_starved_by_load_is_503_with_retry_after_not_a_document_error(tmp_path: Path) -> None:
    """A checker process that stops getting CPU (stopped, as by a saturated machine) is the
    server's condition: a job whose check began, one queued behind it and a study are answered 503
    with Retry-After within the wall cap; once the checker runs again the same job is accepted."""
    limits = {"validation_timeout": 4.0, "validation_load_factor": 1.0, "max_ik_work": 100_000_000}
    with app_client(tmp_path, **limits) as c:
        _warm_up(c, "warm")
        answers: list[Any] = []
        heavy = threading.Thread(
            target=lambda: answers.append(c.post("/api/v1/jobs", json=slow_document(waypoints=200), headers=AUTH))
        )
        heavy.start()
        time.sleep(1.0)  # its check has begun (about 1 s of its several s of computing)
        pids = _stop_checkers(c)
        try:
            heavy.join()
            (began,) = answers
            assert began.status_code == 503 and int(began.headers["retry-after"]) > 0, began.text
            assert "retry" in began.json()["detail"]
        finally:
            _resume(pids)
        _warm_up(c, "warm again")
        pids = _stop_checkers(c)
        try:
            study = _study([{"path": "tolerance", "values": [0.1]}])
            for path, body in (("jobs", small_job("starved")), ("studies", study)):
                r = c.post(f"/api/v1/{path}", json=body, headers=AUTH)
                assert r.status_code == 503 and int(r.headers["retry-after"]) > 0, r.text
        finally:
            _resume(pids)
        _warm_up(c, "starved")
        names = [j["name"] for j in c.get("/api/v1/jobs").json()["items"]]
        assert sorted(names) == ["starved", "warm", "warm again"]


def test_a_document_too_heavy_to_check_is_still_its_own_422(tmp_path: Path) -> None:
    # the 200-waypoint document's check takes 2.7 s of CPU on a fast core: a 1 s cap is well under it
    limits = {"validation_timeout": 1.0, "validation_load_factor": 30.0, "max_ik_work": 100_000_000}
    with app_client(tmp_path, **limits) as c:
        _warm_up(c, "warm")
        r = c.post("/api/v1/jobs", json=slow_document(waypoints=200), headers=AUTH)
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["field"] == "(document)"
        assert "takes more than 1 s of computing" in r.json()["detail"][0]["reason"]


# ---------------------------------------------------------------------------- issue 28, items 7 and 15
SEED2R = (REPO / "examples" / "urdf" / "seed2r.urdf").read_text()


def _urdf_job(text: str, dynamics: str = "rnea", elbow_amplitude: float = 1.0) -> dict[str, Any]:
    return {
        "name": "urdf hardening",
        "robot": {
            "type": "urdf",
            "urdf": text,
            "joints": ["shoulder", "elbow"],
            "tool": "tool",
            "gravity": [0.0, -9.81, 0.0],
            "dynamics": dynamics,
        },
        "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2,
        "trajectory": {
            "type": "harmonic",
            "joints": [{"amplitude": 1.0, "frequency": 1.0}, {"amplitude": elbow_amplitude, "frequency": 1.0}],
            "duration": 1.0,
        },
        "discretization": {"elements": 10, "degree": 3},
    }


def test_urdf_nesting_singular_paths_and_backend_refusals_are_422s_in_words(tmp_path: Path) -> None:
    deep = "<a>" * 100_000 + "</a>" * 100_000
    nested = SEED2R.replace('<link name="tool"/>', f'<link name="tool">{deep}</link>')
    # the shoulder's default axis (x) along links with no inertia about x, the forearm turned 90
    # degrees: D(q) is regular at the start and singular where q2 = 2 sin(t) reaches pi/2
    turned = SEED2R.replace('<axis xyz="0 0 1"/>', "<axis/>", 1).replace('ixx="0.01"', 'ixx="0"')
    elbow = '<origin xyz="1 0 0" rpy="0 0 0"/>\n    <axis'
    turned = turned.replace(elbow, '<origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>\n    <axis')
    prolog = '<?xml version="1.0"?><!--' + "x" * 5000 + "-->" + SEED2R.split("?>", 1)[1]
    cases = [
        (_urdf_job(nested), "elements are nested 17 deep"),
        (_urdf_job(turned, elbow_amplitude=2.0), "along joint 1 ('shoulder', robot.joints.0)"),
        (_urdf_job(prolog, "adam"), "the 'adam' dynamics library could not read this URDF"),
    ]
    with app_client(tmp_path, max_body_bytes=2_000_000) as c:
        for doc, words in cases:
            r = c.post("/api/v1/jobs", json=doc, headers=AUTH)
            assert r.status_code == 422, r.text[:300]
            ((problem),) = r.json()["detail"]
            assert problem["field"] == "robot.urdf" and words in problem["reason"], problem
            assert not any(w in problem["reason"] for w in ("Error", "Exception", "Traceback", "Got:")), problem
        assert c.get("/api/v1/jobs").json()["total"] == 0
        # the same arms where the trouble is absent are accepted: the check refuses only the defect
        assert c.post("/api/v1/jobs", json=_urdf_job(turned, elbow_amplitude=1.0), headers=AUTH).status_code == 202
        assert c.post("/api/v1/jobs", json=_urdf_job(prolog, "rnea"), headers=AUTH).status_code == 202
