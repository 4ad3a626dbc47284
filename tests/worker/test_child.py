"""The solver child process on its own: ``python -m worker.child FD`` reads a job document on
stdin and writes JSON lines on FD; its result is a result document serialised once, so reading
it back as a :class:`ResultDocument` and writing it again changes nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from app.schemas import ResultDocument
from tests.api.harness import REPO, quick_job


def test_child_writes_a_well_formed_result_document() -> None:
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "worker.child", str(write_fd)],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        pass_fds=(write_fd,),
    )
    os.close(write_fd)
    document = quick_job("child alone")
    assert proc.stdin is not None
    proc.stdin.write(json.dumps(document).encode())
    proc.stdin.close()
    with os.fdopen(read_fd, encoding="utf-8") as fh:
        messages = [json.loads(line) for line in fh]
    assert proc.wait(timeout=120) == 0
    kinds = [m["type"] for m in messages]
    assert kinds[0] == "ready" and kinds[-1] == "result" and "progress" in kinds
    result = messages[-1]["result"]
    assert ResultDocument.from_json(result).to_json() == result
    assert result["status"] == "succeeded" and result["name"] == "child alone"
    assert result["controller"] == result["spec"]["controller"]["type"] == "open-loop"
    assert set(ResultDocument.model_fields) <= set(result)  # every typed field, null or not


def _run_child(limit_bytes: int, document: dict, timeout: float = 120) -> tuple[list[dict], float, int]:
    """A real child under ``limit_bytes``: its messages, the seconds from its last message to its
    exit, and its exit code."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "worker.child", str(write_fd), str(limit_bytes)],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        pass_fds=(write_fd,),
    )
    os.close(write_fd)
    assert proc.stdin is not None
    proc.stdin.write(json.dumps(document).encode())
    proc.stdin.close()
    messages, last = [], time.monotonic()
    with os.fdopen(read_fd, encoding="utf-8") as fh:
        for line in fh:
            messages.append(json.loads(line))
            last = time.monotonic()
    try:
        code = proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"the child did not exit {timeout} s after its last message {messages[-1:]}") from None
    return messages, time.monotonic() - last, code


@pytest.mark.parametrize("mib", [64, 200])
def test_a_child_over_a_very_low_memory_limit_reports_it_and_exits_at_once(mib: int) -> None:
    """Under 64-200 MiB the imports themselves fail: the child reports ``memory`` and ends at
    once. Before, it then spun for minutes in the interpreter's finalization (the garbage
    collector retrying as allocations failed), and the job waited for its time limit."""
    messages, linger, code = _run_child(mib << 20, quick_job("very low memory limit"))
    assert messages and messages[-1]["type"] == "error" and messages[-1]["kind"] == "memory", messages[-1:]
    assert code in (2, 3) and linger < 3.0, (code, linger)


def _attempt(tmp_path: Path, limit_bytes: int) -> tuple[str, float, str]:
    """One supervised attempt of a quick job under ``limit_bytes``, with a real child and a real
    SQLite store: its outcome, its duration (s) and the job's error."""
    from app.db.migrate import upgrade
    from app.db.repo import JobStore
    from app.settings import Settings
    from worker.supervisor import Attempt

    settings = Settings(data_dir=tmp_path, env="test", job_memory_limit=limit_bytes, job_time_limit=300)
    upgrade(settings.resolved_database_url)
    store = JobStore.from_url(settings.resolved_database_url)
    try:
        job, _ = store.create(quick_job("very low memory limit"))
        claim = store.claim(job.id, "test-worker")
        assert claim is not None
        t0 = time.monotonic()
        outcome = Attempt(store, settings, claim, threading.Event()).run()
        took = time.monotonic() - t0
        row = store.get(job.id, full=False)
    finally:
        store.dispose()
    assert outcome == row.status, (outcome, row.status)
    return outcome, took, row.error or ""


def test_a_job_under_a_very_low_memory_limit_fails_with_that_reason_in_bounded_time(tmp_path: Path) -> None:
    """128 MiB: OpenBLAS gives up on its buffer, says so on stderr and exits 1 without a message;
    the job fails with the memory reason in seconds, not at its time limit (300 s here)."""
    outcome, took, error = _attempt(tmp_path, 128 << 20)
    assert outcome == "failed" and took < 60, (outcome, took, error)
    assert "DLCC_JOB_MEMORY_LIMIT = 0.125 GiB): the solver could not start under it" in error, error


@pytest.mark.slow
@pytest.mark.parametrize("mib", [300, 480])
def test_a_child_stuck_allocating_at_its_limit_is_ended_as_a_memory_failure(tmp_path: Path, mib: int) -> None:
    """300 MiB (while loading the libraries) and 480 MiB (in IPOPT's first MUMPS factorization):
    OpenBLAS's buffer allocator spins on ``mmap`` when its 128 MiB buffer does not fit under the
    limit, and the child went silent until the time limit. The supervisor ends it after
    ``STALL_S`` s of silence at the limit, as a memory failure."""
    from worker.supervisor import STALL_S

    outcome, took, error = _attempt(tmp_path, mib << 20)
    assert outcome == "failed" and took < STALL_S + 45, (outcome, took, error)
    assert error.startswith("memory limit exceeded (DLCC_JOB_MEMORY_LIMIT = "), error
