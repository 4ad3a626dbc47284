"""Issue 27, item 5: every stage record says how much of its wall time went to the NLP functions
and to IPOPT's KKT solves (:mod:`app.solver.nlp.solve_profile`)."""

from __future__ import annotations

import gc
import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import pytest

from app.solver.nlp import solve_profile
from app.solver.nlp.solve_profile import Journal, function_seconds, kkt_seconds
from app.solver.pipeline import solve

ROOT = Path(__file__).resolve().parents[2]


def _rosenbrock(journal: Journal) -> ca.Function:
    x = ca.SX.sym("x", 2)
    nlp = {"x": x, "f": (x[0] - 1) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, "g": x[0] + x[1]}
    opts = {"print_level": 0, "sb": "yes", **journal.options()}
    return ca.nlpsol("rosenbrock", "ipopt", nlp, {"print_time": False, "ipopt": opts})


def _iterations(solver: ca.Function, x0: list[float]) -> int:
    solver(x0=x0, lbg=-1, ubg=10)
    return int(solver.stats()["iter_count"])


def _child_solve(solver: ca.Function, x0: list[float], out: multiprocessing.Queue) -> None:
    out.put(_iterations(solver, x0))


def test_each_solve_reads_its_own_summary_also_after_a_forked_child_wrote_one() -> None:
    """The feasibility probe's forked child may solve on the parent's IPOPT instance and append
    its summary to the same file: the parent's figure is the summary with its own count."""
    journal = Journal()
    solver = _rosenbrock(journal)
    first = _iterations(solver, [0.0, 0.0])
    kkt_first = journal.kkt_seconds(first)
    assert kkt_first is not None and kkt_first >= 0.0
    assert journal.kkt_seconds(first) is None  # nothing new since

    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    child = ctx.Process(target=_child_solve, args=(solver, [-1.2, 1.0], out))
    child.start()
    child_iterations = out.get(timeout=60)
    child.join(60)
    own = _iterations(solver, [0.0, 0.0])
    assert child_iterations != own  # another start, another count: the two summaries differ
    text = journal.path.read_text()
    assert text.count("Number of Iterations") == 3
    tail = text[text.index("Number of Iterations", text.index("Number of Iterations") + 1) - 200 :]
    assert kkt_seconds(tail, child_iterations) is not None
    assert journal.kkt_seconds(own) == kkt_seconds(tail[tail.rindex("Number of Iterations") - 200 :], own)
    assert kkt_seconds(text, 10_000) is None  # no summary with that count


def test_a_seed_job_s_stages_split_their_seconds_into_functions_and_kkt() -> None:
    """Every stage of the seed job carries both parts; together they are at most its seconds,
    and the KKT solves dominate (the seed's collocation KKT system of order ~7500)."""
    r = solve(json.loads((ROOT / "examples" / "seed-harmonic.json").read_text()))
    assert r.stages
    for s in r.stages:
        assert s.function_seconds is not None and s.kkt_seconds is not None, s.stage
        assert 0.0 < s.function_seconds < s.kkt_seconds, s.stage
        assert s.function_seconds + s.kkt_seconds <= s.seconds * 1.01 + 2e-3, s.stage


def test_function_seconds_sums_casadi_s_function_timers() -> None:
    stats = {"t_wall_nlp_f": 0.5, "t_wall_nlp_g": 0.25, "t_wall_nlp_jac_g": 1.0, "t_wall_nlp_hess_l": 2.0,
             "t_wall_nlp_grad_f": 0.125, "t_wall_callback_fun": 9.0, "t_wall_total": 99.0}  # fmt: skip
    assert function_seconds(stats) == 3.875  # neither the callback nor the total


def test_the_journal_directory_outlives_a_forked_child_and_goes_with_its_process() -> None:
    """A forked child inherits the exit hook; only the process that made the directory removes it."""
    script = (
        "import os, sys\n"
        "from app.solver.nlp.solve_profile import Journal\n"
        "j = Journal(); j.path.write_text('x')\n"
        "pid = os.fork()\n"
        "if pid == 0:\n"
        "    sys.exit(0)\n"  # runs the atexit hooks in the child
        "os.waitpid(pid, 0)\n"
        "print(j.path.parent, j.path.parent.is_dir())\n"
    )
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True)
    directory, alive = out.stdout.split()
    assert alive == "True"
    assert not Path(directory).exists()


def test_without_a_writable_journal_the_solve_still_runs_and_reports_no_kkt_seconds(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """IPOPT will not start when it cannot open its output file: a journal that cannot be made
    (full or missing temporary directory) leaves the instance without one, not the job failed."""
    missing = tmp_path / "gone" / "deeper"
    monkeypatch.setattr(solve_profile, "_directory", (os.getpid(), missing))
    journal = Journal()
    assert journal.path is None and journal.options() == {}
    solver = _rosenbrock(journal)
    iterations = _iterations(solver, [0.0, 0.0])
    assert solver.stats()["success"] and iterations > 0
    assert journal.kkt_seconds(iterations) is None


def test_a_journal_s_file_goes_with_it() -> None:
    journal = Journal()
    path = journal.path
    assert path is not None and path.exists()
    del journal
    gc.collect()
    assert not path.exists()
