"""The gateway side of issue 13 (items 6, 15, 18): a running arm is never halted by a deploy
unless forced with a reason, the port is opened exclusively, the page's "Run" refuses a slot
holding another job's controller, listing ports opens nothing unless asked, and the history is
bounded. Oracles: the virtual device's own state, slot bytes and received-byte counter."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.db.migrate import upgrade
from app.db.repo import JobStore
from app.gateway import PortError
from app.gateway import control_table as ct
from app.gateway.client import GatewayClient
from app.gateway.virtual import VirtualGateway
from app.schemas.gateway import DeployRequest, GatewayTarget, RunRequest
from app.services import deploy, devices
from app.services.errors import DeployRefused
from app.settings import Settings
from tests.api.harness import TOKEN
from tests.api.security_app import app_client, page_csrf
from tests.gateway.conftest import make_gain_table
from tests.services.conftest import finished_job


def _result(gains: dict[str, Any]) -> dict[str, Any]:
    return {
        "status": "succeeded",
        "controller": "test-pd",
        "payload_mode": "fixed",
        "dlcc_kg": 0.5,
        "verification": {"max_tracking_error": 0.01, "tolerance": 0.1, "passed": True},
        "message": "verified",
        "gains": gains,
    }


@pytest.fixture
def gateway() -> Iterator[VirtualGateway]:
    with VirtualGateway(device_id=1, dof=2) as gw:
        yield gw


@pytest.fixture
def settings(tmp_path: Path, gateway: VirtualGateway) -> Settings:
    return Settings(data_dir=tmp_path, serial_allowlist=[gateway.port], env="test", api_token=TOKEN)


@pytest.fixture
def store(settings: Settings) -> Iterator[JobStore]:
    upgrade(settings.resolved_database_url)
    s = JobStore.from_url(settings.resolved_database_url)
    yield s
    s.dispose()


def test_a_running_arm_is_not_halted_by_a_deploy_unless_forced(
    store: JobStore, settings: Settings, gateway: VirtualGateway
) -> None:
    long_run = make_gain_table(duration=8.0)  # runs (realtime) for about 2 s before it faults
    job = finished_job(store, "succeeded", _result(long_run))
    deploy.deploy(store, settings, job.id, DeployRequest(port=gateway.port))
    devices.run(settings, RunRequest(port=gateway.port, realtime=True))
    assert gateway.device.state == ct.STATE_RUNNING
    with pytest.raises(DeployRefused) as refused:
        deploy.deploy(store, settings, job.id, DeployRequest(port=gateway.port))
    assert refused.value.status == 409 and "running" in refused.value.reason
    with pytest.raises(DeployRefused):  # force without a reason is not enough
        deploy.deploy(store, settings, job.id, DeployRequest(port=gateway.port, force=True))
    time.sleep(0.1)
    assert gateway.device.state == ct.STATE_RUNNING  # the arm kept moving through both refusals
    report = deploy.deploy(store, settings, job.id, DeployRequest(port=gateway.port, force=True, reason="e-stop drill"))
    assert report.armed and report.forced and gateway.device.state == ct.STATE_ARMED
    rows = deploy.history(store, job.id).items
    assert [(r.outcome, r.status_code, r.forced) for r in rows[:3]] == [
        ("verified", 200, True),
        ("refused", 409, True),
        ("refused", 409, False),
    ]
    assert rows[0].reason == "e-stop drill"


def test_the_serial_port_is_opened_exclusively(gateway: VirtualGateway) -> None:
    with GatewayClient(gateway.port) as first:
        assert first.ping()[0] == ct.MODEL_NUMBER
        with pytest.raises(PortError):
            GatewayClient(gateway.port)
    with GatewayClient(gateway.port) as again:  # free once the first closed it
        assert again.ping()[0] == ct.MODEL_NUMBER


def test_the_pages_run_refuses_a_slot_holding_another_jobs_controller(
    store: JobStore, settings: Settings, gateway: VirtualGateway
) -> None:
    armed = finished_job(store, "succeeded", _result(make_gain_table(duration=0.2)))
    other = finished_job(store, "succeeded", _result(make_gain_table(duration=0.3)))
    deploy.deploy(store, settings, armed.id, DeployRequest(port=gateway.port))
    with app_client(settings.data_dir, serial_allowlist=[gateway.port]) as c:
        headers = {"X-DLCC-Page": "1", "X-DLCC-Token": TOKEN, "X-DLCC-CSRF": page_csrf(c)}
        body = {"port": gateway.port, "device_id": 1}
        wrong = c.post(f"/jobs/{other.id}/deploy/run", json=body, headers=headers)
        detail = wrong.json()["detail"]
        armed_crc = ct.crc32(ct.encode_slot(make_gain_table(duration=0.2)))
        other_crc = ct.crc32(ct.encode_slot(make_gain_table(duration=0.3)))
        assert wrong.status_code == 409 and f"holds controller CRC-32 {armed_crc:08x}" in detail
        assert f"expected {other_crc:08x} (this job's gain table)" in detail
        assert gateway.device.state == ct.STATE_ARMED  # RUN was never sent
        right = c.post(f"/jobs/{armed.id}/deploy/run", json=body, headers=headers)
        assert right.status_code == 200, right.text
    assert ct.crc32(ct.encode_slot(make_gain_table(duration=0.2))) == ct.crc32(bytes(gateway.device._slot))


def test_listing_ports_opens_nothing_unless_a_probe_is_asked(settings: Settings, gateway: VirtualGateway) -> None:
    listed = devices.ports(settings, 1_000_000, 1)
    assert [p.port for p in listed.ports] == [gateway.port] and listed.ports[0].answer is None
    time.sleep(0.05)
    assert gateway.rx_bytes == 0  # not a byte was written to the device
    probed = devices.ports(settings, 1_000_000, 1, probe=True)
    assert probed.ports[0].answer is not None and probed.ports[0].answer["is_gateway"]
    assert gateway.rx_bytes > 0


def test_a_probe_goes_through_the_exact_entry_when_a_glob_also_names_the_device(
    tmp_path: Path, gateway: VirtualGateway
) -> None:
    links = tmp_path / "links"
    links.mkdir()
    (links / "gw-a").symlink_to(gateway.port)
    settings = Settings(data_dir=tmp_path, serial_allowlist=[f"{links}/gw-*", gateway.port])
    listing = devices.ports(settings, 1_000_000, 1, probe=True)
    assert {p.port for p in listing.ports} == {gateway.port, str(links / "gw-a")}
    assert all(p.answer is not None for p in listing.ports)  # one probe, shared by both names


def test_the_deployment_history_keeps_the_newest_attempts(store: JobStore, settings: Settings) -> None:
    job = finished_job(store, "succeeded", _result(make_gain_table(duration=0.2)))
    for i in range(deploy.HISTORY_KEEP + 7):
        with pytest.raises(DeployRefused):
            deploy.deploy(store, settings, job.id, DeployRequest(port=f"/dev/not-allowed-{i}"))
    history = deploy.history(store, job.id, limit=200)
    assert history.total == deploy.HISTORY_KEEP
    assert history.items[0].port == f"/dev/not-allowed-{deploy.HISTORY_KEEP + 6}"
    assert history.items[-1].port == "/dev/not-allowed-7"  # the 7 oldest are gone


def test_the_api_lists_ports_without_probing(settings: Settings, gateway: VirtualGateway) -> None:
    with app_client(settings.data_dir, serial_allowlist=[gateway.port]) as c:
        auth = {"Authorization": f"Bearer {TOKEN}"}
        r = c.get("/api/v1/gateway/ports", headers=auth)
        assert r.status_code == 200 and r.json()["ports"][0]["answer"] is None
        assert gateway.rx_bytes == 0
        probed = c.get("/api/v1/gateway/ports", params={"probe": "true"}, headers=auth).json()
        assert probed["ports"][0]["answer"]["dof"] == 2
    assert GatewayTarget(port=gateway.port).port == gateway.port


def test_the_apis_run_checks_the_armed_crc_when_asked_and_runs_as_armed_without(
    store: JobStore, settings: Settings, gateway: VirtualGateway
) -> None:
    """``POST /api/v1/gateway/run`` with ``expected_crc`` or ``job_id``: RUN only if the armed
    slot holds that controller (409 naming both CRCs, nothing sent, otherwise); without either
    the armed slot runs, as before. Oracle: the virtual device's state and its slot bytes."""
    armed = finished_job(store, "succeeded", _result(make_gain_table(duration=0.2)))
    other = finished_job(store, "succeeded", _result(make_gain_table(duration=0.3)))
    deploy.deploy(store, settings, armed.id, DeployRequest(port=gateway.port))
    armed_crc = ct.crc32(bytes(gateway.device._slot))  # what the device holds
    assert armed_crc == ct.crc32(ct.encode_slot(make_gain_table(duration=0.2)))
    other_crc = ct.crc32(ct.encode_slot(make_gain_table(duration=0.3)))
    auth = {"Authorization": f"Bearer {TOKEN}"}
    target = {"port": gateway.port, "device_id": 1}
    with app_client(settings.data_dir, serial_allowlist=[gateway.port]) as c:
        for extra, expected in (({"expected_crc": other_crc}, other_crc), ({"job_id": other.id}, other_crc)):
            r = c.post("/api/v1/gateway/run", json={**target, **extra}, headers=auth)
            assert r.status_code == 409, r.text
            assert f"holds controller CRC-32 {armed_crc:08x}, expected {expected:08x}" in r.json()["detail"]
            assert gateway.device.state == ct.STATE_ARMED  # RUN was never sent
        assert other.id in c.post("/api/v1/gateway/run", json={**target, "job_id": other.id}, headers=auth).text
        both = c.post("/api/v1/gateway/run", json={**target, "expected_crc": 1, "job_id": armed.id}, headers=auth)
        assert both.status_code == 422 and "not both" in both.text
        out_of_range = c.post("/api/v1/gateway/run", json={**target, "expected_crc": 1 << 32}, headers=auth)
        assert out_of_range.status_code == 422 and "expected_crc" in out_of_range.text
        missing = c.post("/api/v1/gateway/run", json={**target, "job_id": "no-such-job"}, headers=auth)
        assert missing.status_code == 404
        assert gateway.device.state == ct.STATE_ARMED
        right = c.post("/api/v1/gateway/run", json={**target, "job_id": armed.id}, headers=auth)
        assert right.status_code == 200, right.text
        _wait_until_not_running(gateway)
        by_crc = c.post("/api/v1/gateway/run", json={**target, "expected_crc": armed_crc}, headers=auth)
        assert by_crc.status_code == 200, by_crc.text
        _wait_until_not_running(gateway)
        plain = c.post("/api/v1/gateway/run", json=target, headers=auth)  # the field is optional
        assert plain.status_code == 200, plain.text


def _wait_until_not_running(gateway: VirtualGateway) -> None:
    """Until the device's run (0.2 s of table) has ended, so that the next RUN is accepted."""
    deadline = time.monotonic() + 10
    while gateway.device.state == ct.STATE_RUNNING:
        assert time.monotonic() < deadline, "the device kept running"
        time.sleep(0.05)
