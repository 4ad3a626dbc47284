"""The process helpers: NumPy's and SciPy's BLAS on one thread (app.procutil.single_threaded_blas)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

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


def _probe(env_threads: str | None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if env_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env_threads
    env["PYTHONPATH"] = str(ROOT)
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True, cwd=ROOT)
    return out.stdout.split()


def test_importing_the_pipeline_leaves_numpy_and_scipy_blas_one_thread() -> None:
    assert _probe(None) == ["2", "1"]  # NumPy's and SciPy's builds, both at 1 thread


def test_an_explicit_thread_count_is_kept() -> None:
    assert _probe("2") == ["2", "2"]
