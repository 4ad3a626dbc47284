"""Spare solver children (worker.spares): started and imported ahead of their job, one process per
job all the same, and alive however long the thread that took them lives."""

from __future__ import annotations

import json
import os
import select
import threading
import time
from pathlib import Path

from app.settings import Settings
from tests.api.harness import pid_alive, quick_job
from worker.spares import SolverChild, Spares


def _take(spares: Spares, timeout: float = 60.0) -> SolverChild:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        child = spares.take()
        if child is not None:
            return child
        time.sleep(0.05)
    raise TimeoutError("no spare child became ready")


def _first_message(fd: int, timeout: float) -> dict:
    ready, _, _ = select.select([fd], [], [], timeout)
    assert ready, f"no message within {timeout} s"
    line = b""
    while not line.endswith(b"\n"):
        line += os.read(fd, 1)
    return json.loads(line)


def test_a_spare_is_imported_before_its_job_and_survives_the_thread_that_took_it(tmp_path: Path) -> None:
    spares = Spares(Settings(data_dir=tmp_path, env="test"), 1)
    spares.start()
    try:
        taken: list[SolverChild] = []
        t = threading.Thread(target=lambda: taken.append(_take(spares)))  # a job's thread: ends at once
        t.start()
        t.join(70)
        (child,) = taken
        # the imports are done before any document was written: "ready" is already in the pipe
        assert _first_message(child.messages_fd, 60.0) == {"type": "ready"}
        time.sleep(0.5)
        assert child.proc.poll() is None, "the spare died with the thread that took it"
        replacement = _take(spares)  # started in the background by the spares' own thread
        assert replacement.proc.pid != child.proc.pid
        # the taken spare solves its job as a fresh child would
        assert child.proc.stdin is not None
        child.proc.stdin.write(json.dumps(quick_job("on a spare")).encode())
        child.proc.stdin.close()
        with os.fdopen(child.messages_fd, encoding="utf-8") as fh:
            messages = [json.loads(line) for line in fh]
        assert child.proc.wait(timeout=120) == 0
        assert messages[-1]["type"] == "result" and messages[-1]["result"]["status"] == "succeeded"
        assert messages[-1]["result"]["bounds"]["open_loop_dlcc_kg"] > 0
        spares._ready.appendleft(replacement)  # hand it back: close() must kill the waiting ones
    finally:
        spares.close()
    assert not pid_alive(replacement.proc.pid), "close() leaves no spare behind"


def test_a_spare_that_died_while_waiting_is_discarded(tmp_path: Path) -> None:
    spares = Spares(Settings(data_dir=tmp_path, env="test"), 1)
    spares.start()
    try:
        deadline = time.monotonic() + 60
        while not spares._ready and time.monotonic() < deadline:
            time.sleep(0.05)
        dead = spares._ready[0]
        dead.proc.kill()  # e.g. the OOM killer, while it waited for a job
        dead.proc.wait(10)
        child = _take(spares)
        assert child.proc.pid != dead.proc.pid and child.proc.poll() is None
        spares._ready.appendleft(child)
    finally:
        spares.close()
    assert not pid_alive(child.proc.pid)
