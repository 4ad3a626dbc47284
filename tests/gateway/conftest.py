"""Fixtures of the gateway tests: a PD-like gain table for the seed 2R arm, the desired motion a
table states (the oracle's reference for a deployed table), virtual gateways on real
pseudo-terminals, and a fault-injecting man-in-the-middle relay (:mod:`tests.gateway.relay`)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np
import pytest

from app.gateway.virtual import VirtualGateway
from app.solver.gains.basis import quadratic_basis
from app.solver.gains.table import GainTable
from app.solver.problem.trajectories import Reference
from app.solver.robots.models import arm_from_spec

ROBOT = {
    "type": "planar",
    "links": [{"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166}] * 2,
    "gravity": 9.81,
}
ACTUATORS = [{"stall_torque": 50.0, "no_load_speed": 5.6}] * 2

# (N m) (kg m^2) / rad and (N m s) (kg m^2) / rad: the feedback is D^-1 (KP e + KD edot), so the
# loop's velocity gain is KD D^-2 (largest eigenvalue up to 18.9 KD 1/s on this path). Sampled at
# 1 kHz (h = 1 ms) with the torque held, the velocity loop needs 18.9 KD h < 2: KD = 60 gives 1.1
# (the device and a continuous-time solve_ivp agree to 1e-3); KD = 150 (2.8) diverges, as the
# earlier KP = 3000, KD = 300 did.
KP = 1000.0
KD = 60.0


def make_gain_table(
    duration: float = 1.0,
    rate_hz: float = 1000.0,
    payload_kg: float = 0.5,
    design_payload_kg: float = 0.0,
    q_d_offset: float = 0.0,
    tracking: str = "path",
    tolerance: float | None = None,
    actuators: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """A tracking controller in error coordinates for the seed 2R arm (the gain-table format, README "The gain table").

    Reference: q_ref(t) = (0.3 sin(2 t), 1 - 0.4 (1 - cos(2 t))) rad; u_ff from inverse dynamics
    at ``design_payload_kg``; the table's payload rating (and so the simulated plant) is
    ``payload_kg``, so the feedback has a real disturbance to reject. V(z) = z' P z with
    P = [[a I, KP I], [KP I, KD I]] (sign -1) gives u = u_ff - D(q)^-1 (KP e + KD edot).

    The table carries ``q_d = q_ref + q_d_offset * sin(pi t / duration) * (1, -1)`` (rad; the
    monitoring path, not part of the law), ``tracking`` and ``tolerance`` as the solver's tables
    do."""
    arm = arm_from_spec(ROBOT)
    T = int(round(duration * rate_hz)) + 1
    t = np.linspace(0.0, duration, T)
    w = 2.0
    q = np.stack([0.3 * np.sin(w * t), 1.0 - 0.4 * (1 - np.cos(w * t))], axis=1)
    qd = np.stack([0.3 * w * np.cos(w * t), -0.4 * w * np.sin(w * t)], axis=1)
    qdd = np.stack([-0.3 * w * w * np.sin(w * t), -0.4 * w * w * np.cos(w * t)], axis=1)
    uff = np.array(
        [np.asarray(arm.inverse_dynamics(q[i], qd[i], qdd[i], design_payload_kg)).ravel() for i in range(T)]
    )
    basis = quadratic_basis(4)
    coef = np.zeros(len(basis))
    a = 2 * KP**2 / KD
    for j, e in enumerate(basis):
        e = tuple(e)
        if e in ((2, 0, 0, 0), (0, 2, 0, 0)):
            coef[j] = a
        elif e in ((1, 0, 1, 0), (0, 1, 0, 1)):
            coef[j] = 2 * KP
        elif e in ((0, 0, 2, 0), (0, 0, 0, 2)):
            coef[j] = KD
    table = GainTable(
        dof=2,
        coordinates="error",
        sign=-1.0,
        R=np.eye(2),
        basis=basis,
        time=t,
        coefficients=np.tile(coef, (T, 1)),
        u_ff=uff,
        x_ref=np.hstack([q, qd]),
        payload_kg=payload_kg,
        robot=ROBOT,
        actuators=ACTUATORS if actuators is None else actuators,
        controller="test-pd",
        rate_hz=rate_hz,
        q_d=q + q_d_offset * np.sin(np.pi * t / duration)[:, None] * np.array([1.0, -1.0]),
        tolerance=tolerance,
        tracking=tracking,
    )
    return table.to_document()


def table_reference(doc: dict[str, Any]) -> Reference:
    """The desired motion as a table states it: ``q_d`` (x_ref's position part without it) and
    x_ref's velocity, linearly interpolated between the rows; start ``x_ref(t0)``; the goal of a
    ``final`` (point-to-point) table is its last ``q_d`` row at rest."""
    n = int(doc["dof"])
    t = np.asarray(doc["time"], dtype=float)
    x_ref = np.asarray(doc["x_ref"], dtype=float)
    q_d = x_ref[:, :n] if doc.get("q_d") is None else np.asarray(doc["q_d"], dtype=float)
    final = doc.get("tracking") == "final"
    q_path = x_ref[:, :n] if final else q_d  # final: only x0 comes from here (the goal is q_d[-1])
    assert np.array_equal(q_path[0], x_ref[0, :n]), "the table's path must start at x_ref(t0)"
    lut = ca.interpolant("table_reference", "linear", [t - t[0]], np.hstack([q_path, x_ref[:, n:]]).ravel(order="C"))
    ts = ca.MX.sym("t")
    row = lut(ts)
    f = ca.Function("reference", [ts], [row[:n], row[n:], ca.MX.zeros(n)], ["t"], ["q", "qd", "qdd"])
    goal = np.concatenate([q_d[-1], np.zeros(n)]) if final else None
    return Reference("point-to-point" if final else "path", float(t[-1] - t[0]), n, f, goal)


@pytest.fixture(scope="session")
def gain_table() -> dict[str, Any]:
    return make_gain_table()


@pytest.fixture(scope="session")
def short_gain_table() -> dict[str, Any]:
    """0.1 s of the same controller (101 rows, ~7.4 kB): for the fault-injection uploads."""
    return make_gain_table(duration=0.1)


@pytest.fixture
def gateway() -> Iterator[VirtualGateway]:
    with VirtualGateway(device_id=1, dof=2) as gw:
        yield gw
