"""What a failed job stores is a public reason (app.schemas.errors): an exception nobody raised on
purpose is stored as its class name only, its own words go to the worker's log; a
:class:`PublicError`'s reason is stored as it is."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from app.schemas.errors import PublicError, internal_reason, public_error
from app.services.errors import Conflict
from tests.api.harness import REPO, quick_job

RAISE = (
    "import sys, worker.child as c\n"
    "from app.schemas.errors import PublicError\n"
    "def solve(document, progress):\n"
    "    raise {exc}\n"
    "c._load_solver = lambda: solve\n"
    "sys.exit(c.main(sys.argv[1:]))\n"
)


def _child_error(exc: str) -> dict:
    """The last message of a real child whose solver raises ``exc`` (Python source)."""
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-c", RAISE.format(exc=exc), str(write_fd), "0"],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        pass_fds=(write_fd,),
    )
    os.close(write_fd)
    assert proc.stdin is not None
    proc.stdin.write(b"{}")
    proc.stdin.close()
    with os.fdopen(read_fd, encoding="utf-8") as fh:
        messages = [json.loads(line) for line in fh]
    assert proc.wait(timeout=60) == 2
    assert messages[-1]["type"] == "error"
    return messages[-1]


def test_the_child_sends_a_public_reason_and_keeps_the_text_for_the_log() -> None:
    bug = _child_error("KeyError('links.secret_internal_name')")
    assert bug["kind"] == "KeyError" and bug["message"] == internal_reason("KeyError")
    assert bug["message"] == "internal error in the solver (KeyError); the details are in the worker's log"
    assert "secret_internal_name" in bug["traceback"] and "secret_internal_name" not in bug["message"]
    meant = _child_error("PublicError('the arm cannot hold its own weight at t = 0.4 s')")
    assert meant["message"] == "the arm cannot hold its own weight at t = 0.4 s"


def test_service_errors_are_public_errors_and_stored_text_reads_the_same() -> None:
    assert isinstance(Conflict("job running"), PublicError) and Conflict("job running").reason == "job running"
    leak = "AttributeError: 'NoneType' object has no attribute 'shape'"
    assert public_error(leak) == internal_reason("AttributeError")
    assert public_error("Traceback (most recent call last):\n  ...") == (
        "internal error in the solver; the details are in the worker's log"
    )
    assert public_error("time limit exceeded (300 s); solver stopped") == "time limit exceeded (300 s); solver stopped"


def test_a_failed_result_with_exception_text_is_stored_with_the_public_reason(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from app.db.migrate import upgrade
    from app.db.repo import JobStore
    from app.settings import Settings
    from worker.supervisor import Attempt

    settings = Settings(data_dir=tmp_path, env="test")
    upgrade(settings.resolved_database_url)
    store = JobStore.from_url(settings.resolved_database_url)
    try:
        job, _ = store.create(quick_job("pipeline caught a bug"))
        claim = store.claim(job.id, "test-worker")
        assert claim is not None
        leak = "IndexError: index 7 is out of bounds for axis 0 with size 7"
        attempt = Attempt(store, settings, claim, threading.Event())
        with caplog.at_level(logging.ERROR, logger="dlcc.worker"):
            outcome = attempt._conclude({"type": "result", "result": {"status": "failed", "message": leak}}, 0)
        row = store.get(job.id, full=True)
    finally:
        store.dispose()
    assert outcome == row.status == "failed"
    assert row.error == row.result["message"] == internal_reason("IndexError")
    assert leak in caplog.text
