"""Where one IPOPT solve spent its wall time: the NLP functions and the KKT (primal-dual) solves.

Every stage record of a result carries its solves' profile (``function_seconds``,
``kkt_seconds``), so a change shows where it moved the time (``bench/stage_profile.py`` prints
and stores them):

* **functions**: CasADi's solver statistics time every NLP function IPOPT called
  (``t_wall_nlp_f``, ``_g``, ``_grad_f``, ``_jac_g``, ``_hess_l``), summed here;
* **KKT**: IPOPT's own timing statistics, its ``PDSystemSolverTotal`` (the factorisations and
  back-solves of the primal-dual system, MUMPS here, inertia corrections included). IPOPT prints
  them only into a journal, so every IPOPT instance writes its summary (``file_print_level`` 3:
  no iteration lines, ~5 kB per solve) to a file of its own in a directory of this process
  (:meth:`Journal.options`), read from where the last solve of that instance ended
  (:class:`Journal`). A forked child solving on the same instance (the feasibility probe) may
  append its own summary: a summary counts only when its iteration count is the solve's, and the
  figure is ``None`` when none is.

The rest of a solve's ``seconds`` is IPOPT's own vector algebra, the line search and the
iteration callback.
"""

from __future__ import annotations

import atexit
import os
import re
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

FUNCTION_STATS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g", "t_wall_nlp_hess_l")
_ITERATIONS = re.compile(r"^Number of Iterations\.+:\s*(\d+)", re.MULTILINE)
_KKT = re.compile(r"^PDSystemSolverTotal\.+:.*?wall:\s*([0-9.]+)\)", re.MULTILINE)

_directory: tuple[int, Path] | None = None  # (creating pid, directory) of this process's journals
_count = 0


def function_seconds(stats: dict[str, Any]) -> float:
    """Wall time (s) of the NLP functions of one solve, from CasADi's ``solver.stats()``."""
    return float(sum(float(stats.get(key, 0.0) or 0.0) for key in FUNCTION_STATS))


def _journal_directory() -> Path:
    """This process's journal directory, removed at exit by the process that made it (a forked
    child inherits the path and the atexit hook, and must not remove its parent's files)."""
    global _directory
    if _directory is None or _directory[0] != os.getpid():
        pid, path = os.getpid(), Path(tempfile.mkdtemp(prefix="dlcc-ipopt-"))
        _directory = (pid, path)
        atexit.register(lambda: os.getpid() == pid and shutil.rmtree(path, ignore_errors=True))
    return _directory[1]


class Journal:
    """The summary file of one IPOPT instance: :meth:`options` for its construction,
    :meth:`kkt_seconds` after each of its solves. IPOPT refuses to start when it cannot open its
    output file, so the file is made here first; if that fails (no temporary directory, no
    space) the instance gets no journal and its KKT seconds are ``None``. The file goes when the
    journal does (with its IPOPT instance), so a long-lived process keeps only its live ones."""

    def __init__(self) -> None:
        global _count
        _count += 1
        self.offset = 0
        try:
            self.path: Path | None = _journal_directory() / f"solver-{_count}.txt"
            self.path.touch()
        except OSError:
            self.path = None
        else:
            weakref.finalize(self, _unlink, self.path)

    def options(self) -> dict[str, Any]:
        """IPOPT options that write the instance's summary and timing statistics to the file."""
        if self.path is None:
            return {}
        return {"output_file": str(self.path), "file_print_level": 3, "print_timing_statistics": "yes"}

    def kkt_seconds(self, iterations: int) -> float | None:
        """``PDSystemSolverTotal`` wall seconds of the solve that just ended with ``iterations``
        iterations: the last summary since the previous call with that count, else ``None``."""
        if self.path is None:
            return None
        try:
            with self.path.open("rb") as f:
                f.seek(self.offset)
                text = f.read().decode("utf-8", "replace")
                self.offset = f.tell()
        except OSError:
            return None
        return kkt_seconds(text, iterations)


def _unlink(path: Path) -> None:
    path.unlink(missing_ok=True)


def kkt_seconds(text: str, iterations: int) -> float | None:
    """The KKT seconds of the last summary in ``text`` (IPOPT journal output) that reports
    ``iterations`` iterations; ``None`` if there is none."""
    counts = [(m.start(), int(m.group(1))) for m in _ITERATIONS.finditer(text)]
    times = [(m.start(), float(m.group(1))) for m in _KKT.finditer(text)]
    found = None
    for k, (start, count) in enumerate(counts):
        end = counts[k + 1][0] if k + 1 < len(counts) else len(text)
        inside = [t for pos, t in times if start < pos < end]
        if count == iterations and inside:
            found = inside[0]
    return found
