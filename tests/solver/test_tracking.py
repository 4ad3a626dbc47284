"""The margin policy of the hjb-tracking design loop (:mod:`app.solver.design.tracking`)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from app.solver.design.tracking import TrackingDesign, next_margins
from app.solver.nlp.stage import StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.pipeline import hold_seconds
from app.solver.problem.build import build_problem, validate_job
from app.solver.run import Run

ROOT = Path(__file__).resolve().parents[2]


def test_margins_grow_only_on_the_joints_that_overshot() -> None:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    p = build_problem(validate_job(doc))
    tm, em = np.array([0.01, 0.01]), np.array([0.005, 0.005])
    checks = {
        "tracking_error_per_joint": [0.5 * p.tolerance, 1.2 * p.tolerance],  # joint 2 20 % outside
        "torque_violation_per_joint": [0.2 * p.stall[0], 0.0],  # joint 1 20 % of its stall torque outside
    }
    tm2, em2, beta2 = next_margins(p, tm, em, 0.001, checks)
    # the overshooting joint gets its measured growth, the other keeps its margin
    assert tm2[0] == pytest.approx(0.01 + 1.5 * 0.2) and tm2[1] == pytest.approx(0.01)
    assert em2[0] == pytest.approx(0.005) and em2[1] == pytest.approx(0.005 + 1.5 * 0.2)
    assert beta2 == pytest.approx(0.002)
    # without figures, or figures without an overshoot (e.g. a simulation stopped early): doubled
    for f in (None, {"tracking_error_per_joint": [0.0, 0.0], "torque_violation_per_joint": [0.0, 0.0]}):
        tm3, em3, _ = next_margins(p, tm, em, 0.001, f)
        assert np.allclose(tm3, 0.02) and np.allclose(em3, 0.01)


def test_margins_and_backoff_are_capped() -> None:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    p = build_problem(validate_job(doc))
    # doubling 0.3 / 0.6 / 0.3 would give 0.6 / 1.2 / 0.6: capped at 0.45, 0.85, 0.45
    tm, em, beta = next_margins(p, np.array([0.3, 0.1]), np.array([0.6, 0.2]), 0.3, None)
    assert tm == pytest.approx([0.45, 0.2]) and em == pytest.approx([0.85, 0.4]) and beta == pytest.approx(0.45)
    # a measured overshoot of 10 stall torques on joint 1 is capped too; joint 2 keeps its margin
    checks = {"tracking_error_per_joint": [0.0, 0.0], "torque_violation_per_joint": [10.0 * p.stall[0], 0.0]}
    tm, em, _ = next_margins(p, np.array([0.01, 0.02]), np.array([0.1, 0.1]), 0.001, checks)
    assert tm == pytest.approx([0.45, 0.02]) and em == pytest.approx([0.1, 0.1])


def test_intermediate_attempts_double_only_the_joints_that_left() -> None:
    """A wrist that left the band by a hair (inside the envelope) doubles its own tolerance
    margin; the joints that carry the payload keep their torque margins (the panda's attempt 2)."""
    from app.solver.design.tracking import doubled_margins

    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    p = build_problem(validate_job(doc))
    tm, em = np.array([0.02, 0.02]), np.array([0.01, 0.01])
    checks = {
        "tracking_error_per_joint": [0.5 * p.tolerance, 1.002 * p.tolerance],  # joint 2 0.2 % outside
        "torque_violation_per_joint": [0.0, 0.0],
    }
    tm2, em2, beta2 = doubled_margins(p, tm, em, 0.002, checks)
    assert np.allclose(tm2, [0.02, 0.02]) and em2 == pytest.approx([0.01, 0.02]) and beta2 == pytest.approx(0.004)
    # a large measured overshoot grows by the measurement, beyond doubling
    checks["tracking_error_per_joint"] = [0.5 * p.tolerance, 1.2 * p.tolerance]
    assert doubled_margins(p, tm, em, 0.002, checks)[1] == pytest.approx([0.01, 0.01 + 1.5 * 0.2])
    # a torque overshoot on joint 1 (it couples through the dynamics): every margin doubled
    checks = {
        "tracking_error_per_joint": [0.0, 1.1 * p.tolerance],
        "torque_violation_per_joint": [1e-4 * p.stall[0], 0.0],
    }
    tm3, em3, _ = doubled_margins(p, tm, em, 0.002, checks)
    assert np.allclose(tm3, 0.04) and np.allclose(em3, 0.02)
    # no per-joint figures, or none outside: every margin doubled, as before
    for f in (None, {"tracking_error_per_joint": [0.0, 0.0], "torque_violation_per_joint": [0.0, 0.0]}):
        tm4, em4, _ = doubled_margins(p, tm, em, 0.002, f)
        assert np.allclose(tm4, 0.04) and np.allclose(em4, 0.02)


def _bound_at_20_elements(example: str) -> tuple:
    """An example at N = 20: its spec, problem, a fresh run, its transcription and the bound."""
    doc = json.loads((ROOT / "examples" / example).read_text())
    doc["discretization"]["elements"] = 20
    spec = validate_job(doc)
    p = build_problem(spec)
    run = Run(p.spec, None, started=time.perf_counter())
    tr = Transcription(p, "open-loop", spec.time_limit, hold_seconds=hold_seconds(spec.controller))
    return spec, p, run, tr, tr.solve(StageSettings.maximize(spec.payload.max_mass), "bound")


class _BandOnlyFirst(TrackingDesign):
    """The design loop with its first verification reported as a band-only overshoot of joint 2
    (what a 7-DOF wrist does by 0.04 mrad); later attempts are verified for real."""

    def verify(self, table, stage, fraction):  # type: ignore[no-untyped-def]
        checks = super().verify(table, stage, fraction)
        if stage == "verify #1":
            tol = self.problem.tolerance
            checks = {**checks, "passed": False, "tracking_error_per_joint": [0.9 * tol, 1.001 * tol],
                      "torque_violation_per_joint": [0.0, 0.0]}  # fmt: skip
        return checks


def test_a_band_only_overshoot_reuses_the_margin_payload_and_the_design_stays_in_the_tighter_band() -> None:
    spec, p, run, tr, bound = _bound_at_20_elements("seed-harmonic.json")
    loop = _BandOnlyFirst(p, run, tr, bound, fixed=False)
    final = loop.run_attempts()
    assert final is not None and final.passed
    names = [s.stage for s in run.stages]
    assert names == ["margin #1", "design #1", "design #2 (margin #1 payload)"]  # no second margin stage
    first, second = loop.records
    assert second["tolerance_margins"][0] == first["tolerance_margins"][0]  # joint 1 stayed inside: kept
    assert second["tolerance_margins"][1] >= 2 * first["tolerance_margins"][1]  # joint 2 doubled
    assert second["torque_margins"] == first["torque_margins"]
    assert second["design_payload_kg"] == pytest.approx(first["margin_payload_kg"] * (1 - 0.004), rel=1e-9)
    # the shipped motion keeps joint 2 inside the tighter band at every node (checked on the
    # reference itself, not through the NLP's constraint values)
    eps = p.tolerance * (1 - np.asarray(second["tolerance_margins"]))
    q_ref = p.reference.sample(tr.times)[0]
    assert np.all(np.abs(final.design.X[:, :2] - q_ref) <= eps[None, :] + 1e-7)


def test_the_margin_stage_tolerance_moves_its_payload_far_less_than_the_payload_backoff() -> None:
    """The margin stage converges to ``MARGIN_TOL`` (its payload only sets the design payload,
    backed off by ``payload_backoff``): the same stage converged to ``nlp.TOL`` is the oracle."""
    from app.solver.design.tracking import MARGIN_TOL
    from app.solver.nlp.stage import TOL

    spec, p, run, tr, bound = _bound_at_20_elements("seed-polynomial.json")
    loop = TrackingDesign(p, run, tr, bound, fixed=False)
    loose = loop._maximize_within_margins("margin #1", 0.0, 1.0)
    settings = loop.staged(StageSettings.maximize(bound.payload, loop.torque_margins, loop.tolerance_margins, bound))
    settings.refine = False
    tight = tr.solve(settings, "margin, tight")
    assert MARGIN_TOL > TOL and settings.tol is None
    assert loose.success and tight.success
    assert loose.iterations < tight.iterations
    assert abs(loose.payload - tight.payload) <= 0.1 * spec.controller.payload_backoff * tight.payload
    assert loose.payload < bound.payload and tight.payload < bound.payload
