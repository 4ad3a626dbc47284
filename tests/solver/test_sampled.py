"""The deployed (sampled-data) loop of app.solver.verify.sampled against closed forms.

* ZOH: a one-link arm in a horizontal plane is a double integrator ``J qdd = tau``; under a
  held torque sequence its motion is piecewise quadratic, written out here.
* Spectral radius: the ZOH discretisation of a PD-controlled double integrator, by hand
  (``Phi = [[1, h], [0, 1]]``, ``Gamma = [h^2 / 2J, h / J]``).
* A too-stiff gain passes in continuous time and fails as deployed.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.schemas import JobDocument
from app.solver.design.riccati import coefficients_from_P
from app.solver.gains.basis import quadratic_basis
from app.solver.gains.table import GainTable
from app.solver.problem.build import build_problem
from app.solver.robots.actuators import Actuator
from app.solver.verify.plants import independent_plant
from app.solver.verify.sampled import simulate_zoh, spectral_radii, transitions
from app.solver.verify.verification import verify_table

LENGTH, COM, MASS, INERTIA = 0.5, 0.2, 1.5, 0.03
J = INERTIA + MASS * COM**2  # kg m^2 about the joint
H = 1e-3  # 1 kHz


def one_link(gravity: float = 0.0) -> dict:
    return {
        "type": "planar",
        "links": [{"length": LENGTH, "com": COM, "mass": MASS, "inertia": INERTIA}],
        "gravity": gravity,
    }


def table_1r(time: np.ndarray, u_ff: np.ndarray, kp: float = 0.0, kv: float = 0.0, q_ref: float = 0.0) -> GainTable:
    """Error-coordinate table with ``du = -kp e - kv edot`` (R = 1, so P_v = J (kp, kv))."""
    P = np.array([[1.0, J * kp], [J * kp, J * kv]])
    basis, C = coefficients_from_P(np.tile(P, (len(time), 1, 1)))
    assert basis == quadratic_basis(2)
    return GainTable(
        dof=1,
        coordinates="error",
        sign=-1.0,
        R=np.eye(1),
        basis=basis,
        time=time,
        coefficients=C,
        u_ff=u_ff.reshape(-1, 1),
        x_ref=np.tile([q_ref, 0.0], (len(time), 1)),
        payload_kg=0.0,
        robot=one_link(),
        actuators=[{"stall_torque": 1e4, "no_load_speed": 1e4, "gear_ratio": 1.0}],
        rate_hz=1.0 / H,
    )


def piecewise_quadratic(t: np.ndarray, applied: np.ndarray, q0: float, v0: float) -> np.ndarray:
    """q(t) of ``J qdd = applied[k]`` on ``[k H, (k + 1) H)`` from (q0, v0)."""
    out = np.empty_like(t)
    # integrate tick by tick, exactly
    qs, vs = [q0], [v0]
    for a in applied / J:
        q, v = qs[-1], vs[-1]
        qs.append(q + v * H + 0.5 * a * H * H)
        vs.append(v + a * H)
    for i, ti in enumerate(t):
        k = min(int(np.floor(ti / H + 1e-9)), len(applied) - 1)
        s = ti - k * H
        out[i] = qs[k] + vs[k] * s + 0.5 * applied[k] / J * s * s
    return out


@pytest.mark.parametrize("delay", [0, 1])
def test_zoh_holds_the_torque_between_ticks(delay: int) -> None:
    time = np.linspace(0.0, 0.2, 201)
    u = 0.3 * np.sin(7.0 * time) + 0.1
    table = table_1r(time, u)
    plant = independent_plant(one_link())
    acts = [Actuator(1e4, 1e4)]
    sim = simulate_zoh(table, plant, 0.0, acts, np.array([0.1, -0.2]), 0.2, delay=delay)
    ticks = len(time) - 1
    applied = u[:ticks] if delay == 0 else np.concatenate([u[:1], u[: ticks - 1]])
    expect = piecewise_quadratic(sim.t, applied, 0.1, -0.2)
    assert sim.success and len(sim.t) == 4 * ticks + 1
    np.testing.assert_allclose(sim.x[:, 0], expect, rtol=0, atol=1e-12)
    # the torque acting over each step is the one computed at the last tick (not re-evaluated)
    np.testing.assert_allclose(sim.u[1:5, 0], applied[0], atol=1e-15)


def test_spectral_radius_of_a_sampled_double_integrator() -> None:
    kp, kv = 4.0e3, 60.0
    A = np.array([[[0.0, 1.0], [0.0, 0.0]]])
    B = np.array([[[0.0], [1.0 / J]]])
    K = np.array([[[kp, kv]]])
    F_hand = np.array([[1.0, H], [0.0, 1.0]]) - np.array([[H * H / (2 * J)], [H / J]]) @ np.array([[kp, kv]])
    np.testing.assert_allclose(transitions(A, B, K, 1 / H)[0], F_hand, rtol=1e-12, atol=1e-15)
    tr, det = np.trace(F_hand), np.linalg.det(F_hand)
    roots = np.roots([1.0, -tr, det])
    assert spectral_radii(A, B, K, 1 / H)[0] == pytest.approx(np.max(np.abs(roots)), rel=1e-12)
    # pure velocity feedback: z = 1 - kv h / J, unstable past kv h / J = 2
    for ratio in (0.5, 1.9, 2.5):
        Kv = np.array([[[0.0, ratio * J / H]]])
        r = spectral_radii(A, B, Kv, 1 / H)[0]
        assert r == pytest.approx(max(1.0, abs(1.0 - ratio)), rel=1e-9)
    # one tick of delay: the state (e, du) with transition [[Phi, Gamma], [-K, 0]]
    Phi, Gamma = np.array([[1.0, H], [0.0, 1.0]]), np.array([[H * H / (2 * J)], [H / J]])
    F3 = np.block([[Phi, Gamma], [-np.array([[kp, kv]]), np.zeros((1, 1))]])
    assert spectral_radii(A, B, K, 1 / H, delay=1)[0] == pytest.approx(np.max(np.abs(np.linalg.eigvals(F3))))
    # continuous hold: exp(lambda h) with lambda the roots of J s^2 + kv s + kp
    lam = np.roots([J, kv, kp])
    expect = np.max(np.abs(np.exp(lam * H)))
    assert spectral_radii(A, B, K, 1 / H, hold="continuous")[0] == pytest.approx(expect, rel=1e-10)


def test_too_stiff_gain_passes_continuous_and_fails_as_deployed() -> None:
    """Velocity loop pole kv / J = 3000 rad/s: stable in continuous time, but kv h / J = 3 > 2."""
    doc = {
        "robot": one_link(9.81),
        "actuators": [{"stall_torque": 1e4, "no_load_speed": 1e4}],
        "trajectory": {"type": "harmonic", "duration": 0.3, "joints": [{"amplitude": 0.0, "offset": 0.4}]},
        "tolerance": 0.02,
    }
    problem = build_problem(JobDocument.model_validate(doc))
    time = np.linspace(0.0, 0.3, 301)
    gravity = 9.81 * MASS * COM * np.cos(0.4)
    kv = 3000.0 * J
    kp = 0.2 * kv**2 / J  # overdamped: slow pole ~ kp / kv = 600 rad/s
    table = table_1r(time, np.full(len(time), gravity), kp, kv, q_ref=0.4)
    table.robot = one_link(9.81)
    gains = table.to_document()
    cont, _ = verify_table(gains, problem.reference, 0.02, x0_offset=0.01, hold="continuous")
    zoh, sim = verify_table(gains, problem.reference, 0.02, x0_offset=0.01)
    assert cont["passed"] and cont["max_tracking_error"] == pytest.approx(0.01, rel=1e-6)
    assert cont["max_spectral_radius"] < 1.0
    assert not zoh["passed"] and zoh["hold"] == "zoh"
    assert zoh["max_spectral_radius"] > 1.0
    assert zoh["max_tracking_error"] > 0.02 or not sim.success


def test_batched_matrix_exponential_matches_scipy() -> None:
    from scipy.linalg import expm

    from app.solver.verify.sampled import expm_batched

    rng = np.random.default_rng(0)
    for scale in (1e-3, 0.3, 3.0, 50.0):
        M = rng.normal(size=(20, 9, 9)) * scale
        ref = np.array([expm(m) for m in M])
        assert np.max(np.abs(expm_batched(M) - ref)) <= 1e-11 * np.max(np.abs(ref))
