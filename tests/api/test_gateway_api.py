"""The gateway HTTP API against real processes over real pseudo-terminals.

A ``dlcc gateway-sim`` process serves the virtual gateway on a pty; a second virtual gateway
(3 joints, in this process) answers "wrongly" for a 2-joint controller; a "silent" pty has nobody
behind it; an "outside" pty is not on the allowlist. A real API process (``tests.api.harness``)
runs with ``DLCC_SERIAL_ALLOWLIST`` naming the simulator's pty exactly plus a glob over symlinks,
and a real worker solves two small jobs: the seed harmonic example (20 elements, no robustness
runs; it verifies) and the same with the Algorithm-1 controller on 10 elements (it succeeds but
does not verify).

"Opened nothing" is observed with inotify ``IN_OPEN`` watches on the pty slaves (the kernel
reports every open of the inode by any process) and by the slave's termios, which pyserial
would have switched to raw mode at its own baud rate; a positive control shows the watch sees
the API process opening an allowlisted port.
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import struct
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.gateway import control_table as ct
from app.gateway.ports import expand_allowlist, port_allowed, port_lock
from app.gateway.virtual import VirtualGateway
from app.settings import Settings
from tests.api.harness import AUTH, REPO, Service

EXAMPLE = REPO / "examples" / "seed-harmonic.json"
IN_OPEN = 0x20


# ---------------------------------------------------------------------- helpers
class OpenWatch:
    """inotify IN_OPEN watches on a few paths (any process opening them is reported)."""

    def __init__(self, *paths: str) -> None:
        self.libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self.libc.inotify_init1(os.O_NONBLOCK | os.O_CLOEXEC)
        assert self.fd >= 0, ctypes.get_errno()
        self.paths: dict[int, str] = {}
        for path in paths:
            wd = self.libc.inotify_add_watch(self.fd, os.path.realpath(path).encode(), IN_OPEN)
            assert wd >= 0, (path, ctypes.get_errno())
            self.paths[wd] = path

    def events(self, wait_s: float = 0.3) -> list[str]:
        """Paths opened since the last call (waits up to ``wait_s`` for the first event)."""
        out: list[str] = []
        ready, _, _ = select.select([self.fd], [], [], wait_s)
        while ready:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                break
            off = 0
            while off < len(data):
                wd, mask, _cookie, length = struct.unpack_from("iIII", data, off)
                if mask & IN_OPEN:
                    out.append(self.paths.get(wd, "?"))
                off += 16 + length
            ready, _, _ = select.select([self.fd], [], [], 0.05)
        return out

    def close(self) -> None:
        os.close(self.fd)


class Pty:
    """A pty pair held by the test: nobody answers on it."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self._drain = True
        self._thread = threading.Thread(target=self._drain_loop, daemon=True)
        self._thread.start()

    def _drain_loop(self) -> None:  # swallow whatever a host writes, so its writes never block
        while self._drain:
            try:
                ready, _, _ = select.select([self.master], [], [], 0.05)
                if ready:
                    os.read(self.master, 65536)
            except OSError:
                return

    def termios(self) -> list[Any]:
        return termios.tcgetattr(self.slave)

    def close(self) -> None:
        self._drain = False
        self._thread.join(timeout=1)
        for fd in (self.master, self.slave):
            os.close(fd)


def solver_doc(name: str, elements: int, controller: dict[str, Any] | None = None) -> dict[str, Any]:
    doc = json.loads(EXAMPLE.read_text())
    doc["name"] = name
    doc["discretization"] = {"elements": elements, "degree": 3, "scheme": "radau"}
    doc["verification"] = {"robustness": False}
    if controller is not None:
        doc["controller"] = controller
    return doc


# ---------------------------------------------------------------------- fixtures
class Rig:
    def __init__(self) -> None:
        self.sim_proc: subprocess.Popen[str] | None = None
        self.sim = ""  # /dev/pts/K of dlcc gateway-sim
        self.sim_link = ""  # a symlink to it, allowed through the glob
        self.silent: Pty
        self.silent_link = ""
        self.outside: Pty
        self.wrong: VirtualGateway
        self.svc: Service
        self.http: httpx.Client
        self.verified_job: dict[str, Any] = {}
        self.unverified_job: dict[str, Any] = {}


def _start_sim() -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen(
        [sys.executable, "-c", "from app.cli import main; main()", "gateway-sim", "--id", "1"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    assert line.startswith("listening on /dev/pts/"), line
    return proc, line.removeprefix("listening on ")


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    r = Rig()
    tmp = tmp_path_factory.mktemp("gateway-api")
    r.sim_proc, r.sim = _start_sim()
    r.silent = Pty()
    r.outside = Pty()
    r.wrong = VirtualGateway(device_id=1, dof=3).start()
    links = tmp / "ports"
    links.mkdir()
    (links / "gw-sim").symlink_to(r.sim)
    (links / "gw-silent").symlink_to(r.silent.path)
    (links / "not-a-device").write_text("")  # matches the glob but is no character device
    r.sim_link, r.silent_link = str(links / "gw-sim"), str(links / "gw-silent")
    allowlist = [r.sim, r.wrong.port, f"{links}/gw-*", str(links / "not-a-device")]
    r.svc = Service(tmp / "svc", serial_allowlist=json.dumps(allowlist))
    try:
        r.svc.start_api()
        r.svc.start_worker(concurrency=2)
        r.http = r.svc.client()
        verified = r.svc.submit(r.http, solver_doc("seed harmonic (20 elements)", 20))
        unverified = r.svc.submit(
            r.http, solver_doc("seed harmonic, Algorithm 1", 10, {"type": "hjb-galerkin"})
        )
        r.verified_job = r.svc.wait_status(r.http, verified["id"], ["succeeded", "failed", "infeasible"], 120)
        r.unverified_job = r.svc.wait_status(
            r.http, unverified["id"], ["succeeded", "failed", "infeasible"], 120
        )
        yield r
    finally:
        if getattr(r, "http", None) is not None:
            r.http.close()
        r.svc.stop()
        r.wrong.close()
        r.silent.close()
        r.outside.close()
        r.sim_proc.terminate()
        r.sim_proc.wait(timeout=10)
    assert "Traceback" not in r.svc.log("api.log"), r.svc.log("api.log")


def target(port: str, device_id: int = 1, **extra: Any) -> dict[str, Any]:
    return {"port": port, "baudrate": 1_000_000, "device_id": device_id, **extra}


# ---------------------------------------------------------------------- pure checks (fast)
def test_allowlist_matching_is_per_component_and_normalised(tmp_path: Path) -> None:
    allow = ["/dev/ttyUSB0", "/dev/serial/by-id/*", "/dev/ttyACM[0-3]"]
    assert port_allowed("/dev/ttyUSB0", allow)
    assert port_allowed("/dev/serial/by-id/usb-ROBOTIS_U2D2-if00", allow)
    assert port_allowed("/dev/ttyACM2", allow)
    for bad in [
        "/dev/ttyUSB1",
        "/dev/ttyACM4",
        "/dev/serial/by-id/a/b",  # '*' does not cross '/'
        "/dev/serial/by-id/../../../etc/passwd",
        "/dev/serial/by-id/./x",
        "//dev/serial/by-id/x",
        "/dev/serial/by-id/.hidden",
        "/dev/serial/by-id/x\n",
        "dev/ttyUSB0",
        "",
    ]:
        assert not port_allowed(bad, allow), bad
    assert not port_allowed("/dev/ttyUSB0", [])
    # expansion lists existing character devices only
    (tmp_path / "plain").write_text("")
    (tmp_path / "tty").symlink_to("/dev/null")
    assert expand_allowlist([f"{tmp_path}/*", "/dev/does-not-exist"]) == [str(tmp_path / "tty")]


# ---------------------------------------------------------------------- over real ptys
def test_jobs_solved(rig: Rig) -> None:
    assert rig.verified_job["status"] == "succeeded", rig.verified_job
    assert rig.verified_job["summary"]["verified"] is True
    assert rig.unverified_job["status"] == "succeeded", rig.unverified_job
    assert rig.unverified_job["summary"]["verified"] is False


def test_without_token_401_and_nothing_opened(rig: Rig) -> None:
    job = rig.verified_job["id"]
    total = rig.http.get(f"/jobs/{job}/deployments").json()["total"]
    watch = OpenWatch(rig.silent_link)  # allowlisted: only the token stands in the way
    try:
        for path, body in [
            (f"/jobs/{job}/deploy", target(rig.silent_link)),
            ("/gateway/run", target(rig.silent_link)),
            ("/gateway/stop", target(rig.silent_link)),
        ]:
            assert rig.http.post(path, json=body).status_code == 401
            r = rig.http.post(path, json=body, headers={"Authorization": "Bearer wrong"})
            assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert watch.events() == []
        # positive control: an allowed read does open the (silent) port, and times out -> 504
        r = rig.http.get("/gateway/telemetry", params={"port": rig.silent_link}, headers=AUTH)
        assert r.status_code == 504, r.text
        assert r.json()["error_type"] == "NoAnswerError" and "did not answer" in r.json()["detail"]
        assert rig.silent_link in watch.events()
    finally:
        watch.close()
    assert rig.http.get(f"/jobs/{job}/deployments").json()["total"] == total  # 401s are not recorded


def test_off_allowlist_is_403_and_opens_nothing(rig: Rig) -> None:
    before = rig.outside.termios()
    watch = OpenWatch(rig.outside.path)
    job = rig.verified_job["id"]
    try:
        tricks = [
            rig.outside.path,
            f"{os.path.dirname(rig.sim_link)}/../{os.path.basename(rig.sim_link)}",
            f"/dev/pts/../pts/{os.path.basename(rig.outside.path)}",
            f"{rig.sim}/../{os.path.basename(rig.outside.path)}",
        ]
        for port in tricks:
            r = rig.http.post(f"/jobs/{job}/deploy", json=target(port), headers=AUTH)
            assert r.status_code == 403, (port, r.text)
            assert "DLCC_SERIAL_ALLOWLIST" in r.json()["detail"]
            for path in ("/gateway/run", "/gateway/stop"):
                assert rig.http.post(path, json=target(port), headers=AUTH).status_code == 403
            assert rig.http.get("/gateway/telemetry", params={"port": port}, headers=AUTH).status_code == 403
        # unknown job and off-list port: still 403 (nothing to look up on a device either way)
        missing = "00000000-0000-0000-0000-000000000000"
        r = rig.http.post(f"/jobs/{missing}/deploy", json=target(rig.outside.path), headers=AUTH)
        assert r.status_code == 403
        assert watch.events(wait_s=0.5) == []
        assert rig.outside.termios() == before  # pyserial would have made it raw at 1 Mbit/s
    finally:
        watch.close()
    rows = rig.http.get(f"/jobs/{job}/deployments").json()["items"]
    forbidden = [row for row in rows if row["outcome"] == "forbidden"]
    assert len(forbidden) >= len(tricks) and all(row["status_code"] == 403 for row in forbidden)
    assert rig.outside.path in {row["port"] for row in forbidden}


def test_ports_lists_allowlisted_devices_and_what_answers(rig: Rig) -> None:
    r = rig.http.get("/gateway/ports", params={"probe": "true"}, headers=AUTH)
    assert r.status_code == 200, r.text
    body = r.json()
    ports = {p["port"]: p for p in body["ports"]}
    assert set(ports) == {rig.sim, rig.wrong.port, rig.sim_link, rig.silent_link}  # no outside, no plain file
    for name in (rig.sim, rig.sim_link):
        answer = ports[name]["answer"]
        assert answer is not None and answer["is_gateway"] is True
        assert answer["model_number"] == ct.MODEL_NUMBER and answer["dof"] == 2
        assert answer["layout_version"] == ct.LAYOUT_VERSION
    assert ports[rig.wrong.port]["answer"]["dof"] == 3
    assert ports[rig.silent_link]["answer"] is None
    assert ports[rig.sim_link]["realpath"] == rig.sim
    assert ports[rig.sim_link]["patterns"] == [body["allowlist"][2]]
    # another id on the same bus: nothing answers
    other = rig.http.get("/gateway/ports", params={"device_id": 7, "probe": "true"}, headers=AUTH).json()
    assert all(p["answer"] is None for p in other["ports"])


def test_deploy_verified_job_run_and_telemetry(rig: Rig) -> None:
    job = rig.verified_job
    gains = rig.http.get(f"/jobs/{job['id']}/gains").json()
    result = rig.http.get(f"/jobs/{job['id']}/result").json()
    data = ct.encode_slot(gains)

    r = rig.http.post(f"/jobs/{job['id']}/deploy", json=target(rig.sim), headers=AUTH)
    assert r.status_code == 200, r.text
    rep = r.json()
    assert rep["verified"] is True and rep["armed"] is True and rep["job_verified"] is True
    assert rep["crc32"] == ct.crc32(data) and rep["crc32_hex"] == f"{ct.crc32(data):08x}"
    assert rep["bytes"] == len(data) and rep["packets"] > len(data) // 1024 and rep["retries"] == 0
    assert 0 < rep["duration_s"] < 30 and rep["forced"] is False and rep["deployment_id"] is not None

    status = rig.http.get("/gateway/telemetry", params={"port": rig.sim}, headers=AUTH).json()
    assert status["state"] == "armed" and status["tick"] == 0

    r = rig.http.post("/gateway/run", json=target(rig.sim, realtime=True), headers=AUTH)
    assert r.status_code == 200, r.text
    assert r.json()["state"] == "running" and r.json()["port"] == rig.sim
    seen: list[dict[str, Any]] = []
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        r = rig.http.get("/gateway/telemetry", params={"port": rig.sim, "device_id": 1}, headers=AUTH)
        assert r.status_code == 200, r.text
        seen.append(r.json())
        if seen[-1]["state"] != "running":
            break
        time.sleep(0.1)
    final = seen[-1]
    ticks = [t["tick"] for t in seen]
    assert final["state"] == "done", final
    assert ticks == sorted(ticks) and any(0 < t < final["tick"] for t in ticks), ticks  # progress seen
    assert final["tick"] == len(gains["time"]) - 1
    solver_error = result["verification"]["max_tracking_error"]
    assert final["worst_tracking_error"] == pytest.approx(solver_error, rel=0.10)
    assert len(final["q"]) == 2
    assert "tolerance_exceeded" not in final["flags"] and "diverged" not in final["flags"]

    # through the glob's symlink to the same device (same lock), then stop
    r = rig.http.post(f"/jobs/{job['id']}/deploy", json=target(rig.sim_link), headers=AUTH)
    assert r.status_code == 200 and r.json()["crc32"] == rep["crc32"]
    r = rig.http.post("/gateway/run", json=target(rig.sim, realtime=True), headers=AUTH)
    assert r.status_code == 200 and r.json()["state"] == "running"
    r = rig.http.post("/gateway/stop", json=target(rig.sim), headers=AUTH)
    assert r.status_code == 200 and r.json()["state"] == "stopped", r.text

    rows = rig.http.get(f"/jobs/{job['id']}/deployments").json()["items"]
    ok = [row for row in rows if row["outcome"] == "verified"]
    assert [row["port"] for row in ok[:2]] == [rig.sim_link, rig.sim]  # newest first
    assert ok[1]["crc32"] == rep["crc32"] and ok[1]["bytes"] == len(data) and ok[1]["armed"] is True
    assert ok[1]["packets"] == rep["packets"] and ok[1]["duration_s"] == pytest.approx(rep["duration_s"])
    assert ok[1]["id"] == rep["deployment_id"] and ok[1]["forced"] is False and ok[1]["error"] is None


def test_unverified_controller_needs_force_and_a_reason(rig: Rig) -> None:
    job = rig.unverified_job["id"]
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.sim), headers=AUTH)
    assert r.status_code == 409 and "did not pass verification" in r.json()["detail"], r.text
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.sim, force=True), headers=AUTH)
    assert r.status_code == 422 and r.json()["detail"][0]["field"] == "reason", r.text
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.sim, force=True, reason="   "), headers=AUTH)
    assert r.status_code == 422
    reason = "bench test of the unverified Algorithm-1 law, arm unpowered"
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.sim, force=True, reason=reason), headers=AUTH)
    assert r.status_code == 200, r.text
    rep = r.json()
    assert rep["verified"] is True and rep["forced"] is True and rep["job_verified"] is False
    assert rep["reason"] == reason

    listing = rig.http.get(f"/jobs/{job}/deployments").json()
    assert listing["total"] == 4
    rows = listing["items"]
    assert [(row["outcome"], row["status_code"]) for row in rows] == [
        ("verified", 200),
        ("refused", 422),
        ("refused", 422),
        ("refused", 409),
    ]
    assert rows[0]["forced"] is True and rows[0]["reason"] == reason and rows[0]["job_verified"] is False
    assert rows[0]["crc32"] == rep["crc32"] and rows[0]["crc32_hex"] == rep["crc32_hex"]
    assert rows[3]["forced"] is False and rows[3]["crc32"] is None and "verification" in rows[3]["error"]
    times = [row["created_at"] for row in rows]
    assert times == sorted(times, reverse=True)


def test_gateway_failures_are_502_or_504_and_recorded(rig: Rig) -> None:
    job = rig.verified_job["id"]
    t0 = time.monotonic()
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.silent_link), headers=AUTH)
    assert r.status_code == 504, r.text
    assert r.json()["error_type"] == "NoAnswerError" and "no valid answer" in r.json()["detail"]
    assert time.monotonic() - t0 < 10
    timeout_id = r.json()["deployment_id"]

    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.sim, device_id=9), headers=AUTH)
    assert r.status_code == 504 and r.json()["error_type"] == "NoAnswerError"

    r = rig.http.post(f"/jobs/{job}/deploy", json=target(rig.wrong.port), headers=AUTH)
    assert r.status_code == 502, r.text
    assert r.json()["error_type"] == "WrongDofError" and "3" in r.json()["detail"]
    wrong_id = r.json()["deployment_id"]

    r = rig.http.post("/gateway/run", json=target(rig.wrong.port), headers=AUTH)  # nothing armed
    assert r.status_code == 502 and r.json()["error_type"] == "DeviceError", r.text
    assert "refused run" in r.json()["detail"]
    assert rig.http.post("/gateway/stop", json=target(rig.silent_link), headers=AUTH).status_code == 504

    link_dir = os.path.dirname(rig.silent_link)
    r = rig.http.post(f"/jobs/{job}/deploy", json=target(f"{link_dir}/not-a-device"), headers=AUTH)
    assert r.status_code == 502 and r.json()["error_type"] == "PortError", r.text

    rows = rig.http.get(f"/jobs/{job}/deployments", params={"limit": 4}).json()["items"]
    assert [row["outcome"] for row in rows] == ["failed", "failed", "timeout", "timeout"]
    assert rows[1]["id"] == wrong_id and rows[1]["error_type"] == "WrongDofError"
    assert rows[3]["id"] == timeout_id and rows[3]["status_code"] == 504 and rows[3]["crc32"] is None
    assert rows[3]["duration_s"] > 0

    # job and history lookups
    missing = "00000000-0000-0000-0000-000000000000"
    assert rig.http.post(f"/jobs/{missing}/deploy", json=target(rig.sim), headers=AUTH).status_code == 404
    assert rig.http.get(f"/jobs/{missing}/deployments").status_code == 404


def test_busy_port_is_409(rig: Rig) -> None:
    settings = Settings(data_dir=rig.svc.data_dir)
    with port_lock(settings, rig.sim_link):  # held as if another process were uploading
        r = rig.http.get("/gateway/telemetry", params={"port": rig.sim}, headers=AUTH)
        assert r.status_code == 409 and "busy" in r.json()["detail"]
        ports = {p["port"]: p for p in rig.http.get("/gateway/ports", headers=AUTH).json()["ports"]}
        assert ports[rig.sim]["busy"] is True and ports[rig.sim]["answer"] is None
    assert rig.http.get("/gateway/telemetry", params={"port": rig.sim}, headers=AUTH).status_code == 200
