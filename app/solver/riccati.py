"""HJB in tracking-error coordinates: the Galerkin coefficients from a Riccati equation.

With the quadratic basis in the error ``e = x - x_ref(t)`` the value function is
``V(e, t) = sum_j c_j(t) phi_j(e) = e' P(t) e``. Projecting the HJB (Eq. 8) of the error system
linearised along the designed motion, ``de/dt = A(t) e + B(t) du`` with ``B = g(x_ref) = (0; D^-1)``
and running cost ``e' Q e + du' R du``, onto that basis gives exactly the Riccati equation

    -dP/dt = A' P + P A - P B R^-1 B' P + Q,    P(t_f) = S_f,

and the minimising control ``du = -1/2 R^-1 B' dV/de = -R^-1 B' P e``, i.e. the law of the gain
table with ``sign = -1``. The coefficients follow from P: ``c(e_i^2) = P_ii``,
``c(e_i e_k) = 2 P_ik``.

Weights are normalised so one default works across robots: position error by the tolerance
``eps`` (rad), velocity error by ``eps / 1 s``, feedback torque by the joint stall torque.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from app.schemas import FeedbackWeights
from app.solver.basis import quadratic_basis
from app.solver.robots import PlanarArm


def feedback_weights(
    w: FeedbackWeights,
    tolerance: float,
    stall: np.ndarray,
    inertia: np.ndarray | None = None,
    max_bandwidth: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the error-coordinate design, diagonal matrices in SI units.

    With ``inertia`` (the diagonal of D, kg m^2) and ``max_bandwidth`` (rad/s), each joint's
    torque weight is raised so that its position loop, ``omega ~ sqrt(K_p / D_jj)`` with
    ``K_p ~ sqrt(Q_p / R_j)``, stays below the bandwidth a sampled controller can realise (a
    light wrist on a strong motor would otherwise get a loop far faster than the controller rate,
    and a stiff Riccati equation).
    """
    n = len(stall)
    qp = w.position / tolerance**2
    q = np.concatenate([np.full(n, qp), np.full(n, w.velocity / tolerance**2)])
    r = w.torque / stall**2
    if inertia is not None and max_bandwidth:
        r = np.maximum(r, qp / (max_bandwidth**2 * np.maximum(inertia, 1e-12)) ** 2)
    return np.diag(q), np.diag(r)


def linearisation(arm: PlanarArm) -> ca.Function:
    """(x, u, m_p) -> (A, B) of xdot = (qdot, D^-1 (u - C - G))."""
    n = arm.dof
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n)
    m = ca.SX.sym("m")
    f = ca.vertcat(x[n:], arm.forward_dynamics(x[:n], x[n:], u, m))
    return ca.Function("AB", [x, u, m], [ca.jacobian(f, x), ca.jacobian(f, u)])


def terminal_weight(
    arm: PlanarArm, payload: float, x_f: np.ndarray, u_f: np.ndarray, Q: np.ndarray, R: np.ndarray
) -> np.ndarray:
    """Terminal value ``S_f``: the algebraic Riccati solution of the error system linearised at
    the final state, i.e. the value of continuing to regulate after ``t_f``. It keeps the gains
    from collapsing at the end (``S_f = 0``) and from the stiff transient a large ad-hoc
    ``S_f`` causes."""
    A, B = linearisation(arm)(x_f, u_f, payload)
    try:
        S = solve_continuous_are(np.asarray(A), np.asarray(B), Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return np.zeros_like(Q)
    return 0.5 * (S + S.T)


def solve_riccati(
    arm: PlanarArm,
    payload: float,
    x_ref: np.ndarray,
    u_ff: np.ndarray,
    t: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    S_f: np.ndarray,
) -> np.ndarray:
    """P(t) on the uniform grid ``t`` (ascending), shape (len(t), 2n, 2n), integrated backward
    from ``P(t_f) = S_f`` by classical RK4 on that grid.

    ``x_ref``/``u_ff`` are given on the grid and at its midpoints (shape (2 len(t) - 1, .)), so
    A(t) and B(t) are evaluated in one vectorised call. The grid is the controller's (1 ms by
    default), far finer than the closed-loop time constants, so RK4's error (~(h lambda)^4) is
    negligible next to the collocation error.
    """
    n = arm.dof
    dim = 2 * n
    m = len(t)
    AB = linearisation(arm).map(2 * m - 1)
    A_all, B_all = AB(x_ref.T, u_ff.T, payload)
    A_all = np.asarray(A_all).reshape(dim, 2 * m - 1, dim).transpose(1, 0, 2)  # (k, row, col)
    B_all = np.asarray(B_all).reshape(dim, 2 * m - 1, n).transpose(1, 0, 2)
    Rinv = np.linalg.inv(R)
    for substeps in (1, 4, 16):
        P = _rk4_sweep(A_all, B_all, Rinv, Q, S_f, t, substeps)
        if P is not None:
            return P
    return _implicit_sweep(A_all, B_all, Rinv, Q, S_f, t)


def _implicit_sweep(
    A_all: np.ndarray, B_all: np.ndarray, Rinv: np.ndarray, Q: np.ndarray, S_f: np.ndarray, t: np.ndarray
) -> np.ndarray:
    """Last resort for a very stiff sweep (e.g. a huge terminal weight): LSODA (switches to BDF)."""
    m, dim = len(t), Q.shape[0]
    th = np.linspace(t[0], t[-1], 2 * m - 1)

    def rhs(s: float, p: np.ndarray) -> np.ndarray:
        # A, B linear in time between the half-steps: a continuous right-hand side lets the
        # implicit method take long steps (piecewise-constant coefficients would not)
        x = min(max((s - th[0]) / (th[1] - th[0]), 0.0), 2 * m - 2.0)
        k = min(int(x), 2 * m - 3)
        w = x - k
        A = (1 - w) * A_all[k] + w * A_all[k + 1]
        B = (1 - w) * B_all[k] + w * B_all[k + 1]
        P = p.reshape(dim, dim)
        PB = P @ B
        return (-(A.T @ P + P @ A - PB @ Rinv @ PB.T + Q)).ravel()

    sol = solve_ivp(rhs, (t[-1], t[0]), S_f.ravel(), method="LSODA", t_eval=t[::-1], rtol=1e-6, atol=1e-9)
    if not sol.success or sol.y.shape[1] != m:
        raise RuntimeError(f"Riccati sweep failed: {sol.message}")
    P_all = sol.y.T[::-1].reshape(m, dim, dim)
    return 0.5 * (P_all + np.transpose(P_all, (0, 2, 1)))


def _rk4_sweep(
    A_all: np.ndarray, B_all: np.ndarray, Rinv: np.ndarray, Q: np.ndarray, S_f: np.ndarray, t: np.ndarray, sub: int
) -> np.ndarray | None:
    """Backward RK4 with ``sub`` steps per grid interval; A and B at grid points and midpoints,
    linearly interpolated in between (exact for sub = 1). ``None`` if it goes unstable (stiff
    Riccati from very high gains), so the caller can refine."""
    m, dim = len(t), Q.shape[0]

    def AB(k: float) -> tuple[np.ndarray, np.ndarray]:  # k: fractional half-step index
        k0 = min(int(np.floor(k)), 2 * m - 3)
        w = k - k0
        if w <= 1e-12:
            return A_all[k0], B_all[k0]
        return (1 - w) * A_all[k0] + w * A_all[k0 + 1], (1 - w) * B_all[k0] + w * B_all[k0 + 1]

    def f(P: np.ndarray, k: float) -> np.ndarray:
        A, B = AB(k)
        PB = P @ B
        return -(A.T @ P + P @ A - PB @ Rinv @ PB.T + Q)

    out = np.empty((m, dim, dim))
    P = S_f.astype(float).copy()
    out[-1] = P
    with np.errstate(over="ignore", invalid="ignore"):
        for i in range(m - 1, 0, -1):
            h = (t[i - 1] - t[i]) / sub  # negative: backward in time
            for j in range(sub):
                k_hi = 2 * i - 2 * j / sub  # half-step index at the start of this substep
                k_mid, k_lo = k_hi - 1 / sub, k_hi - 2 / sub
                k1 = f(P, k_hi)
                k2 = f(P + 0.5 * h * k1, k_mid)
                k3 = f(P + 0.5 * h * k2, k_mid)
                k4 = f(P + h * k3, k_lo)
                P = P + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
                P = 0.5 * (P + P.T)
            if not np.all(np.isfinite(P)) or np.abs(P).max() > 1e12:
                return None
            out[i - 1] = P
    return out


def coefficients_from_P(P: np.ndarray) -> tuple[list[tuple[int, ...]], np.ndarray]:
    """Galerkin coefficients of V = e' P e on the quadratic basis, shape (T, n_basis)."""
    dim = P.shape[1]
    basis = quadratic_basis(dim)
    C = np.zeros((P.shape[0], len(basis)))
    for j, e in enumerate(basis):
        nz = [k for k, p in enumerate(e) if p]
        if len(nz) == 1:
            C[:, j] = P[:, nz[0], nz[0]]
        else:
            C[:, j] = 2.0 * P[:, nz[0], nz[1]]
    return basis, C
