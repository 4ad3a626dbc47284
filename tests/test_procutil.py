"""The process helpers: NumPy's and SciPy's BLAS on one thread (app.procutil.single_threaded_blas),
CasADi's BLAS threads asleep when idle and large blocks kept in the heap (sleeping_idle_blas_threads,
reuse_freed_heap)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# NumPy imported before the pipeline (its OpenBLAS pool already running), then the pipeline; every
# OpenBLAS build's thread count read back through its own getter, found by its mapped file
PROBE = """
import ctypes, os
import numpy
import app.solver.pipeline
counts = {}
for line in open("/proc/self/maps"):
    path = line.split()[-1]
    if "openblas" in os.path.basename(path) and path not in counts:
        lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD)
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads"):
            if hasattr(lib, name):
                counts[path] = getattr(lib, name)()
print(len(counts), *sorted(set(counts.values())))
"""


def _python(script: str, *args: str, drop: tuple[str, ...], **env_extra: str) -> list[str]:
    """The words ``script`` prints, run by this interpreter on this tree with the environment
    variables starting with any of ``drop`` removed and ``env_extra`` set."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(drop)}
    env.update(PYTHONPATH=str(ROOT), **env_extra)
    out = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True, text=True, check=True,
                         cwd=ROOT)  # fmt: skip
    return out.stdout.split()


def _probe(env_threads: str | None) -> list[str]:
    extra = {} if env_threads is None else {"OPENBLAS_NUM_THREADS": env_threads}
    return _python(PROBE, drop=("OPENBLAS_NUM_THREADS",), **extra)


def test_importing_the_pipeline_leaves_numpy_and_scipy_blas_one_thread() -> None:
    assert _probe(None) == ["2", "1"]  # NumPy's and SciPy's builds, both at 1 thread


def test_an_explicit_thread_count_is_kept() -> None:
    assert _probe("2") == ["2", "2"]


# a 64 MB block malloc'd, written and freed four times; the page faults of the last three
HEAP_PROBE = """
import ctypes, resource, sys
if sys.argv[1] == "pipeline":
    import app.solver.pipeline
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes, libc.memset.argtypes = [ctypes.c_void_p], [ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t]
size = 64 << 20
def touch():
    block = libc.malloc(size)
    libc.memset(block, 1, size)
    libc.free(block)
touch()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    touch()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""
PAGES_PER_BLOCK = (64 << 20) // os.sysconf("SC_PAGE_SIZE")


def _faults(mode: str, **env_extra: str) -> int:
    return int(_python(HEAP_PROBE, mode, drop=("MALLOC_", "GLIBC_TUNABLES"), **env_extra)[0])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc and Linux's fault counter")
def test_a_solving_process_reuses_a_freed_large_block_without_faulting_it_in_again() -> None:
    # the oracle is the kernel's page-fault counter: without the pipeline every block comes back
    # from the kernel (mmap, munmap) and each of its pages faults again
    assert _faults("plain") >= 3 * PAGES_PER_BLOCK * 0.9
    assert _faults("pipeline") < PAGES_PER_BLOCK * 0.05
    assert _faults("pipeline", MALLOC_MMAP_MAX_="65536") >= 3 * PAGES_PER_BLOCK * 0.9  # the user's tuning kept


# CasADi's OpenBLAS loaded the way a solve loads it (with the IPOPT plugin), one threaded product,
# then the share of 25 samples over the next 50 ms in which another thread of the process is
# runnable: a spinning thread is, whether or not a loaded machine gives it a core (its spin is
# timed by the clock), a sleeping one is not
SPIN_PROBE = """
import ctypes, os, time
import numpy as np
import app.solver.pipeline
import casadi as ca
x = ca.SX.sym("x")
ca.nlpsol("s", "ipopt", {"x": x, "f": x**2}, {"ipopt.print_level": 0, "print_time": False})
path = next(line.split()[-1] for line in open("/proc/self/maps") if "libcasadi-tp-openblas" in line)
blas = ctypes.CDLL(path, mode=os.RTLD_NOLOAD)
n = 600
a, c = np.ones((n, n)), np.zeros((n, n))
i, d, p = ctypes.c_int, ctypes.c_double, ctypes.c_void_p
blas.cblas_dgemm.argtypes = [i, i, i, i, i, i, d, p, i, p, i, d, p, i]
blas.cblas_dgemm(101, 111, 111, n, n, n, 1.0, a.ctypes.data, n, a.ctypes.data, n, 0.0, c.ctypes.data, n)
assert c[0, 0] == n
me, runnable = str(os.getpid()), 0
for _ in range(25):
    time.sleep(0.002)
    states = [open(f"/proc/self/task/{t}/stat").read().rsplit(")", 1)[1].split()[0]
              for t in os.listdir("/proc/self/task") if t != me]
    runnable += "R" in states
print(blas.openblas_get_num_threads(), runnable / 25)
"""


def _idle_runnable(**env_extra: str) -> tuple[int, float]:
    threads, cpu = _python(SPIN_PROBE, drop=("OPENBLAS_THREAD_TIMEOUT", "OPENBLAS_NUM_THREADS"), **env_extra)
    return int(threads), float(cpu)


def test_casadi_s_blas_threads_sleep_when_idle() -> None:
    threads, spinning = _idle_runnable(OPENBLAS_THREAD_TIMEOUT="28")  # OpenBLAS's default, kept when set
    if threads < 2:
        pytest.skip("CasADi's OpenBLAS runs one thread on this machine: nothing to spin")
    assert spinning > 0.6  # the control: an idle thread spins ~2^28 cycles (~0.1 s) after the product
    assert _idle_runnable()[1] < 0.2
