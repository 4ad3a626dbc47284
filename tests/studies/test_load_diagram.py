"""Issue 26, item 2: load diagrams, capacity against the payload's centre-of-mass offset.

- A motionless hold of the seed arm (constant joint angles, open-loop bound): over six offsets
  along the last link the capacity does not increase, and it equals the closed-form static
  capacity (written here from first principles) within 1e-6 relative, with the binding joint
  the closed form predicts.
- A moving path: the capacity with the centre of mass ``d`` along the last link equals that of
  an independent model of the same physics, the last link ``d`` longer with a point payload at
  its end (the point-payload model, no payload body).
- The same six-offset diagram as one study through the service (in-process API, the points'
  jobs finished with the pipeline's results): the table as CSV and JSON, what binds at each
  offset, the page with its offset axis in words and the plot; and ``dlcc load-diagram``.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from app.cli import app
from app.db.repo import JobStore
from app.schemas.study import StudyRequest
from app.services import studies
from app.settings import Settings
from app.solver.pipeline import solve_job
from tests.api.harness import AUTH, SEED
from tests.api.security_app import app_client, settings_for

G = 9.81  # m/s^2, gravity of the seed arm (along -y)
LINKS = [(1.0, 0.5, 2.0), (1.0, 0.5, 2.0)]  # seed-2r (Table I): length (m), com from the joint (m), mass (kg)
STALL = (50.0, 14.0)  # N m, gear 1: joint 2 weakened so that the binding joint changes along the diagram
Q_HOLD = (0.3, 0.5)  # rad: the held pose (tool angle q1 + q2 = 0.8 rad, the last link pointing up and out)
OFFSETS = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]  # m, payload.com.0: along the last link, away from the tool point

HOLD = {
    "name": "seed hold",
    "robot": {"type": "preset", "name": "seed-2r"},
    "actuators": [{"stall_torque": STALL[0], "no_load_speed": 5.6}, {"stall_torque": STALL[1], "no_load_speed": 5.6}],
    "trajectory": {"type": "polynomial", "coefficients": [[Q_HOLD[0]], [Q_HOLD[1]]], "duration": 1.0},
    # the open-loop bound may use the tolerance band to lean the arm; 1e-9 rad leaves it no room
    "tolerance": 1e-9,
    "final_state": "free",
    "controller": {"type": "open-loop"},
    "payload": {"mode": "maximize"},
    "discretization": {"elements": 6, "degree": 3},
    "verification": {"robustness": False},
}

_SOLVED: dict[str, dict[str, Any]] = {}


def solved(document: dict[str, Any]) -> dict[str, Any]:
    """The pipeline's result document of ``document`` (each document solved once per session)."""
    key = json.dumps(document, sort_keys=True)
    if key not in _SOLVED:
        _SOLVED[key] = solve_job(document)
    return _SOLVED[key]


def static_capacity(q: tuple[float, float], com: tuple[float, float]) -> tuple[float, str]:
    """Closed form: the heaviest payload (kg) the planar 2R arm holds at rest at ``q`` (rad) with
    the payload's centre of mass ``com`` (m) from the tool point in the last link's frame, and
    the limit that binds (``torque upper limit joint k``).

    At rest the motor torque balances gravity: joint i carries g times the sum over the bodies
    beyond it of mass x horizontal distance from the joint (gravity along -y), tau_i = T_i + m P_i
    (T_i of the links, P_i per kg of payload). It must stay in [-tau_s, tau_s]: a payload with
    P_i > 0 can grow until tau_i = +tau_s, with P_i < 0 until tau_i = -tau_s."""
    (l1, c1, m1), (l2, c2, m2) = LINKS
    a1, a2 = q[0], q[0] + q[1]  # absolute link angles
    x_j2 = l1 * math.cos(a1)  # joint 2 (joint 1 at the origin)
    x_c1 = c1 * math.cos(a1)
    x_c2 = x_j2 + c2 * math.cos(a2)
    # tool point, then the offset rotated by the tool angle: x along the link, y normal to it
    x_p = x_j2 + l2 * math.cos(a2) + com[0] * math.cos(a2) - com[1] * math.sin(a2)
    links = (G * (m1 * x_c1 + m2 * x_c2), G * m2 * (x_c2 - x_j2))
    per_kg = (G * x_p, G * (x_p - x_j2))
    best, limit = math.inf, ""
    for k in range(2):
        if per_kg[k] > 0:
            m, side = (STALL[k] - links[k]) / per_kg[k], "upper"
        elif per_kg[k] < 0:
            m, side = (-STALL[k] - links[k]) / per_kg[k], "lower"
        else:
            continue
        if m < best:
            best, limit = m, f"torque {side} limit joint {k + 1}"
    return best, limit


def hold_study() -> dict[str, Any]:
    """The load diagram of the hold as a study body (``POST /api/v1/studies``)."""
    request = studies.load_diagram(HOLD, {"values": OFFSETS}, None)
    return request.model_dump(mode="json", exclude_unset=True)


@pytest.fixture(scope="module")
def hold_points() -> list[tuple[studies.Point, dict[str, Any]]]:
    points = studies.expand(StudyRequest.model_validate(hold_study()), Settings(env="test"))
    return [(p, solved(p.document)) for p in points]


def test_a_motionless_hold_is_non_increasing_and_equals_the_static_closed_form(hold_points: list) -> None:
    assert [p.values for p, _ in hold_points] == [{"payload.com.0": d} for d in OFFSETS]
    assert [p.document["payload"]["com"] for p, _ in hold_points] == [[d, 0.0] for d in OFFSETS]
    capacity = [r["bounds"]["open_loop_dlcc_kg"] for _, r in hold_points]
    expected = [static_capacity(Q_HOLD, (d, 0.0)) for d in OFFSETS]
    print("com x (m), open-loop bound (kg), closed form (kg), relative error, binding:")
    for d, c, (e, limit), (_, r) in zip(OFFSETS, capacity, expected, hold_points, strict=True):
        print(f"  {d:.1f}  {c:.9f}  {e:.9f}  {abs(c - e) / e:.2e}  {limit}")
        assert r["status"] == "succeeded"
        assert abs(c - e) <= 1e-6 * e, (d, c, e)
        assert abs(r["bounds"]["static_dlcc_kg"] - e) <= 1e-6 * e  # the app's own static bound agrees
        names = studies.binding_names(r["binding"])  # the torque limit first (active all along), then
        assert names[0] == limit, (d, names)  # the 1e-9 rad band, active at single instants
        assert [n for n in names if n.startswith("torque")] == [limit]
    assert all(b <= a for a, b in zip(capacity, capacity[1:], strict=False)), capacity
    limits = [limit for _, limit in expected]
    assert limits[0] == "torque upper limit joint 1" and limits[-1] == "torque upper limit joint 2"


def test_a_moving_path_matches_the_longer_link_model() -> None:
    d = 0.3
    body = copy.deepcopy(SEED) | {"controller": {"type": "open-loop"}, "verification": {"robustness": False}}
    body["payload"] = {"mode": "maximize", "com": [d, 0.0]}
    longer = copy.deepcopy(SEED) | {"controller": {"type": "open-loop"}, "verification": {"robustness": False}}
    longer["robot"]["links"][1]["length"] = 1.0 + d  # link com, mass and inertia unchanged
    a, b = solved(body)["bounds"]["open_loop_dlcc_kg"], solved(longer)["bounds"]["open_loop_dlcc_kg"]
    plain = solved(copy.deepcopy(SEED) | {"controller": {"type": "open-loop"}, "verification": {"robustness": False}})
    print(f"moving path: com [{d}, 0] {a:.9f} kg, link 2 {1 + d} m long {b:.9f} kg, no offset "
          f"{plain['bounds']['open_loop_dlcc_kg']:.9f} kg")  # fmt: skip
    assert abs(a - b) <= 1e-6 * b, (a, b)
    assert abs(a - plain["bounds"]["open_loop_dlcc_kg"]) > 1e-3 * a  # the offset does change the capacity


def _finish_points(settings: Settings, job_ids: list[str]) -> None:
    """Run the points as a worker would: claim each job, store the pipeline's result."""
    store = JobStore.from_url(settings.resolved_database_url)
    try:
        for job_id in job_ids:
            claim = store.claim(job_id, "test-worker")
            assert claim is not None
            result = solved(claim.document)
            assert store.finish(claim, result["status"], result)
    finally:
        store.dispose()


def test_the_load_diagram_runs_as_one_study_through_the_service(tmp_path: Path, hold_points: list) -> None:
    body = hold_study()
    assert [a["path"] for a in body["axes"]] == ["payload.com.0"] and body["base"]["payload"]["com"] == [0.0, 0.0]
    with app_client(tmp_path) as c:
        r = c.post("/api/v1/studies", json=body, headers=AUTH)
        assert r.status_code == 201, r.text
        study = r.json()
        assert study["total"] == 6 and all(p["binding"] == [] for p in study["points"])
        _finish_points(settings_for(tmp_path), [p["job_id"] for p in study["points"]])

        rows = list(csv.DictReader(io.StringIO(c.get(f"/api/v1/studies/{study['id']}/table?format=csv").text)))
        table = c.get(f"/api/v1/studies/{study['id']}/table").json()
        page = c.get(f"/studies/{study['id']}")
        plot = c.get(f"/api/v1/studies/{study['id']}/plot.png")
    assert len(rows) == 6 and [float(row["payload.com.0"]) for row in rows] == OFFSETS
    expected = [static_capacity(Q_HOLD, (d, 0.0)) for d in OFFSETS]
    for row, point, (cap, limit) in zip(rows, table["points"], expected, strict=True):
        assert row["status"] == "succeeded" and abs(float(row["open_loop_dlcc_kg"]) - cap) <= 1e-6 * cap
        assert row["binding"].split("; ")[0] == limit and point["binding"][0] == limit
    assert table["status"] == "finished"
    assert page.status_code == 200
    assert "Load diagram: capacity vs payload centre of mass along tool x (m)" in page.text
    assert "torque upper limit joint 2" in page.text
    assert plot.status_code == 200 and plot.content.startswith(b"\x89PNG") and len(plot.content) > 10_000


def test_the_cli_builds_and_runs_a_load_diagram(tmp_path: Path) -> None:
    job = tmp_path / "hold.json"
    job.write_text(json.dumps(HOLD))
    r = CliRunner().invoke(app, ["load-diagram", str(job), "--along", "0:0.5:6", "--across", "0,0.05", "--emit"])
    assert r.exit_code == 0, r.output
    emitted = json.loads(r.output)
    assert emitted["axes"] == [{"path": "payload.com.0", "start": 0.0, "stop": 0.5, "num": 6},
                               {"path": "payload.com.1", "values": [0.0, 0.05]}]  # fmt: skip
    assert emitted["name"] == "load diagram: seed hold"

    for args, words in (([], "give the offsets along the tool axis"), (["--along", "0,x"], "--along: expected")):
        r = CliRunner().invoke(app, ["load-diagram", str(job), *args])
        assert r.exit_code == 2 and words in r.output, r.output
    r = CliRunner().invoke(app, ["load-diagram", str(job), "--along", "0,2.5"])
    assert r.exit_code == 2 and "error: points.1.payload.com:" in r.output and "at most 2 m" in r.output

    out = tmp_path / "diagram.csv"
    r = CliRunner().invoke(app, ["load-diagram", str(job), "--along", "0,0.5", "--workers", "2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    rows = list(csv.DictReader(out.open()))
    assert [row["binding"].split("; ")[0] for row in rows] == [static_capacity(Q_HOLD, (d, 0.0))[1] for d in (0, 0.5)]
    for row, d in zip(rows, (0.0, 0.5), strict=True):
        cap = static_capacity(Q_HOLD, (d, 0.0))[0]
        assert abs(float(row["open_loop_dlcc_kg"]) - cap) <= 1e-6 * cap
    lines = [line for line in r.output.splitlines() if line.startswith("payload centre of mass")]
    assert len(lines) == 2 and lines[1].startswith("payload centre of mass along tool x = 0.5 m: ")
    assert "binds: torque upper limit joint 2" in lines[1], lines
