"""Independent pieces of one job run side by side in forked processes.

A job's scenario simulations (the robust design's corners and samples, the report-only perturbed
plants) and its corner-plant bounds do not depend on each other; on a machine with several cores
they run at once. :func:`forked_map` forks ``processes`` workers from the calling process (so the
work, CasADi functions and tables included, is inherited, never pickled); only the results travel
back (pickled). Rules:

* ``DLCC_SOLVER_PROCESSES`` (environment, integer >= 1) caps the processes of one job; unset, the
  cap is the number of cores this process may run on, at most :data:`MAX_PROCESSES`. ``1`` runs
  everything in the calling process, in order (what a worker machine shared by many worker
  processes may want);
* processes that solve jobs side by side (``dlcc serve --workers N``, ``dlcc worker --concurrency
  N``, ``dlcc study --workers N``) split the cores between them (:func:`share_cores`) unless the
  variable is set;
* a daemonic process (which may not have children) and a single item also run in order;
* every forked worker gets ``PR_SET_PDEATHSIG`` (SIGKILL): when the job's process is killed
  (cancellation, time limit, memory) its workers die with it;
* results come back in the order of the items; an exception in one item is raised here.

:class:`BackgroundCall` runs one function in one forked child while the caller goes on (the
feasibility probe's question, asked beside the solve it is about); the caller polls for its
pickled value or kills it.

Each forked worker inherits the job process's address-space limit (``RLIMIT_AS``, the worker's
``DLCC_JOB_MEMORY_LIMIT``) separately; the pages they share with the parent are not copied.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import select
import signal
from collections.abc import Callable, Sequence
from typing import Any, Generic, TypeVar

PROCESSES_ENV = "DLCC_SOLVER_PROCESSES"
MAX_PROCESSES = 8

T = TypeVar("T")
R = TypeVar("R")

_work: tuple[Callable[[Any], Any], Sequence[Any]] | None = None  # inherited by the forked workers


def solver_processes() -> int:
    """The process cap of one job (see the module docstring)."""
    raw = os.environ.get(PROCESSES_ENV, "").strip()
    if raw:
        try:
            value = int(raw)
        except ValueError as exc:
            raise ValueError(f"{PROCESSES_ENV} must be an integer >= 1, got {raw!r}") from exc
        if value < 1:
            raise ValueError(f"{PROCESSES_ENV} must be an integer >= 1, got {raw!r}")
        return value
    return max(1, min(_cores(), MAX_PROCESSES))


def share_cores(consumers: int, environ: dict[str, str] | None = None) -> dict[str, str]:
    """``environ`` (default ``os.environ``) with :data:`PROCESSES_ENV` set so that ``consumers``
    jobs running at once share this machine's cores (``max(1, cores // consumers)`` processes
    each); an explicit setting is kept. Returns a new mapping; ``environ`` is not changed."""
    env = dict(os.environ if environ is None else environ)
    if not env.get(PROCESSES_ENV, "").strip():
        env[PROCESSES_ENV] = str(max(1, _cores() // max(1, consumers)))
    return env


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def forked_map(fn: Callable[[T], R], items: Sequence[T], processes: int | None = None) -> list[R]:
    """``[fn(x) for x in items]``, the items shared out over forked processes (module docstring)."""
    count = min(processes or solver_processes(), len(items))
    if count <= 1 or multiprocessing.current_process().daemon:
        return [fn(x) for x in items]
    global _work
    _work = (fn, items)
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(count, initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
            return pool.map(_run, range(len(items)), chunksize=1)
    finally:
        _work = None


def _run(index: int) -> Any:
    assert _work is not None
    fn, items = _work
    return fn(items[index])


def _die_with_parent(parent: int) -> None:
    """SIGKILL this worker when the job's process ``parent`` ends; a parent already gone before
    the call ends the worker at once (the supervised children's own rule, :mod:`app.procutil`)."""
    from app.procutil import die_with

    die_with(parent)


class BackgroundCall(Generic[R]):
    """``fn()`` in a forked child process, started by :meth:`start` while the caller goes on.

    The child inherits the caller's state (CasADi functions included; it may be started from
    inside an IPOPT callback) and gets ``PR_SET_PDEATHSIG``; it sends back ``fn()``'s pickled
    value and ends with ``os._exit``, never returning into the caller's stack. :meth:`poll` tells
    whether it has ended (``value`` is then its value, or None if ``fn`` raised or the child
    died); :meth:`close` kills a child still running. ``started`` is False until :meth:`start`.
    """

    def __init__(self, fn: Callable[[], R]) -> None:
        self._fn = fn
        self._pid = 0
        self._fd = -1
        self._data = bytearray()
        self.started = False
        self.done = False
        self.value: R | None = None

    def start(self) -> None:
        read, write = os.pipe()
        parent = os.getpid()
        pid = os.fork()
        if pid == 0:  # the child
            code = 1
            try:
                os.close(read)
                _die_with_parent(parent)
                payload = pickle.dumps(self._fn())
                with os.fdopen(write, "wb") as out:
                    out.write(payload)
                code = 0
            finally:
                os._exit(code)
        os.close(write)
        self._pid, self._fd, self.started = pid, read, True

    def poll(self, timeout: float | None = 0.0) -> bool:
        """Whether the call has ended, waiting at most ``timeout`` s for it (None: until it has)."""
        if self.done or not self.started:
            return self.done
        while True:
            ready, _, _ = select.select([self._fd], [], [], timeout)
            if not ready:
                return False
            chunk = os.read(self._fd, 1 << 16)
            if not chunk:  # the child closed its end: it has sent everything it will
                break
            self._data += chunk
        _, status = os.waitpid(self._pid, 0)
        if os.waitstatus_to_exitcode(status) == 0 and self._data:
            self.value = pickle.loads(bytes(self._data))
        self._end()
        return True

    def close(self) -> None:
        """Kill the child if it is still running (its value is then None)."""
        if self.started and not self.done:
            os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
            self._end()

    def _end(self) -> None:
        os.close(self._fd)
        self.done = True
