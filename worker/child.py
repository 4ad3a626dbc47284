"""The solver child process: ``python -m worker.child FD [MEMORY_LIMIT]``.

Imports the solver pipeline, says ``ready``, then reads the job document (JSON) from stdin (so a
spare child, :mod:`worker.spares`, waits there already imported), runs the pipeline and writes
JSON lines to file descriptor ``FD`` (stdout is left to the numerical libraries).
``MEMORY_LIMIT`` (bytes, 0 = none) becomes the process's address-space limit (``RLIMIT_AS``),
set before the numerical libraries are imported: an allocation beyond it fails (``MemoryError``,
reported as kind ``memory``) or kills the process, and either way the job fails with that reason.

- ``{"type": "progress", "stage", "fraction", "iteration", "message"}`` (throttled)
- ``{"type": "result", "result": {...}}``: the result document, serialised once here through
  :class:`app.schemas.ResultDocument` (so what the store keeps is a well-formed document)
- ``{"type": "error", "kind": "spec" | "memory" | <exception name>, "field", "message"}``: for
  an exception name, ``message`` is public (:mod:`app.schemas.errors`) and ``traceback`` the
  exception's own text, for the worker's log

The supervisor owns cancellation and the time limit: it kills this process. Once it has sent
its final message the process ends at once (:func:`exit_now`, no interpreter finalization), and a
child that still lingers is killed by the supervisor after a short grace
(:data:`worker.supervisor.EXIT_GRACE_S`).
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from typing import Any

from app.db.jsonsafe import jsonable

PROGRESS_MIN_INTERVAL = 0.1


Solver = Callable[[dict[str, Any], Callable[[Any], None]], dict[str, Any]]


def _load_solver() -> Solver:
    """The pipeline (imported here: the slow part of start-up, after the priority is lowered),
    wrapped to serialise its :class:`~app.schemas.ResultDocument` once: the wire form the store
    keeps."""
    from app.solver.pipeline import solve

    def run(document: dict[str, Any], progress: Callable[[Any], None]) -> dict[str, Any]:
        return solve(document, progress).to_json()

    return run


class _Channel:
    def __init__(self, fd: int) -> None:
        self._fh = os.fdopen(fd, "w", buffering=1, encoding="utf-8")
        self._last = 0.0
        self._stage = ""

    def send(self, msg: dict[str, Any]) -> None:
        self._fh.write(json.dumps(jsonable(msg), allow_nan=False) + "\n")
        self._fh.flush()

    def progress(self, p: Any) -> None:
        now = time.monotonic()
        stage = str(getattr(p, "stage", ""))
        if stage == self._stage and now - self._last < PROGRESS_MIN_INTERVAL:
            return
        self._last, self._stage = now, stage
        self.send(
            {
                "type": "progress",
                "stage": stage,
                "fraction": float(getattr(p, "fraction", 0.0)),
                "iteration": int(getattr(p, "iteration", 0)),
                "message": str(getattr(p, "message", "")),
            }
        )


def _lower_priority() -> None:
    """Solves are batch work: let the API and the supervisors win the CPU on a small machine."""
    from app.settings import get_settings

    try:
        os.nice(get_settings().solver_nice)
    except OSError:
        pass


def _function_cache() -> None:
    """Compiled NLP derivative functions are shared by every worker under the data dir
    (:mod:`app.solver.nlp.compiled`), unless the environment names another cache."""
    from app.settings import get_settings

    os.environ.setdefault("DLCC_FUNCTION_CACHE", str(get_settings().data_dir.resolve() / "functions"))


MEMORY_MARKERS = (
    "MemoryError",
    "bad_alloc",
    "failed to map segment",
    "Cannot allocate memory",
    "Memory allocation still failed",  # OpenBLAS, before it exits(1)
)


def is_memory_failure(text: str) -> bool:
    """Does an error text say that an allocation was refused?"""
    return any(m in text for m in MEMORY_MARKERS)


def limit_memory(limit_bytes: int) -> None:
    """Cap this process's address space at ``limit_bytes`` (no-op for 0 or where unsupported).

    OpenBLAS reserves a buffer per thread and per core: under an address-space cap its thread
    count must not follow the machine's core count, so it defaults to one thread here."""
    if limit_bytes <= 0:
        return
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))
    except (ImportError, ValueError, OSError):
        pass


def main(argv: list[str]) -> int:
    from app.procutil import die_with_parent

    die_with_parent()
    limit = int(argv[1]) if len(argv) > 1 else 0
    limit_memory(limit)
    _lower_priority()
    _function_cache()
    channel = _Channel(int(argv[0]))
    try:
        solve = _load_solver()
        channel.send({"type": "ready"})
        document = json.loads(sys.stdin.read())  # after the imports: a spare waits here (worker.spares)
        result = solve(document, channel.progress)
    except MemoryError:
        channel.send({"type": "error", "kind": "memory", "message": f"memory limit exceeded ({limit} bytes)"})
        return 3
    except Exception as exc:  # reported to the supervisor, which records the job as failed
        from app.schemas.errors import PublicError, internal_reason
        from app.solver.errors import SpecError

        if limit and is_memory_failure(f"{type(exc).__name__}: {exc}"):
            channel.send({"type": "error", "kind": "memory", "message": f"{type(exc).__name__}: {exc}"[:2000]})
        elif isinstance(exc, SpecError):
            channel.send({"type": "error", "kind": "spec", "field": exc.field, "message": exc.reason})
        else:  # the exception's own words only in the traceback, which the supervisor logs
            public = exc.reason if isinstance(exc, PublicError) else internal_reason(type(exc).__name__)
            channel.send(
                {
                    "type": "error",
                    "kind": type(exc).__name__,
                    "message": public,
                    "traceback": traceback.format_exc()[-4000:],
                }
            )
        return 2
    try:
        channel.send({"type": "result", "result": result})
    except MemoryError:
        del result
        channel.send({"type": "error", "kind": "memory", "message": f"memory limit exceeded ({limit} bytes)"})
        return 3
    return 0


def exit_now(code: int) -> None:
    """End the process without the interpreter's finalization (everything was sent and
    flushed). Under an address-space limit that an allocation has already hit, finalization can
    spin for minutes (the cyclic garbage collector retrying as frees and allocations fail);
    nothing in it matters to a one-shot child."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # a closed or broken stream: nothing left to keep
            pass
    os._exit(code)


if __name__ == "__main__":
    exit_now(main(sys.argv[1:]))
