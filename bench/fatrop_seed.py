"""A measured try of FATROP against IPOPT + MUMPS on the seed harmonic bound (not a test).

The same stage-ordered multiple-shooting transcription (rockit's textbook form) is solved by
both: per interval k = 0..N-1 the state ``s_k = (q, qdot, m_p)`` (the payload carried as a
constant state, ``m_{k+1} = m_k``, so that the problem stays stage-wise as FATROP needs) and the
torque ``u_k``, one RK4 step of ``xdot = (qdot, qddot(q, qdot, u, m_p))`` per interval (4
substeps), the envelope ``|u + k qdot| <= tau_s`` and the band ``|q - q_d| <= eps`` at every
node, payload maximised. N = 40 over 1 s like ``examples/seed-harmonic.json``. Prints each
solver's payload, iterations, build + solve wall and CPU seconds, and the solver's own CPU time
(a second solve of the built instance) per iteration: medians of ``--repeat`` interleaved runs.

Usage: ``.venv/bin/python bench/fatrop_seed.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.robots.models import PRESETS, actuators_from_spec, arm_from_spec  # noqa: E402

N, T, EPS, W = 40, 1.0, 0.15, 1.0


def build(solver: str) -> tuple[ca.Opti, ca.MX]:
    arm = arm_from_spec(PRESETS["seed-2r"]["robot"])
    acts = actuators_from_spec(PRESETS["seed-2r"]["actuators"])
    ts = np.array([a.joint_stall_torque for a in acts])
    slope = np.array([a.slope for a in acts])
    x, u, m = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("m")
    f = ca.Function("f", [x, u, m], [ca.vertcat(x[2:], arm.forward_dynamics(x[:2], x[2:], u, m))])
    h = T / N / 4
    xs, us = ca.MX.sym("xs", 4), ca.MX.sym("us", 2)
    ms = ca.MX.sym("ms")
    xe = xs
    for _ in range(4):
        k1 = f(xe, us, ms)
        k2 = f(xe + h / 2 * k1, us, ms)
        k3 = f(xe + h / 2 * k2, us, ms)
        k4 = f(xe + h * k3, us, ms)
        xe = xe + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("step", [xs, us, ms], [xe]).expand()
    opti = ca.Opti()
    X, U = [], []  # (q, qdot, m_p) and torques, declared stage by stage: x_0, u_0, x_1, ...
    for _ in range(N):
        X.append(opti.variable(5))
        U.append(opti.variable(2))
    X.append(opti.variable(5))
    for k in range(N):  # stage order (FATROP): the gap-closing dynamics of stage k, then its path constraints
        opti.subject_to(X[k + 1] == ca.vertcat(step(X[k][:4], U[k], X[k][4]), X[k][4]))
        t = k * T / N
        qd = np.array([np.sin(W * t), np.cos(W * t)])
        if k == 0:
            x0 = np.array([0.0, 1.0, W, 0.0, 0.0])
            opti.subject_to(opti.bounded(x0, X[0], x0 + np.array([0, 0, 0, 0, 1000.0])))
        else:
            opti.subject_to(opti.bounded(qd - EPS, X[k][:2], qd + EPS))
        opti.subject_to(opti.bounded(-ts, U[k] + slope * X[k][2:4], ts))
        opti.set_initial(X[k], np.array([qd[0], qd[1], W * np.cos(W * t), -W * np.sin(W * t), 0.0]))
    qd = np.array([np.sin(W * T), np.cos(W * T)])
    opti.subject_to(opti.bounded(qd - EPS, X[N][:2], qd + EPS))
    opti.minimize(-X[0][4])
    if solver == "fatrop":
        opti.solver("fatrop", {"structure_detection": "auto", "expand": True, "print_time": False},
                    {"print_level": 0})  # fmt: skip
    else:
        opti.solver("ipopt", {"expand": True, "print_time": False},
                    {"print_level": 0, "sb": "yes", "linear_solver": "mumps"})  # fmt: skip
    return opti, X[0][4]


def solve(solver: str) -> tuple[float, int, float, float, float]:
    """(payload kg, iterations, build + first solve wall s and CPU s, CPU s of a second solve of
    the same instance from the same initial guess: the solver alone, its build excluded)."""
    w0, c0 = time.perf_counter(), time.process_time()
    opti, m = build(solver)
    sol = opti.solve()
    payload, wall, cpu = float(sol.value(m)), time.perf_counter() - w0, time.process_time() - c0
    c1 = time.process_time()
    opti.solve()
    return payload, int(opti.stats()["iter_count"]), wall, cpu, time.process_time() - c1


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rows: dict[str, list[tuple[float, int, float, float, float]]] = {"ipopt": [], "fatrop": []}
    for _ in range(args.repeat):
        for name in rows:
            rows[name].append(solve(name))
    for name, runs in rows.items():
        wall = statistics.median(r[2] for r in runs)
        cpu = statistics.median(r[3] for r in runs)
        inner = statistics.median(r[4] for r in runs)
        it = runs[-1][1]
        print(f"{name:6s}: payload {runs[-1][0]:.4f} kg, {it} iterations; build + solve wall {wall:.3f} s,"
              f" cpu {cpu:.3f} s; solve alone cpu {inner:.3f} s = {1e3 * inner / max(it, 1):.2f} ms/it")  # fmt: skip


if __name__ == "__main__":
    main()
