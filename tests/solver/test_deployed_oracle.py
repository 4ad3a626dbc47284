"""An independent re-simulation of exported gain tables AS DEPLOYED, numpy only.

It reads nothing but the gain-table JSON of a solved job, and has its own everything: the law
(evaluated from ``coefficients``/``basis``/``u_ff``/``x_ref``/``R``/``sign`` with linear
interpolation, the monomial gradients written out here), the zero-order hold at ``rate_hz``,
a fixed-step RK4 with 16 steps per tick (the solver takes 4), and the dynamics: the paper's
closed form (Eq. 24-25) typed in here for the 2R arm, pinocchio used directly for PUMA 560.

Tolerance: both runs integrate the same ZOH problem with RK4, whose error at these steps is
below 1e-8 rad (the solver's 4 steps against 16 agree to that, see the first test); the worst
error is taken over different step grids (every 1/4 and 1/16 tick), which can differ by at most
``|e''| dt^2 / 8`` ~ 1e-7 rad near a maximum on these paths (``|e''|`` < 100 rad/s^2,
``dt`` = 0.25 ms). With worst errors of order 1e-3 to 1e-1 rad, the worst error must agree to
1e-5 relative; the violation to 1e-6 x stall torque (the envelope allowance).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from app.solver.pipeline import solve_job

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SUBSTEPS = 16


def load(name: str, elements: int) -> dict:
    doc = json.loads((EXAMPLES / name).read_text())
    doc["discretization"]["elements"] = elements
    doc.setdefault("verification", {})["robustness"] = False
    return doc


# ----------------------------------------------------------------------------- the law, from JSON
class Law:
    def __init__(self, g: dict, mass_matrix) -> None:  # mass_matrix: q -> D(q) of the controller
        self.n = int(g["dof"])
        self.t = np.asarray(g["time"], dtype=float)
        self.c = np.asarray(g["coefficients"], dtype=float).reshape(len(self.t), -1)
        self.uff = np.asarray(g["u_ff"], dtype=float)
        self.xref = np.asarray(g["x_ref"], dtype=float)
        self.basis = np.asarray(g["basis"], dtype=int)
        self.Rinv = np.linalg.inv(np.asarray(g["R"], dtype=float))
        self.sign = float(g["sign"])
        self.error = g["coordinates"] == "error"
        self.D = mass_matrix

    def _row(self, a: np.ndarray, t: float) -> np.ndarray:
        s = (t - self.t[0]) / (self.t[1] - self.t[0])
        i = int(np.clip(np.floor(s), 0, len(self.t) - 2))
        w = float(np.clip(s - i, 0.0, 1.0))
        return (1 - w) * a[i] + w * a[i + 1]

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        n = self.n
        z = x - self._row(self.xref, t) if self.error else x
        c = self._row(self.c, t)
        grad = np.zeros(n)  # d/d(qdot) of sum_j c_j prod_k z_k^p_jk
        for cj, p in zip(c, self.basis, strict=True):
            for k in range(n, 2 * n):
                if p[k]:
                    q = p.copy()
                    q[k] -= 1
                    grad[k - n] += cj * p[k] * np.prod(z**q)
        return self._row(self.uff, t) + self.sign * 0.5 * self.Rinv @ np.linalg.solve(self.D(x[:n]), grad)


# ----------------------------------------------------------------------------- the deployed loop
def run_deployed(g: dict, law: Law, qdd, x0: np.ndarray, duration: float):
    """ZOH at rate_hz, delay 0; returns (t, x, held torque per step end, envelope violation)."""
    rate = float(g["sampled"]["rate_hz"])
    assert g["sampled"]["hold"] == "zoh" and g["sampled"]["delay"] == 0
    n = law.n
    acts = g["actuators"]
    ts = np.array([a["gear_ratio"] * a["stall_torque"] for a in acts])
    slope = np.array([a["gear_ratio"] ** 2 * a["stall_torque"] / a["no_load_speed"] for a in acts])
    ticks = int(np.ceil(duration * rate - 1e-9))
    t_all, x_all, viol = [0.0], [x0.copy()], []
    x = x0.copy()

    def f(s: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.concatenate([s[n:], qdd(s[:n], s[n:], u)])

    def outside(s: np.ndarray, u: np.ndarray) -> np.ndarray:
        hi, lo = ts - slope * s[n:], -ts - slope * s[n:]
        return np.maximum(0.0, np.maximum(u - hi, lo - u))

    for k in range(ticks):
        tk = k / rate
        u = law(tk, x)
        h = (min((k + 1) / rate, duration) - tk) / SUBSTEPS
        viol.append(outside(x, u))
        for i in range(SUBSTEPS):
            k1 = f(x, u)
            k2 = f(x + 0.5 * h * k1, u)
            k3 = f(x + 0.5 * h * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t_all.append(tk + (i + 1) * h)
            x_all.append(x.copy())
            viol.append(outside(x, u))
    return np.array(t_all), np.array(x_all), float(np.max(viol)), ts


# ----------------------------------------------------------------------------- 2R seed harmonic
def paper_2r(p: dict, mp: float):
    (l1, lc1, m1, i1), (l2, lc2, m2, i2) = ((lk["length"], lk["com"], lk["mass"], lk["inertia"]) for lk in p["links"])
    g = p["gravity"]
    a1 = i1 + m1 * lc1**2 + (m2 + mp) * l1**2
    a2 = i2 + m2 * lc2**2 + mp * l2**2
    a3 = l1 * (m2 * lc2 + mp * l2)
    a4 = m1 * lc1 + l1 * (m2 + mp)
    a5 = m2 * lc2 + mp * l2

    def D(q: np.ndarray) -> np.ndarray:
        c2 = np.cos(q[1])
        return np.array([[a1 + a2 + 2 * a3 * c2, a2 + a3 * c2], [a2 + a3 * c2, a2]])

    def qdd(q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        s2 = np.sin(q[1])
        C = np.array([-a3 * s2 * (2 * qd[0] * qd[1] + qd[1] ** 2), a3 * s2 * qd[0] ** 2])
        G = np.array([g * (a4 * np.cos(q[0]) + a5 * np.cos(q[0] + q[1])), g * a5 * np.cos(q[0] + q[1])])
        return np.linalg.solve(D(q), tau - C - G)

    return D, qdd


@pytest.fixture(scope="module")
def harmonic() -> dict:
    return solve_job(load("seed-harmonic.json", 20))


def test_solver_rk4_steps_are_converged(harmonic: dict) -> None:
    """The solver's 4 RK4 steps per tick against 16: the same ZOH run to 1e-8 rad."""
    from app.solver.gains.table import GainTable
    from app.solver.robots.actuators import Actuator
    from app.solver.verify.plants import independent_plant
    from app.solver.verify.sampled import simulate_zoh

    table = GainTable.from_document(harmonic["gains"])
    plant = independent_plant(table.robot)
    acts = [Actuator(50.0, 5.6)] * 2
    x0 = np.array([0.0, 1.0, 1.0, 0.0])
    a = simulate_zoh(table, plant, table.payload_kg, acts, x0, 1.0, substeps=4)
    b = simulate_zoh(table, plant, table.payload_kg, acts, x0, 1.0, substeps=16)
    assert np.max(np.abs(a.x - b.x[::4])) < 1e-8


def test_2r_seed_harmonic_as_deployed_matches_the_solver(harmonic: dict) -> None:
    r, g = harmonic, harmonic["gains"]
    m = g["payload_kg"]
    D, qdd = paper_2r(g["robot"], m)
    law = Law(g, D)
    x0 = np.array([0.0, 1.0, 1.0, 0.0])  # (sin 0, cos 0), (cos 0, -sin 0)
    t, x, viol, ts = run_deployed(g, law, qdd, x0, 1.0)
    err = float(np.max(np.abs(x[:, :2] - np.stack([np.sin(t), np.cos(t)], axis=1))))
    v = r["verification"]
    assert v["hold"] == "zoh" and v["rate_hz"] == 1000.0
    assert err == pytest.approx(v["max_tracking_error"], rel=1e-5)
    assert abs(viol - v["max_torque_violation"]) <= 1e-6 * ts.max()
    assert v["passed"] == (err <= r["spec"]["tolerance"] and viol <= 1e-6 * ts.max())


# ----------------------------------------------------------------------------- PUMA 560
def pinocchio_puma(g: dict, mp: float):
    rob = g["robot"]
    model = pin.buildModelFromXML(rob["urdf"])
    tool = model.frames[model.getFrameId(rob["tool"])]
    jid = tool.parentJoint
    offset = np.asarray(rob.get("payload_offset") or [0.0, 0.0, 0.0])
    model.inertias[jid] = model.inertias[jid] + pin.Inertia(mp, tool.placement.act(offset), np.zeros((3, 3)))
    if rob.get("armature"):
        model.armature[:] = np.asarray(rob["armature"])
    model.gravity.linear = np.asarray(rob["gravity"], dtype=float)
    data = model.createData()
    assert [model.names[i] for i in range(1, model.njoints)] == rob["joints"] and model.nq == 6

    def D(q: np.ndarray) -> np.ndarray:
        M = pin.crba(model, data, q)
        return np.triu(M) + np.triu(M, 1).T

    def qdd(q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return pin.aba(model, data, q, qd, tau).copy()

    return D, qdd, model


@pytest.mark.full  # make test-all only: the 6-joint arm
@pytest.mark.slow
def test_puma560_as_deployed_matches_the_solver() -> None:
    r = solve_job(load("puma560.json", 10))
    g = r["gains"]
    assert g["robot"]["armature"]  # reflected rotor inertia travels with the table
    D_ctrl, _, _ = pinocchio_puma(g, g["payload_kg"])
    _, qdd, _ = pinocchio_puma(g, g["payload_kg"])
    law = Law(g, D_ctrl)
    x_ref = np.asarray(g["x_ref"])
    goal = np.asarray(g["q_d"])[-1]
    x0 = np.concatenate([x_ref[0, :6], np.zeros(6)])
    t, x, viol, ts = run_deployed(g, law, qdd, x0, float(g["time"][-1]))
    err = float(np.max(np.abs(x[-1, :6] - goal)))
    v = r["verification"]
    assert v["hold"] == "zoh"
    assert err == pytest.approx(v["max_tracking_error"], rel=1e-5)
    assert abs(viol - v["max_torque_violation"]) <= 1e-6 * ts.max()
