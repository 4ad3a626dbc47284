"""``dlcc serve`` as a user starts it, twice on one data directory (issue 30, item 9): Alembic's
set-up lines ("setup plugin ...", seven of them at every start, and "Context impl ...") are not in
the INFO log any more, while the migrations' own "Running upgrade" lines still are."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx

from tests.api.harness import REPO, Service

QUIET = ("setup plugin", "Context impl", "Will assume non-transactional DDL")


def _start_and_stop(svc: Service, log_path: Path) -> str:
    """One ``dlcc serve`` (API and one worker) until /health answers, then Ctrl-C; its log."""
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", "serve", "--port", str(svc.port), "--workers", "1"],
            cwd=REPO,
            env=svc.env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        try:
            deadline = time.monotonic() + 60
            while True:
                assert proc.poll() is None, log_path.read_text()
                assert time.monotonic() < deadline, log_path.read_text()
                try:
                    if httpx.get(f"{svc.base}/health", timeout=2).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                time.sleep(0.2)
            time.sleep(1.0)  # the worker's start-up lines too
        finally:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return log_path.read_text()


def test_serve_keeps_alembic_set_up_lines_out_of_the_info_log(tmp_path: Path) -> None:
    svc = Service(tmp_path / "svc")
    first = _start_and_stop(svc, tmp_path / "first.log")
    assert "Running upgrade  -> 0001_jobs" in first, first  # Alembic's INFO lines do reach this log
    assert "dlcc serve: http://" in first, first
    second = _start_and_stop(svc, tmp_path / "second.log")
    assert "dlcc serve: http://" in second and "Running upgrade" not in second, second  # already current
    for log in (first, second):
        for words in QUIET:
            assert words not in log, (words, log)
