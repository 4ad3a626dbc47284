"""The device runs the law as firmware does (one torque per tick, held) and carries every arm's model.

Oracle: the solver's verification (``verify_table``: its own sampled run on its own plant) of the
table the device holds (``slot_to_document``) with the motion the table states
(:func:`tests.gateway.conftest.table_reference`)."""

from __future__ import annotations

import copy
import json
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.gateway import control_table as ct
from app.gateway.device import GatewayDevice
from app.gateway.envelope import envelope_allowance
from app.gateway.run import SampledRun
from app.solver.gains.basis import quadratic_basis
from app.solver.gains.table import GainTable
from app.solver.robots.models import arm_from_spec
from app.solver.verify.plants import PinocchioPlant, independent_plant
from app.solver.verify.verification import verify_table
from tests.gateway.conftest import make_gain_table, table_reference

PUMA = json.loads((Path(__file__).resolve().parents[2] / "examples" / "puma560.json").read_text())


def _load(dev: GatewayDevice, data: bytes) -> int:
    """LOAD the bytes into the device without a transport, set the CRC and ARM; the ARM result."""
    dev.regs[ct.ADDR_SLOT_LENGTH : ct.ADDR_SLOT_LENGTH + 4] = len(data).to_bytes(4, "little")
    assert dev.command(ct.CMD_LOAD) == 0
    dev._slot[:] = data
    dev.regs[ct.ADDR_SLOT_CRC_EXPECTED : ct.ADDR_SLOT_CRC_EXPECTED + 4] = ct.crc32(data).to_bytes(4, "little")
    return dev.command(ct.CMD_ARM)


def _run(doc: dict[str, Any]) -> GatewayDevice:
    data = ct.encode_slot(doc)
    dev = GatewayDevice(dof=doc["dof"])
    assert _load(dev, data) == 0 and dev.command(ct.CMD_RUN) == 0
    assert dev.wait_run(60) and dev.state == ct.STATE_DONE
    return dev


def _oracle(doc: dict[str, Any], tolerance: float = 1.0) -> dict[str, Any]:
    held = ct.slot_to_document(ct.decode_slot(ct.encode_slot(doc)))
    fig, _ = verify_table(held, table_reference(held), tolerance)
    return fig


def _with(doc: dict[str, Any], *, delay: int = 0, actuators: list[dict[str, float]] | None = None) -> dict[str, Any]:
    out = copy.deepcopy(doc)
    out["sampled"] = {"rate_hz": 1000.0, "hold": "zoh", "delay": delay}
    if actuators is not None:
        out["actuators"] = actuators
    return out


@pytest.mark.parametrize("delay", [0, 1])
def test_device_runs_the_sampled_law_with_its_delay(delay: int) -> None:
    base = make_gain_table(duration=0.3, payload_kg=2.0)
    doc = _with(base, delay=delay)
    dev = _run(doc)
    run = dev.last_run
    assert ct.decode_slot(dev.slot_bytes).delay == delay
    fig = _oracle(doc)
    assert run.worst_tracking_error == pytest.approx(fig["max_tracking_error"], rel=1e-6)
    assert run.worst_torque_violation == pytest.approx(fig["max_torque_violation"], rel=1e-6, abs=1e-9)
    # the torque is computed once per tick from the state read there, and held
    assert len(run.torque) == len(doc["time"])
    if delay:
        other = _oracle(_with(base, delay=0))
        assert abs(other["max_tracking_error"] - fig["max_tracking_error"]) > 1e-4 * fig["max_tracking_error"]
        # delay 1: the first two holds both carry the tick-0 torque
        np.testing.assert_array_equal(run.torque[0], run.torque[1])


def test_device_integrates_the_hold_accurately() -> None:
    # RK4 with the device's 4 steps per tick against 16: the held-torque plant is smooth
    slot = ct.decode_slot(ct.encode_slot(make_gain_table(duration=0.3, payload_kg=2.0)))
    plant = independent_plant(slot.robot_document())
    worst = []
    for substeps in (4, 16):
        run = SampledRun(slot, plant, substeps)
        for _ in run.ticks():
            pass
        worst.append(run.result.q[-1])
    assert np.max(np.abs(np.subtract(*worst))) < 1e-10


def _bisect_stall_torque(doc: dict[str, Any], lo: float, hi: float) -> float:
    """A stall torque (N m) at which the solver's violation is positive but within its allowance."""
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        v = _oracle(_with(doc, actuators=[{"stall_torque": mid, "no_load_speed": 5.6}] * 2))["max_torque_violation"]
        if v <= 0:
            hi = mid
        elif v > 0.5e-6 * mid:
            lo = mid
        else:
            return mid
    raise AssertionError("no stall torque with a violation inside the allowance")


def test_envelope_flag_is_the_solvers_allowance() -> None:
    doc = make_gain_table(duration=0.1, payload_kg=2.0)
    big = _run(_with(doc, actuators=[{"stall_torque": 500.0, "no_load_speed": 5.6}] * 2))
    peak = float(np.max(np.abs(big.last_run.torque)))
    assert big.last_run.worst_torque_violation == 0.0 and big.flags == 0
    ts = _bisect_stall_torque(doc, 0.5 * peak, 2.0 * peak)
    for stall, flagged in ((ts, False), (0.9 * ts, True)):
        case = _with(doc, actuators=[{"stall_torque": stall, "no_load_speed": 5.6}] * 2)
        dev = _run(case)
        fig = _oracle(case)
        slot = ct.decode_slot(dev.slot_bytes)
        assert dev.last_run.worst_torque_violation == pytest.approx(fig["max_torque_violation"], rel=1e-6)
        assert dev.last_run.worst_torque_violation > 0
        assert envelope_allowance(slot) == pytest.approx(1e-6 * stall, rel=1e-6)
        assert bool(dev.flags & ct.FLAG_ENVELOPE) == flagged
        assert (fig["max_torque_violation"] > 1e-6 * stall) == flagged


def _urdf_table(robot: dict[str, Any], rows: int = 11) -> dict[str, Any]:
    """A 6-joint table with the PUMA 560 model: no feedback, u_ff 0, at rest at q = 0."""
    n = 6
    basis = quadratic_basis(2 * n)
    return {
        "dof": n,
        "coordinates": "error",
        "sign": -1.0,
        "R": np.eye(n).tolist(),
        "basis": [list(e) for e in basis],
        "time": np.linspace(0.0, 0.001 * (rows - 1), rows).tolist(),
        "coefficients": np.zeros((rows, len(basis))).tolist(),
        "u_ff": np.zeros((rows, n)).tolist(),
        "x_ref": np.zeros((rows, 2 * n)).tolist(),
        "q_d": np.zeros((rows, n)).tolist(),
        "tracking": "final",
        "tolerance": 0.02,
        "payload_kg": 1.5,
        "robot": robot,
        "actuators": PUMA["actuators"],
    }


def test_urdf_table_carries_its_model() -> None:
    doc = _urdf_table(PUMA["robot"])
    data = ct.encode_slot(doc)
    model_bytes = int.from_bytes(data[52:56], "little")
    assert 0 < model_bytes < len(PUMA["robot"]["urdf"])  # compressed
    assert len(data) == ct.slot_size(6, 78, 11, has_q_d=True, model_bytes=model_bytes)
    start = ct.slot_size(6, 78, 11, has_q_d=True)
    assert json.loads(zlib.decompress(data[start : start + model_bytes])) == PUMA["robot"]
    slot = ct.decode_slot(data)
    assert slot.model == PUMA["robot"] and slot.robot_document() == PUMA["robot"]
    back = ct.slot_to_document(slot)
    assert back["robot"] == PUMA["robot"] and ct.encode_slot(back) == data

    # the device builds the arm from the blob: at rest with zero torque it falls under gravity as
    # the independent plant says (first tick, 4 RK4 steps from rest: q ~ 1/2 qddot h^2)
    dev = GatewayDevice(dof=6)
    assert _load(dev, data) == 0 and dev.state == ct.STATE_ARMED
    assert dev.command(ct.CMD_RUN) == 0 and dev.wait_run(30) and dev.state == ct.STATE_DONE
    qdd = independent_plant(PUMA["robot"]).forward_dynamics(np.zeros(6), np.zeros(6), np.zeros(6), 1.5)
    assert np.abs(qdd).max() > 1.0
    np.testing.assert_allclose(dev.last_run.q[1], 0.5 * qdd * 1e-6, rtol=1e-3, atol=1e-12)


def test_blob_is_covered_and_checked() -> None:
    data = bytearray(ct.encode_slot(_urdf_table(PUMA["robot"])))
    dev = GatewayDevice(dof=6)
    assert _load(dev, bytes(data)) == 0
    # one flipped bit in the model blob: the CRC-32 covers it, ARM is refused
    flipped = bytearray(data)
    flipped[-8] ^= 0x01
    dev.regs[ct.ADDR_SLOT_CRC_EXPECTED : ct.ADDR_SLOT_CRC_EXPECTED + 4] = ct.crc32(data).to_bytes(4, "little")
    dev._slot[:] = flipped
    assert dev.command(ct.CMD_ARM) != 0 and dev.flags & ct.FLAG_CRC_MISMATCH
    # a blob that is not the compressed model (CRC matching): refused as a bad header
    with pytest.raises(ct.SlotFormatError, match="model blob"):
        ct.decode_slot(bytes(flipped))
    assert _load(GatewayDevice(dof=6), bytes(flipped)) != 0
    # a model the firmware cannot build (a joint the URDF lacks): not armable
    robot = {**PUMA["robot"], "joints": [*PUMA["robot"]["joints"][:5], "no_such_joint"]}
    bad = GatewayDevice(dof=6)
    assert _load(bad, ct.encode_slot(_urdf_table(robot))) != 0
    assert bad.flags & ct.FLAG_BAD_HEADER and bad.state != ct.STATE_ARMED
    # the table's joints must match its dof
    with pytest.raises(ct.SlotFormatError, match="joints"):
        ct.encode_slot(_urdf_table({**PUMA["robot"], "joints": PUMA["robot"]["joints"][:5]}))


def test_planar_slot_has_no_blob() -> None:
    # planar arms stay in the links rows: model_bytes 0, the layout slots had before the blob
    data = ct.encode_slot(make_gain_table(duration=0.01))
    assert data[52:56] == bytes(4) and data[15] == 0
    assert len(data) == ct.slot_size(2, 10, 11, has_q_d=True)
    assert ct.decode_slot(data).model is None


ROBOT_3R = {
    "type": "planar",
    "links": [
        {"length": 0.6, "com": 0.3, "mass": 3.0, "inertia": 0.09},
        {"length": 0.5, "com": 0.25, "mass": 2.0, "inertia": 0.04},
        {"length": 0.4, "com": 0.2, "mass": 2.0, "inertia": 0.05},
    ],
    "gravity": 9.81,
}


def _three_link_table(kp: float = 30.0, kd: float = 1.0, duration: float = 0.3) -> dict[str, Any]:
    """PD-like table (V = z' P z as in conftest's) for a 3-link planar arm: u_ff for no payload, a
    1 kg payload rating (the plant's), a harmonic path."""
    n, T = 3, int(round(duration * 1000)) + 1
    arm = arm_from_spec(ROBOT_3R)
    t = np.linspace(0.0, duration, T)
    amp = np.array([0.3, -0.2, 0.4])
    q = np.array([0.2, 0.8, -0.5]) + amp * np.sin(2 * t)[:, None]
    qd, qdd = 2 * amp * np.cos(2 * t)[:, None], -4 * amp * np.sin(2 * t)[:, None]
    uff = np.array([np.asarray(arm.inverse_dynamics(q[i], qd[i], qdd[i], 0.0)).ravel() for i in range(T)])
    basis = quadratic_basis(2 * n)
    coef = np.zeros(len(basis))
    for j, e in enumerate(basis):
        nz = [k for k, p in enumerate(e) if p]
        if len(nz) == 1:
            coef[j] = 2 * kp**2 / kd if nz[0] < n else kd
        elif nz[1] - nz[0] == n:
            coef[j] = 2 * kp
    return GainTable(
        dof=n, coordinates="error", sign=-1.0, R=np.eye(n), basis=basis, time=t,
        coefficients=np.tile(coef, (T, 1)), u_ff=uff, x_ref=np.hstack([q, qd]), payload_kg=1.0,
        robot=ROBOT_3R, actuators=[{"stall_torque": 80.0, "no_load_speed": 6.0}] * n,
        controller="test-pd", rate_hz=1000.0, q_d=q, tracking="path",
    ).to_document()  # fmt: skip


def test_three_link_planar_arm_runs_on_the_pinocchio_plant() -> None:
    doc = _three_link_table()
    assert isinstance(independent_plant(ROBOT_3R), PinocchioPlant)  # not the 2R closed form
    data = ct.encode_slot(doc)
    assert data[52:56] == bytes(4)  # planar: the links rows carry the arm
    dev = _run(doc)
    fig = _oracle(doc)
    assert 0.01 < fig["max_tracking_error"] < 0.2
    assert dev.last_run.worst_tracking_error == pytest.approx(fig["max_tracking_error"], rel=1e-6)
    assert dev.last_run.worst_torque_violation == fig["max_torque_violation"] == 0.0
