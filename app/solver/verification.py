"""Independent verification: simulate the exported gain table on a plant with scipy.

Nothing from the NLP is used here except the gain-table document: the controller is rebuilt
with :meth:`GainTable.from_document`, its ``g(x)`` uses the robot and payload the table was
designed for (what a controller on the arm would know), and the plant is the robot with the
payload and link masses of the case being checked. ``solve_ivp`` (RK45) integrates the closed
loop with ``rtol <= 1e-8``.

Figures (rad, N m):

* ``max_tracking_error``: max over time and joints of ``|q - q_d(t)|`` for paths; for
  point-to-point the final-point error ``max_k |q_k(t_f) - q_goal,k|``;
* ``max_torque_violation``: max over time and joints of the distance of the commanded torque
  outside the speed-dependent envelope at the actual speed (0 when inside);
* ``passed``: error <= tolerance and violation <= ``torque_tolerance`` x the largest stall torque;
* ``tracking_error_per_joint``, ``torque_violation_per_joint``: the same maxima joint by joint
  (the pipeline grows each joint's design margins by its own overshoot).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from app.solver.actuators import Actuator, envelope
from app.solver.basis import symbolic_monomial
from app.solver.gains import GainTable
from app.solver.models import actuators_from_spec, arm_from_spec
from app.solver.robots import PlanarArm
from app.solver.trajectories import Reference


@dataclass
class Simulation:
    t: np.ndarray
    x: np.ndarray  # (T, 2n)
    u: np.ndarray  # (T, n)
    u_min: np.ndarray
    u_max: np.ndarray
    success: bool
    message: str


def closed_loop(table: GainTable, plant: PlanarArm, plant_payload: float) -> ca.Function:
    """``(t, x) -> (xdot, u)`` of the plant under the gain table's law, as one CasADi function.

    The table's rows are linearly interpolated in time (CasADi ``interpolant``, identical to
    :meth:`GainTable.sample` inside ``[time[0], time[-1]]``; the pipeline only evaluates it
    there); ``g(x)`` uses the table's own robot and payload.
    """
    n = table.dof
    model = arm_from_spec(table.robot)
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", 2 * n)
    nb = len(table.basis)
    rows = np.hstack([table.coefficients, table.u_ff, table.x_ref])  # (T, nb + n + 2n)
    if len(table.time) > 1:
        lut = ca.interpolant("table", "linear", [table.time], rows.ravel(order="C"))
        row = lut(t)
    else:
        row = ca.DM(rows[0])
    c, uff, xref = row[:nb], row[nb : nb + n], row[nb + n :]
    z = x - xref if table.coordinates == "error" else x
    zs = ca.SX.sym("z", 2 * n)
    phi = ca.vertcat(*[symbolic_monomial(zs, e) for e in table.basis])
    W = ca.Function("W", [zs], [ca.jacobian(phi, zs[n:]).T])
    qs = ca.SX.sym("q", n)
    vs = ca.SX.sym("v", n)
    Dinv = ca.Function("Dinv", [qs, vs], [ca.solve(model.mass_matrix(qs, table.payload_kg), vs)])
    bracket = ca.mtimes(W(z), c)
    u = uff + table.sign * 0.5 * ca.mtimes(ca.DM(np.linalg.inv(table.R)), Dinv(x[:n], bracket))
    qdd = plant.forward_dynamics(x[:n], x[n:], u, plant_payload)
    f = ca.Function("closed_loop", [t, x], [ca.vertcat(x[n:], qdd), u])
    return f.expand() if len(table.time) <= 1 else f


def simulate(
    table: GainTable,
    plant: PlanarArm,
    plant_payload: float,
    actuators: list[Actuator],
    x0: np.ndarray,
    duration: float,
    t_out: np.ndarray,
    rtol: float = 1e-8,
) -> Simulation:
    n = plant.dof
    f = closed_loop(table, plant, plant_payload)
    count = [0]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        count[0] += 1
        if count[0] > MAX_EVALUATIONS:
            raise _Diverged(f"more than {MAX_EVALUATIONS} evaluations (stiff or diverging) at t = {t:.4g} s")
        return np.asarray(f(t, x)[0]).ravel()

    # Stop as soon as the run is hopeless: far outside any tolerance, or exploding.
    far = max(10.0 * (table.tolerance or 0.1), 1.0)
    if table.tracking == "path" and table.q_d is not None:
        guide = table.q_d  # the desired path
    elif np.any(table.x_ref):
        guide = table.x_ref[:, :n]  # the designed motion (point-to-point: the path is free)
    else:
        guide = None

    def diverged(t: float, x: np.ndarray) -> float:
        room = DIVERGED_STATE - float(np.max(np.abs(x)))
        if guide is None:
            return room
        k = min(max(int(round((t - table.time[0]) * table.rate_hz)), 0), len(table.time) - 1)
        return min(far - float(np.max(np.abs(x[:n] - guide[k]))), room)

    diverged.terminal = True  # type: ignore[attr-defined]
    try:
        sol = solve_ivp(
            rhs, (0.0, duration), x0, method="RK45", t_eval=t_out, rtol=rtol, atol=rtol * 1e-2, events=diverged
        )
        x = sol.y.T
        message = str(sol.message)
        ok = bool(sol.success) and sol.status == 0
        if sol.status == 1:
            message = f"the closed loop diverged at t = {sol.t_events[0][0]:.4g} s"
    except _Diverged as exc:
        x = np.zeros((0, 2 * n))
        message, ok = str(exc), False
    simulate.last_nfev = count[0]
    t_used = t_out[: x.shape[0]]
    if len(t_used):
        u = np.asarray(f.map(len(t_used))(t_used.reshape(1, -1), x.T)[1]).T.reshape(-1, n)
    else:
        u = np.zeros((0, n))
    lo, hi = envelope(actuators, x[:, n:]) if len(x) else (np.zeros((0, n)), np.zeros((0, n)))
    return Simulation(t_used, x, u, lo, hi, ok and len(t_used) == len(t_out), message)


class _Diverged(Exception):
    pass


MAX_EVALUATIONS = 400_000
DIVERGED_STATE = 1e3  # rad or rad/s


def figures(sim: Simulation, reference: Reference, tolerance: float, torque_limit: float) -> dict[str, Any]:
    n = reference.dof
    if len(sim.t) == 0:
        return {
            "max_tracking_error": None,
            "max_torque_violation": None,
            "passed": False,
            "message": f"simulation stopped early: {sim.message}",
        }
    q_d, _, _ = reference.sample(sim.t)
    q = sim.x[:, :n]
    if reference.kind == "point-to-point":
        per_joint = np.abs(q[-1] - reference.x_goal[:n])
        err = float(np.max(per_joint))
        where = reference.duration
        first_exit = None
    else:
        dev = np.abs(q - q_d)
        per_joint = np.max(dev, axis=0)
        outside = np.flatnonzero(np.max(dev, axis=1) > tolerance)
        first_exit = float(sim.t[outside[0]]) if outside.size else None
        k = int(np.argmax(np.max(dev, axis=1)))
        err = float(np.max(dev))
        where = float(sim.t[k])
    viol = np.maximum(0.0, np.maximum(sim.u - sim.u_max, sim.u_min - sim.u))
    v = float(np.max(viol)) if viol.size else 0.0
    if not sim.success:  # stopped early (diverged): figures over what was simulated
        err = max(err, float(np.max(np.abs(q[-1] - q_d[-1]))))
    passed = bool(sim.success and np.isfinite(err) and err <= tolerance and v <= torque_limit)
    out = {
        "max_tracking_error": err,
        "max_tracking_error_time": where,
        "leaves_tolerance_at": first_exit,
        "max_torque_violation": v,
        "passed": passed,
        "tracking_error_per_joint": [float(e) for e in per_joint],
        "torque_violation_per_joint": [float(e) for e in (np.max(viol, axis=0) if viol.size else np.zeros(n))],
    }
    if v > 0:
        i, j = np.unravel_index(int(np.argmax(viol)), viol.shape)
        out["max_torque_violation_joint"] = int(j) + 1
        out["max_torque_violation_time"] = float(sim.t[i])
    if not sim.success:
        out["message"] = f"simulation stopped early: {sim.message}"
        out["simulated_until"] = float(sim.t[-1])
    return out


def verify_table(
    gains_doc: dict[str, Any],
    reference: Reference,
    tolerance: float,
    *,
    plant_payload: float | None = None,
    mass_factor: float = 1.0,
    x0_offset: float = 0.0,
    rtol: float = 1e-8,
    torque_tolerance: float = 1e-4,
    sample_rate: float = 1000.0,
) -> tuple[dict[str, Any], Simulation]:
    """Simulate a gain-table document on (possibly perturbed) plant; return figures and trajectory."""
    table = GainTable.from_document(gains_doc)
    plant = arm_from_spec(table.robot).scaled(mass_factor)
    actuators = actuators_from_spec(table.actuators)
    payload = table.payload_kg if plant_payload is None else plant_payload
    n = plant.dof
    x0 = reference.x0.copy()
    x0[:n] += x0_offset
    steps = max(2, int(round(reference.duration * sample_rate)) + 1)
    t_out = np.linspace(0.0, reference.duration, steps)
    sim = simulate(table, plant, payload, actuators, x0, reference.duration, t_out, rtol=rtol)
    limit = torque_tolerance * max(a.joint_stall_torque for a in actuators)
    return figures(sim, reference, tolerance, limit), sim


ROBUSTNESS_CASES = (
    ("payload +5%", {"payload_factor": 1.05}),
    ("link masses +5%", {"mass_factor": 1.05}),
    ("link masses -5%", {"mass_factor": 0.95}),
    ("initial angles +0.01 rad", {"x0_offset": 0.01}),
)


def robustness(
    gains_doc: dict[str, Any], reference: Reference, tolerance: float, rtol: float, torque_tolerance: float
) -> list[dict[str, Any]]:
    out = []
    m = float(gains_doc["payload_kg"])
    for name, case in ROBUSTNESS_CASES:
        fig, _ = verify_table(
            gains_doc,
            reference,
            tolerance,
            plant_payload=m * case.get("payload_factor", 1.0),
            mass_factor=case.get("mass_factor", 1.0),
            x0_offset=case.get("x0_offset", 0.0),
            rtol=rtol,
            torque_tolerance=torque_tolerance,
            sample_rate=500.0,
        )
        out.append({"case": name, **fig})
    return out
