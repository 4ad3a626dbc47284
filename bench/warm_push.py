"""IPOPT's warm-start restarts pushed 1e-8 or 1e-3 inside their bounds (not a test).

A warm-start restart (a refinement re-solve, a design from the last design) starts IPOPT in its
warm-start mode (``stage.WARM_START``) from a point that violates the rows just added. For every
job, solves it once with the restarts pushed 1e-8 inside their bounds at a barrier parameter of
1e-6 (the setting before) and once with ``stage.WARM_START`` as it is, each in a fresh process (a
process keeps its IPOPT instances, options included, with its transcriptions), and prints the
pipeline's IPOPT iterations, those of its warm restarts, ``solve_seconds``, the verified capacity
and the open-loop bound of each, and the capacity's relative change. Robustness (report-only
perturbed plants) is off.

Jobs: those of ``bench/tie_break.py`` (the seed examples, UR5, PUMA 560, panda, planar3, z1), or
the names given.

Usage: ``.venv/bin/python bench/warm_push.py [NAME ...]``
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

OLD = {
    "mu_init": 1e-6,
    "warm_start_bound_push": 1e-8,
    "warm_start_bound_frac": 1e-8,
    "warm_start_slack_bound_push": 1e-8,
    "warm_start_slack_bound_frac": 1e-8,
}


def child(variant: str, name: str) -> None:
    """Solve ``name`` with ``variant`` ("old" or "now") and print a JSON summary."""
    from tie_break import jobs

    from app.solver.nlp import stage
    from app.solver.nlp import transcription as tr
    from app.solver.pipeline import solve_job

    if variant == "old":
        stage.WARM_START.update(OLD)
    warm_iterations = 0
    solve_once = tr.Transcription.solve_once

    def counted(self, settings, stage_name, progress, warm_mode=False, probe_test=None):
        nonlocal warm_iterations
        result = solve_once(self, settings, stage_name, progress, warm_mode, probe_test)
        warm_iterations += result.iterations if warm_mode else 0
        return result

    tr.Transcription.solve_once = counted
    doc = json.loads(json.dumps(jobs()[name]))
    doc.setdefault("verification", {})["robustness"] = False
    r = solve_job(doc)
    print(json.dumps({
        "iterations": sum(s["iterations"] for s in r["stages"]),
        "warm": warm_iterations,
        "seconds": r["solve_seconds"],
        "dlcc": r["dlcc_kg"],
        "bound": r["bounds"]["open_loop_dlcc_kg"],
    }))  # fmt: skip


def run(variant: str, name: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--child", variant, name], capture_output=True, text=True,
                         check=True, cwd=ROOT)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from tie_break import jobs

    names = sys.argv[1:] or list(jobs())
    print("| job | iterations 1e-8 / 1e-3 | of them warm restarts | solve (s) | verified (kg) | rel. change |"
          " bound (kg) |")
    print("|---|---|---|---|---|---|---|")
    for name in names:
        a, b = run("old", name), run("now", name)
        dm = abs(b["dlcc"] - a["dlcc"]) / a["dlcc"] if None not in (a["dlcc"], b["dlcc"]) else float("nan")
        print(f"| {name} | {a['iterations']} / {b['iterations']} | {a['warm']} / {b['warm']} |"
              f" {a['seconds']:.2f} / {b['seconds']:.2f} | {a['dlcc']!r} / {b['dlcc']!r} | {dm:.1e} |"
              f" {a['bound']:.9g} / {b['bound']:.9g} |", flush=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(sys.argv[2], sys.argv[3])
    else:
        main()
