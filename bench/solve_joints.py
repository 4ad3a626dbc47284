"""Capacity as deployed and solve time on spatial and planar arms (not a test).

One row per arm, each job with the default ``hjb-tracking`` controller verified as deployed (ZOH
at 1 kHz on the independent plant), robustness (report-only perturbed plants) off:

* ``puma560``: ``examples/puma560.json`` (6 DOF, task-space point-to-point with orientation);
* ``ur5``: ``examples/ur5.json`` (6 DOF, joint-space harmonic path, 1.5 s);
* ``panda``: the library robot (``{"type": "library", "name": "panda"}``, 7 DOF, actuators from
  the model), a joint-space harmonic path about the ready pose, 1.5 s, tolerance 0.02 rad;
* ``planar3``: the 3-joint planar arm of the seed's link data, harmonic path, 1 s, 0.05 rad.

Columns: open-loop bound (kg), verified capacity as deployed (kg), their ratio, ``solve_seconds``
(the pipeline's, verification excluded), ``verify_seconds`` (verification of the shipped table),
and each solve divided by the median ``solve_seconds`` of three warm solves of
``examples/seed-harmonic.json`` in the same process (robustness off as well; the process's first,
cold, solve pays imports and first builds and is printed but not used). Targets (issue 12):
ratio >= 0.95 for 6 and 7 DOF, >= 0.90 for the 3-joint arm; solve / seed <= 15 (6 DOF), <= 25 (7 DOF); verify <= solve.

The compiled-function cache (:mod:`app.solver.nlp.compiled`, as the workers use it) is on, under
``data/functions`` unless ``DLCC_FUNCTION_CACHE`` names another directory; each job's functions
are compiled before its solve is timed (``compile`` column: seconds, 0 when already cached).
``cpu`` is the process CPU time of the job (solve and verification), a steadier figure than wall
time on a loaded machine. ``--save DIR`` writes every result document there.

``--repeat R`` (default 1) runs R rounds, each a warm seed solve followed by every arm once, and
prints per arm the medians over the rounds and the median of the rounds' quotients arm / seed of
the same round (the machine's speed drifts between minutes: a quotient within one round is the
steadier figure); the first round's seed divisor is the median of three warm solves as above.

Run: ``.venv/bin/python bench/solve_joints.py [--save DIR] [--repeat R] [ARM ...]`` (default: all four).
"""

from __future__ import annotations

import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.nlp.compiled import CACHE_ENV, WAIT_ENV  # noqa: E402
from app.solver.pipeline import solve_job  # noqa: E402

LINK = {"length": 1.0, "com": 0.5, "mass": 2.0, "inertia": 0.166}
ACT = {"stall_torque": 50.0, "no_load_speed": 5.6}
PANDA_READY = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]


def _example(name: str) -> dict:
    return json.loads((ROOT / "examples" / name).read_text())


def harmonic(n: int, offsets: list[float], amplitude: float, duration: float) -> dict:
    """Joint k: ``offset_k + amplitude sin(2 t + 2 pi k / n)`` (rad), for ``duration`` s."""
    joints = [
        {"amplitude": amplitude, "frequency": 2.0, "phase": 2 * math.pi * k / n, "offset": offsets[k]} for k in range(n)
    ]
    return {"type": "harmonic", "duration": duration, "joints": joints}


def planar3() -> dict:
    return {
        "name": "planar 3R",
        "robot": {"type": "planar", "links": [LINK] * 3, "gravity": 9.81},
        "actuators": [ACT] * 3,
        "trajectory": harmonic(3, [0.5, 0.3, 0.3], 0.3, 1.0),
        "tolerance": 0.05,
        "discretization": {"elements": 30, "degree": 3, "scheme": "radau"},
    }


def panda() -> dict:
    return {
        "name": "Franka Panda (library), harmonic path about the ready pose",
        "robot": {"type": "library", "name": "panda"},
        "trajectory": harmonic(7, PANDA_READY, 0.4, 1.5),
        "tolerance": 0.02,
        "weights": {"Q": 0.01, "R": 1.0},
        "payload": {"mode": "maximize", "max_mass": 100.0},
        "controller": {"type": "hjb-tracking", "torque_margin": 0.02},
        "discretization": {"elements": 30, "degree": 3, "scheme": "radau"},
    }


JOBS = {
    "puma560": lambda: _example("puma560.json"),
    "ur5": lambda: _example("ur5.json"),
    "panda": panda,
    "planar3": planar3,
}
TARGETS = {"puma560": (0.95, 15), "ur5": (0.95, 15), "panda": (0.95, 25), "planar3": (0.90, None)}


def prime(doc: dict) -> float:
    """Compile (or find cached) the job's NLP functions and the feedback design's linearisation;
    seconds."""
    from app.solver.design.riccati import linearisation
    from app.solver.nlp.transcription import Transcription
    from app.solver.pipeline import hold_seconds
    from app.solver.problem.build import build_problem, validate_job

    t0 = time.perf_counter()
    spec = validate_job(doc)
    problem = build_problem(spec)
    Transcription(problem, "open-loop", hold_seconds=hold_seconds(spec.controller))
    linearisation(problem.arm)
    return time.perf_counter() - t0


def run(doc: dict) -> tuple[dict, float, float, float]:
    """(result, wall s, cpu s, compile s) of one job, robustness off."""
    doc.setdefault("verification", {})["robustness"] = False
    compile_s = prime(doc)
    t0, c0 = time.perf_counter(), time.process_time()
    r = solve_job(doc)
    return r, time.perf_counter() - t0, time.process_time() - c0, compile_s


def main() -> None:
    args = sys.argv[1:]
    save, repeat = None, 1
    while args[:1] in (["--save"], ["--repeat"]):
        if args[0] == "--save":
            save = Path(args[1])
            save.mkdir(parents=True, exist_ok=True)
        else:
            repeat = int(args[1])
        args = args[2:]
    os.environ.setdefault(CACHE_ENV, str(ROOT / "data" / "functions"))
    os.environ[WAIT_ENV] = "1"
    names = args or list(JOBS)
    cold, _, _, _ = run(_example("seed-harmonic.json"))  # imports, first builds: not the divisor
    warm = [run(_example("seed-harmonic.json")) for _ in range(3)]
    seed_s = statistics.median(r["solve_seconds"] for r, *_ in warm)
    seed_cpu = statistics.median(cpu for _, _, cpu, _ in warm)
    print(
        f"seed harmonic solve_seconds {seed_s:.2f} s (median of 3 warm solves; the process's first: "
        f"{cold['solve_seconds']:.2f} s), cpu {seed_cpu:.2f} s (verified {cold['dlcc_kg']} kg)"
    )
    rounds: dict[str, list[tuple[dict, float, float, float, float]]] = {name: [] for name in names}
    seeds = [seed_s]
    for k in range(repeat):
        if k > 0:
            seeds.append(run(_example("seed-harmonic.json"))[0]["solve_seconds"])
        for name in names:
            r, wall, cpu, compile_s = run(JOBS[name]())
            rounds[name].append((r, wall, cpu, compile_s, r["solve_seconds"] / seeds[k]))
            if save:
                (save / f"{name}{'' if k == 0 else f'-{k + 1}'}.json").write_text(json.dumps(r))
    if repeat > 1:
        print(f"seed solve_seconds per round: {', '.join(f'{x:.2f}' for x in seeds)}")
    print(
        "| arm | DOF | bound (kg) | verified (kg) | ratio | solve (s) | verify (s) | solve / seed | wall (s) |"
        " cpu (s) | compile (s) | targets |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    for name in names:
        runs = rounds[name]
        r = runs[0][0]
        med = [statistics.median(x[i] for x in runs) for i in range(1, 5)]
        wall, cpu, compile_s, quotient = med
        solve = statistics.median(x[0]["solve_seconds"] for x in runs)
        verify = statistics.median(x[0].get("verify_seconds") or float("nan") for x in runs)
        bound = r["bounds"]["open_loop_dlcc_kg"] or float("nan")
        dlcc = r["dlcc_kg"]
        ratio = dlcc / bound if dlcc is not None and bound else float("nan")
        r_min, s_max = TARGETS[name]
        met = ratio >= r_min and verify <= solve and (s_max is None or quotient <= s_max)
        dof = len(r["spec"]["actuators"])
        shown = f"{dlcc:.4g}" if dlcc is not None else f"none ({r['status']})"
        each = f" ({', '.join(f'{x[4]:.1f}' for x in runs)})" if repeat > 1 else ""
        print(
            f"| {name} | {dof} | {bound:.4g} | {shown} | {ratio:.3f} | {solve:.1f} | {verify:.1f} | "
            f"{quotient:.1f}{each} | {wall:.1f} | {cpu:.1f} | {compile_s:.1f} | {'met' if met else 'MISSED'} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
