"""Issue 26, all items together: a rigid-body payload with joint friction and every limit at once
(acceleration, jerk, torque rate, flange force and moment, RMS against a rated torque with a duty
cycle), verified as deployed (1 kHz zero-order hold on the independent plant with the body and
the friction) at >= 0.95 of the job's own open-loop bound, and every worst value the verified
run measured within its limit.

- A planar body payload (the seed arm, a box off the tool point), in the fast suite.
- ``examples/ur5-gripper-box.json`` as shipped (full suite: several minutes).
- A motionless hold of the UR5 with that box: the load diagram along the flange axis is
  non-increasing and equals the static capacity computed from pinocchio's gravity torques of the
  URDF with the body appended to the tool frame (within 1e-6 relative).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.schemas.study import StudyRequest
from app.services import studies
from app.settings import Settings
from app.solver.nlp import cache
from app.solver.pipeline import solve_job
from tests.api.harness import small_job

pin = pytest.importorskip("pinocchio")

REPO = Path(__file__).resolve().parents[2]
UR5_BOX = REPO / "examples" / "ur5-gripper-box.json"

ALL_QUANTITIES = {"peak torque", "RMS torque", "flange force", "flange moment", "acceleration", "jerk", "torque rate"}


def planar_body_with_everything() -> dict[str, Any]:
    """The seed arm carrying a 0.2 x 0.1 x 0.1 m box (centre of mass 0.1 m along the last link and
    0.05 m across it), joint friction, and one of every limit, each chosen to bind or come close."""
    doc = small_job("body, friction and every limit")
    doc["discretization"] = {"elements": 10}
    doc["verification"] = {"robustness": False}
    doc["payload"] = {"mode": "maximize", "com": [0.1, 0.05], "shape": {"type": "box", "size": [0.2, 0.1, 0.1]}}
    for actuator, rated in zip(doc["actuators"], (40.0, 20.0), strict=True):
        actuator.update({"viscous": 0.5, "coulomb": 0.8, "coulomb_width": 0.05, "rated_torque": rated})
    doc["duty_cycle"] = 0.8
    doc["motion_limits"] = {"acceleration": 10.0, "jerk": 500.0, "torque_rate": 300.0}
    doc["tool_limits"] = {"force": 60.0, "moment": 1.2}
    return doc


def assert_verified_within_every_limit(r: dict[str, Any], document: dict[str, Any]) -> None:
    """The result is verified as deployed at >= 0.95 of its open-loop bound, the exported law
    carries the body and the friction, and every limited row of the as-deployed run is within
    its limit (the limits compared are the document's, not the result's echo of them)."""
    ver = r["verification"]
    assert r["status"] == "succeeded" and ver["passed"] is True, ver.get("message")
    assert ver["hold"] == "zoh" and ver["rate_hz"] == 1000.0 and ver["delay"] == 0
    bound = r["bounds"]["open_loop_dlcc_kg"]
    assert r["dlcc_kg"] >= 0.95 * bound, (r["dlcc_kg"], bound)
    robot = r["gains"]["robot"]
    body = robot["payload_body"]
    assert body["com"] == document["payload"]["com"]
    for law, given in zip(r["gains"]["actuators"], document["actuators"], strict=True):
        assert (law["viscous"], law["coulomb"], law["coulomb_width"]) == (
            given["viscous"], given["coulomb"], given["coulomb_width"])  # fmt: skip

    rows = ver["utilisation"]
    assert {u["quantity"] for u in rows} == ALL_QUANTITIES
    motion = document["motion_limits"]
    tool = document["tool_limits"]
    expected = {
        "acceleration": lambda j: motion["acceleration"],
        "jerk": lambda j: motion["jerk"],
        "torque rate": lambda j: motion["torque_rate"],
        "flange force": lambda j: tool["force"],
        "flange moment": lambda j: tool["moment"],
        "RMS torque": lambda j: document["actuators"][j - 1]["rated_torque"]
        * document["actuators"][j - 1].get("gear_ratio", 1.0),
    }
    for u in rows:
        if u["quantity"] == "peak torque":  # decided by the envelope check with the job's tolerance
            assert u["ratio"] <= 1.0 + 1e-6
            continue
        if u["quantity"] == "RMS torque" and document["actuators"][u["joint"] - 1].get("rated_torque") is None:
            continue
        limit = expected[u["quantity"]](u["joint"])
        assert u["limit"] == pytest.approx(limit, rel=1e-12), u
        assert u["worst"] <= limit * (1 + 1e-6), u


def test_a_planar_body_with_friction_and_every_limit_verifies_as_deployed() -> None:
    doc = planar_body_with_everything()
    cache.clear()
    r = solve_job(copy.deepcopy(doc))
    assert_verified_within_every_limit(r, doc)
    bound_free = solve_job({k: v for k, v in copy.deepcopy(doc).items() if k not in ("motion_limits", "tool_limits")})
    # the limits are not decorative: together they cost payload against the same job without them
    assert r["bounds"]["open_loop_dlcc_kg"] < bound_free["bounds"]["open_loop_dlcc_kg"] * (1 - 1e-3)
    assert {b["constraint"] for b in r["binding"]} & {"flange moment limit", "RMS torque limit", "acceleration limit"}


@pytest.mark.full
def test_the_ur5_gripper_box_example_verifies_as_deployed_within_every_limit() -> None:
    doc = json.loads(UR5_BOX.read_text())
    cache.clear()
    r = solve_job(copy.deepcopy(doc))
    ratios = [(u["quantity"], u["joint"], u["ratio"]) for u in r["verification"]["utilisation"]]
    print("UR5 box:", r["dlcc_kg"], r["bounds"], ratios)
    assert_verified_within_every_limit(r, doc)
    x, y, z = doc["payload"]["shape"]["size"]  # a uniform box about its centre, per kg, tool axes
    box = [(y * y + z * z) / 12, (x * x + z * z) / 12, (x * x + y * y) / 12, 0.0, 0.0, 0.0]
    assert r["gains"]["robot"]["payload_body"]["inertia"] == pytest.approx(box, abs=1e-15)
    binding = {b["constraint"] for b in r["binding"]}
    assert "flange moment limit" in binding  # the wrist rating is what the box's lever arm meets
    (moment,) = [u for u in r["verification"]["utilisation"] if u["quantity"] == "flange moment"]
    assert moment["ratio"] >= 0.9


# ---------------------------------------------------------------------------- UR5 motionless hold
Q_HOLD = [0.0, -0.8, 0.8, 0.0, 1.5707963267948966, 0.0]  # rad: the flange axis horizontal, pointing away from the base
OFFSETS = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25]  # m, payload.com.2: along the flange axis


def ur5_hold() -> dict[str, Any]:
    doc = json.loads(UR5_BOX.read_text())
    doc["name"] = "UR5 box, motionless hold"
    doc["trajectory"] = {"type": "polynomial", "coefficients": [[q] for q in Q_HOLD], "duration": 1.0}
    doc["tolerance"] = 1e-9  # no room to lean the arm inside the band: the capacity is the static one
    doc["final_state"] = "free"
    doc["controller"] = {"type": "open-loop"}
    doc["discretization"] = {"elements": 4, "degree": 3}
    doc["verification"] = {"robustness": False}
    for key in ("motion_limits", "tool_limits", "duty_cycle"):
        doc.pop(key, None)
    for a in doc["actuators"]:
        a.pop("rated_torque", None)
    return doc


def static_capacity_pinocchio(doc: dict[str, Any], com: np.ndarray) -> float:
    """The heaviest body the UR5 holds at rest at ``Q_HOLD`` (kg): pinocchio's gravity torque of
    the URDF, g(q) = g_arm + m g_body (the body of 1 kg appended to the tool frame at ``com``),
    kept within +-stall (friction and every speed term vanish at rest)."""
    model = pin.buildModelFromXML(doc["robot"]["urdf"])
    model.gravity.linear = np.asarray(doc["robot"]["gravity"], dtype=float)
    q = np.asarray(Q_HOLD)
    g_arm = pin.computeGeneralizedGravity(model, model.createData(), q)
    frame = model.frames[model.getFrameId(doc["robot"]["tool"])]
    body = pin.Inertia(1.0, frame.placement.act(com), np.eye(3) * 1e-4)  # inertia is idle at rest
    model.appendBodyToJoint(frame.parentJoint, body, pin.SE3.Identity())
    g_per_kg = pin.computeGeneralizedGravity(model, model.createData(), q) - g_arm
    stall = np.array([a["stall_torque"] * a.get("gear_ratio", 1.0) for a in doc["actuators"]])
    best = np.inf
    for k in range(6):
        if abs(g_per_kg[k]) > 1e-12:
            room = (np.sign(g_per_kg[k]) * stall[k] - g_arm[k]) / g_per_kg[k]
            best = min(best, room)
    return float(best)


def test_the_ur5_box_hold_diagram_is_non_increasing_and_equals_pinocchio_statics() -> None:
    base = ur5_hold()
    request = studies.load_diagram(base, {"values": OFFSETS}, None)
    points = studies.expand(StudyRequest.model_validate(request.model_dump(mode="json", exclude_unset=True)),
                            Settings(env="test"))  # fmt: skip
    capacities = []
    for point, offset in zip(points, OFFSETS, strict=True):
        assert point.document["payload"]["com"] == [0.0, 0.0, offset]
        r = solve_job(point.document)
        got = r["bounds"]["open_loop_dlcc_kg"]
        want = static_capacity_pinocchio(base, np.array([0.0, 0.0, offset]))
        assert got == pytest.approx(want, rel=1e-6), (offset, got, want)
        capacities.append(got)
    assert all(b <= a * (1 + 1e-9) for a, b in zip(capacities[:-1], capacities[1:], strict=True))
    assert capacities[-1] < capacities[0] * 0.9  # the lever arm grows: the diagram falls
