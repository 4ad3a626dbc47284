"""The deploy and device services without HTTP: a real SQLite store and real virtual gateways
on pseudo-terminals (:class:`app.gateway.virtual.VirtualGateway`).

The oracle of a deploy is the device itself: the slot bytes it holds are the control table's
own encoding of the job's gain table, and its state after the upload is ``armed``."""

from __future__ import annotations

import os
import select
import threading
from collections.abc import Iterator
from typing import Any

import pytest

from app.db.repo import JobStore
from app.gateway import control_table as ct
from app.gateway.ports import port_lock
from app.gateway.virtual import VirtualGateway
from app.schemas.gateway import DeployRequest, GatewayTarget, RunRequest
from app.services import deploy, devices
from app.services.errors import DeployRefused, GatewayFailure, NotFound
from app.settings import Settings
from tests.gateway.conftest import make_gain_table
from tests.services.conftest import finished_job


class SilentPort:
    """A pty nobody answers on (whatever a host writes is swallowed)."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self._open = True
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while self._open:
            try:
                if select.select([self.master], [], [], 0.05)[0]:
                    os.read(self.master, 65536)
            except OSError:
                return

    def close(self) -> None:
        self._open = False
        self._thread.join(timeout=1)
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture(scope="module")
def gains() -> dict[str, Any]:
    return make_gain_table(duration=0.2)


@pytest.fixture
def gateway() -> Iterator[VirtualGateway]:
    with VirtualGateway(device_id=1, dof=2) as gw:
        yield gw


@pytest.fixture
def wrong_arm() -> Iterator[VirtualGateway]:
    with VirtualGateway(device_id=1, dof=3) as gw:
        yield gw


@pytest.fixture
def silent() -> Iterator[SilentPort]:
    port = SilentPort()
    yield port
    port.close()


@pytest.fixture
def allowed(settings: Settings, gateway: VirtualGateway, wrong_arm: VirtualGateway, silent: SilentPort) -> Settings:
    return settings.model_copy(update={"serial_allowlist": [gateway.port, wrong_arm.port, silent.path]})


def _result(gains: dict[str, Any], passed: bool) -> dict[str, Any]:
    return {
        "status": "succeeded",
        "controller": "test-pd",
        "payload_mode": "fixed",
        "dlcc_kg": 0.5 if passed else None,
        "verification": {"max_tracking_error": 0.01 if passed else 0.4, "tolerance": 0.1, "passed": passed},
        "message": "verified" if passed else "tracking error reaches 0.4 rad",
        "gains": gains,
    }


def test_a_verified_controller_is_uploaded_armed_and_recorded(
    store: JobStore, allowed: Settings, gateway: VirtualGateway, gains: dict[str, Any]
) -> None:
    job = finished_job(store, "succeeded", _result(gains, passed=True))
    report = deploy.deploy(store, allowed, job.id, DeployRequest(port=gateway.port))
    data = ct.encode_slot(gains)
    assert bytes(gateway.device._slot) == data
    assert report.crc32 == ct.crc32(data) and report.bytes == len(data)
    assert report.verified and report.armed and report.job_verified and not report.forced
    target = GatewayTarget(port=gateway.port)
    assert devices.telemetry(allowed, target)["state"] == "armed"
    history = deploy.history(store, job.id)
    assert history.total == 1 and history.items[0].id == report.deployment_id
    row = history.items[0]
    assert (row.outcome, row.status_code, row.crc32, row.bytes) == ("verified", 200, ct.crc32(data), len(data))
    assert deploy.recent(store, job.id)[0]["crc32_hex"] == f"{ct.crc32(data):08x}"


def test_an_unverified_controller_needs_force_and_a_reason(
    store: JobStore, allowed: Settings, gateway: VirtualGateway, gains: dict[str, Any]
) -> None:
    job = finished_job(store, "succeeded", _result(gains, passed=False))
    with pytest.raises(DeployRefused) as refused:
        deploy.deploy(store, allowed, job.id, DeployRequest(port=gateway.port))
    assert refused.value.status == 409 and "tracking error reaches 0.4 rad" in refused.value.reason
    with pytest.raises(DeployRefused) as no_reason:
        deploy.deploy(store, allowed, job.id, DeployRequest(port=gateway.port, force=True, reason="  "))
    assert (no_reason.value.status, no_reason.value.field) == (422, "reason")
    assert gateway.device._slot == bytearray()  # nothing was written before the gate said yes
    report = deploy.deploy(store, allowed, job.id, DeployRequest(port=gateway.port, force=True, reason="bench"))
    assert report.forced and not report.job_verified and report.reason == "bench"
    assert bytes(gateway.device._slot) == ct.encode_slot(gains)
    rows = deploy.history(store, job.id).items
    assert [(r.outcome, r.status_code, r.job_verified) for r in rows] == [
        ("verified", 200, False),
        ("refused", 422, False),
        ("refused", 409, False),
    ]


def test_a_port_off_the_allowlist_is_refused_before_the_job_is_read(
    store: JobStore, allowed: Settings, gains: dict[str, Any]
) -> None:
    outside = VirtualGateway(device_id=1, dof=2).start()
    try:
        job = finished_job(store, "succeeded", _result(gains, passed=True))
        with pytest.raises(DeployRefused) as refused:
            deploy.deploy(store, allowed, job.id, DeployRequest(port=outside.port))
        assert refused.value.status == 403 and "DLCC_SERIAL_ALLOWLIST" in refused.value.reason
        assert outside.rx_bytes == 0  # not a byte reached the device
        with pytest.raises(DeployRefused):
            deploy.deploy(store, allowed, "no-such-job", DeployRequest(port=outside.port))
        for call in (devices.run, devices.stop, devices.telemetry):
            with pytest.raises(DeployRefused) as other:
                call(allowed, RunRequest(port=outside.port))
            assert other.value.status == 403
    finally:
        outside.close()
    rows = deploy.history(store, job.id).items
    assert [(r.outcome, r.status_code, r.job_verified) for r in rows] == [("forbidden", 403, None)]
    with pytest.raises(NotFound):
        deploy.deploy(store, allowed, "no-such-job", DeployRequest(port=allowed.serial_allowlist[0]))
    with pytest.raises(NotFound):
        deploy.history(store, "no-such-job")


def test_gateway_failures_carry_their_history_row(
    store: JobStore, allowed: Settings, wrong_arm: VirtualGateway, silent: SilentPort, gains: dict[str, Any]
) -> None:
    job = finished_job(store, "succeeded", _result(gains, passed=True))
    with pytest.raises(GatewayFailure) as wrong:
        deploy.deploy(store, allowed, job.id, DeployRequest(port=wrong_arm.port))
    assert (wrong.value.status, wrong.value.error_type) == (502, "WrongDofError")
    assert "3" in wrong.value.detail
    with pytest.raises(GatewayFailure) as quiet:
        deploy.deploy(store, allowed, job.id, DeployRequest(port=silent.path))
    assert (quiet.value.status, quiet.value.error_type) == (504, "NoAnswerError")
    rows = {r.id: r for r in deploy.history(store, job.id).items}
    assert rows[wrong.value.deployment_id].outcome == "failed"
    assert rows[quiet.value.deployment_id].outcome == "timeout"
    assert rows[quiet.value.deployment_id].duration_s > 0


def test_a_busy_port_is_refused_and_not_probed(
    store: JobStore, allowed: Settings, gateway: VirtualGateway, gains: dict[str, Any]
) -> None:
    job = finished_job(store, "succeeded", _result(gains, passed=True))
    with port_lock(allowed, gateway.port):
        with pytest.raises(DeployRefused) as busy:
            deploy.deploy(store, allowed, job.id, DeployRequest(port=gateway.port))
        assert busy.value.status == 409 and "busy" in busy.value.reason
        listed = {p.port: p for p in devices.ports(allowed, 1_000_000, 1).ports}
        assert listed[gateway.port].busy and listed[gateway.port].answer is None
    assert gateway.device._slot == bytearray()


def test_ports_lists_what_answers_on_each(
    allowed: Settings, gateway: VirtualGateway, wrong_arm: VirtualGateway, silent: SilentPort
) -> None:
    listing = devices.ports(allowed, 1_000_000, 1, probe=True)
    answers = {p.port: p.answer for p in listing.ports}
    assert set(answers) == {gateway.port, wrong_arm.port, silent.path}
    assert answers[gateway.port]["is_gateway"] and answers[gateway.port]["dof"] == 2
    assert answers[gateway.port]["model_number"] == ct.MODEL_NUMBER
    assert answers[wrong_arm.port]["dof"] == 3
    assert answers[silent.path] is None
