"""The bound stage's effort tie-break, on and off (not a test).

For every job, solves it twice in this one process, with ``pipeline.BOUND_EFFORT_WEIGHT`` at 0 and
at its value, and prints the IPOPT iterations (bound stage, whole pipeline), ``solve_seconds``,
the verified capacity and the open-loop bound of each, and their relative changes. Robustness
(report-only perturbed plants) is off.

Jobs: the seed examples, ``examples/ur5.json``, ``examples/puma560.json``, panda and planar3 of
``bench/solve_joints.py`` and the z1 document of ``docs/urdf.md``; or the names given.

Usage: ``.venv/bin/python bench/tie_break.py [NAME ...]``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from solve_joints import JOBS  # noqa: E402

from app.solver import pipeline  # noqa: E402

Z1 = {
    "name": "z1 tool-space move",
    "robot": {"type": "library", "name": "z1"},
    "trajectory": {"type": "point-to-point", "start": [0.3, 0.0, 0.3], "goal": [0.3, 0.2, 0.35], "duration": 1.0},
    "tolerance": 0.05,
    "controller": {"type": "hjb-tracking", "torque_margin": 0.02},
    "discretization": {"elements": 10},
}
SEEDS = ["seed-harmonic", "seed-polynomial", "seed-point-to-point", "seed-experimental-datasheet"]


def jobs() -> dict[str, dict]:
    out = {name: json.loads((ROOT / "examples" / f"{name}.json").read_text()) for name in SEEDS}
    out.update({name: JOBS[name]() for name in ("ur5", "puma560", "panda", "planar3")})
    out["z1"] = Z1
    return out


def run(doc: dict, weight: float) -> dict:
    pipeline.BOUND_EFFORT_WEIGHT = weight
    doc = json.loads(json.dumps(doc))
    doc.setdefault("verification", {})["robustness"] = False
    return pipeline.solve_job(doc)


def main() -> None:
    weight = pipeline.BOUND_EFFORT_WEIGHT
    every = jobs()
    names = sys.argv[1:] or list(every)
    print(f"| job | bound iterations 0 / {weight:g} | pipeline iterations | solve (s) | verified (kg) | rel. change |"
          " bound (kg) | rel. change |")
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        a, b = run(every[name], 0.0), run(every[name], weight)
        its = [sum(s["iterations"] for s in r["stages"]) for r in (a, b)]
        bound_its = [next(s["iterations"] for s in r["stages"] if s["stage"] == "bound") for r in (a, b)]
        m = [r["dlcc_kg"] for r in (a, b)]
        mb = [r["bounds"]["open_loop_dlcc_kg"] for r in (a, b)]
        dm = abs(m[1] - m[0]) / m[0] if None not in m else float("nan")
        print(f"| {name} | {bound_its[0]} / {bound_its[1]} | {its[0]} / {its[1]} |"
              f" {a['solve_seconds']:.2f} / {b['solve_seconds']:.2f} | {m[0]!r} / {m[1]!r} | {dm:.1e} |"
              f" {mb[0]:.9g} / {mb[1]:.9g} | {abs(mb[1] - mb[0]) / mb[0]:.1e} |", flush=True)
    pipeline.BOUND_EFFORT_WEIGHT = weight


if __name__ == "__main__":
    main()
