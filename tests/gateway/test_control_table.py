"""Slot serialisation and the firmware control law against the solver's GainTable."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from app.gateway import control_table as ct
from app.gateway.device import GatewayDevice, SlotController, envelope_violation, inverse
from app.solver.gains.table import GainTable
from app.solver.robots.actuators import violation
from app.solver.robots.models import actuators_from_spec, arm_from_spec
from tests.gateway.conftest import make_gain_table


def test_slot_round_trip(gain_table: dict) -> None:
    data = ct.encode_slot(gain_table)
    assert len(data) == ct.slot_size(2, 10, 1001)
    slot = ct.decode_slot(data)
    assert (slot.dof, slot.n_basis, slot.n_samples, slot.coordinates) == (2, 10, 1001, 1)
    assert slot.sample_period == pytest.approx(1e-3) and slot.sign == -1.0
    back = ct.slot_to_document(slot)
    for key in ("coefficients", "u_ff", "x_ref", "time", "R"):
        np.testing.assert_allclose(back[key], gain_table[key], rtol=1e-6, atol=1e-6)
    assert back["basis"] == gain_table["basis"]
    np.testing.assert_allclose(back["q_d"], gain_table["q_d"], rtol=1e-6, atol=1e-6)
    assert (back["tracking"], back["tolerance"]) == ("path", None)
    assert back["robot"]["links"][0]["inertia"] == pytest.approx(0.166, rel=1e-6)
    assert ct.encode_slot(back) == data  # float32 values are a fixed point


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.__setitem__("time", [0.0, 0.001, 0.003] + d["time"][3:]), "uniform"),
        (lambda d: d.pop("coefficients"), "incomplete"),
        (lambda d: d.__setitem__("interpolation", "cubic"), "linear"),
        (lambda d: d["robot"].__setitem__("links", d["robot"]["links"][:1]), "links"),
    ],
)
def test_encode_rejects_bad_documents(gain_table: dict, mutate, message: str) -> None:
    doc = copy.deepcopy(gain_table)
    mutate(doc)
    with pytest.raises(ct.SlotFormatError, match=message):
        ct.encode_slot(doc)


def test_decode_rejects_truncated_or_mangled() -> None:
    data = bytearray(ct.encode_slot(make_gain_table(duration=0.01)))
    with pytest.raises(ct.SlotFormatError):
        ct.decode_slot(data[:-4])
    data[0] ^= 1
    with pytest.raises(ct.SlotFormatError):
        ct.decode_slot(data)


def test_firmware_law_equals_gain_table_law(gain_table: dict) -> None:
    table = GainTable.from_document(gain_table)
    law = SlotController(ct.decode_slot(ct.encode_slot(gain_table)))
    arm = arm_from_spec(gain_table["robot"])
    rng = np.random.default_rng(0)
    for _ in range(50):
        t = rng.uniform(-0.1, 1.1)
        x = rng.normal(size=4)
        D = np.asarray(arm.mass_matrix(x[:2], gain_table["payload_kg"]))
        ref = table.torque(t, x, lambda q, v, D=D: np.linalg.solve(D, v))
        got = law.torque(t, x, inverse(D))
        np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-4)


def test_slot_carries_q_d_tolerance_and_tracking() -> None:
    doc = make_gain_table(duration=0.05, q_d_offset=0.2, tracking="final", tolerance=0.05)
    data = ct.encode_slot(doc)
    assert data[4:6] == ct.SLOT_FORMAT.to_bytes(2, "little") and ct.SLOT_FORMAT == 2
    assert len(data) == ct.slot_size(2, 10, 51, has_q_d=True)
    slot = ct.decode_slot(data)
    assert slot.has_q_d and slot.tracking_mode == "final"
    assert slot.tolerance == pytest.approx(0.05, rel=1e-7)
    assert slot.q_d.dtype == np.float32 and slot.q_d.shape == (51, 2)
    np.testing.assert_allclose(slot.q_d, doc["q_d"], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(slot.x_ref, doc["x_ref"], rtol=1e-6, atol=1e-7)
    assert slot.law_rows.shape == (51, 10 + 6)
    back = ct.slot_to_document(slot)
    assert (back["tracking"], back["tolerance"]) == ("final", pytest.approx(0.05))
    assert ct.encode_slot(back) == data

    # a table without q_d: 3n columns per row, q_d falls back to x_ref's position part
    doc.pop("q_d")
    data = ct.encode_slot(doc)
    assert len(data) == ct.slot_size(2, 10, 51, has_q_d=False)
    slot = ct.decode_slot(data)
    assert not slot.has_q_d and slot.rows.shape == (51, 16)
    np.testing.assert_array_equal(slot.q_d, slot.x_ref[:, :2])
    assert ct.slot_to_document(slot)["q_d"] is None

    with pytest.raises(ct.SlotFormatError):
        ct.encode_slot({**doc, "tracking": "sometimes"})
    bad = bytearray(data)
    bad[11] = 7  # tracking mode out of range
    with pytest.raises(ct.SlotFormatError):
        ct.decode_slot(bad)


def test_envelope_violation_is_the_solvers_speed_dependent_envelope() -> None:
    acts = [
        {"stall_torque": 1.5, "no_load_speed": 6.18, "gear_ratio": 3.0},
        {"stall_torque": 50.0, "no_load_speed": 5.6, "gear_ratio": 1.0},
    ]
    slot = ct.decode_slot(ct.encode_slot(make_gain_table(duration=0.01, actuators=acts)))
    models = actuators_from_spec(acts)
    rng = np.random.default_rng(3)
    for _ in range(200):
        qdot = rng.normal(scale=3.0, size=2)
        tau = rng.normal(scale=60.0, size=2)
        ref = float(np.max(violation(models, qdot, tau)))
        assert envelope_violation(slot, qdot, tau) == pytest.approx(ref, rel=1e-6, abs=1e-5)
    # u_max = r (tau_s - tau_s/omega_s r qdot) for joint 1: 3 (1.5 - 1.5/6.18 * 3 * 1) = 2.3155...
    hi = 3.0 * (1.5 - 1.5 / 6.18 * 3.0 * 1.0)
    qdot = np.array([1.0, 0.0])
    assert envelope_violation(slot, qdot, np.array([hi + 0.25, 0.0])) == pytest.approx(0.25, abs=1e-5)
    assert envelope_violation(slot, qdot, np.array([hi - 0.25, 0.0])) == 0.0


def _run_direct(doc: dict) -> GatewayDevice:
    """Load, arm and run a table on a device without a transport; returns the device."""
    data = ct.encode_slot(doc)
    dev = GatewayDevice(dof=2)
    dev.regs[ct.ADDR_SLOT_LENGTH : ct.ADDR_SLOT_LENGTH + 4] = len(data).to_bytes(4, "little")
    assert dev.command(ct.CMD_LOAD) == 0
    dev._slot[:] = data
    dev.regs[ct.ADDR_SLOT_CRC_EXPECTED : ct.ADDR_SLOT_CRC_EXPECTED + 4] = ct.crc32(data).to_bytes(4, "little")
    assert dev.command(ct.CMD_ARM) == 0 and dev.command(ct.CMD_RUN) == 0
    assert dev.wait_run(30)
    assert dev.state == ct.STATE_DONE
    return dev


def _telemetry_worst(dev: GatewayDevice) -> float:
    return float(np.frombuffer(bytes(dev.regs[ct.ADDR_WORST_ERROR : ct.ADDR_WORST_ERROR + 4]), "<f4")[0])


@pytest.mark.parametrize("tracking", ["path", "final"])
def test_device_measures_tracking_error_against_q_d(tracking: str) -> None:
    # q_d bulges 0.3 rad away from the law's reference mid-run and meets it again at the end: the
    # error must follow q_d, not x_ref; "final" measures at the last sample only
    doc = make_gain_table(duration=0.2, payload_kg=2.0, q_d_offset=0.3, tracking=tracking, tolerance=0.04)
    dev = _run_direct(doc)
    run = dev.last_run
    q = np.asarray(run.q)
    q_d = np.asarray(doc["q_d"], dtype=np.float32).astype(float)
    assert q.shape == q_d.shape == (201, 2)
    dev_q_d = np.abs(q - q_d).max(axis=1)
    dev_x_ref = np.abs(q - np.asarray(doc["x_ref"])[:, :2]).max()
    expected = dev_q_d[-1] if tracking == "final" else dev_q_d.max()
    assert run.worst_tracking_error == pytest.approx(expected, rel=1e-12)
    assert _telemetry_worst(dev) == pytest.approx(expected, rel=1e-6)
    assert dev_q_d.max() > dev_x_ref + 0.1  # the two references really differ here
    if tracking == "final":
        assert expected < dev_q_d.max() - 0.01  # the last sample is not the worst of the path
    assert dev.regs[ct.ADDR_TEL_TRACKING] == ct.TRACKING[tracking]
    # tolerance 0.04 rad: flagged exactly when the measured figure exceeds it
    assert expected > 0.04 if tracking == "path" else expected < 0.04
    assert (dev.flags & ct.FLAG_TOLERANCE) == (ct.FLAG_TOLERANCE if expected > 0.04 else 0)


def test_device_falls_back_to_x_ref_without_q_d() -> None:
    doc = make_gain_table(duration=0.1, payload_kg=2.0, q_d_offset=0.3)
    doc["q_d"] = None
    dev = _run_direct(doc)
    q = np.asarray(dev.last_run.q)
    x_ref = np.asarray(doc["x_ref"], dtype=np.float32).astype(float)[:, :2]
    assert dev.last_run.worst_tracking_error == pytest.approx(np.abs(q - x_ref).max(), rel=1e-12)
