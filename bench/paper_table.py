"""Reproduce the paper's cases with every controller family and print a Markdown table
(the README's "Reproducing the paper" section). Not a test.

Usage: ``.venv/bin/python bench/paper_table.py``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.pipeline import solve_job  # noqa: E402

CASES = [
    ("Sec. 4.1 point-to-point (1.1, 0) -> (0, 1.6)", "seed-point-to-point.json", "9 kg"),
    ("Table II polynomial path", "seed-polynomial.json", "5.8 kg"),
    ("Table III harmonic path, w = 1 rad/s", "seed-harmonic.json", "5 kg"),
    ("Sec. 5 experimental arm, Table IV as printed", "seed-experimental.json", "5 kg"),
    ("Sec. 5 arm with AX-12A datasheet actuators", "seed-experimental-datasheet.json", "(5 kg)"),
]
FAMILIES = ["hjb-tracking", "open-loop", "hjb-galerkin"]


def fmt(v: float | None, digits: int = 4) -> str:
    return "—" if v is None else f"{v:.{digits}g}"


def main() -> None:
    print("| case | paper | family | verified DLCC (kg) | NLP payload (kg) | open-loop bound (kg) | static bound (kg) |"
          " verification | worst error (rad) | solve (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for title, file, paper in CASES:
        for fam in FAMILIES:
            doc = json.loads((ROOT / "examples" / file).read_text())
            own = doc.get("controller") or {"type": "hjb-tracking"}
            doc["controller"] = own if own.get("type", "hjb-tracking") == fam else {"type": fam}  # keep its options
            doc["verification"] = {"robustness": False}
            r = solve_job(doc)
            v = r.get("verification") or {}
            b = r.get("bounds") or {}
            verdict = "passed" if v.get("passed") else ("failed" if v else r["status"])
            if v and not v.get("passed") and v.get("leaves_tolerance_at") is not None:
                verdict += f" (leaves tolerance at t = {v['leaves_tolerance_at']:.2f} s)"
            print(
                f"| {title} | {paper} | {fam} | {fmt(r.get('dlcc_kg'))} | {fmt(r.get('nlp_dlcc_kg'))} |"
                f" {fmt(b.get('open_loop_dlcc_kg'))} | {fmt(b.get('static_dlcc_kg'))} | {verdict} |"
                f" {fmt(v.get('max_tracking_error'), 3)} | {fmt(r.get('solve_seconds'), 3)} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
