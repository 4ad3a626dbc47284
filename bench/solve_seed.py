"""Benchmark of the solver pipeline on the seed harmonic case (not a test).

Prints, with medians over ``--repeat`` interleaved runs in this one process:

1. the default pipeline's ``solve_seconds`` divided by a plain open-loop direct-collocation DLCC
   solve of the same case (CasADi Opti, the textbook formulation: explicit ODE ``xdot = f(x, u)``
   at the Radau points, torque and payload as decision variables, envelope and tolerance at the
   collocation points, ``expand=True``, default IPOPT options), build and solve timed together as
   in ``solve_seconds`` (target <= 1.5, goal <= 1.0);
2. ``solve_seconds`` for N = 20, 40, 80, 160 elements and the ratio N=160 / N=40 (target <= 5);
3. the peak resident memory of a whole ``dlcc solve examples/seed-harmonic.json`` process
   (target < 400 MB).

Usage: ``.venv/bin/python bench/solve_seed.py [--repeat 3]`` (the memory figure runs ``dlcc solve`` with
this interpreter on this tree's code)
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.models import PRESETS, actuators_from_spec, arm_from_spec  # noqa: E402
from app.solver.pipeline import solve_job  # noqa: E402

SEED = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())


def plain_open_loop_dlcc(elements: int = 40, degree: int = 3) -> tuple[float, float]:
    """The baseline: (payload kg, seconds for build + solve)."""
    t0 = time.perf_counter()
    arm = arm_from_spec(PRESETS["seed-2r"]["robot"])
    acts = actuators_from_spec(PRESETS["seed-2r"]["actuators"])
    ts = np.array([a.joint_stall_torque for a in acts])
    k = np.array([a.slope for a in acts])
    w, eps, T = 1.0, SEED["tolerance"], SEED["trajectory"]["duration"]
    tau = np.append(0, ca.collocation_points(degree, "radau"))
    C = np.zeros((degree + 1, degree + 1))
    D = np.zeros(degree + 1)
    for j in range(degree + 1):
        p = np.poly1d([1])
        for r in range(degree + 1):
            if r != j:
                p *= np.poly1d([1, -tau[r]]) / (tau[j] - tau[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        for r in range(degree + 1):
            C[j, r] = dp(tau[r])
    h = T / elements
    opti = ca.Opti()
    m = opti.variable()
    opti.subject_to(opti.bounded(0, m, 1000))
    x0 = np.array([0.0, 1.0, w, 0.0])
    xk = opti.variable(4)
    opti.subject_to(xk == x0)
    for i in range(elements):
        xc = [opti.variable(4) for _ in range(degree)]
        uc = [opti.variable(2) for _ in range(degree)]
        xend = D[0] * xk
        for j in range(1, degree + 1):
            t = (i + tau[j]) * h
            xp = C[0, j] * xk
            for r in range(degree):
                xp = xp + C[r + 1, j] * xc[r]
            x, u = xc[j - 1], uc[j - 1]
            f = ca.vertcat(x[2:], arm.forward_dynamics(x[:2], x[2:], u, m))
            opti.subject_to(h * f == xp)
            opti.subject_to(opti.bounded(-ts, u + k * x[2:], ts))
            qd = np.array([np.sin(w * t), np.cos(w * t)])
            opti.subject_to(opti.bounded(qd - eps, x[:2], qd + eps))
            opti.set_initial(x, np.array([qd[0], qd[1], w * np.cos(w * t), -w * np.sin(w * t)]))
            xend = xend + D[j] * x
        xk = opti.variable(4)
        opti.subject_to(xk == xend)
    opti.minimize(-m)
    opti.solver("ipopt", {"expand": True, "print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    return float(sol.value(m)), time.perf_counter() - t0


def pipeline(elements: int = 40) -> dict:
    doc = copy.deepcopy(SEED)
    doc["discretization"]["elements"] = elements
    doc["verification"] = {"robustness": False}
    return solve_job(doc)


def peak_memory_mb() -> float:
    """Peak RSS (VmHWM) of a ``dlcc solve`` child, polled from /proc while it runs (getrusage's
    child figure would include the memory of this process that the fork copied)."""
    # this interpreter and this tree's code (a worktree has no .venv/bin/dlcc of its own)
    cli = "from app.cli import main; main()"
    proc = subprocess.Popen(
        [sys.executable, "-c", cli, "solve", str(ROOT / "examples" / "seed-harmonic.json"), "--json"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    peak_kb = 0
    status = Path(f"/proc/{proc.pid}/status")
    while proc.poll() is None:
        try:
            for line in status.read_text().splitlines():
                if line.startswith("VmHWM:"):
                    peak_kb = max(peak_kb, int(line.split()[1]))
        except OSError:
            break
        time.sleep(0.02)
    if proc.returncode not in (0, None):
        raise SystemExit(f"dlcc solve failed with exit code {proc.returncode}")
    return peak_kb / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    pipe, base, payloads = [], [], []
    for _ in range(args.repeat):
        r = pipeline(40)
        pipe.append(r["solve_seconds"])
        m, s = plain_open_loop_dlcc(40)
        base.append(s)
        payloads.append((r["dlcc_kg"], r["bounds"]["open_loop_dlcc_kg"], m))
    mp, mb = statistics.median(pipe), statistics.median(base)
    runs_p, runs_b = ", ".join(f"{v:.3f}" for v in pipe), ", ".join(f"{v:.3f}" for v in base)
    print(f"seed harmonic, N=40: default pipeline solve_seconds median {mp:.3f} s (runs {runs_p})")
    print(f"plain open-loop direct-collocation DLCC solve median {mb:.3f} s (runs {runs_b})")
    d, open_loop, plain = payloads[-1]
    print(f"  verified DLCC {d:.4f} kg, pipeline open-loop bound {open_loop:.4f} kg, plain solve {plain:.4f} kg")
    print(f"RATIO pipeline / plain = {mp / mb:.3f}  (target <= 1.5, goal <= 1.0)")
    scaling = {}
    for n in (20, 40, 80, 160):
        runs = [pipeline(n)["solve_seconds"] for _ in range(args.repeat)]
        scaling[n] = statistics.median(runs)
        print(f"N={n:4d}: solve_seconds median {scaling[n]:.3f} s (runs {', '.join(f'{v:.3f}' for v in runs)})")
    print(f"RATIO N=160 / N=40 = {scaling[160] / scaling[40]:.2f}  (target <= 5)")
    print(f"peak RSS of `dlcc solve examples/seed-harmonic.json`: {peak_memory_mb():.0f} MB  (target < 400)")


if __name__ == "__main__":
    main()
