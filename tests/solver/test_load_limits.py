"""Issue 26, item 5: structural and thermal limits (flange force and moment, RMS vs rated torque).

- The flange wrench of the NLP (CasADi, from the arm's tool-point function) and of the
  verification (numpy closed form) against pinocchio: the payload body on an extra joint at the
  tool point held at q = qdot = qddot = 0, whose ``data.f`` is the wrench the flange carries
  (<= 1e-9); and against a point mass at distance d from first principles (static: F = m (0, g),
  M = m g d cos(phi); moving: the centre of mass's acceleration by central differences).
- The summed ``rms`` group's exact Jacobian and Hessian against CasADi's automatic ones.
- The RMS row against a closed form: a motionless hold, whose RMS is the static torque, so the
  capacity with rated torque r equals the closed-form static capacity for r.
- A planar body payload, verified as deployed (1 kHz ZOH, the independent plant with the body),
  with a flange moment limit and a rated torque: the verified run's rows are within the limits,
  a binding limit lowers the capacity and ``binding`` names it.
- Bad input: 422 / exit 2 naming the field and the reason.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from app.solver.nlp import cache
from app.solver.nlp.load_rows import planar_wrench
from app.solver.nlp.transcription import Transcription
from app.solver.pipeline import solve_job
from app.solver.problem.build import build_problem, job_errors, validate_job
from app.solver.robots.models import arm_from_spec
from app.solver.verify.utilisation import planar_wrench_numeric
from tests.api.harness import AUTH, small_job
from tests.api.security_app import app_client

pin = pytest.importorskip("pinocchio")

REPO = Path(__file__).resolve().parents[2]
G0 = 9.81
LINKS = [(1.0, 0.5, 2.0, 0.166), (0.8, 0.3, 1.5, 0.1), (0.5, 0.2, 0.7, 0.02)]  # length, com, mass, inertia
CX, CY, IZZ = 0.12, -0.07, 0.015  # body com from the tool point (last link frame, m), izz per kg (m^2)
MP = 2.3


def _robot(links: list[tuple[float, float, float, float]], com: tuple[float, float], izz: float) -> dict:
    return {
        "type": "planar",
        "links": [{"length": a, "com": b, "mass": c, "inertia": d} for a, b, c, d in links],
        "gravity": G0,
        "payload_body": {"com": list(com), "inertia": izz},
    }


def _casadi_wrench(robot: dict):
    arm = arm_from_spec(robot)
    n = arm.dof
    q, qd, qdd, m = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n), ca.SX.sym("m")
    F, M = planar_wrench(arm, q, qd, qdd, m)
    return ca.Function("w", [q, qd, qdd, m], [F, M])


def _pinocchio_wrench(links, com, izz, m, q, qd, qdd) -> tuple[np.ndarray, float]:
    """The oracle: the chain in pinocchio (revolute z joints), the body on an extra joint at the tool
    point held at rest; ``data.f`` of that joint (its frame = the last link's, origin the tool
    point) rotated to the base is the force, its z component the moment about the tool point."""
    model = pin.Model()
    parent, offset = 0, 0.0
    for k, (length, c, mass, inertia) in enumerate(links):
        jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([offset, 0, 0])), f"j{k}")
        model.appendBodyToJoint(jid, pin.Inertia(mass, np.array([c, 0, 0]), np.diag([1e-6, 1e-6, inertia])),
                                pin.SE3.Identity())  # fmt: skip
        parent, offset = jid, length
    tool = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([offset, 0, 0])), "flange")
    body = pin.Inertia(m, np.array([com[0], com[1], 0.0]), np.diag([1e-3, 1e-3, m * izz]))
    model.appendBodyToJoint(tool, body, pin.SE3.Identity())
    model.gravity.linear = np.array([0.0, -G0, 0.0])
    data = model.createData()
    pin.rnea(model, data, np.append(q, 0.0), np.append(qd, 0.0), np.append(qdd, 0.0))
    f = data.f[tool]
    phi = float(np.sum(q))
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    return R @ f.linear[:2], float(f.angular[2])


@pytest.mark.parametrize("dof", [2, 3])
def test_flange_wrench_equals_pinocchio(dof: int) -> None:
    links = LINKS[:dof]
    robot = _robot(links, (CX, CY), IZZ)
    ours = _casadi_wrench(robot)
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd, qdd = (rng.uniform(-2.5, 2.5, dof) for _ in range(3))
        F_pin, M_pin = _pinocchio_wrench(links, (CX, CY), IZZ, MP, q, qd, qdd)
        F_nlp, M_nlp = (np.asarray(v, dtype=float).ravel() for v in ours(q, qd, qdd, MP))
        F_ver, M_ver = planar_wrench_numeric(robot, q[None, :], qd[None, :], qdd[None, :], MP)
        scale = max(np.abs(F_pin).max(), abs(M_pin), 1.0)
        assert np.abs(F_nlp - F_pin).max() <= 1e-9 * scale and abs(M_nlp[0] - M_pin) <= 1e-9 * scale
        assert np.abs(F_ver[0] - F_pin).max() <= 1e-9 * scale and abs(M_ver[0] - M_pin) <= 1e-9 * scale


def test_flange_wrench_of_a_point_mass_at_distance_d() -> None:
    """F = m (a_c - g), M = d x F for a point mass d along the last link (izz = 0)."""
    d, m = 0.25, 1.7
    links = LINKS[:2]
    robot = _robot(links, (d, 0.0), 0.0)
    ours = _casadi_wrench(robot)
    q = np.array([0.4, -0.9])
    F, M = (np.asarray(v, dtype=float).ravel() for v in ours(q, np.zeros(2), np.zeros(2), m))
    assert np.abs(F - [0.0, m * G0]).max() <= 1e-12
    assert abs(M[0] - m * G0 * d * np.cos(q.sum())) <= 1e-12  # the lever of the weight about the tool point

    def com(t: float, q0: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        qt = q0 + v * t + 0.5 * a * t**2
        p1 = links[0][0] * np.array([np.cos(qt[0]), np.sin(qt[0])])
        return p1 + (links[1][0] + d) * np.array([np.cos(qt.sum()), np.sin(qt.sum())])

    rng = np.random.default_rng(1)
    for _ in range(5):
        q0, v, a = (rng.uniform(-2, 2, 2) for _ in range(3))
        h = 1e-3
        acc = (-com(2 * h, q0, v, a) + 16 * com(h, q0, v, a) - 30 * com(0, q0, v, a) + 16 * com(-h, q0, v, a)
               - com(-2 * h, q0, v, a)) / (12 * h**2)  # fmt: skip
        F_cf = m * (acc - np.array([0.0, -G0]))
        r = d * np.array([np.cos(q0.sum()), np.sin(q0.sum())])
        M_cf = r[0] * F_cf[1] - r[1] * F_cf[0]
        F, M = (np.asarray(x, dtype=float).ravel() for x in ours(q0, v, a, m))
        scale = np.abs(F_cf).max()
        assert np.abs(F - F_cf).max() <= 1e-7 * scale and abs(M[0] - M_cf) <= 1e-7 * scale


def _limited(doc: dict, moment: float | None = None, rated: list | None = None, duty: float = 1.0) -> dict:
    doc = copy.deepcopy(doc)
    if moment is not None:
        doc["tool_limits"] = {"moment": moment}
    for a, r in zip(doc["actuators"], rated or [], strict=False):
        if r is not None:
            a["rated_torque"] = r
    doc["duty_cycle"] = duty
    return doc


def _body_job() -> dict:
    doc = small_job("body with limits")
    doc["discretization"] = {"elements": 10}
    doc["verification"] = {"robustness": False}
    doc["payload"] = {"mode": "maximize", "com": [0.1, 0.05], "shape": {"type": "box", "size": [0.2, 0.1, 0.1]}}
    return doc


def _ur5_job() -> dict:
    doc = json.loads((REPO / "examples" / "ur5.json").read_text())
    doc["payload"] = {"mode": "maximize", "com": BODY_3D["com"], "inertia": BODY_3D["inertia"]}
    doc["discretization"] = {"elements": 3}
    # the actuators the URDF's limits give (effort, 2 x velocity), written out to carry ratings
    doc["actuators"] = [{"stall_torque": e, "no_load_speed": 6.3} for e in (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)]
    return doc


@pytest.mark.parametrize(("arm", "family"), [("planar", "open-loop"), ("planar", "hjb-galerkin"), ("ur5", "open-loop")])
def test_limit_rows_have_exact_derivatives(arm: str, family: str) -> None:
    if arm == "planar":
        doc = _limited(_body_job(), rated=[45.0, 30.0], duty=0.6)
        doc["discretization"] = {"elements": 4}
        doc["tool_limits"] = {"force": 80.0, "moment": 3.0}
    else:  # ratings the bare UR5 meets on its path
        doc = _limited(_ur5_job(), rated=[None, 140.0, 140.0, None, 25.0, None], duty=0.7)
        doc["tool_limits"] = {"force": 300.0, "moment": 20.0}
    tr = Transcription(build_problem(validate_job(doc)), family)
    assert {"flange", "rms"} <= set(tr.slices)
    w, p, f, g = (tr.nlp[k] for k in ("x", "p", "f", "g"))
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", tr.ng)
    J_auto = ca.Function("J", [w, p], [ca.jacobian(g, w)])
    H_auto = ca.Function("H", [w, p, lf, lg], [ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    J_ours, H_ours = tr.structured.jac_g(), tr.structured.hess_lag()
    rng = np.random.default_rng(5)
    w0 = tr.initial_guess(0.8) + 0.05 * rng.standard_normal(tr.nw)
    p0, lam = np.array([1.0, 0.5]), rng.standard_normal(tr.ng)
    Ja, (_, Jo) = J_auto(w0, p0), J_ours(w0, p0)
    Ha, Ho = H_auto(w0, p0, 0.7, lam), H_ours(w0, p0, 0.7, lam)
    assert float(ca.mmax(ca.fabs(ca.densify(Jo - Ja)))) <= 1e-11 * float(ca.mmax(ca.fabs(Ja)))
    assert float(ca.mmax(ca.fabs(ca.densify(Ho - Ha)))) <= 1e-11 * float(ca.mmax(ca.fabs(Ha)))


# ---------------------------------------------------------------------------- RMS: a motionless hold
Q_HOLD = (0.3, 0.5)
SEED_LINKS = [(1.0, 0.5, 2.0), (1.0, 0.5, 2.0)]  # seed-2r: length, com, mass
D_BODY = 0.2  # m, the body's centre of mass along the last link from the tool point


def _static_capacity(limit: np.ndarray) -> float:
    """Closed form: the largest m with |G(q; m)| <= limit at the hold, G = G0 + m Gp."""
    (l1, c1, m1), (l2, c2, m2) = SEED_LINKS
    a1, a12 = np.cos(Q_HOLD[0]), np.cos(sum(Q_HOLD))
    g0 = G0 * np.array([(m1 * c1 + m2 * l1) * a1 + m2 * c2 * a12, m2 * c2 * a12])
    gp = G0 * np.array([l1 * a1 + (l2 + D_BODY) * a12, (l2 + D_BODY) * a12])
    return float(np.min((limit - g0) / gp))


@pytest.mark.parametrize(("rated", "duty"), [((45.0, None), 1.0), ((None, 12.0), 0.4)])
def test_rms_of_a_motionless_hold_is_the_static_torque(rated: tuple, duty: float) -> None:
    doc = {
        "name": "hold",
        "robot": {"type": "preset", "name": "seed-2r"},
        "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}, {"stall_torque": 50.0, "no_load_speed": 5.6}],
        "trajectory": {"type": "polynomial", "coefficients": [[Q_HOLD[0]], [Q_HOLD[1]]], "duration": 1.0},
        "tolerance": 1e-9,  # no room to lean the arm
        # at rest at t_f too: with a free final speed the mean torque could dip by D qdot(t_f) / t_f
        # (the band's 1e-8 rad of IPOPT bound relaxation let it end at ~1e-6 rad/s: +1e-6 relative)
        "final_state": "desired",
        "controller": {"type": "open-loop"},
        "payload": {"mode": "maximize", "com": [D_BODY, 0.0]},
        "discretization": {"elements": 6, "degree": 3},
        "verification": {"robustness": False},
    }
    doc = _limited(doc, rated=list(rated), duty=duty)
    limit = np.array([r if r is not None else 50.0 for r in rated])
    expected = _static_capacity(limit)
    cache.clear()
    r = solve_job(doc)
    bound = r["bounds"]["open_loop_dlcc_kg"]
    print(f"rated {rated} duty {duty}: bound {bound:.9g} kg, closed form {expected:.9g} kg")
    assert abs(bound - expected) <= 1e-6 * expected
    joint = 1 if rated[0] is not None else 2
    assert any(b["constraint"] == "RMS torque limit" and b["joint"] == joint for b in r["binding"])
    rows = [u for u in r["verification"]["utilisation"] if u["quantity"] == "RMS torque"]
    assert [u["joint"] for u in rows] == [joint]
    assert rows[0]["worst"] <= rows[0]["limit"] * (1 + 1e-6)


# ---------------------------------------------------------------------------- as deployed, binding
def test_a_body_payload_verifies_as_deployed_within_a_flange_moment_limit_and_a_rated_torque() -> None:
    base = _body_job()
    cache.clear()
    free = solve_job(copy.deepcopy(base))
    assert free["status"] == "succeeded" and free["verification"]["passed"]
    # the same quantities on the unlimited job, measured here from the independent plant's run
    free_rows = {(u["quantity"], u["joint"]): u for u in free["verification"]["utilisation"]}
    assert ("flange moment", None) not in free_rows  # no limit: no rows but the envelope's
    peak = free_rows[("peak torque", 1)]
    assert peak["ratio"] <= 1 + 1e-6 and peak["limit"] <= 50.0

    moment_limit, rated = 1.2, 38.0  # below the unlimited motion's (about 1.77 N m, RMS 41.9 N m)
    for doc, name in (
        (_limited(base, moment=moment_limit), "flange moment limit"),
        (_limited(base, rated=[rated, None]), "RMS torque limit"),
    ):
        cache.clear()
        r = solve_job(doc)
        ver = r["verification"]
        print(name, r["dlcc_kg"], free["dlcc_kg"], ver["utilisation"])
        assert r["status"] == "succeeded" and ver["passed"] is True
        assert ver["hold"] == "zoh" and ver["rate_hz"] == 1000.0
        assert r["dlcc_kg"] < free["dlcc_kg"] * (1 - 1e-3)  # the limit costs payload
        assert any(b["constraint"] == name for b in r["binding"])
        rows = {u["quantity"]: u for u in ver["utilisation"]}
        if name == "flange moment limit":
            row = rows["flange moment"]
            assert row["limit"] == moment_limit and row["joint"] is None and row["unit"] == "N m"
        else:
            row = rows["RMS torque"]
            assert row["limit"] == rated and row["joint"] == 1
        assert 0.9 <= row["ratio"] <= 1.0 and row["worst"] <= row["limit"]


# ---------------------------------------------------------------------------- bad input
BAD = [
    ({"tool_limits": {"moment": 0.0}}, "tool_limits.moment", "greater than 0"),
    ({"tool_limits": {"force": -5.0}}, "tool_limits.force", "greater than 0"),
    ({"duty_cycle": 0.0}, "duty_cycle", "greater than 0"),
    ({"duty_cycle": 1.5}, "duty_cycle", "less than or equal to 1"),
    ({"rated": [0.0, None]}, "actuators.0.rated_torque", "greater than 0"),
    ({"rated": [60.0, None]}, "actuators.0", "exceeds stall_torque"),
    ({"rated": [None, 1.0]}, "actuators.1.rated_torque", "the arm without payload already needs an RMS torque"),
]


def _bad(change: dict) -> dict:
    doc = small_job("bad limits")
    for k, v in change.items():
        if k == "rated":
            doc = _limited(doc, rated=v)
        else:
            doc[k] = v
    return doc


@pytest.mark.parametrize(("change", "field", "words"), BAD)
def test_bad_limits_are_refused_naming_the_field(change: dict, field: str, words: str) -> None:
    errors = job_errors(_bad(change))
    assert any(f == field and words in reason for f, reason in errors), errors


def test_bad_limits_get_422_and_exit_2(tmp_path: Path) -> None:
    doc = _bad({"rated": [None, 1.0]})
    with app_client(tmp_path) as c:
        r = c.post("/api/v1/jobs", json=doc, headers=AUTH)
    assert r.status_code == 422 and "actuators.1.rated_torque" in r.text
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_bad({"duty_cycle": 1.5})))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, "-m", "app.cli", "solve", str(path)], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2 and "duty_cycle" in out.stderr and "Traceback" not in out.stderr


# ---------------------------------------------------------------------------- urdf arms (3-D)
BODY_3D = {"com": [0.03, -0.02, 0.08], "inertia": [0.004, 0.006, 0.003, 0.0005, -0.0003, 0.0002]}


def test_spatial_flange_wrench_equals_pinocchio() -> None:
    """UR5 with a payload body: the NLP's wrench (root axes) and the verification's (pinocchio
    kinematics, magnitudes) against the extra-joint oracle (the body on a joint at the tool point)."""
    from app.solver.nlp.load_rows import spatial_wrench
    from app.solver.verify.utilisation import spatial_wrench_numeric

    robot = json.loads((REPO / "examples" / "ur5.json").read_text())["robot"]
    robot = {**robot, "payload_offset": [0.0, 0.0, 0.05], "payload_body": BODY_3D}
    arm = arm_from_spec(robot)
    n = arm.dof
    q, qd, qdd, m = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n), ca.SX.sym("m")
    ours = ca.Function("w", [q, qd, qdd, m], list(spatial_wrench(arm, q, qd, qdd, m)))

    model = pin.buildModelFromXML(robot["urdf"])
    frame = model.frames[model.getFrameId(robot["tool"])]
    at_tool = frame.placement * pin.SE3(np.eye(3), np.array(robot["payload_offset"]))
    flange = model.addJoint(frame.parentJoint, pin.JointModelRZ(), at_tool, "flange")
    c = np.array(BODY_3D["com"])
    ixx, iyy, izz, ixy, ixz, iyz = BODY_3D["inertia"]
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    model.appendBodyToJoint(flange, pin.Inertia(MP, c, MP * inertia), pin.SE3.Identity())
    model.gravity.linear = np.array(robot.get("gravity", [0.0, 0.0, -9.81]))
    data = model.createData()
    assert model.nq == n + 1  # revolute joints: one coordinate each
    rng = np.random.default_rng(11)
    for _ in range(6):
        qv, qdv, qddv = (rng.uniform(-2.0, 2.0, n) for _ in range(3))
        pin.rnea(model, data, np.append(qv, 0.0), np.append(qdv, 0.0), np.append(qddv, 0.0))
        pin.forwardKinematics(model, data, np.append(qv, 0.0))  # rnea leaves data.oMi as it was
        R = data.oMi[flange].rotation
        F_pin, M_pin = R @ data.f[flange].linear, R @ data.f[flange].angular
        F_nlp, M_nlp = (np.asarray(v, dtype=float).ravel() for v in ours(qv, qdv, qddv, MP))
        F_ver, M_ver = spatial_wrench_numeric(robot, qv[None, :], qdv[None, :], qddv[None, :], MP)
        scale = max(np.abs(F_pin).max(), np.abs(M_pin).max(), 1.0)
        assert np.abs(F_nlp - F_pin).max() <= 1e-9 * scale and np.abs(M_nlp - M_pin).max() <= 1e-9 * scale
        assert abs(np.linalg.norm(F_ver[0]) - np.linalg.norm(F_pin)) <= 1e-9 * scale
        assert abs(np.linalg.norm(M_ver[0]) - np.linalg.norm(M_pin)) <= 1e-9 * scale


@pytest.mark.full
def test_the_ur5_with_a_body_verifies_as_deployed_within_a_flange_moment_limit() -> None:
    """The UR5 example with its payload's centre of mass 8 cm along the flange axis and a 6 N m
    flange moment rating: the as-deployed run (1 kHz ZOH, pinocchio with the body) stays within it,
    the limit binds at the open-loop capacity and costs payload (several minutes: full suite)."""
    base = json.loads((REPO / "examples" / "ur5.json").read_text())
    base["payload"] = {**base["payload"], "com": [0.0, 0.0, 0.08]}
    base["verification"] = {"robustness": False}
    limited = {**copy.deepcopy(base), "tool_limits": {"moment": 6.0}}
    cache.clear()
    free = solve_job(base)
    cache.clear()
    r = solve_job(limited)
    ver = r["verification"]
    print("UR5 dlcc free / limited:", free["dlcc_kg"], r["dlcc_kg"], "bounds", free["bounds"], r["bounds"])
    assert free["status"] == r["status"] == "succeeded" and ver["passed"] is True
    assert ver["hold"] == "zoh" and ver["rate_hz"] == 1000.0
    (row,) = [u for u in ver["utilisation"] if u["quantity"] == "flange moment"]
    assert row["limit"] == 6.0 and row["worst"] <= 6.0
    assert any(b["constraint"] == "flange moment limit" for b in r["binding"])
    assert r["bounds"]["open_loop_dlcc_kg"] < free["bounds"]["open_loop_dlcc_kg"] * (1 - 1e-3)
    assert r["dlcc_kg"] < free["dlcc_kg"]
