"""The solver child process on its own: ``python -m worker.child FD`` reads a job document on
stdin and writes JSON lines on FD; its result is a result document serialised once, so reading
it back as a :class:`ResultDocument` and writing it again changes nothing."""

from __future__ import annotations

import json
import os
import subprocess
import sys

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
