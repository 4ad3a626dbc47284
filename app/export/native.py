"""The exported C library compiled on this machine and called through ``ctypes``: how the tests
put the C law in the as-deployed loop (``tests/export``).

:func:`build` compiles the library of a directory written by ``dlcc export --c`` into a shared
object with the system C compiler (``cc -std=c99 -Wall -Wextra -Werror -O2`` by default);
:class:`NativeLaw` calls ``dlcc_law`` / ``dlcc_step`` with numpy arrays.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np

CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2")


def compiler() -> str | None:
    """The system C compiler (``cc``), or None when there is none."""
    return shutil.which("cc")


def build(directory: Path, *, float32: bool = False, out: str | None = None, extra: tuple[str, ...] = ()) -> Path:
    """Compile ``dlcc_controller.c`` and ``dlcc_table.c`` of ``directory`` into a shared object
    (``libdlcc.so`` or ``libdlcc_f32.so``); raises ``subprocess.CalledProcessError`` with the
    compiler's messages on any warning."""
    directory = Path(directory)
    target = directory / (out or ("libdlcc_f32.so" if float32 else "libdlcc.so"))
    cmd = [compiler() or "cc", *CFLAGS, *extra, "-fPIC", "-shared"]
    if float32:
        cmd.append("-DDLCC_FLOAT=1")
    cmd += ["-o", str(target), "dlcc_controller.c", "dlcc_table.c", "-lm"]
    subprocess.run(cmd, cwd=directory, check=True, capture_output=True, text=True)
    return target


class NativeLaw:
    """``dlcc_law`` and ``dlcc_step`` of a compiled library for a ``dof``-joint table."""

    def __init__(self, library: Path, dof: int, float32: bool = False) -> None:
        self.lib = ctypes.CDLL(str(library))
        self.n = dof
        self.dtype = np.float32 if float32 else np.float64
        real = ctypes.c_float if float32 else ctypes.c_double
        ptr = ctypes.POINTER(real)
        self._ptr = ptr
        for name in ("dlcc_law",):
            fn = getattr(self.lib, name)
            fn.argtypes = [ctypes.c_uint32, ptr, ptr, ptr]
            fn.restype = ctypes.c_int
        self.lib.dlcc_step.argtypes = [ctypes.c_void_p, ctypes.c_uint32, ptr, ptr, ptr]
        self.lib.dlcc_step.restype = ctypes.c_int
        self.lib.dlcc_init.argtypes = [ctypes.c_void_p]
        self.lib.dlcc_mass_matrix.argtypes = [ptr, ptr]
        self._state = ctypes.create_string_buffer(64 + 8 * dof)  # >= sizeof(dlcc_state)
        self.init()

    def _p(self, a: np.ndarray) -> ctypes._Pointer:
        return a.ctypes.data_as(self._ptr)

    def init(self) -> None:
        self.lib.dlcc_init(self._state)

    def law(self, tick: int, x: np.ndarray) -> tuple[np.ndarray, int]:
        """``(tau (N m), flags)`` of ``dlcc_law`` at row ``tick`` for the state ``x = (q, qdot)``."""
        q = np.ascontiguousarray(x[: self.n], dtype=self.dtype)
        qd = np.ascontiguousarray(x[self.n :], dtype=self.dtype)
        tau = np.zeros(self.n, dtype=self.dtype)
        flags = self.lib.dlcc_law(tick, self._p(q), self._p(qd), self._p(tau))
        return tau.astype(np.float64), int(flags)

    def step(self, tick: int, x: np.ndarray) -> tuple[np.ndarray, int]:
        """``(tau (N m), flags)`` of ``dlcc_step`` (delay and envelope applied; stateful)."""
        q = np.ascontiguousarray(x[: self.n], dtype=self.dtype)
        qd = np.ascontiguousarray(x[self.n :], dtype=self.dtype)
        tau = np.zeros(self.n, dtype=self.dtype)
        flags = self.lib.dlcc_step(self._state, tick, self._p(q), self._p(qd), self._p(tau))
        return tau.astype(np.float64), int(flags)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``D(q)`` (kg m^2) as the library computes it."""
        qq = np.ascontiguousarray(q, dtype=self.dtype)
        D = np.zeros(self.n * self.n, dtype=self.dtype)
        self.lib.dlcc_mass_matrix(self._p(qq), self._p(D))
        return D.reshape(self.n, self.n).astype(np.float64)

    def loop_law(self, rate_hz: float) -> Callable[[float, np.ndarray], np.ndarray]:
        """``(t_k, x) -> u`` for :func:`app.solver.verify.sampled.simulate_zoh`: ``dlcc_law`` at tick
        ``round(t_k * rate_hz)`` (the delay stays the simulation's)."""
        return lambda t, x: self.law(int(round(t * rate_hz)), x)[0]
