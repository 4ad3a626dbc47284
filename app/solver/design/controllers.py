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

from dataclasses import replace

import numpy as np

from app.schemas import HjbTrackingController
from app.solver.design.riccati import (
    cap_poles,
    coefficients_from_P,
    feedback_weights,
    frozen_riccati,
    linearised_model,
    solve_riccati,
    terminal_weight,
)
from app.solver.gains.basis import quadratic_basis
from app.solver.gains.table import GainTable, as_stored
from app.solver.nlp.transcription import GALERKIN_SIGN, NlpResult, Transcription
from app.solver.problem.build import Problem
from app.solver.verify.plants import Plant, independent_plant, mass_matrices
from app.solver.verify.sampled import table_gains, table_spectral_radii, transitions

# Every joint's loop (position and velocity) is capped at this fraction of the controller rate
# (rad/s per Hz): 2 pi rate / 20, 314 rad/s at 1 kHz, where the hold costs ~9 degrees of phase.
BANDWIDTH_FRACTION = 2 * np.pi / 20
# The sampled error dynamics must contract: redesign while some sample's spectral radius exceeds
# this (raising the torque weight of the joints in the worst mode), at most MAX_REDESIGNS times.
SPECTRAL_LIMIT = 1.0 - 1e-9
MAX_REDESIGNS = 8
FEEDBACK_ROOM = 0.5  # where pulled in, the held feedforward leaves this share of the torque margin
ISOLATED_TICKS = 3  # the held feedforward is pulled into the envelope only in runs this short
CAP_SAMPLES = 8  # frozen-time samples along the motion at which the coupled poles are capped
REDESIGN_FACTOR = 4.0  # torque weight x4: the joint's gains / 2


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


GAUSS_NODES, GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(3)


def tick_means(problem: Problem, design: NlpResult, t: np.ndarray) -> np.ndarray:
    """The mean of :func:`feedforward` over every tick ``[t_k, t_k+1]`` (N m, (T - 1, n)).

    The inverse dynamics jump at element boundaries (the acceleration of the collocation
    polynomials is discontinuous there), so a tick containing one is split there and each piece
    integrated by 3-point Gauss-Legendre (its points are inside one element, where the needed
    torque is smooth: sixth-order accurate, ~1e-9 N m over a 1 ms tick). Simpson's rule over such a tick
    mixed the two sides (its end point belongs to the next element) and left the held torque off
    by up to a sixth of the jump."""
    bounds = np.arange(1, problem.grid.elements) * problem.grid.h
    starts, ends, owner = [], [], []
    for k in range(len(t) - 1):
        inside = bounds[(bounds > t[k] + 1e-12) & (bounds < t[k + 1] - 1e-12)]
        cuts = np.concatenate([[t[k]], inside, [t[k + 1]]])
        starts.extend(cuts[:-1])
        ends.extend(cuts[1:])
        owner.extend([k] * (len(cuts) - 1))
    a, b = np.array(starts), np.array(ends)
    points = (0.5 * (a + b)[:, None] + 0.5 * (b - a)[:, None] * GAUSS_NODES[None, :]).ravel()
    values = feedforward(problem, design, points).reshape(len(a), len(GAUSS_NODES), -1)
    piece = np.einsum("g,pgn->pn", GAUSS_WEIGHTS / 2.0, values) * (b - a)[:, None]
    out = np.zeros((len(t) - 1, values.shape[2]))
    np.add.at(out, np.array(owner), piece)
    return out / np.diff(t)[:, None]


def held_feedforward(
    u2: np.ndarray,
    envelope_of: tuple[tuple, tuple] | None = None,
    room: np.ndarray | float = 0.0,
    means: np.ndarray | None = None,
) -> np.ndarray:
    """The feedforward a zero-order hold should apply at each tick (N m, (T, n)).

    ``u2``: the inverse dynamics of the designed motion on the table grid and its midpoints
    (2T - 1 rows). Held over ``[t_k, t_k+1]``, the constant torque that moves the arm along the
    motion on average is the mean of the inverse dynamics over that interval (Simpson's rule),
    not its value at ``t_k`` (which lags by half a tick). The last row (no hold after it) is the
    value at ``t_f``. ``means`` ((T - 1, n), :func:`tick_means`) replaces Simpson's rule.

    ``envelope_of`` = ((lo_min, lo_max), (hi_min, hi_max)) (T, n) N m: the envelope over the
    reference speeds of each hold. Where the held torque leaves it only because the speed moves
    during the hold (by at most the envelope's own drift over the hold), and only in runs of at
    most ``ISOLATED_TICKS`` ticks, it is pulled back in, ``room`` (N m) further so that the
    feedback correcting the small impulse lost has room too. Along a long stretch riding the
    envelope (a bang-bang phase) it is left as it is: pulling every tick in makes the arm lag and
    the feedback pushes the torque out anyway, so the violation is reported and the design's
    torque margins must make room."""
    T = (len(u2) + 1) // 2
    u = np.empty((T, u2.shape[1]))
    u[:-1] = (u2[0:-1:2] + 4.0 * u2[1::2] + u2[2::2]) / 6.0 if means is None else means
    u[-1] = u2[-1]
    if envelope_of is not None:
        (lo_min, lo_max), (hi_min, hi_max) = envelope_of
        over = (u > hi_min) & (u <= hi_max)  # out of the envelope by its drift over the hold only
        under = (u < lo_max) & (u >= lo_min)
        u = np.where(_short_runs(over), np.minimum(u, hi_min - room), u)
        u = np.where(_short_runs(under), np.maximum(u, lo_max + room), u)
    return u


def _short_runs(mask: np.ndarray, longest: int = ISOLATED_TICKS) -> np.ndarray:
    """``mask`` (T, n) restricted to runs of at most ``longest`` consecutive True ticks per joint."""
    out = np.zeros_like(mask)
    for j in range(mask.shape[1]):
        k = 0
        while k < len(mask):
            if not mask[k, j]:
                k += 1
                continue
            end = k
            while end < len(mask) and mask[end, j]:
                end += 1
            out[k:end, j] = end - k <= longest
            k = end
    return out


def _sampling(problem: Problem) -> tuple[str, int]:
    """(hold, delay) of the controller as the arm runs it (every controller type has both)."""
    c = problem.spec.controller
    return c.hold, c.delay


def _common(problem: Problem, payload: float, rate_hz: float, controller: str) -> dict:
    t = table_time(problem.reference.duration, rate_hz)
    hold, delay = _sampling(problem)
    q_d = problem.reference.sample(t)[0]
    if problem.reference.kind == "point-to-point":
        q_d = np.tile(problem.reference.x_goal[: problem.dof], (len(t), 1))
    return {
        "q_d": as_stored(q_d),
        "tolerance": float(problem.tolerance),
        "tracking": "final" if problem.reference.kind == "point-to-point" else "path",
        "dof": problem.dof,
        "payload_kg": float(payload),
        "robot": problem.robot_document(),
        "actuators": problem.actuator_documents(),
        "controller": controller,
        "rate_hz": float(rate_hz),
        "hold": hold,
        "delay": delay,
    }


def smallest_inertia(plant: Plant, payload: float, x_ref: np.ndarray, stride: int = 10) -> np.ndarray:
    """Per joint, the smallest effective inertia ``1 / (D^-1)_jj`` (kg m^2) along the motion: the
    inertia a joint's loop sees with the other joints free (smaller than ``D_jj`` when coupled)."""
    D_inv = np.linalg.inv(mass_matrices(plant, x_ref[::stride, : plant.dof], payload))
    return np.min(1.0 / np.diagonal(D_inv, axis1=1, axis2=2), axis=0)


def tracking_table(
    problem: Problem,
    design: NlpResult,
    spec: HjbTrackingController,
    feedforward_scale: tuple[float, float] = (1.0, 1.0),
) -> GainTable:
    """The default controller: Riccati feedback on the designed motion, redesigned (torque weights
    raised joint by joint) until the sampled error dynamics contract at every sample.

    ``feedforward_scale`` = (link mass factor, payload factor): the feedforward is the inverse
    dynamics of the model with its link masses and inertias and the design payload scaled so
    (the robust design's; 1, 1 = the model itself). The feedback is designed on the model."""
    n = problem.dof
    grid = problem.grid
    hold, delay = _sampling(problem)
    t = table_time(problem.reference.duration, spec.rate_hz)
    x_ref = grid.interpolate(design.X, t)
    # grid and midpoints for the RK4 Riccati sweep and the held feedforward
    t2 = np.linspace(t[0], t[-1], 2 * len(t) - 1)
    x2 = grid.interpolate(design.X, t2)
    u2 = feedforward(problem, design, t2)
    sp = np.stack([x2[0::2, n:], np.vstack([x2[1::2, n:], x2[-1:, n:]]), np.vstack([x2[2::2, n:], x2[-1:, n:]])])
    lo, hi = -problem.stall - problem.slope * sp, problem.stall - problem.slope * sp
    env = ((lo.min(axis=0), lo.max(axis=0)), (hi.min(axis=0), hi.max(axis=0)))
    room = FEEDBACK_ROOM * spec.torque_margin * problem.stall
    u_model = held_feedforward(u2, env, room, tick_means(problem, design, t))  # the feedback's linearisation
    u_ff = u_model
    if feedforward_scale != (1.0, 1.0):
        u_ff = _scaled_feedforward(problem, design, feedforward_scale, t, t2, env, room)
    plant = independent_plant(problem.robot_document())
    inertia = smallest_inertia(plant, design.payload, x_ref)
    Q, R = feedback_weights(spec.feedback, problem.tolerance, problem.stall, inertia, BANDWIDTH_FRACTION * spec.rate_hz)
    A, B = linearised_model(problem.arm, design.payload, x_ref, u_model)
    omega = BANDWIDTH_FRACTION * spec.rate_hz
    R = cap_poles(A[:: max(1, len(t) // CAP_SAMPLES)], B[:: max(1, len(t) // CAP_SAMPLES)], Q, R, omega)
    design_kind = "riccati-sweep"
    for _ in range(MAX_REDESIGNS + 1):
        if design_kind == "riccati-sweep":
            S_f = spec.feedback.terminal * terminal_weight(problem.arm, design.payload, x2[-1], u2[-1], Q, R)
            P = solve_riccati(problem.arm, design.payload, x2, u2, t, Q, R, S_f)
        else:
            P = frozen_riccati(A, B, Q, R)
        table = _error_table(problem, design, spec, t, R, P, x_ref, u_ff)
        table.feedback_design = design_kind
        F = transitions(A, B, table_gains(table, x_ref), spec.rate_hz, hold, delay)
        radii = np.max(np.abs(np.linalg.eigvals(F)), axis=1)
        table.max_spectral_radius = float(np.max(radii))
        if table.max_spectral_radius <= SPECTRAL_LIMIT:
            break
        if design_kind == "riccati-sweep":
            # the finite-horizon sweep's frozen loops need not contract sample by sample: use the
            # stationary (algebraic) Riccati solution along the motion, stable at every sample
            design_kind = "frozen-care"
            continue
        joints = worst_mode_joints(F[int(np.argmax(radii))], n)  # the hold destabilises: slow that mode
        R[joints, joints] *= REDESIGN_FACTOR
    return table


def _scaled_feedforward(
    problem: Problem,
    design: NlpResult,
    scale: tuple[float, float],
    t: np.ndarray,
    t2: np.ndarray,
    envelope_of: tuple[tuple, tuple],
    room: np.ndarray | float,
) -> np.ndarray:
    """The held feedforward (N m, (T, n)) of the model with link masses x ``scale[0]`` and the
    design payload x ``scale[1]`` along the designed motion (see :func:`tracking_table`)."""
    scaled = replace(problem, arm=problem.arm.scaled(scale[0]))
    loaded = replace(design, payload=design.payload * scale[1])
    return held_feedforward(feedforward(scaled, loaded, t2), envelope_of, room, tick_means(scaled, loaded, t))


def _error_table(
    problem: Problem,
    design: NlpResult,
    spec: HjbTrackingController,
    t: np.ndarray,
    R: np.ndarray,
    P: np.ndarray,
    x_ref: np.ndarray,
    u_ff: np.ndarray,
) -> GainTable:
    basis, C = coefficients_from_P(P)
    assert len(basis) == len(quadratic_basis(2 * problem.dof))
    return GainTable(
        coordinates="error",
        sign=-1.0,
        R=as_stored(R),
        basis=basis,
        time=t,
        coefficients=as_stored(C),
        u_ff=as_stored(u_ff),
        x_ref=as_stored(x_ref),
        **_common(problem, design.payload, spec.rate_hz, "hjb-tracking"),
    )


def worst_mode_joints(F: np.ndarray, n: int, share: float = 0.5) -> np.ndarray:
    """Joints carrying the mode of largest modulus of the transition ``F``: those whose
    position + velocity share of its eigenvector is at least ``share`` x the largest."""
    w, V = np.linalg.eig(F)
    v = np.abs(V[: 2 * n, int(np.argmax(np.abs(w)))])
    weight = v[:n] + v[n : 2 * n]
    return np.flatnonzero(weight >= share * weight.max())


def open_loop_table(problem: Problem, design: NlpResult, rate_hz: float) -> GainTable:
    n = problem.dof
    t = table_time(problem.reference.duration, rate_hz)
    basis = quadratic_basis(2 * n)
    table = GainTable(
        coordinates="state",
        sign=1.0,
        R=as_stored(np.diag(problem.R)),
        basis=basis,
        time=t,
        coefficients=np.zeros((len(t), len(basis))),
        u_ff=as_stored(feedforward(problem, design, t)),
        x_ref=as_stored(problem.grid.interpolate(design.X, t)),
        **_common(problem, design.payload, rate_hz, "open-loop"),
    )
    hold, delay = _sampling(problem)
    plant = independent_plant(problem.robot_document(), actuators=problem.actuator_documents())
    radii = table_spectral_radii(table, plant, design.payload, hold=hold, delay=delay)
    table.max_spectral_radius = float(np.max(radii))
    return table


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
        R=as_stored(np.diag(problem.R)),
        basis=full,
        time=t,
        coefficients=as_stored(C),
        u_ff=np.zeros((len(t), n)),
        x_ref=np.zeros((len(t), 2 * n)),
        **_common(problem, result.payload, rate_hz, "hjb-galerkin"),
    )
