"""Benchmark of the solver pipeline on the seed harmonic case (not a test).

Prints, with medians over ``--repeat`` interleaved runs in this one process:

1. the default pipeline's ``solve_seconds`` divided by a plain open-loop direct-collocation DLCC
   solve of the same case written as a competent CasADi user would (:func:`plain_open_loop_dlcc`:
   Opti with matrix variables, implicit inverse dynamics mapped over the elements, envelope and
   band at the collocation points, ``expand=True``), build and solve timed together as in
   ``solve_seconds``; the pipeline does more (closed-loop design, verification as deployed), so
   the quotient is the price of that, not a like-for-like race (issue 27's target <= 3);
   With it, the floor of that quotient for any change that keeps IPOPT's iterates (which the
   capacities depend on): the pipeline's IPOPT solves less their NLP function evaluations, and
   their KKT solves alone (``Stage.function_seconds``, ``Stage.kkt_seconds``), over the plain solve;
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

from app.solver.pipeline import solve_job  # noqa: E402
from app.solver.robots.models import PRESETS, actuators_from_spec, arm_from_spec  # noqa: E402

SEED = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())


def plain_open_loop_dlcc(elements: int = 40, degree: int = 3) -> tuple[float, float]:
    """The baseline, as a competent CasADi user writes it: (payload kg, seconds for build + solve).

    Opti with matrix decision variables (states at the element starts and at the Radau points,
    torques at the Radau points, the payload), the dynamics in implicit form
    ``ID(q, qdot, qddot, m) = u`` through the arm's own inverse-dynamics function mapped over the
    elements (no mass-matrix inverse), one vector constraint per collocation point index, the
    envelope and the band at the collocation points, ``expand=True``, IPOPT's defaults."""
    t0 = time.perf_counter()
    arm = arm_from_spec(PRESETS["seed-2r"]["robot"])
    acts = actuators_from_spec(PRESETS["seed-2r"]["actuators"])
    ts = np.array([a.joint_stall_torque for a in acts])
    k = np.array([a.slope for a in acts])
    w, eps, T = 1.0, SEED["tolerance"], SEED["trajectory"]["duration"]
    N, K = elements, degree
    tau = np.append(0, ca.collocation_points(K, "radau"))
    C = np.zeros((K + 1, K + 1))  # C[r, j]: derivative of Lagrange polynomial r at tau_j
    D = np.zeros(K + 1)  # D[r]: its value at the element end
    for j in range(K + 1):
        p = np.poly1d([1])
        for r in range(K + 1):
            if r != j:
                p *= np.poly1d([1, -tau[r]]) / (tau[j] - tau[r])
        D[j] = p(1.0)
        dp = np.polyder(p)
        for r in range(K + 1):
            C[j, r] = dp(tau[r])
    h = T / N
    opti = ca.Opti()
    m = opti.variable()
    X0 = opti.variable(4, N + 1)  # (q, qdot) at the element starts and at t_f
    Xc = opti.variable(4, N * K)  # at the Radau points, element-major
    U = opti.variable(2, N * K)  # joint torques at the Radau points
    ID = arm.inverse_dynamics.map(N)
    opti.subject_to(X0[:, 0] == np.array([0.0, 1.0, w, 0.0]))
    x_end = D[0] * X0[:, :N]
    for j in range(1, K + 1):
        dx = C[0, j] * X0[:, :N]  # h x time derivative at point j of every element
        for r in range(K):
            dx = dx + C[r + 1, j] * Xc[:, r::K]
        x = Xc[:, j - 1 :: K]
        opti.subject_to(dx[:2, :] == h * x[2:, :])
        opti.subject_to(ID(x[:2, :], x[2:, :], dx[2:, :] / h, m) == U[:, j - 1 :: K])
        x_end = x_end + D[j] * x
    opti.subject_to(X0[:, 1:] == x_end)
    times = ((np.arange(N)[:, None] + tau[None, 1:]) * h).ravel()
    stall = np.repeat(ts[:, None], N * K, axis=1)
    opti.subject_to(opti.bounded(-stall, U + np.repeat(k[:, None], N * K, axis=1) * Xc[2:, :], stall))
    q_d = np.vstack([np.sin(w * times), np.cos(w * times)])
    opti.subject_to(opti.bounded(q_d - eps, Xc[:2, :], q_d + eps))
    opti.subject_to(opti.bounded(0, m, 1000))
    opti.set_initial(Xc, np.vstack([q_d, w * np.cos(w * times), -w * np.sin(w * times)]))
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
    pipe, base, payloads, algebra, kkt = [], [], [], [], []
    for _ in range(args.repeat):
        r = pipeline(40)
        pipe.append(r["solve_seconds"])
        stages = r["stages"]
        if all(s["kkt_seconds"] is not None for s in stages):
            algebra.append(sum(s["seconds"] - s["function_seconds"] for s in stages))
            kkt.append(sum(s["kkt_seconds"] for s in stages))
        m, s = plain_open_loop_dlcc(40)
        base.append(s)
        payloads.append((r["dlcc_kg"], r["bounds"]["open_loop_dlcc_kg"], m))
    mp, mb = statistics.median(pipe), statistics.median(base)
    runs_p, runs_b = ", ".join(f"{v:.3f}" for v in pipe), ", ".join(f"{v:.3f}" for v in base)
    print(f"seed harmonic, N=40: default pipeline solve_seconds median {mp:.3f} s (runs {runs_p})")
    print(f"plain open-loop direct-collocation DLCC solve median {mb:.3f} s (runs {runs_b})")
    d, open_loop, plain = payloads[-1]
    print(f"  verified DLCC {d:.4f} kg, pipeline open-loop bound {open_loop:.4f} kg, plain solve {plain:.4f} kg")
    print(f"RATIO pipeline / plain = {mp / mb:.3f}  (target <= 3)")
    if algebra:
        floor, kkt_only = statistics.median(algebra) / mb, statistics.median(kkt) / mb
        print(
            f"  floor with IPOPT's iterates kept: its solves less function evaluations / plain = {floor:.2f},"
            f" its KKT solves alone / plain = {kkt_only:.2f}"
        )
    scaling = {}
    for n in (20, 40, 80, 160):
        runs = [pipeline(n)["solve_seconds"] for _ in range(args.repeat)]
        scaling[n] = statistics.median(runs)
        print(f"N={n:4d}: solve_seconds median {scaling[n]:.3f} s (runs {', '.join(f'{v:.3f}' for v in runs)})")
    print(f"RATIO N=160 / N=40 = {scaling[160] / scaling[40]:.2f}  (target <= 5)")
    print(f"peak RSS of `dlcc solve examples/seed-harmonic.json`: {peak_memory_mb():.0f} MB  (target < 400)")


if __name__ == "__main__":
    main()
