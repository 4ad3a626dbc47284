"""The total cost cap (issue 28, item 4): a job's and a study's solver time is estimated from the
document before anything runs, and a job or study over ``DLCC_MAX_JOB_WORK`` /
``DLCC_MAX_STUDY_WORK`` is refused through HTTP naming the field; the estimate is an upper
bound of a measured run, not far above it."""

from __future__ import annotations

import copy
import json
import resource
import time
from pathlib import Path

from app.schemas import JobDocument
from app.services.validation import estimated_work
from tests.api.harness import AUTH, REPO
from tests.api.security_app import app_client

SEED = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
LINK = {"length": 0.4, "com": 0.2, "mass": 1.0, "inertia": 0.02}


def _heavy_job() -> dict:
    """Inside every single limit (links, elements, NLP variables, solves, table rows), but hours
    of work: six joints at 1000 elements x degree 4, ten design attempts, an uncertainty box."""
    return {
        "name": "heavy",
        "robot": {"type": "planar", "links": [LINK] * 6, "gravity": 9.81},
        "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 6,
        "trajectory": {
            "type": "harmonic",
            "duration": 1.0,
            "joints": [{"amplitude": 0.2, "frequency": 1.0, "offset": 0.3}] * 6,
        },
        "tolerance": 0.05,
        "controller": {"type": "hjb-tracking", "max_attempts": 10},
        "discretization": {"elements": 1000, "degree": 4},
        "uncertainty": {"link_mass": 0.05, "com": 0.01, "initial_angle": 0.01, "samples": 20},
    }


def test_a_job_over_the_work_cap_is_refused_naming_the_field(tmp_path: Path) -> None:
    with app_client(tmp_path, max_elements=2000) as c:
        r = c.post("/api/v1/jobs", json=_heavy_job(), headers=AUTH)
        assert r.status_code == 422, r.text
        reasons = {e["field"]: e["reason"] for e in r.json()["detail"]}
        assert "discretization.elements" in reasons, reasons
        assert "of solver time" in reasons["discretization.elements"] and "at most 8 h per job" in reasons[
            "discretization.elements"
        ]
        assert c.get("/api/v1/jobs").json()["total"] == 0  # nothing stored
        light = _heavy_job()
        light["discretization"] = {"elements": 20, "degree": 3}
        light.pop("uncertainty")
        assert c.post("/api/v1/jobs", json=light, headers=AUTH).status_code == 202


def test_a_study_over_the_work_cap_is_refused(tmp_path: Path) -> None:
    base = copy.deepcopy(SEED)
    base["discretization"]["elements"] = 200
    study = {"name": "many", "base": base, "axes": [{"path": "tolerance", "start": 0.1, "stop": 0.2, "num": 40}]}
    per_point = estimated_work(JobDocument.model_validate(base)).seconds
    cap = 10 * per_point  # ten points' worth
    with app_client(tmp_path, max_study_work=cap) as c:
        r = c.post("/api/v1/studies", json=study, headers=AUTH)
        assert r.status_code == 422, r.text
        reasons = {e["field"]: e["reason"] for e in r.json()["detail"]}
        assert "40 points would take about" in reasons["axes"] and "per study" in reasons["axes"]
        study["axes"][0]["num"] = 8
        assert c.post("/api/v1/studies", json=study, headers=AUTH).status_code == 201


def test_the_estimate_bounds_a_measured_solve_from_above() -> None:
    """The seed job solved here (its robustness runs in forked children, counted too): the
    estimate is at least the CPU time used and at most 20x it. It is an upper estimate (every
    design attempt the document allows is counted, where the seed needs one), and its constants
    must stay upper bounds on slower cores than this test runs on, so the ratio varies with the
    machine."""
    from app.solver.pipeline import solve_job

    doc = copy.deepcopy(SEED)
    estimate = estimated_work(JobDocument.model_validate(doc)).seconds
    own0 = time.process_time()
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    result = solve_job(doc)
    kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = time.process_time() - own0 + (kids1.ru_utime - kids0.ru_utime) + (kids1.ru_stime - kids0.ru_stime)
    assert result["status"] == "succeeded"
    assert cpu <= estimate <= 20 * cpu, (cpu, estimate)
