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

from collections import OrderedDict

import casadi as ca
import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from app.schemas import FeedbackWeights
from app.solver.gains.basis import quadratic_basis
from app.solver.nlp.compiled import compiled
from app.solver.robots.arms import PlanarArm

MAX_WEIGHT_SPREAD = 1e12  # largest / smallest torque weight cap_poles may reach (scipy's CARE refuses ~4e15)


def feedback_weights(
    w: FeedbackWeights,
    tolerance: float,
    stall: np.ndarray,
    inertia: np.ndarray | None = None,
    max_bandwidth: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the error-coordinate design, diagonal matrices in SI units.

    With ``inertia`` (the smallest diagonal of D along the motion, kg m^2) and ``max_bandwidth``
    (rad/s), each joint's torque weight is raised so that BOTH poles of its loop stay below the
    bandwidth a sampled controller can realise. Per joint, the design is that of the double
    integrator ``D_jj e'' = du`` with cost ``q_p e^2 + q_v e'^2 + r du^2``, whose LQR gains are
    ``K_p = sqrt(q_p / r)``, ``K_v = sqrt(q_v / r + 2 D_jj K_p)`` and poles the roots of
    ``D_jj s^2 + K_v s + K_p``; both have magnitude <= omega when ``K_v / D_jj <= omega`` (the
    fast, velocity-loop pole) and ``sqrt(K_p / D_jj) <= omega`` (the position loop). With
    ``sigma = r^-1/2`` these read ``sigma <= omega^2 D / sqrt(q_p)`` and
    ``q_v sigma^2 + 2 D sqrt(q_p) sigma <= omega^2 D^2``. A light wrist on a strong motor would
    otherwise get a loop far faster than the controller rate: unstable once sampled.
    """
    n = len(stall)
    qp = w.position / tolerance**2
    qv = w.velocity / tolerance**2
    q = np.concatenate([np.full(n, qp), np.full(n, qv)])
    r = w.torque / stall**2
    if inertia is not None and max_bandwidth:
        r = np.maximum(r, min_torque_weight(qp, qv, np.asarray(inertia, dtype=float), max_bandwidth))
    return np.diag(q), np.diag(r)


def min_torque_weight(qp: float, qv: float, inertia: np.ndarray, omega: float) -> np.ndarray:
    """Smallest torque weight per joint (1/(N m)^2) keeping both loop poles below ``omega``
    (rad/s); see :func:`feedback_weights`."""
    D = np.maximum(inertia, 1e-12)
    sigma_position = omega**2 * D / np.sqrt(qp)
    sigma_velocity = D * (np.sqrt(qp + qv * omega**2) - np.sqrt(qp)) / qv
    return 1.0 / np.minimum(sigma_position, sigma_velocity) ** 2


def fastest_pole(A: np.ndarray, B: np.ndarray, Q: np.ndarray, r: np.ndarray, fixed: np.ndarray | None = None) -> float:
    """Largest pole magnitude (rad/s) of the frozen LQR loop ``A - B R^-1 B' S`` (S: the CARE),
    leaving out the loop's poles within 1 % of one of the plant poles ``fixed`` (see
    :func:`cap_poles`); 0 when none is left."""
    R = np.diag(r)
    try:
        S = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        return float("inf")
    poles = np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ S))
    if fixed is not None and len(fixed):
        near = np.abs(poles[:, None] - fixed[None, :]) <= 0.01 * np.abs(fixed[None, :])
        poles = poles[~near.any(axis=1)]
    return float(np.max(np.abs(poles))) if len(poles) else 0.0


def cap_poles(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, omega: float, iterations: int = 40
) -> np.ndarray:
    """Torque weights (diagonal R) raised until every frozen LQR loop at the samples ``A`` (S, 2n,
    2n), ``B`` (S, 2n, n) has all its poles below ``omega`` (rad/s).

    The per-joint rule of :func:`feedback_weights` ignores the coupling through ``D^-1`` (a light
    wrist behind heavy joints can put a coupled pole far above every joint's own), so each
    iteration takes the worst sample, measures how much doubling each joint's weight lowers its
    fastest pole, and raises the weights of the joints that matter most (x4).

    A pole of the plant itself above ``omega`` (the fast, well-damped mode a steep Coulomb
    friction smoothing ``fc / w`` gives a light joint) stays however cheap the feedback is made:
    the loop's poles near such a plant pole are not counted, and the weights never spread beyond
    ``MAX_WEIGHT_SPREAD`` (the CARE needs a well-conditioned R). Without plant poles above
    ``omega`` the caps are exactly the per-pole rule above."""
    r = np.diag(R).astype(float).copy()
    fixed = []
    for a in A:
        mu = np.linalg.eigvals(a)
        fixed.append(mu[np.abs(mu) > omega])
    for _ in range(iterations):
        fast = [fastest_pole(a, b, Q, r, f) for a, b, f in zip(A, B, fixed, strict=True)]
        k = int(np.argmax(fast))
        if fast[k] <= omega or r.max() / r.min() >= MAX_WEIGHT_SPREAD:
            break
        gain = np.empty(len(r))
        for j in range(len(r)):
            trial = r.copy()
            trial[j] *= 2.0
            gain[j] = fast[k] - fastest_pole(A[k], B[k], Q, trial, fixed[k])
        if gain.max() <= 0:
            break
        r[gain >= 0.5 * gain.max()] *= 4.0
        r = np.minimum(r, r.min() * MAX_WEIGHT_SPREAD)
    return np.diag(r)


def frozen_riccati(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P (T, 2n, 2n): the algebraic Riccati solution of the error dynamics frozen at every sample.

    It is the value function of the stationary HJB of each frozen linearisation, so every frozen
    loop ``A_k - B_k R^-1 B_k' P_k`` is stable (the finite-horizon sweep's need not be, sample by
    sample); the law keeps the table's structure ``du = -R^-1 D^-1 (P e)_velocity``. Sample by
    sample along the motion: Newton-Kleinman steps (one Lyapunov solve each) from the previous
    sample's solution, a full Schur solve where they do not converge."""
    T = len(A)
    Rinv = np.linalg.inv(R)
    out = np.empty((T,) + Q.shape)
    P = solve_continuous_are(A[0], B[0], Q, R)
    for k in range(T):
        P = _kleinman(A[k], B[k], Q, R, Rinv, P) if k else P
        out[k] = 0.5 * (P + P.T)
    return out


def _kleinman(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, Rinv: np.ndarray, P0: np.ndarray, steps: int = 6
) -> np.ndarray:
    P = P0
    scale = max(float(np.max(np.abs(P0))), 1e-300)
    for _ in range(steps):
        K = Rinv @ B.T @ P
        Acl = A - B @ K
        if np.max(np.linalg.eigvals(Acl).real) >= 0:
            break
        P_new = solve_continuous_lyapunov(Acl.T, -(Q + K.T @ R @ K))
        if np.max(np.abs(P_new - P)) <= 1e-10 * scale:
            return P_new
        P = P_new
    return solve_continuous_are(A, B, Q, R)


def linearisation(arm: PlanarArm) -> ca.Function:
    """(x, u, m_p) -> (A, B) of xdot = (qdot, D^-1 (u - C - G)), compiled to C when the function
    cache has it (:func:`~app.solver.nlp.compiled.compiled`: the Riccati sweep maps it over every
    tick and half tick, ~16 000 SX instructions per point on a 6-joint arm). One per arm object,
    for the few arms of the last jobs."""
    hit = _LINEARISATIONS.get(id(arm))
    if hit is not None and hit[0] is arm:
        _LINEARISATIONS.move_to_end(id(arm))
        return hit[1]
    n = arm.dof
    x = ca.SX.sym("x", 2 * n)
    u = ca.SX.sym("u", n)
    m = ca.SX.sym("m")
    f = ca.vertcat(x[n:], arm.forward_dynamics(x[:n], x[n:], u, m))
    F = compiled(ca.Function("AB", [x, u, m], [ca.jacobian(f, x), ca.jacobian(f, u)]))
    _LINEARISATIONS[id(arm)] = (arm, F)  # the arm held with it: its id is not reused meanwhile
    while len(_LINEARISATIONS) > 4:
        _LINEARISATIONS.popitem(last=False)
    return F


_LINEARISATIONS: OrderedDict[int, tuple[PlanarArm, ca.Function]] = OrderedDict()


def linearised_model(arm: PlanarArm, payload: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the NLP model's ``xdot = (qdot, D^-1 (u - C - G))`` at every row of ``x`` (T, 2n)
    and ``u`` (T, n): A (T, 2n, 2n), B (T, 2n, n), exact derivatives in one mapped call (the
    feedback design's linearisation; the verification linearises its independent plant)."""
    T, dim = x.shape
    n = dim // 2
    A, B = linearisation(arm).map(T)(x.T, u.T, payload)
    A = np.asarray(A).reshape(dim, T, dim).transpose(1, 0, 2)
    B = np.asarray(B).reshape(dim, T, n).transpose(1, 0, 2)
    return A, B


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
    from scipy.integrate import solve_ivp  # here: importing it is ~0.3 s of every process start-up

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
        if sub == 1:  # a grid point or a midpoint: no interpolation (also at t_f, where w = 1 is exact)
            return A_all[int(k)], B_all[int(k)]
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
            if not np.abs(P).max() <= 1e12:  # also inf and NaN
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
