"""Small process helpers: die with the parent, read resident memory, tune a solving process's BLAS
threads and heap."""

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


BLAS_SPIN_ENV = "OPENBLAS_THREAD_TIMEOUT"
BLAS_SPIN_EXPONENT = "4"  # an idle OpenBLAS thread spins 2^4 cycles, then sleeps (OpenBLAS's minimum)


def sleeping_idle_blas_threads() -> None:
    """CasADi's OpenBLAS threads (the BLAS under IPOPT's MUMPS) sleep as soon as they are idle,
    unless ``OPENBLAS_THREAD_TIMEOUT`` is set.

    OpenBLAS reads the variable once, when it is loaded; CasADi's build is loaded with the IPOPT
    plugin at the first ``nlpsol``, so this runs before that (:mod:`app.solver.pipeline` calls it
    on import). By default an idle thread spins in ``sched_yield`` for 2^28 cycles after every
    threaded BLAS call, and between MUMPS's fronts that keeps a second core busy in the kernel for
    most of a 6-DOF solve, a core that the rest of a 2-core machine (a second worker, the
    verification's forks, the next job's spare child) then lacks. Only when the threads sleep
    changes, not how the work is split between them, so every result stays the same."""
    os.environ.setdefault(BLAS_SPIN_ENV, BLAS_SPIN_EXPONENT)


M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4  # glibc's mallopt parameters (malloc.h)
HEAP_TRIM_THRESHOLD = 1 << 30  # bytes of free heap top kept for reuse before any goes back to the kernel
MALLOC_ENV = ("MALLOC_MMAP_MAX_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "GLIBC_TUNABLES")


def reuse_freed_heap() -> bool:
    """glibc's malloc serves every block from the heap and keeps freed memory (up to
    :data:`HEAP_TRIM_THRESHOLD` of free heap top) for the next allocation, unless the environment
    tunes malloc itself; a no-op without glibc. True if applied.

    A solve's iterations allocate and free blocks of megabytes (inside IPOPT and MUMPS). glibc
    serves a block that large by ``mmap`` and hands it back to the kernel on ``free``, so every
    iteration page-faults it in again, zeroed by the kernel: on a 6-DOF job about a million
    faults. Kept in the heap, the pages are reused. The allocator does not change
    any value, so every result stays the same; a process's resident memory stays near its peak
    instead of falling after each block, and the solving processes live for one job (a worker's
    solver child, ``dlcc solve``) or one study (``dlcc study``'s pool)."""
    if not sys.platform.startswith("linux") or any(os.environ.get(k) for k in MALLOC_ENV):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, HEAP_TRIM_THRESHOLD))


def _loaded_libraries(fragment: str) -> list[str]:
    """Paths of the shared libraries mapped into this process whose file name holds ``fragment``."""
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if ".so" in line}
    except OSError:
        return []
    return sorted(p for p in paths if fragment in os.path.basename(p) and os.path.isabs(p))
