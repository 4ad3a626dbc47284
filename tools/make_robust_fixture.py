"""Write the realistic robust result documents used by the page and CLI tests.

Runs :func:`app.solver.pipeline.solve_job` on ``examples/seed-harmonic.json`` (20 elements,
perturbed-plant runs off) twice: as deployed (ZOH at the default rate) with the uncertainty set
{payload 5 %, link mass 5 %, initial angle 0.01 rad}, and with ``controller.hold`` continuous and
no uncertainty. The outputs are solver outputs, never edited by hand::

    PYTHONPATH=$PWD python tools/make_robust_fixture.py   # writes tests/web/fixtures/*.json
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

from app.solver.pipeline import solve_job

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "tests" / "web" / "fixtures"
UNCERTAINTY = {"payload": 0.05, "link_mass": 0.05, "initial_angle": 0.01}


def _base() -> dict:
    doc = json.loads((REPO / "examples" / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = 20
    doc["verification"] = {**doc.get("verification", {}), "robustness": False}
    return doc


def robust_job() -> dict:
    """The seed harmonic job with the uncertainty set, verified as deployed (ZOH)."""
    doc = _base()
    doc["uncertainty"] = dict(UNCERTAINTY)
    return doc


def continuous_job() -> dict:
    """The seed harmonic job verified with the continuous-time law (diagnostic hold)."""
    doc = copy.deepcopy(_base())
    doc["controller"] = {"type": "hjb-tracking", **doc.get("controller", {}), "hold": "continuous"}
    return doc


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for name, job in (("seed-harmonic-robust", robust_job()), ("seed-harmonic-continuous", continuous_job())):
        result = solve_job(job)
        (OUT / f"{name}.job.json").write_text(json.dumps(job, indent=1) + "\n")
        (OUT / f"{name}.result.json").write_text(json.dumps(result) + "\n")
        print(name, result["status"], result.get("dlcc_kg"), result.get("robust_dlcc_kg"))


if __name__ == "__main__":
    main()
