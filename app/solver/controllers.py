"""Gain tables of the three controller families, built from solved NLP stages.

* ``hjb-tracking`` (default, verified): minimum-effort motion at the design payload as the
  feedforward ``u_ff`` and reference ``x_ref``, plus the HJB feedback in error coordinates whose
  Galerkin coefficients come from the Riccati equation (``sign = -1``, see :mod:`riccati`).
* ``open-loop``: ``u_ff`` only (all coefficients zero): the torque-as-decision-variable bound.
* ``hjb-galerkin``: the paper's Algorithm 1 law, coefficients of the full-state basis from the
  NLP (``coordinates = "state"``, ``sign = +1``, ``u_ff = 0``); pure-position coefficients are
  not identifiable and are exported as zeros, flagged by ``reaches_torque``.
"""

from __future__ import annotations

import numpy as np

from app.schemas import HjbTrackingController
from app.solver.basis import quadratic_basis
from app.solver.gains import GainTable
from app.solver.problem import Problem
from app.solver.riccati import coefficients_from_P, feedback_weights, solve_riccati, terminal_weight
from app.solver.transcription import GALERKIN_SIGN, NlpResult, Transcription


def table_time(duration: float, rate_hz: float) -> np.ndarray:
    return np.linspace(0.0, duration, int(round(duration * rate_hz)) + 1)


def feedforward(problem: Problem, design: NlpResult, t: np.ndarray) -> np.ndarray:
    """Model inverse dynamics along the designed motion, ``u_ff = D qdd + C + G`` (N m).

    The collocation equations fix the torque only at the roots, where it equals this; between
    them the NLP's torque polynomial is not what the plant needs to follow the state polynomial,
    while this is (the NLP also bounds it at the midpoints between nodes).
    """
    n = problem.dof
    x = problem.grid.interpolate(design.X, t)
    a = problem.grid.interpolate_derivative(design.X, t)[:, n:]
    ID = problem.arm.inverse_dynamics.map(len(t))
    return np.asarray(ID(x[:, :n].T, x[:, n:].T, a.T, design.payload)).T


def _common(problem: Problem, payload: float, rate_hz: float, controller: str) -> dict:
    t = table_time(problem.reference.duration, rate_hz)
    q_d = problem.reference.sample(t)[0]
    if problem.reference.kind == "point-to-point":
        q_d = np.tile(problem.reference.x_goal[: problem.dof], (len(t), 1))
    return {
        "q_d": q_d,
        "tolerance": float(problem.tolerance),
        "tracking": "final" if problem.reference.kind == "point-to-point" else "path",
        "dof": problem.dof,
        "payload_kg": float(payload),
        "robot": problem.robot_document(),
        "actuators": problem.actuator_documents(),
        "controller": controller,
        "rate_hz": float(rate_hz),
    }


def tracking_table(problem: Problem, design: NlpResult, spec: HjbTrackingController) -> GainTable:
    n = problem.dof
    grid = problem.grid
    t = table_time(problem.reference.duration, spec.rate_hz)
    x_ref = grid.interpolate(design.X, t)
    u_ff = feedforward(problem, design, t)
    inertia = np.diag(np.asarray(problem.arm.mass_matrix(x_ref[0, :n], design.payload)))
    # a loop bandwidth of at most rate/20 (314 rad/s at 1 kHz)
    Q, R = feedback_weights(spec.feedback, problem.tolerance, problem.stall, inertia, 2 * np.pi * spec.rate_hz / 20)
    # grid and midpoints for the RK4 Riccati sweep
    t2 = np.linspace(t[0], t[-1], 2 * len(t) - 1)
    x2 = grid.interpolate(design.X, t2)
    u2 = feedforward(problem, design, t2)
    S_f = spec.feedback.terminal * terminal_weight(problem.arm, design.payload, x2[-1], u2[-1], Q, R)
    P = solve_riccati(problem.arm, design.payload, x2, u2, t, Q, R, S_f)
    basis, C = coefficients_from_P(P)
    assert len(basis) == len(quadratic_basis(2 * n))
    return GainTable(
        coordinates="error",
        sign=-1.0,
        R=R,
        basis=basis,
        time=t,
        coefficients=C,
        u_ff=u_ff,
        x_ref=x_ref,
        **_common(problem, design.payload, spec.rate_hz, "hjb-tracking"),
    )


def open_loop_table(problem: Problem, design: NlpResult, rate_hz: float) -> GainTable:
    n = problem.dof
    t = table_time(problem.reference.duration, rate_hz)
    basis = quadratic_basis(2 * n)
    return GainTable(
        coordinates="state",
        sign=1.0,
        R=np.diag(problem.R),
        basis=basis,
        time=t,
        coefficients=np.zeros((len(t), len(basis))),
        u_ff=feedforward(problem, design, t),
        x_ref=problem.grid.interpolate(design.X, t),
        **_common(problem, design.payload, rate_hz, "open-loop"),
    )


def galerkin_table(problem: Problem, tr: Transcription, result: NlpResult, rate_hz: float) -> GainTable:
    n = problem.dof
    t = table_time(problem.reference.duration, rate_hz)
    full = quadratic_basis(2 * n)
    cols = [full.index(e) for e in tr.basis]
    c_nodes = result.V * tr.c_scale
    C = np.zeros((len(t), len(full)))
    C[:, cols] = problem.grid.interpolate(c_nodes, t)
    return GainTable(
        coordinates="state",
        sign=GALERKIN_SIGN,
        R=np.diag(problem.R),
        basis=full,
        time=t,
        coefficients=C,
        u_ff=np.zeros((len(t), n)),
        x_ref=np.zeros((len(t), 2 * n)),
        **_common(problem, result.payload, rate_hz, "hjb-galerkin"),
    )
