"""The compiled-function cache: same numbers as the SX function, content-addressed, optional."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from app.solver.nlp.compiled import CACHE_ENV, WAIT_ENV, cache_dir, compiled, library_path


def _function(scale: float) -> ca.Function:
    z = ca.SX.sym("z", 3)
    return ca.Function("blk", [z], [ca.vertcat(ca.sin(z[0]) * z[1] ** 2, scale * ca.exp(z[2]) * z[0])])


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_compiled_function_equals_the_sx_function_and_is_reused(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    monkeypatch.setenv(WAIT_ENV, "1")
    F = _function(2.0)
    C = compiled(F)
    assert C.class_name() == "External"
    so = library_path(F, tmp_path)
    assert so.exists() and not list(tmp_path.glob("*.c"))  # source removed after the build
    Z = np.random.default_rng(0).normal(size=(3, 50))
    assert np.allclose(np.asarray(C.map(50)(Z)), np.asarray(F.map(50)(Z)), rtol=1e-14, atol=1e-14)
    mtime = so.stat().st_mtime_ns
    assert compiled(_function(2.0)).class_name() == "External" and so.stat().st_mtime_ns == mtime  # a cache hit
    assert library_path(_function(3.0), tmp_path) != so  # another expression, another file


@pytest.mark.parametrize("value", ["off", "OFF", ""])
def test_with_the_cache_off_the_sx_function_is_used(value, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(CACHE_ENV, value)
    monkeypatch.setenv(WAIT_ENV, "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    F = _function(2.0)
    assert cache_dir() is None and compiled(F) is F
    assert not any(tmp_path.rglob("*"))  # nothing compiled anywhere


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_unset_the_user_cache_directory_is_used(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(CACHE_ENV, raising=False)
    monkeypatch.setenv(WAIT_ENV, "1")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    F = _function(4.0)
    assert compiled(F).class_name() == "External"
    assert library_path(F, tmp_path / "xdg" / "dlcc" / "functions").exists()
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "dlcc" / "functions"


def test_background_compile_leaves_this_job_on_the_sx_function(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    monkeypatch.delenv(WAIT_ENV, raising=False)
    F = _function(5.0)
    assert compiled(F) is F  # not compiled yet: this job does not wait for the compiler


@pytest.mark.skipif(shutil.which("nice") is None or not Path("/proc/self/stat").exists(), reason="no nice(1) or /proc")
def test_background_compile_runs_at_the_lowest_cpu_priority_in_the_callers_session(tmp_path, monkeypatch) -> None:
    """The compiler only speeds up later jobs: it must not take the CPU from the API or the solves
    (the attack benchmark: four compiles of a 12-joint arm, each in a session of its own, took over
    a core from the service whatever their niceness). It gets a process group of its own."""
    bin_dir, seen = tmp_path / "bin", tmp_path / "seen"
    bin_dir.mkdir()
    fake_cc = bin_dir / "cc"  # records its niceness (nice(1)'s reading) and /proc's pgrp and session
    record = f'echo $(nice) $(cut -d" " -f5,6 /proc/$$/stat) > "{seen}.tmp" && mv "{seen}.tmp" "{seen}"'
    fake_cc.write_text(f"#!/bin/sh\n{record}\n")
    fake_cc.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{os.environ['PATH']}")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(WAIT_ENV, raising=False)
    F = _function(6.0)
    assert compiled(F) is F
    deadline = time.monotonic() + 20
    while not seen.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    niceness, group, session = (int(v) for v in seen.read_text().split())
    assert niceness == 19
    assert session == os.getsid(0)
    assert group not in (os.getpgid(0), session)


def _zombie_children() -> list[int]:
    """Pids of this process's children that ended and were not reaped (state Z)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                state, ppid = entry.joinpath("stat").read_text().rsplit(")", 1)[1].split()[:2]
            except OSError:
                continue
            if int(ppid) == os.getpid() and state == "Z":
                out.append(int(entry.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="no /proc")
def test_a_finished_background_compile_is_reaped(tmp_path, monkeypatch) -> None:
    """A long-lived worker starts compiles now and then; each must be reaped when it ends, not left
    a zombie until the next subprocess call happens to collect it."""
    bin_dir, ran = tmp_path / "bin", tmp_path / "ran"
    bin_dir.mkdir()
    (bin_dir / "cc").write_text(f'#!/bin/sh\necho >> "{ran}"\n')  # a compiler that exits at once
    (bin_dir / "cc").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}:{os.environ['PATH']}")
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(WAIT_ENV, raising=False)
    before = set(_zombie_children())
    for value in (7.0, 8.0, 9.0):
        F = _function(value)
        assert compiled(F) is F
    deadline = time.monotonic() + 20
    while (not ran.exists() or len(ran.read_text().split("\n")) < 4) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ran.read_text().count("\n") == 3, "the three compiles ran"
    time.sleep(1.0)  # their shells have ended by now
    assert not set(_zombie_children()) - before, "unreaped compile processes"
