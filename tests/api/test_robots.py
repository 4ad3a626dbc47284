"""``GET /api/v1/robots`` against the wheel's URDF files, and a library-robot job solved end to
end by a real API process and a real worker process."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from app.solver.errors import SpecError
from tests.api.harness import AUTH, Service

try:
    from app.solver.robots.library import ARMS, robots_dir

    ROBOTS = robots_dir()
except SpecError:  # pragma: no cover - the extra is part of dev
    pytest.skip("example-robot-data (dlcc[robots]) is not installed", allow_module_level=True)

Z1_JOB = {
    "name": "z1 tool-space move",
    "robot": {"type": "library", "name": "z1"},
    "trajectory": {"type": "point-to-point", "start": [0.3, 0.0, 0.3], "goal": [0.3, 0.2, 0.35], "duration": 1.0},
    "tolerance": 0.05,
    "controller": {"type": "hjb-tracking", "torque_margin": 0.02},
    "discretization": {"elements": 10},
    "verification": {"robustness": False},
}


def test_robots_lists_every_arm_with_the_files_limits(client: httpx.Client) -> None:
    r = client.get("/robots")
    assert r.status_code == 200
    body = r.json()
    assert body["installed"] is True
    by_name = {rb["name"]: rb for rb in body["robots"]}
    assert {"ur3", "ur5", "ur10", "panda", "kinova", "xarm7", "z1", "so101"} <= set(by_name)
    assert by_name["panda"]["dof"] == 7 and by_name["so101"]["dof"] == 5 and by_name["ur5"]["dof"] == 6
    for name, rb in by_name.items():
        urdf = ET.parse(ROBOTS / ARMS[name].file).getroot()
        assert rb["tool_link"] == ARMS[name].tool_link and rb["links"][-1] == rb["tool_link"]
        for j in rb["joints"]:
            lim = urdf.find(f"joint[@name='{j['name']}']/limit")
            assert j["effort"] == float(lim.get("effort")) and j["velocity"] == float(lim.get("velocity"))
            if urdf.find(f"joint[@name='{j['name']}']").get("type") == "revolute":
                assert (j["lower"], j["upper"]) == (float(lim.get("lower")), float(lim.get("upper")))


def test_unknown_library_robot_is_a_field_error(client: httpx.Client) -> None:
    doc = {**Z1_JOB, "robot": {"type": "library", "name": "r2d2"}}
    r = client.post("/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422, r.text
    fields = {e["field"]: e["reason"] for e in r.json()["detail"]}
    assert "z1" in fields["robot.name"] and "r2d2" in fields["robot.name"]


@pytest.fixture
def worker_service(tmp_path: Path) -> Iterator[Service]:
    svc = Service(tmp_path / "svc", heartbeat_timeout=30)
    yield svc
    svc.stop()


@pytest.mark.full  # make test-all only: a library arm solved through the service
def test_library_robot_job_solves_end_to_end(worker_service: Service) -> None:
    svc = worker_service
    svc.start_api()
    svc.start_worker()
    with svc.client() as c:
        job = svc.submit(c, Z1_JOB)
        done = svc.wait_status(c, job["id"], {"succeeded", "infeasible", "failed"}, timeout=400)
        assert done["status"] == "succeeded", done
        result = c.get(f"/jobs/{job['id']}/result").json()
    ver = result["verification"]
    assert result["dlcc_kg"] is not None and result["dlcc_kg"] > 0
    assert result["dlcc_kg"] <= result["bounds"]["open_loop_dlcc_kg"] * (1 + 1e-6)
    assert ver["passed"] and ver["max_tracking_error"] <= 0.05
    # the derived actuators are in the spec: effort and 2 x velocity of the wheel's z1.urdf
    urdf = ET.parse(ROBOTS / ARMS["z1"].file).getroot()
    for a, name in zip(result["spec"]["actuators"], ARMS["z1"].joints, strict=True):
        lim = urdf.find(f"joint[@name='{name}']/limit")
        assert a["stall_torque"] == float(lim.get("effort"))
        assert a["no_load_speed"] == pytest.approx(2 * float(lim.get("velocity")))
    assert result["spec"]["robot"]["type"] == "library"
    assert any("example-robot-data" in n for n in result["notes"])
    print(
        f"z1 library job: dlcc {result['dlcc_kg']:.4g} kg, bound {result['bounds']['open_loop_dlcc_kg']:.4g} kg, "
        f"solve {result['solve_seconds']:.3g} s, verify {result['verify_seconds']:.3g} s"
    )
