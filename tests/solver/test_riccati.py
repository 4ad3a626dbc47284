"""The error-coordinate HJB (Riccati) sweep against independent oracles."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from app.solver.design.riccati import coefficients_from_P, linearisation, solve_riccati, terminal_weight
from app.solver.robots.models import PRESETS, arm_from_spec

ARM = arm_from_spec(PRESETS["seed-2r"]["robot"])
T = np.linspace(0.0, 1.0, 1001)


def _hold(q: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """A static configuration held by its gravity torque: constant A, B along the 'path'."""
    x = np.array([*q, 0.0, 0.0])
    u = np.asarray(ARM.gravity_torque(q, 0.5)).ravel()
    return np.tile(x, (2 * len(T) - 1, 1)), np.tile(u, (2 * len(T) - 1, 1))


def test_algebraic_riccati_terminal_value_is_a_fixed_point() -> None:
    x2, u2 = _hold([0.3, 0.5])
    Q, R = np.diag([44.0, 44.0, 0.4, 0.4]), np.diag([1.6e-3, 1.6e-3])
    S = terminal_weight(ARM, 0.5, x2[-1], u2[-1], Q, R)
    A, B = (np.asarray(M) for M in linearisation(ARM)(x2[-1], u2[-1], 0.5))
    assert np.allclose(S, solve_continuous_are(A, B, Q, R), rtol=1e-10)
    P = solve_riccati(ARM, 0.5, x2, u2, T, Q, R, S)
    assert np.allclose(P, S[None], rtol=1e-8, atol=1e-10)


def test_sweep_matches_an_implicit_reference_integration() -> None:
    x2, u2 = _hold([0.2, -0.4])
    Q, R = np.diag([10.0, 10.0, 0.1, 0.1]), np.diag([1e-2, 1e-2])
    S = np.diag([5.0, 5.0, 0.05, 0.05])
    P = solve_riccati(ARM, 0.5, x2, u2, T, Q, R, S)
    A, B = (np.asarray(M) for M in linearisation(ARM)(x2[0], u2[0], 0.5))
    Ri = np.linalg.inv(R)

    def rhs(_t: float, p: np.ndarray) -> np.ndarray:
        Pm = p.reshape(4, 4)
        return (-(A.T @ Pm + Pm @ A - Pm @ B @ Ri @ B.T @ Pm + Q)).ravel()

    ref = solve_ivp(rhs, (1.0, 0.0), S.ravel(), method="Radau", t_eval=T[::-1], rtol=1e-11, atol=1e-12)
    P_ref = ref.y.T[::-1].reshape(-1, 4, 4)
    assert np.max(np.abs(P - P_ref)) < 1e-6 * np.max(np.abs(P_ref))


def test_coefficients_reproduce_the_quadratic_form() -> None:
    rng = np.random.default_rng(1)
    M = rng.normal(size=(3, 4, 4))
    P = M @ np.transpose(M, (0, 2, 1))
    basis, C = coefficients_from_P(P)
    z = rng.normal(size=4)
    for k in range(3):
        v = sum(c * np.prod(z ** np.array(e)) for c, e in zip(C[k], basis, strict=True))
        assert np.isclose(v, z @ P[k] @ z, rtol=1e-12)


# ----------------------------------------------------------------------------- sampled-loop caps
def _double_integrator(D: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0 / D]])


def _lqr_poles(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    S = solve_continuous_are(A, B, Q, R)
    return np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ S))


def test_min_torque_weight_caps_both_poles_of_a_joint() -> None:
    """The smallest weight puts the joint's fastest LQR pole (scipy CARE) exactly at the cap."""
    from app.solver.design.riccati import min_torque_weight

    omega = 2 * np.pi * 1000 / 20
    for D, qp, qv in ((1e-4, 2500.0, 25.0), (0.02, 2500.0, 25.0), (3.0, 100.0, 1.0), (0.5, 1e4, 1e-3)):
        r = float(min_torque_weight(qp, qv, np.array([D]), omega)[0])
        A, B = _double_integrator(D)
        Q = np.diag([qp, qv])
        fast = np.max(np.abs(_lqr_poles(A, B, Q, np.array([[r]]))))
        assert fast <= omega * (1 + 1e-9)
        assert fast >= 0.5 * omega  # not over-conservative: at the cap up to the pole-pair geometry
        assert np.max(np.abs(_lqr_poles(A, B, Q, np.array([[0.5 * r]])))) > fast  # a lighter weight is faster


def test_cap_poles_caps_a_coupled_arm() -> None:
    """2R arm with a light, strong second joint: the coupled loop stays below the cap."""
    from app.solver.design.riccati import cap_poles, fastest_pole

    x2, u2 = _hold([0.3, 0.5])
    A, B = (np.asarray(M) for M in linearisation(ARM)(x2[0], u2[0], 0.5))
    Q, R = np.diag([1e4, 1e4, 100.0, 100.0]), np.diag([1e-8, 1e-8])
    assert fastest_pole(A, B, Q, np.diag(R)) > 1e3
    Rc = cap_poles(A[None], B[None], Q, R, 300.0)
    assert fastest_pole(A, B, Q, np.diag(Rc)) <= 300.0
    assert np.all(np.diag(Rc) >= np.diag(R))


def test_cap_poles_leaves_a_plant_pole_above_the_cap_alone() -> None:
    """Two decoupled joints; the second is light with a steep friction slope b (its open-loop pole
    b / D = 3000 rad/s sits far above the 300 rad/s cap: no torque weight can lower it). The caps
    must stop just above that pole instead of raising the weight without end (a torque weight
    matrix spread past 1e15 makes scipy's CARE refuse it: 'Matrix r is numerically singular')."""
    from app.solver.design.riccati import MAX_WEIGHT_SPREAD, cap_poles, fastest_pole

    D1, D2, b = 1.0, 0.01, 30.0  # kg m^2, kg m^2, N m s/rad
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[3, 3] = -b / D2
    B = np.zeros((4, 2))
    B[2, 0], B[3, 1] = 1.0 / D1, 1.0 / D2
    Q, R = np.diag([1e4, 1e4, 100.0, 100.0]), np.diag([1e-6, 1e-6])
    plant_pole = b / D2
    assert fastest_pole(A, B, Q, np.diag(R), np.array([-plant_pole])) > 300.0
    Rc = cap_poles(A[None], B[None], Q, R, 300.0)
    r = np.diag(Rc)
    assert r.max() / r.min() <= MAX_WEIGHT_SPREAD
    poles = np.sort(np.abs(_lqr_poles(A, B, Q, Rc)))  # scipy's CARE: a usable design, no ValueError
    assert abs(poles[-1] - plant_pole) <= 0.01 * plant_pole  # the plant's own pole, left where it is
    assert poles[-2] <= 300.0  # every pole the feedback sets is capped, the free joint's too
    assert fastest_pole(A, B, Q, np.diag(R)) > 1e3  # which the uncapped weights were not


def test_frozen_riccati_is_the_algebraic_solution_at_every_sample() -> None:
    from app.solver.design.riccati import frozen_riccati

    Q, R = np.diag([44.0, 44.0, 0.4, 0.4]), np.diag([1.6e-3, 1.6e-3])
    qs = [[0.3 + 0.01 * k, 0.5 - 0.02 * k] for k in range(6)]
    AB = [tuple(np.asarray(M) for M in linearisation(ARM)(*_hold(q)[0][:1], *_hold(q)[1][:1], 0.5)) for q in qs]
    A = np.array([a for a, _ in AB])
    B = np.array([b for _, b in AB])
    P = frozen_riccati(A, B, Q, R)
    for k in range(len(qs)):
        np.testing.assert_allclose(P[k], solve_continuous_are(A[k], B[k], Q, R), rtol=1e-8)


def _time_varying(m: int, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A(t), B(t) of a 2-joint error system at m grid points and their midpoints (2 m - 1)."""
    s = np.linspace(0.0, 1.0, 2 * m - 1)[:, None, None]
    rng = np.random.default_rng(seed)
    A0, A1 = np.zeros((4, 4)), 0.5 * rng.standard_normal((4, 4))
    A0[:2, 2:] = np.eye(2)
    B0 = np.vstack([np.zeros((2, 2)), np.array([[2.0, -0.5], [-0.5, 3.0]])])
    return A0 + np.sin(3.0 * s) * A1, B0 * (1.0 + 0.3 * s)


def _reference_sweep(A_all: np.ndarray, B_all: np.ndarray, Rinv: np.ndarray, Q: np.ndarray, S: np.ndarray,
                     t: np.ndarray) -> np.ndarray:  # fmt: skip
    """The Riccati ODE with A, B linear between the half steps, integrated by Radau (tight)."""
    th = np.linspace(t[0], t[-1], len(A_all))

    def rhs(s: float, p: np.ndarray) -> np.ndarray:
        A = np.stack([np.interp(s, th, A_all[:, i, j]) for i in range(4) for j in range(4)]).reshape(4, 4)
        B = np.stack([np.interp(s, th, B_all[:, i, j]) for i in range(4) for j in range(2)]).reshape(4, 2)
        P = p.reshape(4, 4)
        return (-(A.T @ P + P @ A - P @ B @ Rinv @ B.T @ P + Q)).ravel()

    ref = solve_ivp(rhs, (t[-1], t[0]), S.ravel(), method="Radau", t_eval=t[::-1], rtol=1e-11, atol=1e-12)
    return ref.y.T[::-1].reshape(-1, 4, 4)


def test_substepped_sweep_matches_a_reference_integration_of_time_varying_coefficients() -> None:
    from app.solver.design.riccati import _rk4_sweep

    t = np.linspace(0.0, 1.0, 201)
    A_all, B_all = _time_varying(len(t))
    Q, Rinv, S = np.diag([10.0, 10.0, 0.1, 0.1]), np.linalg.inv(np.diag([0.5, 0.2])), np.eye(4)
    P_ref = _reference_sweep(A_all, B_all, Rinv, Q, S, t)
    # RK4's error falls ~4^4 with 4 substeps (h lambda ~ 0.1 here)
    for sub, rtol in ((1, 3e-5), (4, 1e-6)):
        P = _rk4_sweep(A_all, B_all, Rinv, Q, S, t, sub)
        assert np.max(np.abs(P - P_ref)) < rtol * np.max(np.abs(P_ref)), sub
        assert np.array_equal(P, np.transpose(P, (0, 2, 1)))


def test_sweep_that_blows_up_reports_none() -> None:
    from app.solver.design.riccati import _rk4_sweep

    t = np.linspace(0.0, 1.0, 51)
    A_all, B_all = _time_varying(len(t))
    # an unstable plant with almost no control authority and a huge terminal weight: P grows past 1e12
    P = _rk4_sweep(40.0 * np.abs(A_all), 1e-9 * B_all, np.eye(2), np.eye(4), 1e6 * np.eye(4), t, 1)
    assert P is None


def test_the_compiled_linearisation_is_the_model_s_and_matches_pinocchio(tmp_path, monkeypatch) -> None:
    """The feedback design's (A, B) on a 6-joint arm, compiled to C through the function cache,
    against pinocchio's analytic ABA derivatives of the same URDF (another library; no friction,
    so ``d qddot / d x`` and ``D^-1`` are the whole of A and B), and equal to the SX function's."""
    import json
    from pathlib import Path

    import pinocchio as pin

    from app.solver.design import riccati
    from app.solver.nlp.compiled import CACHE_ENV, WAIT_ENV
    from app.solver.problem.build import build_problem, validate_job

    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    monkeypatch.setenv(WAIT_ENV, "1")
    doc = json.loads((Path(__file__).resolve().parents[2] / "examples" / "ur5.json").read_text())
    arm = build_problem(validate_job(doc)).arm
    F = linearisation(arm)
    assert F.is_a("External") and linearisation(arm) is F  # compiled, and built once per arm
    riccati._LINEARISATIONS.clear()
    monkeypatch.setenv(CACHE_ENV, "off")
    sx = linearisation(arm)
    assert not sx.is_a("External")
    model = pin.buildModelFromXML(doc["robot"]["urdf"])
    data = model.createData()
    rng = np.random.default_rng(4)
    for _ in range(5):
        x, u = rng.uniform(-1.5, 1.5, 12), rng.uniform(-20, 20, 6)
        A, B = (np.asarray(v) for v in F(x, u, 0.0))
        A_sx, B_sx = (np.asarray(v) for v in sx(x, u, 0.0))
        np.testing.assert_allclose(A, A_sx, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(B, B_sx, rtol=1e-12, atol=1e-12)
        pin.computeABADerivatives(model, data, x[:6], x[6:], u)
        scale = float(np.abs(data.ddq_dq).max())
        np.testing.assert_allclose(A[6:, :6], data.ddq_dq, atol=1e-8 * scale)
        np.testing.assert_allclose(A[6:, 6:], data.ddq_dv, atol=1e-8 * scale)
        np.testing.assert_allclose(B[6:], data.Minv, rtol=1e-8, atol=1e-10)
        np.testing.assert_array_equal(A[:6], np.hstack([np.zeros((6, 6)), np.eye(6)]))
