"""Every shipped example, verified as deployed (not a test): one row per example.

Prints: verified capacity, open-loop bound, their ratio, worst tracking error against the
tolerance, worst envelope excess, the largest spectral radius of the sampled loop, solve and
verify seconds. Robustness (report-only perturbed plants) is off to keep it short.

Usage: ``.venv/bin/python bench/examples_deployed.py [NAME ...]`` (default: every examples/*.json)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.pipeline import solve_job  # noqa: E402


def main() -> None:
    names = sys.argv[1:] or sorted(p.name for p in (ROOT / "examples").glob("*.json"))
    print("| example | verified (kg) | bound (kg) | ratio | error / tolerance (rad) | excess (N m) |"
          " spectral radius | solve (s) | verify (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in names:
        doc = json.loads((ROOT / "examples" / name).read_text())
        doc.setdefault("verification", {})["robustness"] = False
        r = solve_job(doc)
        v = r["verification"] or {}
        bound = r["bounds"]["open_loop_dlcc_kg"]
        ratio = f"{r['dlcc_kg'] / bound:.3f}" if r["dlcc_kg"] and bound else "—"
        dlcc = f"{r['dlcc_kg']:.4g}" if r["dlcc_kg"] is not None else "—"
        error = f"{v.get('max_tracking_error', 0):.3g} / {r['spec']['tolerance']:g}"
        print(f"| {name} | {dlcc} | {bound:.4g} | {ratio} | {error}"
              f" | {v.get('max_torque_violation', 0):.2g} | {v.get('max_spectral_radius', float('nan')):.4f}"
              f" | {r['solve_seconds']:.1f} | {r['verify_seconds']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
