"""The ``hjb-tracking`` design loop and its margin policy.

For attempt k = 1, 2, ... (at most ``max_attempts``):

1. ``margin #k``: re-solve the open-loop bound with per-joint torque and tolerance margins
   (fractions of the stall torque and of the tolerance); a maximising payload m_margin;
2. back the payload off: ``m_design = m_margin (1 - payload_backoff)`` (fixed payloads: the
   job's mass, no margin stage);
3. ``design #k``: the minimum-effort motion at ``m_design`` inside the margined envelope;
4. ``riccati #k``: the error-coordinate HJB coefficients along it (:func:`tracking_table`);
5. ``verify #k``: simulate the exported gain table; the first attempt that verifies is the result.

Between attempts the margins grow (:func:`next_margins`): doubled on the joints that left the
band (tolerance margin) or the envelope (torque margin), all doubled when the verification gave
no per-joint figures, and before the last attempt grown joint by joint by what the last
verification measured. Margins that
leave no feasible motion have their growth halved (twice at most) towards the last solvable ones.
An attempt after a band-only overshoot (torque margins unchanged, tolerance margins grown) skips
its margin stage: its design is solved at the last margin payload, from the last design
(:meth:`TrackingDesign._reused_margin_design`). The margin stage's hold points are not refined
(its solution only fixes the design payload); the design stage's are.
See the README, "How the capacity is computed", items 2-3, for the method.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from app.schemas import HjbTrackingController
from app.solver.design.controllers import tracking_table
from app.solver.gains.table import GainTable
from app.solver.nlp.stage import NlpResult, StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.problem.build import Problem
from app.solver.problem.motion_limits import QUANTITIES
from app.solver.run import Run
from app.solver.verify.motion_figures import LIMIT_RTOL

MAX_TORQUE_MARGIN = 0.45  # of the stall torque
MAX_TOLERANCE_MARGIN = 0.85  # of the tolerance
MAX_PAYLOAD_BACKOFF = 0.45
WARM_DESIGN_MOVE = 1e-3  # relative margin-payload change below which a design restarts from the last
# IPOPT tolerance of the margin stage: it only picks the design payload, which the design stage
# then holds to nlp.TOL. Measured against 1e-8 (payload change as a fraction of the default
# payload_backoff 2e-3, IPOPT iterations): polynomial N = 20 -0.049 (34 -> 23), N = 40 -0.009
# (35 -> 26); harmonic -0.003 (41 -> 33), -0.001 (29 -> 21); point-to-point -0.000. 1e-5 lost up to
# 0.12 of the back-off (polynomial, N = 20)
MARGIN_TOL = 1e-6
# IPOPT iterations a margin or design stage may take (refinements included) before the attempt
# ends with the cap as its reason and the next one starts: converging stages of the examples take
# 20-120 (seed, UR5, panda), the UR5 gripper box's design #1 260-350 (its barrier parameter drops
# to 1e-11 while the motion is still infeasible and recovers after ~250 iterations); a design that
# cannot be feasible is stopped long before by the feasibility probe (DESIGN_PROBE_ITERATIONS)
STAGE_MAX_ITERATIONS = 500
# IPOPT iterations after which a solve of a design stage that is still running has its payload
# tested on the same NLP, beside it (feasibility.probed_solve): a design whose refined hold points
# leave its payload out of reach ends ~75 iterations into that solve instead of crawling on (z1:
# 788 iterations to IPOPT's own verdict)
DESIGN_PROBE_ITERATIONS = 40
GROWTH_SAFETY = 1.5  # measured overshoot x this = margin growth (last attempt)
# fraction of each motion limit (acceleration, jerk, torque rate) the designs keep free for the
# feedback and the held torque; grown by what a verification measured over a limit
DESIGN_MOTION_MARGIN = 0.05
MAX_MOTION_MARGIN = 0.5
TRACKING_PROGRESS_START, TRACKING_PROGRESS_SHARE = 0.35, 0.45  # of the pipeline's progress, all attempts


@dataclass
class DesignAttempt:
    """An attempt that produced a controller: the design solve, its exported gain table, the
    table's verification figures (``checks``) and the solve time up to verification (s)."""

    design: NlpResult
    table: GainTable
    checks: dict[str, Any]
    solve_seconds: float

    @property
    def passed(self) -> bool:
        return bool(self.checks["passed"])


def _overshoots(problem: Problem, checks: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray] | None:
    """A verification's per-joint overshoots: the torque outside the envelope (N m) and the
    tracking error outside the band (rad; 0 where inside). ``None`` when the verification gave
    no per-joint figures (no ``checks``, or none per joint)."""
    if not checks or checks.get("torque_violation_per_joint") is None:
        return None
    violation = np.asarray(checks["torque_violation_per_joint"], dtype=float)
    tracking = np.asarray(checks["tracking_error_per_joint"], dtype=float)
    return violation, np.maximum(0.0, tracking - problem.tolerance)


def motion_overshoots(checks: dict[str, Any] | None) -> dict[str, float]:
    """The worst ratio (worst / limit) above 1 of each motion-limit quantity in a verification's
    utilisation rows, by ``motion_limits`` key (``torque_rate``); empty when none is over."""
    out: dict[str, float] = {}
    for row in (checks or {}).get("utilisation") or []:
        key = str(row["quantity"]).replace(" ", "_")
        if key in QUANTITIES and row["ratio"] is not None and row["ratio"] > 1.0 + LIMIT_RTOL:
            out[key] = max(out.get(key, 0.0), float(row["ratio"]))
    return out


def next_margins(
    problem: Problem,
    torque_margins: np.ndarray,
    tolerance_margins: np.ndarray,
    payload_backoff: float,
    checks: dict[str, Any] | None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-joint margins (and the payload back-off) for the next design attempt.

    Without figures: all doubled (cheap in payload; a slightly larger margin often removes a
    small overshoot, which does not scale with the margin). With the last verification's
    figures (used for the last attempt): grown joint by joint by what was measured, a torque
    overshoot of v N m on joint j gives joint j the torque margin ``m_j + 1.5 v / tau_s,j``, a
    tracking overshoot likewise its tolerance margin, and joints that stayed inside keep theirs:
    one light wrist that overshoots does not shrink the band of the joints that carry the
    payload, and a margin that would make the problem infeasible is not forced on every joint.
    Capped at 0.45 (torque), 0.85 (tolerance) and 0.45 (back-off).
    """
    backoff = min(MAX_PAYLOAD_BACKOFF, 2 * payload_backoff)
    measured = _overshoots(problem, checks)
    if measured is not None:
        violation, over = measured
        if np.any(violation > 0) or np.any(over > 0):
            torque = np.where(violation > 0, torque_margins + GROWTH_SAFETY * violation / problem.stall, torque_margins)
            tolerance = np.where(
                over > 0, tolerance_margins + GROWTH_SAFETY * over / problem.tolerance, tolerance_margins
            )
            return np.minimum(MAX_TORQUE_MARGIN, torque), np.minimum(MAX_TOLERANCE_MARGIN, tolerance), backoff
    return (
        np.minimum(MAX_TORQUE_MARGIN, 2 * torque_margins),
        np.minimum(MAX_TOLERANCE_MARGIN, 2 * tolerance_margins),
        backoff,
    )


def doubled_margins(
    problem: Problem,
    torque_margins: np.ndarray,
    tolerance_margins: np.ndarray,
    payload_backoff: float,
    checks: dict[str, Any] | None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Margins of an intermediate attempt. When the run stayed inside the envelope and only left
    the band: the tolerance margins of the joints that left doubled (at least grown by what was
    measured, see :func:`next_margins`), every other margin kept. A 7-DOF arm whose wrist left
    the band by 0.04 mrad keeps the torque margins of the joints that carry the payload (doubling
    all of them cost the panda 9 % of its capacity). A torque excess (it couples through the
    dynamics), no per-joint figures, or none showing an overshoot (a run stopped early, a
    spectral radius >= 1): all doubled."""
    doubled = next_margins(problem, torque_margins, tolerance_margins, payload_backoff, None)
    measured = _overshoots(problem, checks)
    if measured is None:
        return doubled
    violation, over = measured
    if np.any(violation > 0) or not np.any(over > 0):
        return doubled  # torque excess couples through the dynamics: every joint's margins grow
    measured = next_margins(problem, torque_margins, tolerance_margins, payload_backoff, checks)
    tolerance = np.where(over > 0, np.maximum(doubled[1], measured[1]), tolerance_margins)
    return torque_margins, tolerance, doubled[2]


def margins_record(torque_margins: np.ndarray, tolerance_margins: np.ndarray) -> dict[str, Any]:
    """An attempt's margins: the largest (one number, as in the job document) and per joint."""
    return {
        "torque_margin": float(np.max(torque_margins)),
        "tolerance_margin": float(np.max(tolerance_margins)),
        "torque_margins": [float(v) for v in torque_margins],
        "tolerance_margins": [float(v) for v in tolerance_margins],
    }


class TrackingDesign:
    """One run of the design loop on the open-loop transcription, from the bound's solution."""

    def __init__(self, problem: Problem, run: Run, open_loop: Transcription, bound: NlpResult, fixed: bool) -> None:
        self.problem, self.run, self.open_loop, self.bound, self.fixed = problem, run, open_loop, bound, fixed
        self.controller: HjbTrackingController = run.spec.controller  # type: ignore[assignment]
        n = problem.dof
        self.torque_margins = np.full(n, self.controller.torque_margin)
        self.tolerance_margins = np.full(n, self.controller.tolerance_margin)
        self.payload_backoff = self.controller.payload_backoff
        self.motion_margins = dict.fromkeys(QUANTITIES, DESIGN_MOTION_MARGIN)
        self.warm = bound
        self.solvable: tuple[np.ndarray, np.ndarray] | None = None  # margins of the last solvable margin stage
        self.margin_payload = 0.0  # kg, the payload of the last solvable margin stage
        self.last_design: NlpResult | None = None  # the last solved design stage
        self.records: list[dict[str, Any]] = []  # one per attempt, for the result document

    def run_attempts(self) -> DesignAttempt | None:
        """The design loop: the first attempt that verifies, else the last one that produced a
        controller (``None`` if none did). ``records`` holds every attempt."""
        attempts = self.controller.max_attempts
        final: DesignAttempt | None = None
        for k in range(attempts):
            if k > 0:
                # double where it left first (cheap in payload); on the last attempt grow by what
                # was measured
                checks = final.checks if final else None
                if k == attempts - 1 or self.grow_by_measurement:
                    self.grow_margins(checks)
                else:
                    self.double_margins(checks)
            attempt = self._attempt(k)
            if attempt is not None:
                final = attempt
                if attempt.passed:
                    break
        return final

    progress_start, progress_share = TRACKING_PROGRESS_START, TRACKING_PROGRESS_SHARE
    grow_by_measurement = False  # True: every attempt grows the margins by what was measured

    def grow_margins(self, checks: dict[str, Any] | None) -> None:
        """Margins of the next attempt (:func:`next_margins`)."""
        if self._grow_motion_margins(checks):
            return
        self.torque_margins, self.tolerance_margins, self.payload_backoff = next_margins(
            self.problem, self.torque_margins, self.tolerance_margins, self.payload_backoff, checks
        )

    def double_margins(self, checks: dict[str, Any] | None) -> None:
        """Margins of an intermediate attempt (:func:`doubled_margins`)."""
        if self._grow_motion_margins(checks):
            return
        self.torque_margins, self.tolerance_margins, self.payload_backoff = doubled_margins(
            self.problem, self.torque_margins, self.tolerance_margins, self.payload_backoff, checks
        )

    def _grow_motion_margins(self, checks: dict[str, Any] | None) -> bool:
        """When the last run failed only by a motion limit (inside the band and the envelope,
        spectral radius < 1), grow the margin of each limit it exceeded: ``m + 1.5 (ratio - 1)``,
        at least doubled, capped at :data:`MAX_MOTION_MARGIN`. True if that is all that grows."""
        over = motion_overshoots(checks)
        if not over or _overshoots(self.problem, checks) is None:
            return False
        violation, outside = _overshoots(self.problem, checks)
        radius = checks.get("max_spectral_radius")
        if np.any(violation > 0) or np.any(outside > 0) or (radius is not None and radius >= 1.0):
            return False
        for quantity, ratio in over.items():
            m = self.motion_margins[quantity]
            self.motion_margins[quantity] = min(MAX_MOTION_MARGIN, max(2 * m, m + GROWTH_SAFETY * (ratio - 1.0)))
        return True

    def _progress(self, k: int) -> tuple[float, float]:
        """Start and share of attempt k (0-based) on the pipeline's progress."""
        span = self.progress_share / self.controller.max_attempts
        return self.progress_start + span * k, span

    def _attempt(self, k: int) -> DesignAttempt | None:
        """Attempt k + 1: margin stage, design stage, Riccati table, verification."""
        base, span = self._progress(k)
        record = {"attempt": k + 1}
        design, m_margin, m_design = self._reused_margin_design(k, base, span)
        if design is None:
            moved = 1.0  # relative change of the margin payload since the last margin stage
            if self.fixed:
                m_design, m_margin = self.run.spec.payload.mass, None
            else:
                shrunk = self._margin_stage(k, base, span)
                if not shrunk.success:
                    self.records.append({**record, **self._margins(), "status": shrunk.status, "reason": shrunk.reason})
                    return None
                self.warm = shrunk
                self.solvable = (self.torque_margins.copy(), self.tolerance_margins.copy())
                moved = abs(shrunk.payload - self.margin_payload) / max(shrunk.payload, 1e-12)
                self.margin_payload = m_margin = shrunk.payload
                m_design = shrunk.payload * (1.0 - self.payload_backoff)
            # a margin stage that barely moved: the last design is the closest start (measured: 7
            # instead of 35 iterations); after a larger growth it is not (92 instead of 44)
            restart = self.last_design if self.warm_restarts and moved < WARM_DESIGN_MOVE else None
            # after its margin stage the design's first NLP is the one that stage maximised: known
            # to carry m_design <= m_margin, so only its refinement re-solves are probed
            design = self._design(k, m_design, base, span, warm=restart, carried=not self.fixed)
        if not design.success:
            self.records.append({**record, **self._margins(), "design_payload_kg": m_design, "status": design.status,
                                 "reason": design.reason})  # fmt: skip
            return None
        self.run.report(f"riccati #{k + 1}", base + 2 * span / 3, 0, "HJB (Riccati) coefficients")
        table = self.controller_table(design)
        solve_seconds = self.run.elapsed()
        checks = self.verify(table, f"verify #{k + 1}", base + span)
        self.records.append(
            {
                **record,
                **self._margins(),
                "payload_backoff": self.payload_backoff,
                "margin_payload_kg": m_margin,
                "design_payload_kg": m_design,
                "status": design.status,
                "verification": checks,
            }
        )
        return DesignAttempt(design, table, checks, solve_seconds)

    def _design(
        self,
        k: int,
        m_design: float,
        base: float,
        span: float,
        stage: str = "",
        warm: NlpResult | None = None,
        carried: bool = False,
    ) -> NlpResult:
        """The minimum-effort motion at ``m_design`` (kg) inside the current margins, from ``warm``
        (default: the last margin stage). ``carried``: a margin stage just carried more on the same
        NLP, so the first solve is not probed (:data:`DESIGN_PROBE_ITERATIONS`)."""
        settings = StageSettings.min_effort(m_design, self.torque_margins, self.tolerance_margins, warm or self.warm)
        settings = self.staged(settings)
        settings.ipopt_warm = warm is not None  # a design re-solved from a design: same objective
        settings.max_iterations = STAGE_MAX_ITERATIONS
        settings.probe_after, settings.probe_first = DESIGN_PROBE_ITERATIONS, not carried
        stage = stage or f"design #{k + 1}"
        design = self.run.nlp(self.open_loop, settings, stage, base + span / 3, base + 2 * span / 3)
        if design.success:
            self.last_design = design
        return design

    reuses_margin_stage = True  # False: every attempt re-solves its margin stage (the robust design)
    # True (the robust design, whose attempts differ by a time-local margin growth): the margin stage
    # of attempt k > 1 restarts IPOPT in warm-start mode from attempt k - 1's, and so does the design
    # stage from the last design when the margin payload moved less than WARM_DESIGN_MOVE
    warm_restarts = False

    def _reused_margin_design(self, k: int, base: float, span: float) -> tuple[NlpResult | None, float | None, float]:
        """Attempt k + 1 without its margin stage, when that stage could only confirm the last
        one: the torque margins are those of the last solvable margin stage and the tolerance
        margins only grew (a band-only overshoot). The design is solved at the last margin
        payload backed off by the current ``payload_backoff``; a band that no longer admits it
        (the design fails) falls back to the full attempt. ``(None, None, 0)`` when not tried.

        Why it is sound: the margin stage only picks the design payload; a design that is
        feasible at that payload within the new margins is as valid as one at a re-maximised
        payload, which the tighter band can only lower (measured on UR5: margin #2 = margin #1
        to 6 digits, 17 s of a 85 s solve)."""
        if (
            not self.reuses_margin_stage
            or self.fixed
            or k == 0
            or self.solvable is None
            or self.last_design is None
            or not np.array_equal(self.torque_margins, self.solvable[0])
            or not np.all(self.tolerance_margins >= self.solvable[1])
        ):
            return None, None, 0.0
        m_design = self.margin_payload * (1.0 - self.payload_backoff)
        stage = f"design #{k + 1} (margin #{k} payload)"
        design = self._design(k, m_design, base, span, stage, warm=self.last_design)  # the closest motion
        if not design.success:
            return None, None, 0.0
        self.solvable = (self.torque_margins.copy(), self.tolerance_margins.copy())
        return design, self.margin_payload, m_design

    def controller_table(self, design: NlpResult) -> GainTable:
        """The attempt's gain table on its design (:func:`tracking_table`)."""
        return tracking_table(self.problem, design, self.controller)

    def verify(self, table: GainTable, stage: str, fraction: float) -> dict[str, Any]:
        """The attempt's verification figures: the nominal plant, as deployed."""
        return self.run.verify(self.problem, table, stage, fraction)

    def _margin_stage(self, k: int, base: float, span: float) -> NlpResult:
        """The bound re-solved inside the margins. Margins that leave no feasible motion have
        their growth since the last solvable ones halved, at most twice (part of this attempt;
        near-infeasible arms need this)."""
        shrunk = self._maximize_within_margins(f"margin #{k + 1}", base, span)
        for retry in range(2):
            if shrunk.success or self.solvable is None:
                break
            self.torque_margins = 0.5 * (self.torque_margins + self.solvable[0])
            self.tolerance_margins = 0.5 * (self.tolerance_margins + self.solvable[1])
            stage = f"margin #{k + 1} (growth halved{' again' if retry else ''})"
            shrunk = self._maximize_within_margins(stage, base, span)
        return shrunk

    def _maximize_within_margins(self, stage: str, base: float, span: float) -> NlpResult:
        """The margin stage. Its hold points are not refined: refinement moved its payload by
        ~3e-6 relative (UR5, PUMA 560), far inside the design's ``payload_backoff``, at the cost
        of one to three more IPOPT solves; the design stage refines its own (the motion that
        ships). For the same reason it converges to :data:`MARGIN_TOL`, not ``nlp.TOL``."""
        settings = StageSettings.maximize(self.bound.payload, self.torque_margins, self.tolerance_margins, self.warm)
        settings = self.staged(settings)
        settings.refine, settings.tol = False, MARGIN_TOL
        settings.max_iterations = STAGE_MAX_ITERATIONS
        settings.ipopt_warm = self.warm_restarts and self.warm is not self.bound and self._small_change()
        return self.run.nlp(self.open_loop, settings, stage, base, base + span / 3)

    def _small_change(self) -> bool:
        """Whether the margins moved so little since the last margin stage that IPOPT's warm-start
        mode pays: the band must be the same. A grown tolerance margin moves state bounds past the
        last solution, and the small barrier parameter then crawls (robust harmonic attempt 2: 50
        iterations, 10 s, against 34 and 3 s from a cold start; attempt 3, profile grown only: 2
        iterations warm, 36 cold)."""
        return self.solvable is not None and np.array_equal(self.tolerance_margins, self.solvable[1])

    def staged(self, settings: StageSettings) -> StageSettings:
        """Design stages of a zero-order-hold controller also keep the held torque inside the
        envelope over one tick (the speed moves while the torque is held); every design stage
        keeps ``motion_margins`` of the motion limits free."""
        settings.motion_margin = dict(self.motion_margins)
        return settings.holding() if self.controller.hold == "zoh" else settings

    def _margins(self) -> dict[str, Any]:
        return margins_record(self.torque_margins, self.tolerance_margins)
