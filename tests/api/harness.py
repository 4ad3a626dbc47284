"""Real service processes for tests and benchmarks: uvicorn API and worker processes on a
temporary data directory (SQLite files) or on given database/queue URLs."""

from __future__ import annotations

import collections
import copy
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import httpx

from app.cli.service import api_command

REPO = Path(__file__).resolve().parents[2]
TOKEN = "test-token-Kq3vZ8pW1xYb7N2mR5tL0cJ9hF4dG6sA"  # >= 32 random bytes' worth (item 16)
AUTH = {"Authorization": f"Bearer {TOKEN}"}
API = "/api/v1"

SEED = {
    "name": "seed arm, harmonic path (quick)",
    "robot": {
        "type": "planar",
        "links": [
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
            {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166},
        ],
        "gravity": 9.81,
    },
    "actuators": [{"stall_torque": 50.0, "no_load_speed": 5.6}, {"stall_torque": 50.0, "no_load_speed": 5.6}],
    "trajectory": {
        "type": "harmonic",
        "joints": [{"amplitude": 1, "frequency": 1}, {"amplitude": 1, "frequency": 1, "phase": 1.5707963}],
        "duration": 1,
    },
    "tolerance": 0.1,
    "final_state": "free",
    "weights": {"Q": 0.1, "R": 1.0},
    "payload": {"mode": "maximize"},
    "discretization": {"elements": 10, "degree": 3},
}


def small_job(name: str = "quick") -> dict[str, Any]:
    doc = copy.deepcopy(SEED)
    doc["name"] = name
    return doc


def quick_job(name: str = "quick open-loop") -> dict[str, Any]:
    """The seed arm with the open-loop controller and no robustness runs: a ~2 s real solve."""
    doc = small_job(name)
    doc["controller"] = {"type": "open-loop"}
    doc["verification"] = {"robustness": False}
    return doc


def slow_job(elements: int = 200, name: str = "slow") -> dict[str, Any]:
    doc = small_job(name)
    doc["discretization"] = {"elements": elements, "degree": 3}
    return doc


CHECK_TIMEOUT_S = 120.0  # DLCC_VALIDATION_TIMEOUT of the test services unless a test sets its own


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Service:
    """An API process and worker processes sharing one data directory / database / queue."""

    def __init__(self, data_dir: Path, **settings: Any) -> None:
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("DLCC_") or k in _PASS}
        self.env.update(
            {
                "DLCC_DATA_DIR": str(self.data_dir),
                "DLCC_API_TOKEN": TOKEN,
                "DLCC_ENV": "test",
                "PYTHONUNBUFFERED": "1",
                # the checks run niced: with the suite's two processes keeping both cores busy a
                # check can take a while in wall time, which is not what these tests are about
                "DLCC_VALIDATION_TIMEOUT": str(CHECK_TIMEOUT_S),
                "DLCC_VALIDATION_WORKERS": "1",  # one checker process per test service (each imports the solver)
            }
        )
        for k, v in settings.items():
            self.env[f"DLCC_{k.upper()}"] = str(v)
        self.api: subprocess.Popen[bytes] | None = None
        self.workers: list[subprocess.Popen[bytes]] = []
        self._logs: list[Any] = []
        self.base = f"http://127.0.0.1:{self.port}"

    # ------------------------------------------------------------------ processes
    def _spawn(self, args: list[str], log_name: str) -> subprocess.Popen[bytes]:
        log = open(self.data_dir / log_name, "ab")  # closed in stop()
        self._logs.append(log)
        return subprocess.Popen(
            [sys.executable, *args], cwd=REPO, env=self.env, stdout=log, stderr=subprocess.STDOUT
        )

    def migrate(self) -> None:
        subprocess.run(
            [sys.executable, "-m", "app.cli", "db", "upgrade"],
            cwd=REPO,
            env=self.env,
            check=True,
            capture_output=True,
        )

    def start_api(self, timeout: float = 30.0) -> subprocess.Popen[bytes]:
        limit = int(self.env.get("DLCC_MAX_CONNECTIONS", "512"))
        cmd = api_command("127.0.0.1", self.port, access_log=False, max_connections=limit)  # as `dlcc serve` runs it
        self.api = self._spawn(cmd[1:], "api.log")
        self.wait_http(timeout)
        return self.api

    def start_worker(self, concurrency: int = 1) -> subprocess.Popen[bytes]:
        p = self._spawn(
            ["-m", "worker", "--concurrency", str(concurrency)], f"worker-{len(self.workers)}.log"
        )
        self.workers.append(p)
        return p

    def wait_http(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.api is not None and self.api.poll() is not None:
                raise RuntimeError(f"API exited with {self.api.returncode}:\n{self.log('api.log')}")
            try:
                if httpx.get(f"{self.base}{API}/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise TimeoutError(f"API not up after {timeout} s:\n{self.log('api.log')}")

    def kill_api(self, sig: int = signal.SIGKILL) -> None:
        if self.api is not None and self.api.poll() is None:
            self.api.send_signal(sig)
            self.api.wait(timeout=15)

    def log(self, name: str) -> str:
        path = self.data_dir / name
        return path.read_text(errors="replace")[-6000:] if path.exists() else ""

    def worker_logs(self, until: str | None = None, timeout: float = 15.0) -> str:
        """The workers' logs; with ``until``, read again (up to ``timeout`` s) until that text is
        in them: a worker logs an attempt's outcome just after the database has it."""
        deadline = time.monotonic() + timeout
        while True:
            logs = "\n".join(self.log(f"worker-{i}.log") for i in range(len(self.workers)))
            if until is None or until in logs or time.monotonic() > deadline:
                return logs
            time.sleep(0.1)

    def stop(self) -> None:
        procs = [p for p in [self.api, *self.workers] if p is not None]
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)
        for log in self._logs:
            log.close()

    # ------------------------------------------------------------------ HTTP
    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.base + API, timeout=30)

    def submit(self, client: httpx.Client, document: dict[str, Any], **headers: str) -> dict[str, Any]:
        r = client.post("/jobs", json=document, headers={**AUTH, **headers})
        assert r.status_code == 202, r.text
        return r.json()

    def wait_status(
        self,
        client: httpx.Client,
        job_id: str,
        statuses: Iterable[str],
        timeout: float = 120.0,
        poll: float = 0.05,
    ) -> dict[str, Any]:
        wanted = set(statuses)
        deadline = time.monotonic() + timeout
        job: dict[str, Any] = {}
        while time.monotonic() < deadline:
            job = client.get(f"/jobs/{job_id}").json()
            if job.get("status") in wanted:
                return job
            time.sleep(poll)
        raise TimeoutError(f"job {job_id} not in {wanted} after {timeout} s: {job}\n{self.worker_logs()}")

    def wait_mid_solve(self, client: httpx.Client, job_id: str, timeout: float = 120.0) -> dict[str, Any]:
        """Running, with the solver child reporting a stage: the NLP is being solved."""
        deadline = time.monotonic() + timeout
        job: dict[str, Any] = {}
        while time.monotonic() < deadline:
            job = client.get(f"/jobs/{job_id}").json()
            if job["status"] == "running" and job["stage"] not in ("", "starting", "queued"):
                return job
            assert job["status"] in ("queued", "running"), job
            time.sleep(0.05)
        raise TimeoutError(f"job {job_id} not mid-solve after {timeout} s: {job}\n{self.worker_logs()}")


_PASS = {"DLCC_REQUIRE_SERVICES"}


def stored_results_service(data_dir: Path, jobs: dict[Any, tuple[dict[str, Any], dict[str, Any]]],
                           **settings: Any) -> Service:  # fmt: skip
    """An API process (no worker) whose database already holds ``jobs`` (key -> (job document,
    result document)) as succeeded: pages and downloads of solver outputs without solving.
    ``svc.ids`` maps each key to its job id."""
    from app.db.repo import JobStore

    svc = Service(data_dir, **settings)
    svc.migrate()
    store = JobStore.from_url(f"sqlite:///{svc.data_dir / 'dlcc.db'}")
    svc.ids = {}  # type: ignore[attr-defined]
    for key, (job, result) in jobs.items():
        row, _ = store.create(job, name=job.get("name", str(key)))
        claim = store.claim(row.id, "test-worker")
        assert claim is not None and store.finish(claim, "succeeded", result, None)
        svc.ids[key] = row.id  # type: ignore[attr-defined]
    store.dispose()
    svc.start_api()
    return svc


def assert_each_succeeded_once(svc: Service, ids: list[str]) -> None:
    """Each job of ``ids`` has exactly one "-> succeeded" line in the workers' logs (one solve,
    no duplicate delivery), and the jobs were spread over at least two worker processes."""
    done = collections.Counter(re.findall(r"job (\S+): attempt \d+ -> succeeded", svc.worker_logs()))
    assert set(done) == set(ids) and set(done.values()) == {1}, "each job solved exactly once"
    per_worker = [svc.log(f"worker-{i}.log").count("-> succeeded") for i in range(len(svc.workers))]
    assert sum(per_worker) == len(ids) and sum(1 for n in per_worker if n) >= 2, per_worker


def solver_children(worker_pid: int) -> list[int]:
    """Pids of live ``worker.child`` processes whose parent is ``worker_pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmd = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == worker_pid and b"worker.child" in cmd and " Z " not in stat.rsplit(")", 1)[1][:4]:
            out.append(int(entry.name))
    return out


def job_child(svc: Service, job_id: str) -> int:
    """Pid of the solver child that ran ``job_id`` (the worker logs it when the attempt starts;
    the worker's other children are spares waiting for the next job, worker.spares)."""
    found = re.findall(rf"job {re.escape(job_id)}: solver child (\d+)", svc.worker_logs())
    assert found, f"no solver child logged for job {job_id}"
    return int(found[-1])


def pid_alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"
