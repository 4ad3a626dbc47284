"""Small process helpers: die with the parent, read resident memory."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> None:
    """Ask Linux to send ``sig`` to this process when its parent (thread) dies; no-op elsewhere."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    except (OSError, AttributeError):
        return


def die_with(expected_parent: int) -> None:
    """SIGKILL this process when its parent (thread) dies; exit at once if ``expected_parent``
    is already gone (it died before the request was made)."""
    die_with_parent(signal.SIGKILL)
    if os.getppid() != expected_parent:
        os._exit(1)


def child_preexec(expected_parent: int) -> None:
    """``preexec_fn`` for supervised children: own process group, killed with the parent."""
    os.setpgid(0, 0)
    die_with(expected_parent)


def rss_bytes(pid: int | None = None) -> int:
    """Resident set size of ``pid`` (default: this process) from /proc, in bytes."""
    path = f"/proc/{pid or os.getpid()}/status"
    with open(path) as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"
# the thread setters of NumPy's and SciPy's OpenBLAS builds (symbol prefix scipy_, 64- and 32-bit
# integers); CasADi's own OpenBLAS calls its setter openblas_set_num_threads
_BLAS_THREAD_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads")


def single_threaded_blas() -> None:
    """NumPy's and SciPy's OpenBLAS on one thread, unless ``OPENBLAS_NUM_THREADS`` is set.

    The matrices the solver hands them are small (4x4 Riccati and CARE steps, eigenvalues of
    the sampled loop), too small to gain from threads, and on a shared machine an OpenBLAS
    thread pool waits for cores that other processes hold: an 8x8 triangular solve took 2 ms
    instead of 12 us on 2 loaded cores, the seed's gain table 0.25 s of CPU instead of 0.06.
    Both libraries must be loaded already (:mod:`app.solver.pipeline` calls this after its
    imports). CasADi's own OpenBLAS, under IPOPT's MUMPS, keeps its threads: MUMPS's larger
    fronts are split across them, so its thread count moves IPOPT's iterates by rounding (UR5's
    bound stage with SX blocks: 50 iterations instead of 79 on one thread, the payload 1e-8
    relative), a change of what is computed."""
    if os.environ.get(BLAS_THREADS_ENV, "").strip():
        return
    for path in _loaded_libraries("scipy_openblas"):
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LOCAL)
        except OSError:
            continue
        for name in _BLAS_THREAD_SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter(1)
                break


def _loaded_libraries(fragment: str) -> list[str]:
    """Paths of the shared libraries mapped into this process whose file name holds ``fragment``."""
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if ".so" in line}
    except OSError:
        return []
    return sorted(p for p in paths if fragment in os.path.basename(p) and os.path.isabs(p))
