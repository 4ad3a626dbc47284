"""``dlcc serve``: API plus embedded workers in one command; migrations at start; a dead
worker is restarted; SIGINT drains the running job, a second SIGINT stops now."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.api.harness import REPO, Service, quick_job, slow_job


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
                cmd = (entry / "cmdline").read_bytes()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid and b"-m\x00worker\x00" in cmd:
                out.append(int(entry.name))
    return out


def _serve(svc: Service, workers: int) -> subprocess.Popen[bytes]:
    log = open(svc.data_dir / "serve.log", "ab")  # closed by Service.stop()
    svc._logs.append(log)
    args = [
        "-m",
        "app.cli",
        "serve",
        "--port",
        str(svc.port),
        "--workers",
        str(workers),
        "--no-access-log",
    ]
    return subprocess.Popen(
        [sys.executable, *args], cwd=REPO, env=svc.env, stdout=log, stderr=subprocess.STDOUT
    )


@pytest.mark.slow
def test_serve_restarts_dead_workers_and_drains_on_sigint(service_factory) -> None:
    svc: Service = service_factory()
    proc = _serve(svc, workers=1)
    try:
        svc.wait_http(60)
        deadline = time.monotonic() + 20
        while not _children(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        (first,) = _children(proc.pid)
        subprocess.run(["kill", "-9", str(first)], check=True)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and (not _children(proc.pid) or _children(proc.pid) == [first]):
            time.sleep(0.1)
        assert _children(proc.pid) and first not in _children(proc.pid), "worker restarted"

        with svc.client() as c:
            job = svc.submit(c, slow_job(60, "drained"))
            svc.wait_mid_solve(c, job["id"], timeout=60)
            proc.send_signal(signal.SIGINT)  # drain: the running job finishes
            assert proc.wait(timeout=240) == 0
        said = svc.log("serve.log")
        # one Ctrl-C says what the drain waits for: the running job by id, and the processes
        assert f"waiting for 1 running job(s) to finish: {job['id']}" in said, said
        assert "worker-1" in said and "stopped; all stopped" in said, said
        svc.start_api()
        with svc.client() as c:
            assert c.get(f"/jobs/{job['id']}").json()["status"] == "succeeded"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=30)


@pytest.mark.slow
def test_serve_workers_zero_is_api_only(service_factory) -> None:
    svc: Service = service_factory()
    proc = _serve(svc, workers=0)
    try:
        svc.wait_http(60)
        assert not _children(proc.pid)
        with svc.client() as c:
            job = svc.submit(c, quick_job("stays queued"))
            time.sleep(1)
            assert c.get(f"/jobs/{job['id']}").json()["status"] == "queued"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=30) == 0
        with pytest.raises(httpx.HTTPError):
            httpx.get(f"{svc.base}/api/v1/health", timeout=1)
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.full  # make test-all only: a long process-control run
@pytest.mark.slow
def test_serve_second_sigint_stops_now_and_hands_the_job_back(service_factory) -> None:
    svc: Service = service_factory()
    proc = _serve(svc, workers=1)
    try:
        svc.wait_http(60)
        with svc.client() as c:
            # long enough (~3 s of solving) that both signals land while the solve runs
            job = svc.submit(c, slow_job(60, "interrupted"))
            svc.wait_mid_solve(c, job["id"], timeout=60)
            t0 = time.monotonic()
            proc.send_signal(signal.SIGINT)
            time.sleep(0.3)
            proc.send_signal(signal.SIGINT)  # stop now
            assert proc.wait(timeout=20) == 0
            assert time.monotonic() - t0 < 8
        svc.start_api()
        with svc.client() as c:
            back = c.get(f"/jobs/{job['id']}").json()
            assert back["status"] == "queued" and back["attempts"] == 1, back
            svc.start_worker()
            done = svc.wait_status(c, job["id"], {"succeeded", "failed", "infeasible"}, timeout=120)
            assert done["status"] == "succeeded" and done["attempts"] == 2
    finally:
        if proc.poll() is None:
            proc.kill()


def test_serve_on_a_busy_port_fails_fast_with_one_line(tmp_path: Path) -> None:
    """Issue 13, item 19: the second server used to restart its API forever while its workers
    joined the first server's queue."""
    import os
    import socket

    from tests.api.harness import TOKEN

    busy = socket.socket()
    busy.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    env = {k: v for k, v in os.environ.items() if not k.startswith("DLCC_")}
    env.update({"DLCC_DATA_DIR": str(tmp_path), "DLCC_API_TOKEN": TOKEN, "DLCC_ENV": "test"})
    try:
        t0 = time.monotonic()
        done = subprocess.run(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--workers", "1"],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        elapsed = time.monotonic() - t0
    finally:
        busy.close()
    lines = [line for line in done.stderr.splitlines() if line.startswith("dlcc serve:")]
    assert done.returncode == 2 and elapsed < 20
    assert lines == [f"dlcc serve: 127.0.0.1:{port} is already in use (another dlcc serve?); use --port"]
    assert "Traceback" not in done.stderr and not (tmp_path / "dlcc.db").exists()  # nothing started
