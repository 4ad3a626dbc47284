"""The gain table run as deployed: a sampled-data controller with the torque held between ticks.

Rule (the gateway's device model applies the same one):

* ticks ``t_k = k / rate_hz``, k = 0, 1, ... while ``t_k < duration``;
* at tick k the controller reads the state ``x(t_k)`` and computes ONE torque
  ``u_k = GainTable.torque(t_k, x(t_k))``, with ``g(x)`` from the table's own robot and payload
  (what the controller knows);
* ``delay = 0``: ``u_k`` is applied on ``[t_k, t_{k+1})``; ``delay = 1``: on
  ``[t_{k+1}, t_{k+2})``, and on ``[t_0, t_1)`` the arm gets ``u_0`` (the controller primed
  with the initial state, as if it had been reading it at rest before the start);
* between ticks the torque is held (zero-order hold) and the plant (an independent model,
  :mod:`plants`) is integrated by classical RK4 with ``substeps`` equal steps per tick;
* the tracking error is measured at every RK4 step point, and the envelope of the held torque
  at the speed of every step point during its hold (both the torque ending and the torque
  starting at a tick are checked against the speed at that tick).

With the torque held, the plant between ticks is the open-loop arm under a constant torque:
smooth and not stiff whatever the feedback gains are, so a fixed-step RK4 is accurate (the
error against a 4x finer step is reported by the tests) and fast.

``hold = "continuous"`` (a diagnostic) re-evaluates the law at every instant (scipy solve_ivp,
as the verification did before). Units: s, rad, rad/s, N m.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from app.solver.gains.table import GainTable
from app.solver.robots.actuators import Actuator, envelope, violation
from app.solver.verify.plants import Plant, forward_dynamics_many, independent_plant, mass_matrices, solve_mass

DIVERGED_STATE = 1e3  # rad or rad/s
SUBSTEPS = 4  # RK4 steps per tick


@dataclass
class Simulation:
    """A closed-loop run: ``t`` (T,) s, ``x`` (T, 2n), ``u`` (T, n) the torque acting at each
    point (for ZOH: the torque held over the step ending there), envelope ``u_min``/``u_max`` at
    the point's speed, and ``violation`` (T, n) N m, the worst envelope exit at each point."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    success: bool
    message: str
    violation: np.ndarray | None = None


def controller_law(table: GainTable) -> Callable[[float, np.ndarray], np.ndarray]:
    """``(t, x) -> u`` (N m): the table's law with ``g(x)`` from the table's robot at its design
    payload, ``D(q)`` evaluated by the independent model of that robot (equal to the NLP model's
    to rounding, see tests/solver/test_plants.py)."""
    model = independent_plant(table.robot)
    m = table.payload_kg

    def d_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return solve_mass(model, q, m, v)

    return lambda t, x: table.torque(t, x, d_inv)


def _guide(table: GainTable) -> np.ndarray | None:
    """What the run is checked against for early stop: the desired path, else the design motion."""
    n = table.dof
    if table.tracking == "path" and table.q_d is not None:
        return table.q_d
    if np.any(table.x_ref):
        return table.x_ref[:, :n]
    return None


def _divergence_check(table: GainTable, guide: np.ndarray | None) -> Callable[[float, np.ndarray], bool]:
    """``(t, x) -> bool``: the run has diverged (a state beyond :data:`DIVERGED_STATE`, or NaN) or
    left the guide (the angles more than ``max(10 tolerance, 1)`` rad from it at the nearest
    table sample). Checked at every tick, so its constants are fixed here once."""
    n = table.dof
    far = max(10.0 * (table.tolerance or 0.1), 1.0)
    t0, rate, last = float(table.time[0]), float(table.rate_hz), len(table.time) - 1

    def too_far(t: float, x: np.ndarray) -> bool:
        # ndarray methods: np.max's dispatch is a third of this check
        if not float(abs(x).max()) <= DIVERGED_STATE:  # also NaN
            return True
        if guide is None:
            return False
        k = min(max(int(round((t - t0) * rate)), 0), last)
        return float(abs(x[:n] - guide[k]).max()) > far

    return too_far


def rk4_hold(plant: Plant, payload: float, x: np.ndarray, u: np.ndarray, h: float, steps: int) -> np.ndarray:
    """States after each of ``steps`` RK4 steps of size ``h`` (s) with the torque ``u`` (N m) held,
    (steps, 2n). The gateway's device model integrates its hold with this too. A plant with its
    own ``rk4_hold`` (the closed-form 2R arm: the same scheme on floats) integrates itself."""
    own = getattr(plant, "rk4_hold", None)
    if own is not None:
        return own(payload, x, u, h, steps)
    n = plant.dof
    fd = plant.forward_dynamics

    def f(s: np.ndarray) -> np.ndarray:
        return np.concatenate([s[n:], fd(s[:n], s[n:], u, payload)])

    out = np.empty((steps, 2 * n))
    for i in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[i] = x
    return out


def simulate_zoh(
    table: GainTable,
    plant: Plant,
    plant_payload: float,
    actuators: list[Actuator],
    x0: np.ndarray,
    duration: float,
    *,
    rate_hz: float | None = None,
    delay: int = 0,
    substeps: int = SUBSTEPS,
    law: Callable[[float, np.ndarray], np.ndarray] | None = None,
) -> Simulation:
    """Run the table as deployed (see the module docstring) from ``x0`` for ``duration`` s.
    ``law`` ``(t_k, x) -> u`` (N m) replaces the table's own (:func:`controller_law`), e.g. the
    exported C library's (tests/export); the delay is still applied here."""
    rate = float(rate_hz or table.rate_hz)
    law = law or controller_law(table)
    too_far = _divergence_check(table, _guide(table))
    n = plant.dof
    ticks = int(np.ceil(duration * rate - 1e-9))
    total = ticks * substeps + 1
    tick = np.arange(ticks + 1) / rate
    tick[-1] = min(tick[-1], duration)  # the last tick's hold ends at the duration
    steps = np.arange(1, substeps + 1)
    t = np.empty(total)
    t[0] = 0.0
    t[1:] = (tick[:-1, None] + (tick[1:] - tick[:-1])[:, None] * steps[None, :] / substeps).ravel()
    X = np.empty((total, 2 * n))
    U_end = np.empty((total, n))  # torque held over the step ending at each point
    U_start = np.empty((total, n))  # torque held over the step starting at each point
    X[0] = x0
    x = np.asarray(x0, dtype=float).copy()
    pending = None
    ok, message, last = True, "", 0
    for k in range(ticks):
        tk, t_next = float(tick[k]), float(tick[k + 1])
        computed = law(tk, x)
        if delay == 0:
            u = computed
        else:
            u = computed if pending is None else pending
            pending = computed
        i0 = k * substeps
        X[i0 + 1 : i0 + substeps + 1] = rk4_hold(plant, plant_payload, x, u, (t_next - tk) / substeps, substeps)
        U_start[i0 : i0 + substeps] = u
        U_end[i0 + 1 : i0 + substeps + 1] = u
        x = X[i0 + substeps].copy()
        last = i0 + substeps
        if too_far(t_next, x):
            ok, message = False, f"the closed loop diverged at t = {t_next:.4g} s"
            break
    U_end[0] = U_start[0]
    U_start[last] = U_end[last]
    t, X, U_end, U_start = t[: last + 1], X[: last + 1], U_end[: last + 1], U_start[: last + 1]
    lo, hi = (np.asarray(v) for v in envelope(actuators, X[:, n:]))
    viol = np.maximum(violation(actuators, X[:, n:], U_end), violation(actuators, X[:, n:], U_start))
    return Simulation(t, X, U_end, lo, hi, ok, message or "ok", viol)


MAX_EVALUATIONS = 400_000


class _Diverged(Exception):
    pass


def simulate_continuous(
    table: GainTable,
    plant: Plant,
    plant_payload: float,
    actuators: list[Actuator],
    x0: np.ndarray,
    duration: float,
    t_out: np.ndarray,
    rtol: float = 1e-8,
) -> Simulation:
    """Diagnostic: the law re-evaluated at every instant (solve_ivp RK45), figures at ``t_out``."""
    from scipy.integrate import solve_ivp  # here: importing it is ~0.3 s of every process start-up

    n = plant.dof
    law = controller_law(table)
    too_far = _divergence_check(table, _guide(table))
    count = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        count[0] += 1
        if count[0] > MAX_EVALUATIONS:
            raise _Diverged(f"more than {MAX_EVALUATIONS} evaluations (stiff or diverging) at t = {t:.4g} s")
        return np.concatenate([x[n:], plant.forward_dynamics(x[:n], x[n:], law(t, x), plant_payload)])

    def stop(t: float, x: np.ndarray) -> float:
        return -1.0 if too_far(t, x) else 1.0

    stop.terminal = True  # type: ignore[attr-defined]
    try:
        sol = solve_ivp(rhs, (0.0, duration), x0, method="RK45", t_eval=t_out, rtol=rtol, atol=rtol * 1e-2, events=stop)
        x = sol.y.T
        ok, message = bool(sol.success) and sol.status == 0, str(sol.message)
        if sol.status == 1:
            message = f"the closed loop diverged at t = {sol.t_events[0][0]:.4g} s"
    except _Diverged as exc:
        x, ok, message = np.zeros((0, 2 * n)), False, str(exc)
    t_used = t_out[: x.shape[0]]
    u = np.array([law(ti, xi) for ti, xi in zip(t_used, x, strict=True)]).reshape(-1, n)
    lo, hi = envelope(actuators, x[:, n:])
    viol = violation(actuators, x[:, n:], u)
    return Simulation(t_used, x, u, lo, hi, ok and len(t_used) == len(t_out), message, viol)


# ---------------------------------------------------------------------------- sampled error dynamics
def linearised_plant(plant: Plant, payload: float, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of ``xdot = (qdot, qddot(q, qdot, u))`` at each row of ``x`` (T, 2n) and ``u``
    (T, n), B (T, 2n, n) ``= (0; D(q)^-1)``. A (T, 2n, 2n): the plant's own analytic derivatives
    where it has them (``dynamics_jacobians_many``: pinocchio's ABA derivatives), else central
    differences of its forward dynamics (step ``1e-6 max(1, |x_j|)``), every perturbed state of
    every sample through the plant in one call (:func:`plants.forward_dynamics_many`)."""
    T, dim = x.shape
    n = dim // 2
    A = np.zeros((T, dim, dim))
    B = np.zeros((T, dim, n))
    A[:, :n, n:] = np.eye(n)
    analytic = getattr(plant, "dynamics_jacobians_many", None)
    if analytic is not None:
        A[:, n:], B[:, n:] = analytic(x, u, payload)
        return A, B
    step = 1e-6 * np.maximum(1.0, np.abs(x))
    shifted = np.repeat(x[None], 2 * dim, axis=0)  # (2 dim, T, dim): +step_j, then -step_j, per j
    for j in range(dim):
        shifted[2 * j, :, j] += step[:, j]
        shifted[2 * j + 1, :, j] -= step[:, j]
    flat = shifted.reshape(-1, dim)
    acc = forward_dynamics_many(plant, flat[:, :n], flat[:, n:], np.tile(u, (2 * dim, 1)), payload)
    acc = acc.reshape(2 * dim, T, n)
    for j in range(dim):
        A[:, n:, j] = (acc[2 * j] - acc[2 * j + 1]) / (2 * step[:, j : j + 1])
    B[:, n:] = np.linalg.inv(mass_matrices(plant, x[:, :n], payload))
    return A, B


def table_gains(table: GainTable, x: np.ndarray) -> np.ndarray:
    """K (T, n, 2n) with ``du = -K dx``: the derivative of the table's torque at ``(t_k, x_k)``.

    Error-coordinate quadratic tables (``u = u_ff + s R^-1 D(q)^-1 (P z)_velocity``): exactly
    ``-s R^-1 D(q_ref)^-1 P[n:, :]`` at ``z = 0``; other tables by central differences."""
    n = table.dof
    if table.coordinates == "error" and table.value_matrix(0) is not None:
        D = mass_matrices(independent_plant(table.robot), x[:, :n], table.payload_kg)
        P = np.stack([table.value_matrix(k)[n:] for k in range(len(table.time))])
        return -table.sign * (table.R_inverse @ np.linalg.solve(D, P))
    law = controller_law(table)
    K = np.zeros((len(table.time), n, 2 * n))
    for k, tk in enumerate(table.time):
        for j in range(2 * n):
            d = 1e-6 * max(1.0, abs(x[k, j]))
            up, dn = x[k].copy(), x[k].copy()
            up[j] += d
            dn[j] -= d
            K[k, :, j] = -(law(tk, up) - law(tk, dn)) / (2 * d)
    return K


def expm_batched(M: np.ndarray, order: int = 16) -> np.ndarray:
    """Matrix exponentials of a stack (T, d, d): scaling and squaring with a Taylor polynomial.

    All samples in one vectorised pass (scipy's expm loops over the stack, ~ms per matrix under
    load). After scaling every matrix to 1-norm <= 1/2, the truncation error of the order-16
    Taylor sum is below 0.5^17 / 17! ~ 1e-20, far below rounding."""
    norm = np.max(np.sum(np.abs(M), axis=-2), axis=-1)
    squarings = int(max(0, np.ceil(np.log2(max(float(np.max(norm)), 1e-300) / 0.5))))
    A = M / 2.0**squarings
    eye = np.broadcast_to(np.eye(M.shape[-1]), M.shape)
    term, total = eye.copy(), eye.copy()
    for k in range(1, order + 1):
        term = term @ A / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


def transitions(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, rate_hz: float, hold: str = "zoh", delay: int = 0
) -> np.ndarray:
    """One-tick transition matrices (T, d, d) of the error dynamics ``de = A e + B du``,
    ``du = -K e``, frozen at each sample.

    ``zoh``: ``Phi = e^(A h)``, ``Gamma = int_0^h e^(A s) ds B`` (from one matrix exponential of
    ``[[A, B], [0, 0]] h``) and the transition ``Phi - Gamma K`` (d = 2n); with ``delay = 1`` the
    state is ``(e_k, du applied on [t_k, t_k+1))`` and the transition ``[[Phi, Gamma], [-K, 0]]``
    (d = 3n); ``continuous``: ``e^((A - B K) h)``."""
    h = 1.0 / rate_hz
    T, dim, n = B.shape
    if hold == "continuous":
        return expm_batched((A - B @ K) * h)
    M = np.zeros((T, dim + n, dim + n))
    M[:, :dim, :dim] = A * h
    M[:, :dim, dim:] = B * h
    E = expm_batched(M)
    Phi, Gamma = E[:, :dim, :dim], E[:, :dim, dim:]
    if delay == 0:
        return Phi - Gamma @ K
    F = np.zeros((T, dim + n, dim + n))
    F[:, :dim, :dim], F[:, :dim, dim:], F[:, dim:, :dim] = Phi, Gamma, -K
    return F


def spectral_radii(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, rate_hz: float, hold: str = "zoh", delay: int = 0
) -> np.ndarray:
    """Spectral radius (T,) of :func:`transitions`. Below 1: the sampled loop contracts the error."""
    return np.max(np.abs(np.linalg.eigvals(transitions(A, B, K, rate_hz, hold, delay))), axis=1)


def table_spectral_radii(
    table: GainTable,
    plant: Plant,
    payload: float,
    *,
    rate_hz: float | None = None,
    hold: str = "zoh",
    delay: int = 0,
    x_lin: np.ndarray | None = None,
) -> np.ndarray:
    """Spectral radius per table sample of the table's loop on ``plant``, linearised along the
    table's ``x_ref`` with ``u_ff`` (or along ``x_lin`` when given, e.g. a simulated motion for
    tables without a reference), at the table's rate unless ``rate_hz`` is given."""
    x = table.x_ref if x_lin is None else x_lin
    law = controller_law(table)
    u = table.u_ff if x_lin is None else np.array([law(t, xk) for t, xk in zip(table.time, x, strict=True)])
    A, B = linearised_plant(plant, payload, x, u)
    return spectral_radii(A, B, table_gains(table, x), float(rate_hz or table.rate_hz), hold, delay)
