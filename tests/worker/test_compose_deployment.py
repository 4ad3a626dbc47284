"""The docker compose deployment (issue 28, item 13): no public default password for PostgreSQL
or Redis (``dlcc compose-env`` makes fresh ones), and the workers share the data volume, hence
the metrics directory, with the API, their metric files named so that pids repeating across
containers cannot collide."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
COMPOSE = REPO / "docker" / "compose.yaml"


def _dlcc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("DLCC_")}
    code = "from app.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True)


def test_compose_env_writes_fresh_strong_passwords_once(tmp_path: Path) -> None:
    target = tmp_path / "docker" / ".env"
    r = _dlcc("compose-env", str(target), cwd=REPO)
    assert r.returncode == 0, r.stderr
    values = dict(line.split("=", 1) for line in target.read_text().splitlines())
    assert set(values) == {"POSTGRES_PASSWORD", "REDIS_PASSWORD"}
    assert values["POSTGRES_PASSWORD"] != values["REDIS_PASSWORD"]
    assert all(len(v) >= 43 and re.fullmatch(r"[A-Za-z0-9_-]+", v) for v in values.values())  # 32 bytes
    assert target.stat().st_mode & 0o777 == 0o600
    again = _dlcc("compose-env", str(target), cwd=REPO)
    assert again.returncode == 2 and "exists" in again.stderr
    assert dict(line.split("=", 1) for line in target.read_text().splitlines()) == values  # untouched


def test_compose_has_no_default_password_and_workers_share_the_data_volume() -> None:
    text = COMPOSE.read_text()
    assert ":-dlcc}" not in text
    for name in ("POSTGRES_PASSWORD", "REDIS_PASSWORD"):
        uses = re.findall(r"\$\{" + name + r"([^}]*)\}", text)
        assert uses and all(u.startswith(":?") for u in uses), (name, uses)  # required, no fallback
    compose = yaml.safe_load(text)
    data_dir = compose["x-dlcc-env"]["DLCC_DATA_DIR"]
    api_volumes = compose["services"]["api"]["volumes"]
    for worker in ("worker-1", "worker-2"):
        volumes = compose["services"][worker]["volumes"]
        assert f"dlcc-data:{data_dir}" in volumes and f"dlcc-data:{data_dir}" in api_volumes


def test_worker_metric_files_are_named_by_host_and_pid(tmp_path: Path) -> None:
    code = (
        "from app.settings import Settings\n"
        "from worker import metrics\n"
        f"metrics.configure(Settings(data_dir={str(tmp_path)!r}))\n"
        "metrics.attempt_ended('succeeded', 1.5)\n"
        "import os; print(os.getpid())\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("DLCC_", "PROMETHEUS_"))}
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env, capture_output=True, text=True, check=True)
    pid = r.stdout.strip()
    files = sorted(p.name for p in (tmp_path / "metrics").iterdir())
    assert files and all(f.endswith(f"_{socket.gethostname()}-{pid}.db") for f in files), files
    from prometheus_client import CollectorRegistry, generate_latest
    from prometheus_client.multiprocess import MultiProcessCollector

    registry = CollectorRegistry()
    MultiProcessCollector(registry, path=str(tmp_path / "metrics"))
    scrape = generate_latest(registry).decode()
    assert 'dlcc_worker_attempts_total{outcome="succeeded"} 1.0' in scrape
