"""Write the 6- and 7-joint result documents the job-page layout tests read
(``tests/web/test_many_joint_pages.py``).

Solves the UR5 (``examples/ur5.json``) and the panda (library, 7 joints) jobs of
``bench/solve_joints.py`` with 8 finite elements and the perturbed-plant runs off, through
:func:`app.solver.pipeline.solve_job`. The outputs are solver outputs; only the gain table's rows
are thinned to every 10th (100 Hz instead of 1 kHz: the pages plot them, nobody runs them), which
keeps each file under about 1 MB::

    PYTHONPATH=$PWD python tools/make_arm_page_fixtures.py   # writes tests/web/fixtures/*.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "web" / "fixtures"
EVERY = 10  # gain-table rows kept: one in EVERY


def job(name: str) -> dict:
    sys.path.insert(0, str(REPO))
    from bench.solve_joints import JOBS

    doc = JOBS[name]()
    doc["discretization"] = {"elements": 8, "degree": 3, "scheme": "radau"}
    doc["verification"] = {"robustness": False}
    return doc


def thinned(result: dict) -> dict:
    gains = result.get("gains") or {}
    for key in ("time", "coefficients", "u_ff", "x_ref"):
        if gains.get(key):
            gains[key] = gains[key][::EVERY]
    return result


def main() -> None:
    from app.solver.pipeline import solve_job

    OUT.mkdir(parents=True, exist_ok=True)
    for name, stem in (("ur5", "ur5-harmonic"), ("panda", "panda-harmonic")):
        doc = job(name)
        result = thinned(solve_job(doc))
        (OUT / f"{stem}.job.json").write_text(json.dumps(doc, indent=1) + "\n")
        (OUT / f"{stem}.result.json").write_text(json.dumps(result, separators=(",", ":")) + "\n")
        print(stem, result["status"], result.get("dlcc_kg"), result["bounds"]["open_loop_dlcc_kg"])


if __name__ == "__main__":
    main()
