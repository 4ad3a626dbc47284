"""The device runs the exported C (issue 31, item 4): with a C compiler the virtual gateway's
law is the compiled export of the slot it holds (``app.gateway.native``), and its run equals
the Python law's (``app.gateway.law``, the oracle) tick by tick and in its figures; without one
(``native=False``, as with no compiler) the Python law runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.export.native import compiler
from app.gateway import control_table as ct
from app.gateway.device import GatewayDevice
from app.solver.gains.basis import quadratic_basis
from app.solver.verify.plants import independent_plant
from tests.gateway.conftest import make_gain_table

CASES = {"2R, no delay": {}, "2R, delay 1": {"delay": 1}, "PUMA 560": {"urdf": True}}
PUMA = json.loads((Path(__file__).resolve().parents[2] / "examples" / "puma560.json").read_text())


def _puma_table(rows: int = 201, kp: float = 400.0, kd: float = 40.0) -> dict:
    """A 6-joint PD-like table on the PUMA 560 (URDF) holding q = 0.1 rad against gravity:
    ``V = sum_i d_i^2 (kp e_i edot_i + kd/2 edot_i^2)`` with ``d_i = D_ii(q_ref)``, so the
    feedback ``-1/2 D(q)^-1 (d_i^2 (kp e_i + kd edot_i))_i`` puts the C's D(q) (generated from
    the URDF model) in every torque and the joint accelerations near ``-(kp e + kd edot) / 2``."""
    n = 6
    d = np.diag(independent_plant(PUMA["robot"]).mass_matrix(np.full(n, 0.1), 1.5))
    basis = [list(e) for e in quadratic_basis(2 * n)]
    c = np.zeros(len(basis))
    for j, e in enumerate(basis):
        for i in range(n):
            if e[i] == 1 and e[n + i] == 1 and sum(e) == 2:
                c[j] = kp * d[i] ** 2
            if e[n + i] == 2:
                c[j] = kd / 2 * d[i] ** 2
    x_ref = np.zeros((rows, 2 * n))
    x_ref[:, :n] = 0.1
    return {
        "dof": n, "coordinates": "error", "sign": -1.0, "R": np.eye(n).tolist(), "basis": basis,
        "time": (np.arange(rows) / 1000.0).tolist(), "coefficients": np.tile(c, (rows, 1)).tolist(),
        "u_ff": np.zeros((rows, n)).tolist(), "x_ref": x_ref.tolist(), "q_d": x_ref[:, :n].tolist(),
        "tracking": "path", "tolerance": 0.5, "payload_kg": 1.5, "robot": PUMA["robot"],
        "actuators": PUMA["actuators"],
    }  # fmt: skip


def _run(doc: dict, native: bool) -> GatewayDevice:
    data = ct.encode_slot(doc)
    dev = GatewayDevice(dof=doc["dof"], native=native)
    dev.regs[ct.ADDR_SLOT_LENGTH : ct.ADDR_SLOT_LENGTH + 4] = len(data).to_bytes(4, "little")
    assert dev.command(ct.CMD_LOAD) == 0
    dev._slot[:] = data
    dev.regs[ct.ADDR_SLOT_CRC_EXPECTED : ct.ADDR_SLOT_CRC_EXPECTED + 4] = ct.crc32(data).to_bytes(4, "little")
    assert dev.command(ct.CMD_ARM) == 0 and dev.command(ct.CMD_RUN) == 0
    assert dev.wait_run(120) and dev.state == ct.STATE_DONE
    return dev


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_compiled_export_runs_the_pythons_law(case: str) -> None:
    if compiler() is None:
        pytest.skip("no C compiler (cc) on this machine")
    if CASES[case].get("urdf"):
        doc = _puma_table()
    else:
        doc = make_gain_table(duration=0.5, payload_kg=0.8, design_payload_kg=0.3, q_d_offset=0.01, tolerance=0.05)
    if CASES[case].get("delay"):
        doc["sampled"] = {"rate_hz": 1000.0, "hold": "zoh", "delay": 1}
    c, py = _run(doc, True).last_run, _run(doc, False).last_run
    assert c is not None and py is not None
    assert c.law == "c" and py.law == "python"
    tc, tp = np.array(c.torque), np.array(py.torque)
    assert tc.shape == tp.shape == (len(doc["time"]), doc["dof"])
    assert np.max(np.abs(tp[1:] - tp[0])) > 1e-3  # the feedback acts: the torques change
    assert np.max(np.abs(tc - tp)) <= 1e-9 * np.max(np.abs(tp))
    assert np.max(np.abs(np.array(c.q) - np.array(py.q))) <= 1e-9
    assert c.worst_tracking_error == pytest.approx(py.worst_tracking_error, rel=1e-9)
    assert c.worst_torque_violation == pytest.approx(py.worst_torque_violation, rel=1e-9, abs=1e-12)
    assert c.completed and py.completed
