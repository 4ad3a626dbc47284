"""This tree's ``dlcc solve`` against another checkout's, interleaved (not a test).

For each job document, runs ``dlcc solve JOB --json`` (robustness off) from the other tree and from
this one in turn, ``--repeat`` times each, and prints the median ``solve_seconds`` of each, their
ratio (this / other), the stage iterations, whether every capacity (verified, open-loop bound)
agrees to ``--rtol``, and this tree's KKT solves over the other's ``solve_seconds`` (medians): the
floor of the ratio for any change to this tree that keeps IPOPT's iterates, on which the
capacities depend (``Stage.kkt_seconds``; a dash where a stage has none). Both use this
interpreter; the other tree is put first on ``PYTHONPATH``.
Make the other checkout with ``git worktree add --detach ../base COMMIT``.

Usage: ``.venv/bin/python bench/against_tree.py OTHER_TREE JOB [JOB ...] [--repeat 3]`` (a job is a
document file or ``panda``, ``planar3``, ``z1``)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DLCC = Path(sys.executable).with_name("dlcc")


def document(job: str) -> dict:
    """A job file, or a job by name: ``panda``, ``planar3`` (``bench/solve_joints.py``), ``z1``
    (``bench/tie_break.py``)."""
    if Path(job).is_file():
        return json.loads(Path(job).read_text())
    sys.path.insert(0, str(ROOT / "bench"))
    from solve_joints import JOBS
    from tie_break import Z1

    return Z1 if job == "z1" else JOBS[job]()


def solve(tree: Path, job: str) -> dict:
    doc = json.loads(json.dumps(document(job)))
    doc.setdefault("verification", {})["robustness"] = False
    with tempfile.NamedTemporaryFile("w", suffix=".json") as f:
        json.dump(doc, f)
        f.flush()
        env = {**os.environ, "PYTHONPATH": str(tree)}
        out = subprocess.run([str(DLCC), "solve", f.name, "--json"], env=env, cwd=tree, capture_output=True,
                             text=True, check=True)  # fmt: skip
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("other", type=Path)
    ap.add_argument("jobs", nargs="+", help="job files, or panda, planar3, z1")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rtol", type=float, default=1e-4)
    args = ap.parse_args()
    trees = {"other": args.other.resolve(), "this": ROOT}
    print(
        "| job | other (s) | this (s) | this / other | iterations other / this | capacities agree |"
        " KKT solves of this / other |"
    )
    print("|---|---|---|---|---|---|---|")
    for job in args.jobs:
        runs: dict[str, list[dict]] = {"other": [], "this": []}
        for _ in range(args.repeat):
            for name, tree in trees.items():
                runs[name].append(solve(tree, job))
        med = {name: statistics.median(r["solve_seconds"] for r in rs) for name, rs in runs.items()}
        its = {name: sum(s["iterations"] for s in rs[0]["stages"]) for name, rs in runs.items()}
        caps = {name: (rs[0]["dlcc_kg"], rs[0]["bounds"]["open_loop_dlcc_kg"]) for name, rs in runs.items()}
        agree = all(
            (a is None and b is None) or (a is not None and b is not None and abs(a - b) <= args.rtol * abs(a))
            for a, b in zip(caps["other"], caps["this"], strict=True)
        )
        kkt = [sum(s["kkt_seconds"] for s in r["stages"]) for r in runs["this"]
               if all(s.get("kkt_seconds") is not None for s in r["stages"])]  # fmt: skip
        floor = f"{statistics.median(kkt) / med['other']:.2f}" if len(kkt) == args.repeat else "-"
        each = {name: ", ".join(f"{r['solve_seconds']:.2f}" for r in rs) for name, rs in runs.items()}
        print(f"| {Path(job).name} | {med['other']:.3f} ({each['other']}) | {med['this']:.3f} ({each['this']}) |"
              f" **{med['this'] / med['other']:.2f}** | {its['other']} / {its['this']} |"
              f" {'yes' if agree else 'NO'}: {caps['other']} / {caps['this']} | {floor} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
