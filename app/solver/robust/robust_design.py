"""The robust capacity of a job with ``uncertainty``: the robust bound and the robust design.

1. **Robust bound** (:func:`robust_bound_kg`): the open-loop bound re-solved on every corner plant
   of the set (:func:`robust.plant_corners`: link masses, planar centres of mass, initial angle),
   each warm-started from the nominal bound, then ``min / (1 + p)`` (:func:`robust.robust_bound`).
2. **Robust design** (:class:`RobustDesign`): the nominal design loop of :mod:`tracking` on a
   multi-scenario NLP: one motion whose inverse dynamics, for every vertex of the mass box
   (link masses x ``1 -/+ f``, payload x ``1 -/+ p``; :func:`robust.mass_corners`), stay inside the
   envelope, also over a held tick (``held_envelope``: ``env_set``). The feedback then has the
   torque it needs to correct any plant of the box. The tolerance margin grows by
   ``initial_angle / tolerance`` (the error starts there). An attempt passes only if its table
   verifies, as deployed, on the nominal plant and on every scenario (corners and random samples,
   centres of mass, friction and initial offsets included), the real payload at the scenario's
   factor x the rating; otherwise the next attempt grows each joint's margins by the worst
   overshoot over all of them (:func:`tracking.next_margins`, measured growth at every attempt).

Why a multi-scenario NLP and not margins alone: a per-joint torque margin sized from the
worst-case torque change (``torque_sensitivity``, reported) is charged everywhere along the path,
while the corners' extra torque is large only where the torque is; measured on the seed harmonic
path the margins gave 0.87 x the robust bound, the corner constraints ~0.9+. The mass box is
exact at its vertices because the inverse dynamics are linear in masses, inertias and payload;
centre-of-mass shifts (not linear) and friction are left to the margins and the verification.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from app.schemas.controller import FeedbackWeights
from app.solver.design.controllers import tracking_table
from app.solver.design.tracking import (
    GROWTH_SAFETY,
    MAX_TOLERANCE_MARGIN,
    MAX_TORQUE_MARGIN,
    TrackingDesign,
)
from app.solver.gains.table import GainTable
from app.solver.nlp.stage import MarginProfile, NlpResult, StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.parallel import forked_map
from app.solver.problem.build import Problem
from app.solver.robust.robust import (
    Scenario,
    Uncertainty,
    mass_corners,
    perturbed_problem,
    plant_corners,
    plant_inverse_dynamics,
    robust_bound,
    scenarios,
    torque_sensitivity,
    verify_scenarios,
    violation_series,
    worst_case,
)
from app.solver.run import Run

ROBUST_PROGRESS_START, ROBUST_PROGRESS_SHARE = 0.80, 0.12
# measured excess x this = time-local margin growth, at the first, second and later growths: a
# first growth close to the excess keeps the payload (seed polynomial path, robust / bound 0.895 at
# 1.25, 0.906 at 1.1), an excess left after it grows faster (point-to-point at 1.1 throughout, and
# the polynomial path at 1.0 throughout, did not verify in 4 attempts)
PROFILE_GROWTHS = (1.1, 1.25, 1.5)
# The feedforward of the robust design is the model's inverse dynamics with link masses and payload
# scaled half-way to the heaviest vertex of the mass box (1 + w f, 1 + w p). Heavy plants ride the
# envelope and must get their torque from the feedforward: with the model's own (w = 0) they lag
# and the feedback wins the torque back from the lag, which on a gravity-loaded joint asks more
# torque still (seed polynomial path, heavy corner 0.2-0.7 N m over the envelope along the whole
# motion); with the heaviest vertex's (w = 1) the light plants get more torque than they need and
# the correction of an initial offset lands on a feedforward already at the envelope. Measured,
# robust / bound on the seed polynomial path, first growth 1.25, the profile dilated by two
# elements / half an element / one bin: w = 0 0.852 / 0.873 / -, 0.25 0.874 / - / -,
# 0.5 0.871 / 0.887 / 0.895, 0.65 - / - / 0.885, 1 0.795 / 0.845 / -; harmonic and
# point-to-point gained 0.003-0.007 (w = 0.5, one bin).
FEEDFORWARD_VERTEX_WEIGHT = 0.5
WARM_PROFILE_STEP = 0.005  # of the stall torque; see RobustDesign._small_change
# Starting margins of the robust design when the job leaves them unset: the corner constraints
# already hold the torque the feedback needs, and the time-local profile grows where a run left the
# envelope; larger uniform starts (the nominal defaults) slowed that growth down on point-to-point.
# The feedback weights too: a velocity weight 0.2 (nominal default 0.01) damps the correction of an
# initial offset, whose velocity error the under-damped law (damping ratio ~0.8) otherwise wins back
# later with torque the heavy corners do not have (seed polynomial path: 0.79 -> 0.85 of the robust
# bound, point-to-point 0.93 -> 0.96, harmonic unchanged; velocity weights 0.1-1 measured, 0.2 best).
ROBUST_START: dict[str, object] = {
    "torque_margin": 0.001,
    "tolerance_margin": 0.005,
    "payload_backoff": 0.001,
    "feedback": FeedbackWeights(velocity=0.2),
}


def robust_bound_kg(
    problem: Problem, run: Run, u: Uncertainty, bound: NlpResult, max_mass: float, hold_seconds: float
) -> tuple[float | None, list[dict[str, Any]]]:
    """``min`` over the corner plants of their open-loop bound, ``/ (1 + p)`` (kg), and one
    record per corner (``case``, ``open_loop_dlcc_kg``, ``status``). The corners are solved side
    by side in forked processes (:func:`parallel.forked_map`), each warm-started from the nominal
    bound; their progress is reported as a whole."""
    planar = problem.robot_document().get("type") != "urdf"
    cases = plant_corners(u, problem.dof, planar)
    settings = StageSettings.maximize(max_mass, warm=bound)

    def corner_bound(s: Scenario) -> CornerBound:
        tr = Transcription(perturbed_problem(problem, s), "open-loop", run.spec.time_limit, hold_seconds=hold_seconds)
        r = tr.solve(settings, f"robust bound ({s.name})")
        return CornerBound(r.status, r.success, r.iterations, r.seconds, r.payload)

    run.report("robust bound", ROBUST_PROGRESS_START, 0, f"robust bound: {len(cases)} corner plants")
    records, values = [], []
    for s, r in zip(cases, forked_map(corner_bound, cases), strict=True):
        run.record("open-loop", f"robust bound ({s.name})", r)
        values.append(r.payload if r.success else None)
        records.append({"case": s.name, "open_loop_dlcc_kg": r.payload if r.success else None, "status": r.status})
    return robust_bound(values, u.payload), records


@dataclass(frozen=True)
class CornerBound:
    """What a forked corner-bound solve sends back (the fields of a stage record)."""

    status: str
    success: bool
    iterations: int
    seconds: float
    payload: float


class RobustDesign(TrackingDesign):
    """The design loop for the set: the multi-scenario NLP (mass-box vertices inside the
    envelope), time-local torque margins grown where a run left the envelope, every scenario
    verified as deployed. ``sensitivity`` (N m per joint) is reported, not used by the design."""

    progress_start, progress_share = ROBUST_PROGRESS_START, ROBUST_PROGRESS_SHARE
    grow_by_measurement = True
    reuses_margin_stage = False  # a grown time-local torque margin profile changes what the stage allows
    warm_restarts = True

    def __init__(
        self,
        problem: Problem,
        run: Run,
        bound: NlpResult,
        fixed: bool,
        u: Uncertainty,
        hold_seconds: float,
        hold_times: np.ndarray | None = None,
    ) -> None:
        """``hold_times`` (s): refinement hold points found by the nominal design on the same
        motion; starting from them spares most refinement re-solves of the larger NLP."""
        corners = mass_corners(u)
        multi = Transcription(problem, "open-loop", run.spec.time_limit, hold_seconds=hold_seconds, corners=corners,
                              extra_hold_times=hold_times)  # fmt: skip
        super().__init__(problem, run, multi, bound, fixed)
        self._start_margins()
        self.uncertainty = u
        self.cases = scenarios(u, problem.dof)
        n = problem.dof
        x = bound.X[:-1]
        a = problem.grid.interpolate_derivative(bound.X, problem.grid.node_times[:-1])[:, n:]
        model = plant_inverse_dynamics(problem.robot_document(), problem.actuator_documents())
        self.sensitivity = torque_sensitivity(model, x, a, bound.payload, u, n)
        self.tolerance_margins = np.minimum(
            MAX_TOLERANCE_MARGIN, self.tolerance_margins + u.initial_angle / problem.tolerance
        )
        self.profile = MarginProfile()
        self.growths = 0  # torque profile growths so far
        self.profile_step = 0.0  # largest growth of the profile at the last growth (of the stall torque)

    def _start_margins(self) -> None:
        """Margins and feedback weights the job left unset start from ``ROBUST_START`` (the
        margins are also the feedforward's room in :func:`tracking_table`, which reads the
        controller's ``torque_margin``); those it set are kept."""
        unset = {k: v for k, v in ROBUST_START.items() if k not in self.controller.model_fields_set}
        self.controller = self.controller.model_copy(update=unset)
        n = self.problem.dof
        self.torque_margins = np.full(n, self.controller.torque_margin)
        self.tolerance_margins = np.full(n, self.controller.tolerance_margin)
        self.payload_backoff = self.controller.payload_backoff

    def staged(self, settings: StageSettings) -> StageSettings:
        """Every design stage keeps the corner plants inside the envelope too, with the
        time-local torque margins grown so far."""
        settings = super().staged(settings)
        settings.robust_set = True
        settings.margin_profile = self.profile
        return settings

    def controller_table(self, design: NlpResult) -> GainTable:
        """The gain table with the feedforward of the plant half-way to the heaviest vertex of the
        mass box (``FEEDFORWARD_VERTEX_WEIGHT``); feedback designed on the model."""
        w, u = FEEDFORWARD_VERTEX_WEIGHT, self.uncertainty
        return tracking_table(self.problem, design, self.controller, (1.0 + w * u.link_mass, 1.0 + w * u.payload))

    def grow_margins(self, checks: dict[str, Any] | None) -> None:
        """Where a run left the envelope, grow the torque margin there: ``PROFILE_GROWTHS`` x the
        worst excess over the runs (fraction of the stall torque), one profile bin either side;
        a joint that left the band grows its tolerance margin by ``GROWTH_SAFETY`` x its
        overshoot. Nothing is doubled blindly."""
        if checks is None:
            return super().grow_margins(None)
        profile = checks.get("violation_profile")
        tracking = np.asarray(checks.get("tracking_error_per_joint") or np.zeros(self.problem.dof), dtype=float)
        over = np.maximum(0.0, tracking - self.problem.tolerance)
        self.tolerance_margins = np.minimum(
            MAX_TOLERANCE_MARGIN, self.tolerance_margins + GROWTH_SAFETY * over / self.problem.tolerance
        )
        if profile is None or not np.any(profile > 0):
            return None
        growth = PROFILE_GROWTHS[min(self.growths, len(PROFILE_GROWTHS) - 1)]
        self.growths += 1
        before = self.profile
        self.profile = grown_profile(before, profile, self.problem, growth)
        base = before.at(self.profile.times) if len(before.times) else 0.0
        self.profile_step = float(np.max(self.profile.values - base))
        return None

    def _small_change(self) -> bool:
        """Warm-start mode also needs a small torque-profile growth (at most ``WARM_PROFILE_STEP``
        of the stall torque). Measured margin stages, warm against cold: seed harmonic path, first
        growth 2.8 % of stall, 71 iterations / 15.4 s against 38 / 3.5 s; point-to-point, second
        growth 0.34 %, 20 / 1.6 s against 37 / 3.3 s."""
        return super()._small_change() and self.profile_step <= WARM_PROFILE_STEP

    def verify(self, table: GainTable, stage: str, fraction: float) -> dict[str, Any]:
        """Nominal plant and every scenario, as deployed; the worst of them decides."""
        nominal = self.run.verify(self.problem, table, stage, fraction)
        nominal_profile = violation_series(self.run.last_simulation, self.problem)
        cases = self.run.timed_verification(
            lambda: verify_scenarios(table.to_document(), self.problem, self.cases,
                                     self.run.spec.verification.torque_tolerance)  # fmt: skip
        )
        out = worst_case(nominal, cases)
        out["violation_profile"] = np.max([nominal_profile, *(c.pop("violation_series") for c in cases)], axis=0)
        return out


def grown_profile(profile: MarginProfile, excess: np.ndarray, problem: Problem, growth: float) -> MarginProfile:
    """``profile`` plus ``growth`` x the binned excess (N m, (bins, n)) / stall, dilated by one bin
    on each side (the excess moves a little with the design), on the bins' centres.

    The runs are closed-loop, so the excess already holds the feedback's transient: dilating it
    by two elements on each side (as first built) charged margin where no run left the envelope
    (seed polynomial path, robust / bound 0.852 -> 0.873 with half an element; 0.871 -> 0.895
    with one bin and the half-way feedforward)."""
    bins = excess.shape[0]
    duration = problem.reference.duration
    centres = (np.arange(bins) + 0.5) * duration / bins
    grown = np.zeros_like(excess)
    for shift in (-1, 0, 1):
        grown = np.maximum(grown, np.roll(excess, shift, axis=0) * _inside(bins, shift)[:, None])
    extra = growth * grown / problem.stall[None, :]
    base = profile.at(centres) if len(profile.times) else np.zeros_like(extra)
    return MarginProfile(centres, np.minimum(MAX_TORQUE_MARGIN, base + extra))


def _inside(bins: int, shift: int) -> np.ndarray:
    """1 where ``np.roll(..., shift)`` did not wrap around, else 0."""
    keep = np.ones(bins)
    if shift > 0:
        keep[:shift] = 0.0
    elif shift < 0:
        keep[shift:] = 0.0
    return keep
