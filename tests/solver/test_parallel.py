"""Forked side-by-side work of one job (app/solver/parallel.py): real forked processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from app.solver import parallel
from app.solver.parallel import PROCESSES_ENV, forked_map, solver_processes

ROOT = Path(__file__).resolve().parents[2]


def _pid_and_square(x: int) -> tuple[int, int]:
    return os.getpid(), x * x


def test_results_come_back_in_item_order_from_other_processes() -> None:
    out = forked_map(_pid_and_square, list(range(7)), processes=2)
    assert [sq for _, sq in out] == [x * x for x in range(7)]
    pids = {pid for pid, _ in out}
    assert os.getpid() not in pids  # the work ran in forked workers
    assert 1 <= len(pids) <= 2


def test_closures_and_unpicklable_state_are_inherited_not_pickled() -> None:
    table = {"gain": 3.0, "fn": lambda v: v + 1.0}  # a lambda cannot be pickled

    def work(v: float) -> float:
        return table["fn"](v) * table["gain"]

    assert forked_map(work, [1.0, 2.0, 3.0], processes=2) == [6.0, 9.0, 12.0]


def test_one_process_runs_in_order_in_the_caller() -> None:
    out = forked_map(_pid_and_square, [1, 2, 3], processes=1)
    assert out == [(os.getpid(), 1), (os.getpid(), 4), (os.getpid(), 9)]


def _fails_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("item three")
    return x


def test_an_exception_in_one_item_is_raised_in_the_caller() -> None:
    with pytest.raises(ValueError, match="item three"):
        forked_map(_fails_on_three, [1, 2, 3, 4], processes=2)
    assert parallel._work is None  # nothing left behind for a later call


def test_the_process_cap_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(PROCESSES_ENV, "3")
    assert solver_processes() == 3
    for bad in ("0", "-2", "two"):
        monkeypatch.setenv(PROCESSES_ENV, bad)
        with pytest.raises(ValueError, match=PROCESSES_ENV):
            solver_processes()
    monkeypatch.delenv(PROCESSES_ENV)
    assert 1 <= solver_processes() <= min(len(os.sched_getaffinity(0)), parallel.MAX_PROCESSES)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead too (its parent has not reaped it yet)
    stat = Path(f"/proc/{pid}/stat")
    return stat.exists() and stat.read_text().split(")")[-1].split()[0] != "Z"


def test_forked_workers_die_when_the_job_process_is_killed(tmp_path: Path) -> None:
    """A job process killed mid-map (what the worker does on cancel or time-out) leaves no
    forked worker running."""
    pids_file = tmp_path / "pids"
    script = textwrap.dedent(
        f"""
        import os, time
        from app.solver.parallel import forked_map

        def work(i):
            with open({str(pids_file)!r}, "a") as fh:
                fh.write(f"{{os.getpid()}}\\n")
            time.sleep(60)

        forked_map(work, [0, 1], processes=2)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if pids_file.exists() and len(pids_file.read_text().split()) == 2:
                break
            time.sleep(0.05)
        workers = [int(p) for p in pids_file.read_text().split()]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(p) for p in workers):
            time.sleep(0.05)
        assert not any(_alive(p) for p in workers), "a forked worker outlived the killed job process"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_jobs_side_by_side_split_the_cores_unless_the_user_set_a_cap() -> None:
    cores = len(os.sched_getaffinity(0))
    assert parallel.share_cores(1, {})[PROCESSES_ENV] == str(cores)
    assert parallel.share_cores(cores * 4, {})[PROCESSES_ENV] == "1"  # never 0
    assert parallel.share_cores(2, {PROCESSES_ENV: "5", "OTHER": "x"}) == {PROCESSES_ENV: "5", "OTHER": "x"}
    env = {"OTHER": "x"}
    parallel.share_cores(2, env)
    assert env == {"OTHER": "x"}  # a new mapping; the caller's is left alone


# ---------------------------------------------------------------------------- BackgroundCall
def test_a_background_call_runs_in_another_process_while_the_caller_goes_on() -> None:
    started = time.perf_counter()
    call = parallel.BackgroundCall(lambda: (time.sleep(0.3), os.getpid(), [1.5] * 20000)[1:])
    call.start()
    assert not call.poll()  # the caller is not held up
    assert time.perf_counter() - started < 0.2
    assert call.poll(None)  # waits for it
    pid, big = call.value
    assert pid != os.getpid() and big == [1.5] * 20000  # a value larger than a pipe's buffer
    assert time.perf_counter() - started >= 0.3


def test_a_failed_background_call_has_no_value_and_a_running_one_is_killed_by_close() -> None:
    def fail() -> None:
        raise RuntimeError("boom")

    failed = parallel.BackgroundCall(fail)
    failed.start()
    assert failed.poll(None) and failed.value is None
    slow = parallel.BackgroundCall(lambda: time.sleep(60))
    slow.start()
    pid = slow._pid
    t0 = time.perf_counter()
    slow.close()
    assert slow.done and slow.value is None and time.perf_counter() - t0 < 5
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # killed and reaped: no zombie left
    never = parallel.BackgroundCall(lambda: 1)
    assert not never.poll() and not never.started
    never.close()  # nothing to kill
