"""Per-stage profile of ``dlcc solve``: where each IPOPT stage spent its time (not a test).

For each job, runs ``dlcc solve JOB --json`` (robustness off) ``--repeat`` times, each in a fresh
process, and prints one row per stage: iterations, wall seconds, ms per iteration, and the shares
of those seconds in the NLP functions and in IPOPT's KKT solves (the result document's
``function_seconds`` and ``kkt_seconds``, :mod:`app.solver.nlp.solve_profile`); "other" is IPOPT's
own algebra, the line search and the iteration callback. Medians over the runs, per stage.

``--save FILE`` stores the profile (with the commit and the date) as JSON; ``--against FILE``
prints a stored profile's figures beside this run's and the ratios. The machine's speed moves
between hours (2x seen on the shared 2-core machine), so read the stored seconds as that day's:
iterations and shares carry over, seconds compare only within one run (``bench/against_tree.py``
runs two trees interleaved).

Usage: ``.venv/bin/python bench/stage_profile.py [JOB ...] [--repeat 3] [--save FILE] [--against
FILE]`` (a job is a document file or ``panda``, ``planar3``, ``z1``; default: the seed harmonic
example, ``examples/ur5.json`` and the panda). The stored profile of the README: ``bench/profiles/stages.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
from against_tree import solve  # noqa: E402

DEFAULT_JOBS = ("examples/seed-harmonic.json", "examples/ur5.json", "panda")


def _median(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return statistics.median(known) if known else None


def profile(job: str, repeat: int) -> dict:
    """Medians over ``repeat`` fresh ``dlcc solve`` runs of one job, per stage (by position)."""
    runs = [solve(ROOT, job) for _ in range(repeat)]
    stages = []
    for k, first in enumerate(runs[0]["stages"]):
        same = [r["stages"][k] for r in runs if len(r["stages"]) > k and r["stages"][k]["stage"] == first["stage"]]
        stages.append({
            "stage": first["stage"],
            "iterations": [s["iterations"] for s in same],
            "seconds": _median([s["seconds"] for s in same]),
            "function_seconds": _median([s.get("function_seconds") for s in same]),
            "kkt_seconds": _median([s.get("kkt_seconds") for s in same]),
        })  # fmt: skip
    return {
        "solve_seconds": statistics.median(r["solve_seconds"] for r in runs),
        "dlcc_kg": runs[0]["dlcc_kg"],
        "stages": stages,
    }


def _share(part: float | None, whole: float) -> str:
    return "-" if part is None or whole <= 0 else f"{100 * part / whole:.0f} %"


def print_profile(job: str, p: dict, stored: dict | None) -> None:
    print(f"\n{Path(job).name}: solve_seconds {p['solve_seconds']:.3f} s (median), verified {p['dlcc_kg']} kg")
    extra = " | stored it | stored s | s / stored |" if stored else " |"
    print("| stage | iterations | s | ms / it | functions | KKT | other" + extra)
    print("|---|---|---|---|---|---|---" + ("|---|---|---|" if stored else "|"))
    old = {s["stage"]: s for s in (stored or {}).get("stages", [])}
    for s in p["stages"]:
        it = statistics.median(s["iterations"])
        sec = s["seconds"]
        known = [x for x in (s["function_seconds"], s["kkt_seconds"]) if x is not None]
        other = sec - sum(known) if len(known) == 2 else None
        shares = " | ".join(_share(x, sec) for x in (s["function_seconds"], s["kkt_seconds"], other))
        its = "/".join(map(str, s["iterations"]))
        row = f"| {s['stage']} | {its} | {sec:.3f} | {1000 * sec / max(it, 1):.1f} | {shares} |"
        if stored:
            o = old.get(s["stage"])
            stored_its = "/".join(map(str, o["iterations"])) if o else "-"
            row += f" {stored_its} | {o['seconds']:.3f} | {sec / o['seconds']:.2f} |" if o else " - | - | - |"
        print(row)
    if stored:
        print(f"solve_seconds / stored: {p['solve_seconds'] / stored['solve_seconds']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("jobs", nargs="*", default=list(DEFAULT_JOBS), help="job files, or panda, planar3, z1")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--save", type=Path)
    ap.add_argument("--against", type=Path)
    args = ap.parse_args()
    stored = json.loads(args.against.read_text()) if args.against else {}
    if stored:
        print(f"stored profile: commit {stored.get('commit')}, {stored.get('date')}")
    profiles = {}
    for job in args.jobs:
        profiles[job] = profile(job, args.repeat)
        print_profile(job, profiles[job], stored.get("jobs", {}).get(job))
    if args.save:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        doc = {
            "commit": commit.stdout.strip() or None,
            "date": datetime.date.today().isoformat(),
            "repeat": args.repeat,
            "jobs": profiles,
        }
        args.save.parent.mkdir(parents=True, exist_ok=True)
        args.save.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"\nsaved {args.save}")


if __name__ == "__main__":
    main()
