"""Per-point derivative functions compiled to C and cached on disk, shared by every worker.

The NLP's Jacobian and Hessian blocks (:mod:`structured`) are small SX functions (the dynamics
residual or the held envelope at one point, differentiated on its ~20 inputs) mapped over every
point. CasADi's SX virtual machine evaluates them ~10x slower than the same function generated
as C and compiled (measured on the PUMA 560's Hessian blocks, 202 nonzeros: 7.1 ms -> 0.8 ms
per map over 90 points, loaded machine). They depend on the robot, its actuators and the hold,
never on the mesh or the stage, so one compiled library serves every job of that robot.

Cache: ``DLCC_FUNCTION_CACHE`` names a directory (the worker sets ``<data_dir>/functions``);
unset, every other solve (the CLI, studies, benchmarks, the library) uses the user's cache,
``$XDG_CACHE_HOME/dlcc/functions`` or ``~/.cache/dlcc/functions`` (:func:`default_dir`);
``off`` (or empty) = no compilation, the SX functions are used (the test suite sets it, so that a
compile finishing in the background never changes a test's iterates). A function is stored as
``<name>_<key>.so``, ``key`` the SHA-256 of its serialized expression, the CasADi version and the
compiler flags, so a changed robot or model is a new file and a stale one is never loaded. A
missing library is compiled in a detached background process (``cc -O1``; written to a
temporary name and renamed, so concurrent workers never load half a file) while this job runs on
the SX function, at the lowest CPU priority (``nice -n 19``: it only speeds up later jobs, and
must not take the CPU from the API or the solves). It gets a process group of its own (a signal to
the job's group does not end it) but stays in the caller's session: where the kernel groups CPU
shares by session (``sched_autogroup``), a session of its own would weigh as much as the whole
service, whatever its niceness. The compile is detached (its shell exits at once), so PID 1 reaps
it: in a container that must be an init (``docker/compose.yaml`` sets ``init: true``).
``DLCC_FUNCTION_CACHE_WAIT=1`` compiles before
returning instead (benchmarks, tests). Any failure (no compiler, a read-only directory) falls
back to the SX function: the numbers are the same to rounding, only slower.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

CACHE_ENV = "DLCC_FUNCTION_CACHE"
WAIT_ENV = "DLCC_FUNCTION_CACHE_WAIT"
FLAGS = ("-O1", "-shared", "-fPIC")
COMPILE_SECONDS = 600.0  # a blocking compile waits at most this long
BACKGROUND_NICE = 19


OFF_VALUES = frozenset({"", "off", "0", "false", "no", "none"})  # DLCC_FUNCTION_CACHE values that disable it


def default_dir() -> Path:
    """The per-user cache of compiled functions: ``$XDG_CACHE_HOME/dlcc/functions``, else
    ``~/.cache/dlcc/functions``."""
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "dlcc" / "functions"


def cache_dir() -> Path | None:
    """The cache directory (``DLCC_FUNCTION_CACHE``, or :func:`default_dir` when it is unset), or
    None when compilation is off."""
    value = os.environ.get(CACHE_ENV)
    if value is None:
        return default_dir()
    value = value.strip()
    return None if value.lower() in OFF_VALUES else Path(value)


def library_path(F: ca.Function, directory: Path) -> Path:
    """Where the compiled ``F`` lives in ``directory`` (content-addressed)."""
    digest = hashlib.sha256()
    digest.update(F.serialize().encode())
    digest.update(ca.__version__.encode())
    digest.update(" ".join(FLAGS).encode())
    return directory / f"{F.name()}_{digest.hexdigest()[:24]}.so"


def compiled(F: ca.Function) -> ca.Function:
    """``F`` as a compiled external function when the cache has it (or, with
    ``DLCC_FUNCTION_CACHE_WAIT=1``, after compiling it); otherwise ``F`` itself."""
    directory = cache_dir()
    compiler = shutil.which("cc") or shutil.which("gcc")
    if directory is None or compiler is None:
        return F
    so = library_path(F, directory)
    if not so.exists():
        wait = os.environ.get(WAIT_ENV, "") == "1"
        if not _compile(F, so, compiler, wait) or not so.exists():
            return F
    try:
        return ca.external(F.name(), str(so))
    except RuntimeError:  # unreadable or foreign file: never fail a job for a cache
        return F


def _compile(F: ca.Function, so: Path, compiler: str, wait: bool) -> bool:
    """Generate C for ``F`` next to ``so`` and compile it (in the background unless ``wait``).
    False when it cannot start; a compile already under way (its source exists) is not doubled."""
    try:
        so.parent.mkdir(parents=True, exist_ok=True)
        source = so.with_suffix(".c")
        if source.exists() and not wait and time.time() - source.stat().st_mtime < COMPILE_SECONDS:
            return False  # under way in another process
        work = Path(tempfile.mkdtemp(dir=so.parent, prefix=".build-"))
        cwd = os.getcwd()
        os.chdir(work)  # CasADi writes the generated file in the working directory
        try:
            F.generate(f"{F.name()}.c")
        finally:
            os.chdir(cwd)
        os.replace(work / f"{F.name()}.c", source)
        tmp = work / so.name
        cmd = f'"{compiler}" {" ".join(FLAGS)} -o "{tmp}" "{source}" && mv "{tmp}" "{so}"; rm -rf "{work}" "{source}"'
        if wait:
            subprocess.run(["sh", "-c", cmd], check=False, timeout=COMPILE_SECONDS, capture_output=True)
        else:
            nice = shutil.which("nice")
            # the shell forks the compile off and exits at once, and is reaped here: the compile is
            # then an orphan its init reaps, never a zombie of a long-lived worker (a waiter thread
            # would do it too, but its stack and malloc arena count against the job's RLIMIT_AS)
            detached = ["sh", "-c", f"({cmd}) &"]
            subprocess.run(
                [nice, "-n", str(BACKGROUND_NICE), *detached] if nice else detached,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                process_group=0,
                check=False,
                timeout=30,
            )
        return True
    except (OSError, RuntimeError, subprocess.SubprocessError):
        return False
