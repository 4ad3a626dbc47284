"""What a design promises for the torque the arm will hold: a kinematically consistent motion,
the exact mean of the needed torque over every tick, and the held envelope at every tick.

Oracles: numerical differentiation of the solution's own q polynomial, the inverse dynamics of
the independent plant (pinocchio / closed form, ``D (qdd - fd(q, qdot, 0))``) integrated by a
fine midpoint rule, and the speed-dependent envelope evaluated at every controller tick.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.design.controllers import tick_means
from app.solver.nlp.held_envelope import hold_offsets
from app.solver.nlp.hold_refinement import REFINE_EXCESS
from app.solver.nlp.transcription import StageSettings, Transcription
from app.solver.problem.build import build_problem, validate_job
from app.solver.verify.plants import independent_plant

ROOT = Path(__file__).resolve().parents[2]


def _problem(name: str, elements: int):
    doc = json.loads((ROOT / "examples" / f"{name}.json").read_text())
    doc["discretization"]["elements"] = elements
    return build_problem(validate_job(doc))


def _plant_torque(p, x: np.ndarray, qdd: np.ndarray, payload: float, link_mass_factor: float = 1.0) -> np.ndarray:
    """Inverse dynamics of the independent plant (link masses and inertias x ``link_mass_factor``),
    row by row (N m)."""
    plant = independent_plant(p.robot_document(), link_mass_factor=link_mass_factor)
    n = p.dof
    out = np.empty((len(x), n))
    for k in range(len(x)):
        q, qd = x[k, :n], x[k, n:]
        out[k] = plant.mass_matrix(q, payload) @ (qdd[k] - plant.forward_dynamics(q, qd, np.zeros(n), payload))
    return out


@pytest.fixture(scope="module")
def bound():
    p = _problem("seed-harmonic", 7)  # elements of 1/7 s: their boundaries fall inside ticks
    tr = Transcription(p, "open-loop", hold_seconds=1e-3)
    r = tr.solve(StageSettings.maximize(1e3, initial={"w": tr.initial_guess(0.0)}))
    assert r.success
    return p, tr, r


def test_q_polynomial_derivative_is_the_qdot_polynomial_everywhere(bound) -> None:
    # q' = qdot only at the roots let a maximising solution's q and qdot polynomials disagree
    # between them (by ~1 rad/s on the 3-joint bench arm); with no tau^K term in qdot as well
    # they are one motion.
    p, _, r = bound
    n, h = p.dof, p.grid.h
    t = (np.arange(p.grid.elements)[:, None] + np.linspace(0.02, 0.98, 49)[None, :]).ravel() * h
    d = 1e-6
    dq = (p.grid.interpolate(r.X, t + d)[:, :n] - p.grid.interpolate(r.X, t - d)[:, :n]) / (2 * d)
    qd = p.grid.interpolate(r.X, t)[:, n:]
    assert np.max(np.abs(dq - qd)) <= 1e-6 * np.max(np.abs(qd))


def test_held_feedforward_is_the_tick_mean_of_the_needed_torque(bound) -> None:
    p, _, r = bound
    n = p.dof
    t = np.linspace(0.0, p.reference.duration, 1001)
    means = tick_means(p, r, t)
    boundaries = np.arange(1, p.grid.elements) * p.grid.h
    straddle = [int(np.floor(b * 1000)) for b in boundaries]
    for k in [*straddle, 3, 500, 998]:
        # oracle: the midpoint rule, 400 samples on each side of an element boundary in the tick
        cuts = np.concatenate([[t[k]], boundaries[(boundaries > t[k]) & (boundaries < t[k + 1])], [t[k + 1]]])
        oracle = np.zeros(n)
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            s = a + (np.arange(400) + 0.5) / 400 * (b - a)
            x = p.grid.interpolate(r.X, s)
            qdd = p.grid.interpolate_derivative(r.X, s)[:, n:]
            oracle += np.mean(_plant_torque(p, x, qdd, r.payload), axis=0) * (b - a) / (t[k + 1] - t[k])
        assert means[k] == pytest.approx(oracle, abs=2e-5)
    # the rule it replaced (Simpson's on the tick's ends and middle) is off where a tick holds an
    # element boundary, where the needed torque jumps
    k = straddle[0]
    ends = np.array([t[k], 0.5 * (t[k] + t[k + 1]), t[k + 1]])
    x = p.grid.interpolate(r.X, ends)
    qdd = p.grid.interpolate_derivative(r.X, ends)[:, n:]
    simpson = np.array([1, 4, 1]) @ _plant_torque(p, x, qdd, r.payload) / 6.0
    assert np.max(np.abs(simpson - means[k])) > 1e-3


def test_held_torque_stays_in_the_margined_envelope_at_every_tick() -> None:
    # A maximising stage with the held-torque envelope (one tick, no delay): the torque held from
    # every tick (the needed torque at its middle) must be inside the margined envelope at the
    # speeds the hold starts and ends with, at every tick, not only at the hold points.
    p = _problem("seed-harmonic", 10)
    tr = Transcription(p, "open-loop", hold_seconds=1e-3)
    margin = 0.01
    settings = StageSettings.maximize(1e3, margin, 0.0, initial={"w": tr.initial_guess(0.0)}).holding()
    r = tr.solve(settings)
    assert r.success
    n = p.dof
    s = (np.arange(1000) + 0.5) / 1000.0
    x = p.grid.interpolate(r.X, s)
    qdd = p.grid.interpolate_derivative(r.X, s)[:, n:]
    tau = _plant_torque(p, x, qdd, r.payload)
    worst = np.zeros(n)
    for dt in (-0.5e-3, 0.5e-3):
        speed = x[:, n:] + dt * qdd
        worst = np.maximum(worst, np.max(np.abs(tau + p.slope * speed) / p.stall, axis=0))
    assert np.all(worst <= 1.0 - margin + REFINE_EXCESS + 1e-6)
    assert len(tr.extra_hold_times) > 0  # the refinement had something to add on this mesh


def test_hold_window_is_centred_on_the_tick_and_shifted_by_the_delay() -> None:
    # the torque held from t_k is the needed torque at t_k + T/2; it acts on [t_k, t_k+1]
    # (delay 0) or [t_k+1, t_k+2] (delay 1): the speeds it meets are T/2 before and after the
    # middle, or T/2 and 3T/2 after it
    assert hold_offsets(1e-3, 1000.0) == pytest.approx((-0.5e-3, 0.5e-3))
    assert hold_offsets(2e-3, 1000.0) == pytest.approx((0.5e-3, 1.5e-3))
    assert hold_offsets(0.0, 1000.0) == (0.0, 0.0)


def test_scaled_feedforward_is_the_tick_mean_of_the_scaled_plants_torque_and_keeps_the_feedback(bound) -> None:
    # The robust design's feedforward (links x 0.96, payload x 0.9 here: inside the envelope
    # everywhere, so no tick is pulled in) against the independent plant built with those
    # masses; the feedback stays the model's.
    from app.schemas import HjbTrackingController
    from app.solver.design.controllers import tracking_table

    p, _, r = bound
    n, spec = p.dof, HjbTrackingController()
    scaled = tracking_table(p, r, spec, (0.96, 0.9))
    model = tracking_table(p, r, spec)
    assert np.array_equal(scaled.coefficients, model.coefficients) and np.array_equal(scaled.x_ref, model.x_ref)
    t = np.asarray(scaled.time)
    for k in (3, 250, 500, 998):
        s = t[k] + (np.arange(400) + 0.5) / 400 * (t[k + 1] - t[k])
        x = p.grid.interpolate(r.X, s)
        qdd = p.grid.interpolate_derivative(r.X, s)[:, n:]
        tau = _plant_torque(p, x, qdd, 0.9 * r.payload, link_mass_factor=0.96)
        assert np.asarray(scaled.u_ff)[k] == pytest.approx(np.mean(tau, axis=0), abs=2e-5)
        assert np.max(np.abs(np.asarray(scaled.u_ff)[k] - np.asarray(model.u_ff)[k])) > 0.1  # it did scale
