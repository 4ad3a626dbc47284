"""Planar arm dynamics against independent oracles.

* 2R arm: the closed form of Eq. 24-25 of the paper (payload m_p inside a1..a5), written out
  here by hand from the paper, not from our code.
* 3R arm: pinocchio, built programmatically (revolute-Z joints in the xy plane, gravity -y).
* Actuator envelope: Eq. 19-22 with the gear ratio applied by hand.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from app.schemas import ActuatorSpec, PresetRobotSpec
from app.solver.problem.build import build_problem, validate_job
from app.solver.robots.actuators import Actuator, envelope, violation
from app.solver.robots.arms import Link, PlanarArm
from app.solver.robots.models import actuators_from_spec, arm_from_spec, resolve_robot

TOL_2R = 1e-10
TOL_PIN = 1e-8
N_SAMPLES = 60


# ----------------------------------------------------------------------------- oracles
def paper_2r(q, qd, mp, l1, lc1, m1, i1, l2, lc2, m2, i2, g):
    """D, C, G of Eq. 24 with the coefficients of Eq. 25 (x1, x2 = q; x3, x4 = qd)."""
    a1 = i1 + m1 * lc1**2 + (m2 + mp) * l1**2
    a2 = i2 + m2 * lc2**2 + mp * l2**2
    a3 = l1 * (m2 * lc2 + mp * l2)
    a4 = m1 * lc1 + l1 * (m2 + mp)
    a5 = m2 * lc2 + mp * l2
    x1, x2 = q
    x3, x4 = qd
    c2 = np.cos(x2)
    D = np.array([[a1 + a2 + 2 * a3 * c2, a2 + a3 * c2], [a2 + a3 * c2, a2]])
    C = np.array([-a3 * np.sin(x2) * (2 * x3 * x4 + x4**2), a3 * np.sin(x2) * x3**2])
    G = np.array([g * (a4 * np.cos(x1) + a5 * np.cos(x1 + x2)), g * a5 * np.cos(x1 + x2)])
    return D, C, G


def fk_by_hand(q, lengths):
    x = y = phi = 0.0
    for qi, li in zip(q, lengths, strict=True):
        phi += qi
        x += li * np.cos(phi)
        y += li * np.sin(phi)
    return np.array([x, y])


def num(v) -> np.ndarray:
    return np.asarray(ca.DM(v), dtype=float)


def vec(v) -> np.ndarray:
    return num(v).reshape(-1)


# Table I of the paper, typed in from the paper (not read from our preset table).
TABLE_I = dict(l1=1.0, lc1=0.5, m1=2.0, i1=0.166, l2=1.0, lc2=0.5, m2=2.0, i2=0.166, g=9.81)


def seed_arm() -> PlanarArm:
    planar, _, _ = resolve_robot(PresetRobotSpec(type="preset", name="seed-2r"), None)
    return arm_from_spec(planar)


def random_2r_params(rng: np.random.Generator) -> dict[str, float]:
    l1, l2 = rng.uniform(0.2, 2.0, size=2)
    return dict(
        l1=l1,
        lc1=rng.uniform(0, l1),
        m1=rng.uniform(0.1, 10),
        i1=rng.uniform(0.001, 1.0),
        l2=l2,
        lc2=rng.uniform(0, l2),
        m2=rng.uniform(0.1, 10),
        i2=rng.uniform(0.001, 1.0),
        g=rng.uniform(0.5, 12.0),
    )


def arm_from_params(p: dict[str, float]) -> PlanarArm:
    return arm_from_spec(
        {
            "type": "planar",
            "links": [
                {"length": p["l1"], "com": p["lc1"], "mass": p["m1"], "inertia": p["i1"]},
                {"length": p["l2"], "com": p["lc2"], "mass": p["m2"], "inertia": p["i2"]},
            ],
            "gravity": p["g"],
        }
    )


def random_states(rng: np.random.Generator, n: int, count: int = N_SAMPLES):
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, n)
        qd = rng.uniform(-6, 6, n)
        qdd = rng.uniform(-20, 20, n)
        mp = rng.uniform(0, 15) if rng.random() > 0.1 else 0.0
        yield q, qd, qdd, mp


def _cases():
    rng = np.random.default_rng(20240601)
    return [("seed-2r", TABLE_I), ("random-a", random_2r_params(rng)), ("random-b", random_2r_params(rng))]


CASES = _cases()


# ----------------------------------------------------------------------------- 2R vs Eq. 24-25
def test_seed_preset_is_table_i():
    arm = seed_arm()
    assert arm.dof == 2
    assert arm.gravity == pytest.approx(TABLE_I["g"])
    for k, lk in enumerate(arm.links, start=1):
        assert (lk.length, lk.com, lk.mass, lk.inertia) == pytest.approx(
            (TABLE_I[f"l{k}"], TABLE_I[f"lc{k}"], TABLE_I[f"m{k}"], TABLE_I[f"i{k}"])
        )


@pytest.mark.parametrize("name,params", CASES, ids=[c[0] for c in CASES])
def test_2r_dcg_match_eq_24_25(name, params):
    arm = seed_arm() if name == "seed-2r" else arm_from_params(params)
    rng = np.random.default_rng(7)
    for q, qd, _, mp in random_states(rng, 2):
        D, C, G = paper_2r(q, qd, mp, **params)
        np.testing.assert_allclose(num(arm.mass_matrix(q, mp)), D, rtol=0, atol=TOL_2R)
        np.testing.assert_allclose(vec(arm.coriolis(q, qd, mp)), C, rtol=0, atol=TOL_2R)
        np.testing.assert_allclose(vec(arm.gravity_torque(q, mp)), G, rtol=0, atol=TOL_2R)


@pytest.mark.parametrize("name,params", CASES, ids=[c[0] for c in CASES])
def test_2r_inverse_and_forward_dynamics(name, params):
    arm = seed_arm() if name == "seed-2r" else arm_from_params(params)
    rng = np.random.default_rng(11)
    for q, qd, qdd, mp in random_states(rng, 2):
        D, C, G = paper_2r(q, qd, mp, **params)
        tau = D @ qdd + C + G
        np.testing.assert_allclose(vec(arm.inverse_dynamics(q, qd, qdd, mp)), tau, rtol=0, atol=1e-9)
        # Forward dynamics inverts it, and agrees with D^-1 (tau - C - G) of the closed form.
        np.testing.assert_allclose(vec(arm.forward_dynamics(q, qd, tau, mp)), qdd, rtol=1e-9, atol=1e-9)
        tau2 = rng.uniform(-80, 80, 2)
        np.testing.assert_allclose(
            vec(arm.forward_dynamics(q, qd, tau2, mp)), np.linalg.solve(D, tau2 - C - G), rtol=1e-9, atol=1e-9
        )


def test_2r_dcg_are_affine_in_payload():
    """D, C, G are affine in m_p (what lets m_p be a decision variable)."""
    arm = seed_arm()
    rng = np.random.default_rng(3)
    for q, qd, _, _ in random_states(rng, 2, 10):
        for f, args in ((arm.mass_matrix, (q,)), (arm.coriolis, (q, qd)), (arm.gravity_torque, (q,))):
            v0, v1, v3 = (num(f(*args, m)) for m in (0.0, 1.0, 3.0))
            np.testing.assert_allclose(v3 - v0, 3 * (v1 - v0), atol=1e-10)


def test_2r_zero_gravity_gives_zero_g():
    p = dict(TABLE_I, g=0.0)
    arm = arm_from_params(p)
    rng = np.random.default_rng(5)
    for q, qd, qdd, mp in random_states(rng, 2, 20):
        assert np.all(vec(arm.gravity_torque(q, mp)) == 0.0)
        D, C, _ = paper_2r(q, qd, mp, **p)
        np.testing.assert_allclose(vec(arm.inverse_dynamics(q, qd, qdd, mp)), D @ qdd + C, atol=1e-9)


def test_mass_matrix_symbolic_in_payload():
    """The Functions also accept CasADi symbols (the NLP uses them that way)."""
    arm = seed_arm()
    mp = ca.SX.sym("mp")
    D = arm.mass_matrix(ca.DM([0.3, -0.7]), mp)
    f = ca.Function("f", [mp], [D])
    Dp, _, _ = paper_2r([0.3, -0.7], [0, 0], 2.5, **TABLE_I)
    np.testing.assert_allclose(num(f(2.5)), Dp, atol=TOL_2R)


# ----------------------------------------------------------------------------- 3R vs pinocchio
LINKS_3R = (
    Link(length=0.9, com=0.35, mass=3.2, inertia=0.21),
    Link(length=0.7, com=0.41, mass=1.7, inertia=0.083),
    Link(length=0.45, com=0.2, mass=0.9, inertia=0.017),
)
GRAVITY_3R = 9.81


def pin_planar(links, mp: float, gravity: float) -> pin.Model:
    """Three revolute-Z joints; each joint frame sits at the end of the previous link (along x)."""
    model = pin.Model()
    parent = 0
    offset = 0.0
    for k, lk in enumerate(links):
        placement = pin.SE3(np.eye(3), np.array([offset, 0.0, 0.0]))
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{k + 1}")
        rot = np.diag([1e-3, 1e-3, lk.inertia])  # only Izz matters for motion in the plane
        model.appendBodyToJoint(jid, pin.Inertia(lk.mass, np.array([lk.com, 0.0, 0.0]), rot), pin.SE3.Identity())
        parent, offset = jid, lk.length
    # The payload: a point mass (zero rotational inertia) at the tool point of the last link.
    model.appendBodyToJoint(
        parent, pin.Inertia(mp, np.array([links[-1].length, 0.0, 0.0]), np.zeros((3, 3))), pin.SE3.Identity()
    )
    model.gravity.linear = np.array([0.0, -gravity, 0.0])
    return model


def pin_dynamics(links, q, qd, qdd, mp, gravity):
    model = pin_planar(links, mp, gravity)
    data = model.createData()
    M = pin.crba(model, data, q).copy()
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    tau = pin.rnea(model, data, q, qd, qdd).copy()
    model0 = pin_planar(links, mp, 0.0)
    data0 = model0.createData()
    bias = pin.rnea(model0, data0, q, qd, np.zeros(len(q))).copy()
    qdd_fd = pin.aba(model, data, q, qd, tau).copy()
    return M, bias, g, tau, qdd_fd


@pytest.fixture(scope="module")
def arm3() -> PlanarArm:
    return PlanarArm(links=LINKS_3R, gravity=GRAVITY_3R)


def test_3r_matches_pinocchio(arm3):
    rng = np.random.default_rng(99)
    for q, qd, qdd, mp in random_states(rng, 3, 40):
        M, bias, g, tau, _ = pin_dynamics(LINKS_3R, q, qd, qdd, mp, GRAVITY_3R)
        np.testing.assert_allclose(num(arm3.mass_matrix(q, mp)), M, rtol=0, atol=TOL_PIN)
        np.testing.assert_allclose(vec(arm3.coriolis(q, qd, mp)), bias, rtol=0, atol=TOL_PIN)
        np.testing.assert_allclose(vec(arm3.gravity_torque(q, mp)), g, rtol=0, atol=TOL_PIN)
        np.testing.assert_allclose(vec(arm3.inverse_dynamics(q, qd, qdd, mp)), tau, rtol=0, atol=TOL_PIN)
        np.testing.assert_allclose(vec(arm3.forward_dynamics(q, qd, tau, mp)), qdd, rtol=1e-8, atol=TOL_PIN)


def test_3r_payload_changes_dynamics_like_pinocchio(arm3):
    """Guard against an oracle that ignores the payload: the payload's share must match."""
    q, qd = np.array([0.4, -1.1, 0.8]), np.array([1.5, -0.5, 2.0])
    M0, b0, g0, _, _ = pin_dynamics(LINKS_3R, q, qd, np.zeros(3), 0.0, GRAVITY_3R)
    M5, b5, g5, _, _ = pin_dynamics(LINKS_3R, q, qd, np.zeros(3), 5.0, GRAVITY_3R)
    assert np.abs(g5 - g0).max() > 1.0
    np.testing.assert_allclose(num(arm3.mass_matrix(q, 5.0)) - num(arm3.mass_matrix(q, 0.0)), M5 - M0, atol=TOL_PIN)
    np.testing.assert_allclose(vec(arm3.coriolis(q, qd, 5.0)) - vec(arm3.coriolis(q, qd, 0.0)), b5 - b0, atol=TOL_PIN)
    np.testing.assert_allclose(
        vec(arm3.gravity_torque(q, 5.0)) - vec(arm3.gravity_torque(q, 0.0)), g5 - g0, atol=TOL_PIN
    )


def test_3r_zero_gravity(arm3):
    flat = PlanarArm(links=LINKS_3R, gravity=0.0)
    rng = np.random.default_rng(4)
    for q, qd, qdd, mp in random_states(rng, 3, 15):
        assert np.all(vec(flat.gravity_torque(q, mp)) == 0.0)
        M, bias, g, tau, _ = pin_dynamics(LINKS_3R, q, qd, qdd, mp, 0.0)
        np.testing.assert_allclose(g, 0.0, atol=1e-12)
        np.testing.assert_allclose(vec(flat.inverse_dynamics(q, qd, qdd, mp)), tau, atol=TOL_PIN)
        # Gravity does not enter D or C.
        np.testing.assert_allclose(num(flat.mass_matrix(q, mp)), num(arm3.mass_matrix(q, mp)), atol=1e-12)
        np.testing.assert_allclose(vec(flat.coriolis(q, qd, mp)), vec(arm3.coriolis(q, qd, mp)), atol=1e-12)


def test_3r_tool_position_and_jacobian(arm3):
    lengths = [lk.length for lk in LINKS_3R]
    model = pin_planar(LINKS_3R, 0.0, GRAVITY_3R)
    data = model.createData()
    rng = np.random.default_rng(8)
    for q, _, _, _ in random_states(rng, 3, 30):
        hand = fk_by_hand(q, lengths)
        ours = vec(arm3.tool_position(q))
        np.testing.assert_allclose(ours, hand, atol=1e-12)
        pin.forwardKinematics(model, data, q)
        tool_pin = data.oMi[model.njoints - 1].act(np.array([lengths[-1], 0.0, 0.0]))
        np.testing.assert_allclose(ours, tool_pin[:2], atol=1e-12)
        assert abs(tool_pin[2]) < 1e-15
        # Jacobian against central differences of the hand-written forward kinematics.
        h = 1e-6
        J_fd = np.column_stack(
            [(fk_by_hand(q + h * e, lengths) - fk_by_hand(q - h * e, lengths)) / (2 * h) for e in np.eye(3)]
        )
        np.testing.assert_allclose(num(arm3.tool_jacobian(q)), J_fd, atol=1e-8)
        np.testing.assert_allclose(arm3.link_points(q)[-1], hand, atol=1e-12)
    assert arm3.reach == pytest.approx(sum(lengths))


def test_2r_tool_position_by_hand():
    arm = seed_arm()
    for q in ([0.0, 0.0], [np.pi / 2, 0.0], [0.0, np.pi / 2], [0.3, -2.1]):
        np.testing.assert_allclose(vec(arm.tool_position(q)), fk_by_hand(q, [1.0, 1.0]), atol=1e-12)
    np.testing.assert_allclose(vec(arm.tool_position([np.pi / 2, -np.pi / 2])), [1.0, 1.0], atol=1e-12)


def test_mass_matrix_is_symmetric_positive_definite(arm3):
    rng = np.random.default_rng(1)
    for q, _, _, mp in random_states(rng, 3, 20):
        M = num(arm3.mass_matrix(q, mp))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0


# ----------------------------------------------------------------------------- actuators
def eq_19_22(tau_s, omega_s, r, qdot):
    """Motor envelope of Eq. 19-22 evaluated at the motor speed r * qdot, mapped to the joint."""
    omega_motor = r * np.asarray(qdot, dtype=float)
    k1, k2 = tau_s, tau_s / omega_s
    u_max_motor = k1 - k2 * omega_motor
    u_min_motor = -k1 - k2 * omega_motor
    return r * u_min_motor, r * u_max_motor


@pytest.mark.parametrize("tau_s,omega_s,r", [(50.0, 5.6, 1.0), (1.5, 6.18, 1.0), (0.8, 400.0, 50.0), (3.0, 9.0, 2.5)])
def test_actuator_envelope_eq_19_22(tau_s, omega_s, r):
    act = Actuator(tau_s, omega_s, r)
    speeds = np.linspace(-1.5 * omega_s / r, 1.5 * omega_s / r, 41)
    lo, hi = act.limits(speeds)
    lo_ref, hi_ref = eq_19_22(tau_s, omega_s, r, speeds)
    np.testing.assert_allclose(lo, lo_ref, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(hi, hi_ref, rtol=1e-13, atol=1e-12)
    # Landmarks: stall torque (x r) at rest, zero upper limit at the joint's no-load speed.
    assert act.limits(0.0) == pytest.approx((-r * tau_s, r * tau_s))
    assert act.limits(omega_s / r)[1] == pytest.approx(0.0, abs=1e-12)
    assert act.limits(-omega_s / r)[0] == pytest.approx(0.0, abs=1e-12)
    # CasADi symbols work too.
    w = ca.SX.sym("w")
    f = ca.Function("f", [w], list(act.limits(w)))
    assert [float(v) for v in f(0.7)] == pytest.approx(list(eq_19_22(tau_s, omega_s, r, 0.7)))


def test_envelope_and_violation_vectorised():
    acts = [Actuator(50.0, 5.6, 1.0), Actuator(2.0, 10.0, 8.0)]
    rng = np.random.default_rng(2)
    qdot = rng.uniform(-3, 3, (25, 2))
    tau = rng.uniform(-120, 120, (25, 2))
    lo, hi = envelope(acts, qdot)
    for j, (ts, ws, r) in enumerate([(50.0, 5.6, 1.0), (2.0, 10.0, 8.0)]):
        lo_ref, hi_ref = eq_19_22(ts, ws, r, qdot[:, j])
        np.testing.assert_allclose(lo[:, j], lo_ref, atol=1e-12)
        np.testing.assert_allclose(hi[:, j], hi_ref, atol=1e-12)
    v = violation(acts, qdot, tau)
    expect = np.where(tau > hi, tau - hi, np.where(tau < lo, lo - tau, 0.0))
    np.testing.assert_allclose(v, expect, atol=1e-12)
    assert np.all(v >= 0)


def test_actuator_spec_default_gear_ratio_and_conversion():
    acts = actuators_from_spec(
        [
            {"stall_torque": 50.0, "no_load_speed": 5.6},
            ActuatorSpec(stall_torque=2.0, no_load_speed=7.0, gear_ratio=3.0),
        ]
    )
    assert acts[0].gear_ratio == 1.0
    assert acts[0].limits(1.0) == pytest.approx(eq_19_22(50.0, 5.6, 1.0, 1.0))
    assert acts[1].limits(-0.4) == pytest.approx(eq_19_22(2.0, 7.0, 3.0, -0.4))


def test_problem_uses_joint_side_envelope_with_gear_ratio():
    """A job document with gear ratios: the problem's stall torques and slopes are Eq. 21-22 at the
    joint (r * tau_s and r^2 * tau_s / omega_s)."""
    doc = json.loads((Path(__file__).resolve().parents[2] / "examples" / "seed-expression.json").read_text())
    doc["actuators"] = [
        {"stall_torque": 0.5, "no_load_speed": 300.0, "gear_ratio": 100.0},
        {"stall_torque": 50.0, "no_load_speed": 5.6},
    ]
    problem = build_problem(validate_job(doc))
    np.testing.assert_allclose(problem.stall, [100.0 * 0.5, 50.0])
    np.testing.assert_allclose(problem.slope, [100.0**2 * 0.5 / 300.0, 50.0 / 5.6])
    for act, (ts, ws, r) in zip(problem.actuators, [(0.5, 300.0, 100.0), (50.0, 5.6, 1.0)], strict=True):
        assert act.limits(0.9) == pytest.approx(eq_19_22(ts, ws, r, 0.9))
