"""The virtual gateway over real pseudo-terminals: dynamixel-sdk interop, upload, arm, run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler
from scipy.integrate import solve_ivp

from app.gateway import control_table as ct
from app.gateway.client import (
    ArmRefusedError,
    GatewayClient,
    NoAnswerError,
    TableTooLargeError,
    WrongDofError,
    WrongModelError,
)
from app.gateway.operations import deploy, probe
from app.gateway.virtual import VirtualGateway
from app.solver.gains.table import GainTable
from app.solver.robots.models import arm_from_spec


def test_dynamixel_sdk_pings_and_reads(gateway: VirtualGateway) -> None:
    port = PortHandler(gateway.port)
    assert port.openPort() and port.setBaudRate(1_000_000)
    try:
        ph = PacketHandler(2.0)
        model, result, error = ph.ping(port, 1)
        assert (result, error, model) == (COMM_SUCCESS, 0, ct.MODEL_NUMBER)
        value, result, error = ph.read2ByteTxRx(port, 1, ct.ADDR_MODEL_NUMBER)
        assert (result, error, value) == (COMM_SUCCESS, 0, ct.MODEL_NUMBER)
        value, result, error = ph.read2ByteTxRx(port, 1, ct.ADDR_LAYOUT_VERSION)
        assert (result, value) == (COMM_SUCCESS, ct.LAYOUT_VERSION)
        assert ph.write4ByteTxRx(port, 1, ct.ADDR_SLOT_LENGTH, 1234) == (COMM_SUCCESS, 0)
        assert ph.read4ByteTxRx(port, 1, ct.ADDR_SLOT_LENGTH)[:2] == (1234, COMM_SUCCESS)
        # REG_WRITE is deferred until ACTION
        assert (
            ph.regWriteTxRx(port, 1, ct.ADDR_SLOT_LENGTH, 4, list((99).to_bytes(4, "little")))[0]
            == COMM_SUCCESS
        )
        assert ph.read4ByteTxRx(port, 1, ct.ADDR_SLOT_LENGTH)[0] == 1234
        ph.action(port, 1)
        time.sleep(0.05)  # the SDK does not wait for ACTION's status
        assert ph.read4ByteTxRx(port, 1, ct.ADDR_SLOT_LENGTH)[0] == 99
        # read-only register: access error in the status
        result, error = ph.write2ByteTxRx(port, 1, ct.ADDR_MODEL_NUMBER, 7)
        assert result == COMM_SUCCESS and error == 7
        assert ph.ping(port, 2)[1] != COMM_SUCCESS  # nobody at id 2
    finally:
        port.closePort()


def test_upload_verifies_and_arms(gateway: VirtualGateway, gain_table: dict) -> None:
    report = deploy(gain_table, gateway.port, device_id=1)
    data = ct.encode_slot(gain_table)
    assert report["verified"] and report["armed"]
    assert report["crc32"] == ct.crc32(data) == ct.crc32(gateway.device.slot_bytes)
    assert report["bytes"] == len(data) and report["retries"] == 0
    assert report["packets"] >= len(data) // 1012 and report["duration_s"] < 5
    assert gateway.device.state == ct.STATE_ARMED
    info = probe(gateway.port)
    assert info is not None and info["is_gateway"] and info["state"] == "armed"


def test_corrupted_table_is_never_armed(gateway: VirtualGateway, gain_table: dict) -> None:
    data = ct.encode_slot(gain_table)
    with GatewayClient(gateway.port) as c:
        c.write_u32(ct.ADDR_SLOT_LENGTH, len(data))
        c.command(ct.CMD_LOAD)
        win = 0
        for pos in range(0, len(data), 1000):
            if pos + 1000 > win + ct.WINDOW_SIZE:
                win = pos
                c.write_u32(ct.ADDR_WINDOW_OFFSET, win)
            assert c.read_u32(ct.ADDR_WINDOW_OFFSET) == win
            c.write(ct.WINDOW_BASE + pos - win, data[pos : pos + 1000])
        c.write_u32(ct.ADDR_WINDOW_OFFSET, 0)
        c.write(ct.WINDOW_BASE + 5000, bytes([data[5000] ^ 0x10]))  # one flipped bit
        c.write_u32(ct.ADDR_SLOT_CRC_EXPECTED, ct.crc32(data))
        with pytest.raises(ArmRefusedError, match="crc_mismatch"):
            c.command(ct.CMD_ARM)
        assert c.status()["state"] != "armed"
        with pytest.raises(Exception, match="not_armed"):
            c.run()
        assert c.read_u32(ct.ADDR_SLOT_CRC_COMPUTED) != ct.crc32(data)
    assert gateway.device.state == ct.STATE_LOADING


def test_clear_errors(gain_table: dict) -> None:
    with VirtualGateway(dof=3) as gw, pytest.raises(WrongDofError, match="2 joints.*has 3"):
        deploy(gain_table, gw.port)
    with VirtualGateway(slot_capacity=10_000) as gw, pytest.raises(TableTooLargeError, match="at most 10000"):
        deploy(gain_table, gw.port)
    with VirtualGateway() as gw:
        gw.device.regs[0:2] = (0x0406).to_bytes(2, "little")  # an XM430 answers at this id
        with pytest.raises(WrongModelError, match="0x0406"):
            deploy(gain_table, gw.port)
    with VirtualGateway() as gw:
        t0 = time.monotonic()
        with pytest.raises(NoAnswerError):
            deploy(gain_table, gw.port, device_id=7, timeout=0.05, retries=3)
        assert time.monotonic() - t0 < 1.0
        assert probe(gw.port, device_id=7) is None


def _reference_worst_error(doc: dict) -> float:
    """Independent check: solve_ivp on the JSON table (GainTable), tight tolerances."""
    table = GainTable.from_document(doc)
    arm = arm_from_spec(doc["robot"])
    mp = doc["payload_kg"]

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        q, qd = x[:2], x[2:]
        D = np.asarray(arm.mass_matrix(q, mp))
        tau = table.torque(t, x, lambda q_, v: np.linalg.solve(D, v))
        return np.concatenate([qd, np.asarray(arm.forward_dynamics(q, qd, tau, mp)).ravel()])

    t = np.asarray(doc["time"])
    sol = solve_ivp(
        rhs, (t[0], t[-1]), np.asarray(doc["x_ref"][0]), t_eval=t, rtol=1e-9, atol=1e-11, max_step=1e-3
    )
    qref = np.asarray(doc["x_ref"])[:, :2]
    return float(np.max(np.abs(sol.y[:2].T - qref)))


@pytest.mark.slow
def test_run_on_simulated_arm_matches_independent_verification(
    gateway: VirtualGateway, gain_table: dict
) -> None:
    with GatewayClient(gateway.port) as c:
        c.upload(gain_table)
        t0 = time.monotonic()
        c.run()
        assert c.telemetry()["state"] == "running"
        tel = c.wait_run(timeout=30)
        wall = time.monotonic() - t0
    assert tel["state"] == "done" and tel["tick"] == 1000 and tel["time"] == pytest.approx(1.0)
    print(f"1 s simulated in {gateway.device.last_run.wall_s:.2f} s (round trip {wall:.2f} s)")
    assert gateway.device.last_run.wall_s < 3.0  # ~0.6 s on an idle machine; generous for loaded CI
    ref = _reference_worst_error(gain_table)
    assert 0.005 < ref < 0.1
    print(f"device worst tracking error {tel['worst_tracking_error']:.6f} rad, solve_ivp {ref:.6f} rad")
    assert tel["worst_tracking_error"] == pytest.approx(ref, rel=0.10)
    assert tel["worst_torque_violation"] == 0.0 and tel["flags"] == []
    assert len(tel["q"]) == 2 and np.all(np.isfinite(tel["torque"]))


def test_stop_halts_a_realtime_run(gain_table: dict) -> None:
    with VirtualGateway(realtime=True) as gw, GatewayClient(gw.port) as c:
        c.upload(gain_table)
        c.run()
        time.sleep(0.3)
        c.stop()
        tel = c.telemetry()
        assert tel["state"] == "stopped" and 0.1 < tel["time"] < 0.8
        time.sleep(0.1)
        assert c.telemetry()["tick"] == tel["tick"]
        c.run()  # re-run from the start is allowed after a stop
        assert c.status()["state"] == "running"
        c.stop()


def test_gateway_sim_command() -> None:
    code = (
        "import typer\nfrom app.cli.gateway import register\napp = typer.Typer()\n"
        "@app.callback()\ndef main() -> None: pass\nregister(app)\napp()"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "gateway-sim", "--id", "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=os.getcwd(),
    )
    try:
        line = proc.stdout.readline().strip()
        assert line.startswith("listening on /dev/pts/"), line
        port = line.removeprefix("listening on ")
        info = probe(port, device_id=3, timeout=0.2, retries=3)
        assert info is not None and info["model_number"] == ct.MODEL_NUMBER and info["id"] == 3
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=5) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
