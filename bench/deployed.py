"""Benchmark of verification as deployed on the seed harmonic case (not a test).

Prints medians over ``--repeat`` interleaved runs in this one process of three jobs of the same
document (``examples/seed-harmonic.json``):

1. the default ``hjb-tracking`` pipeline (nominal: design for the sampled loop, ZOH verification
   on the independent plant), its ``solve_seconds`` and wall time;
2. the same job with ``controller: open-loop`` (torque as decision variable: one NLP and its
   table; as fast as a tuned hand-written CasADi Opti script, see ``bench/solve_seed.py``), the
   honest baseline: ratio 1 / 2 (target <= 2.0);
3. the same job with ``uncertainty`` {payload 0.05, link_mass 0.05, initial_angle 0.01} (robust
   bound, robust design, every corner verified as deployed): wall time / nominal wall time
   (target <= 5) and the robust capacity against the robust bound.

Usage: ``.venv/bin/python bench/deployed.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.pipeline import solve_job  # noqa: E402

SEED = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
UNCERTAINTY = {"payload": 0.05, "link_mass": 0.05, "initial_angle": 0.01}


def run(doc: dict) -> tuple[dict, float]:
    t0 = time.perf_counter()
    r = solve_job(doc)
    return r, time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    nominal = copy.deepcopy(SEED)
    open_loop = {**copy.deepcopy(SEED), "controller": {"type": "open-loop"}}
    robust = {**copy.deepcopy(SEED), "uncertainty": UNCERTAINTY}
    rows: dict[str, list[tuple[float, float]]] = {"nominal": [], "open-loop": [], "robust": []}
    last: dict[str, dict] = {}
    for _ in range(args.repeat):
        for name, doc in (("nominal", nominal), ("open-loop", open_loop), ("robust", robust)):
            r, wall = run(doc)
            rows[name].append((r["solve_seconds"], wall))
            last[name] = r

    def med(name: str, i: int) -> float:
        return statistics.median(v[i] for v in rows[name])

    print(f"seed harmonic, N = {SEED['discretization']['elements']}, medians of {args.repeat} interleaved runs")
    for name in rows:
        print(f"  {name:10s} solve_seconds {med(name, 0):7.3f} s   wall {med(name, 1):7.3f} s")
    print(f"nominal solve_seconds / open-loop solve_seconds = {med('nominal', 0) / med('open-loop', 0):.2f} (<= 2.0)")
    print(f"robust wall / nominal wall = {med('robust', 1) / med('nominal', 1):.2f} (<= 5)")
    n, rb = last["nominal"], last["robust"]
    print(f"nominal: verified {n['dlcc_kg']:.4g} kg / bound {n['bounds']['open_loop_dlcc_kg']:.4g} kg"
          f" = {n['ratio_to_open_loop']:.3f}, spectral radius {n['verification']['max_spectral_radius']:.4f}")
    ratio = (rb["robust_dlcc_kg"] or 0.0) / rb["robust_bound_kg"]
    print(f"robust: {rb['robust_dlcc_kg']} kg / robust bound {rb['robust_bound_kg']:.4g} kg = {ratio:.3f} (>= 0.90)")


if __name__ == "__main__":
    main()
