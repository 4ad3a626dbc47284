"""The DLCC pipeline: job document -> result document (README, "How the capacity is computed").

Stages, for every job:

1. ``bound``: open-loop DLCC (torque as decision variable, payload maximised alone), the upper
   bound for every controller; also the static-holding bound (no NLP).
2. the chosen family:

   * ``hjb-tracking`` (default): the design loop of :mod:`app.solver.design.tracking` (margins,
     payload back-off, minimum-effort design, Riccati coefficients, verification, up to
     ``max_attempts`` times); the first attempt that verifies is the result.
   * ``open-loop``: the bound's own torque history as a pure feedforward table.
   * ``hjb-galerkin``: Algorithm 1 (full-state basis, coefficients as NLP unknowns), warm-started
     from a least-squares fit of the coefficients to the open-loop torques, payload maximised.

3. independent verification of the exported table (and perturbed plants for the final one).

``dlcc_kg`` is the payload of the controller as verified, or ``None`` if its verification fails.
This module only orchestrates: run state and timing in :mod:`app.solver.run`, the result
document and its words in :mod:`app.solver.report`.
"""

from __future__ import annotations

import time
from typing import Any

from app.procutil import reuse_freed_heap, single_threaded_blas, sleeping_idle_blas_threads
from app.schemas import (
    FixedPayload,
    HjbGalerkinController,
    HjbTrackingController,
    JobDocument,
    OpenLoopController,
)
from app.schemas.result import Bounds, Infeasibility, ResultDocument, ResultStatus, RobustnessCase
from app.schemas.robust import RobustReport
from app.solver import report
from app.solver.design.controllers import galerkin_table, open_loop_table
from app.solver.design.tracking import TrackingDesign
from app.solver.errors import TIME_LIMIT_STATUSES, Cancelled, StageTimeLimit
from app.solver.gains.basis import monomial_name, quadratic_basis, reaches_torque
from app.solver.gains.table import GainTable
from app.solver.nlp import cache, load_rows
from app.solver.nlp.motion_rows import binding_rows
from app.solver.nlp.stage import NlpResult, StageSettings
from app.solver.nlp.transcription import Transcription
from app.solver.problem.build import Problem, build_problem, job_errors, validate_job
from app.solver.problem.static_bound import static_dlcc
from app.solver.progress import ProgressCallback
from app.solver.robust.robust import Uncertainty, uncertainty_of
from app.solver.robust.robust_design import RobustDesign, robust_bound_kg
from app.solver.run import Run

__all__ = ["solve", "solve_job", "validate_job", "job_errors"]

single_threaded_blas()  # NumPy's and SciPy's BLAS (both loaded by the imports above) on one thread
sleeping_idle_blas_threads()  # CasADi's (loaded with IPOPT, at the first solve) sleeps when idle
reuse_freed_heap()  # IPOPT's large blocks reused from the heap, not page-faulted in afresh

UNLIMITED_TORQUE_MARGIN = -1e6  # a torque margin that removes the envelope (diagnosis)
BISECTION_RTOL = 1e-4
# effort weight of the bound stage: the largest payload is carried by many motions, and without a
# tie-break IPOPT wanders along them long after the payload has converged (UR5: 79 iterations
# against 49). With ``J / J_scale`` at most ~1 (full stall torque all along), it can lower the
# bound by at most ~1e-8 kg; it picks the least-effort motion among those that carry it
BOUND_EFFORT_WEIGHT = 1e-8


def solve(document: dict[str, Any] | JobDocument, progress: ProgressCallback | None = None) -> ResultDocument:
    """Run the whole pipeline. Raises ``pydantic.ValidationError``/``SpecError`` for invalid
    documents (callers validate first); every other outcome is a result document (cancelled by
    the progress callback, or failed with the exception's type and message)."""
    spec = validate_job(document)
    t0 = time.perf_counter()
    problem = build_problem(spec)
    run = Run(problem.spec, progress, started=t0)  # with the actuators derived from the model
    try:
        result = _solve(problem, run)
    except Cancelled as exc:
        result = report.document(problem, run, status=ResultStatus.cancelled, message=str(exc) or "cancelled")
        result.solve_seconds = run.elapsed()
    except StageTimeLimit as exc:  # a reason in words: the job ran out of time, not the robot of torque
        result = report.document(problem, run, status=ResultStatus.failed, message=str(exc))
        result.solve_seconds = run.elapsed()
    except Exception as exc:  # a failed job must say why, never crash the caller
        result = report.document(problem, run, status=ResultStatus.failed, message=f"{type(exc).__name__}: {exc}")
        result.solve_seconds = run.elapsed()
    result.stages = run.stages  # every stage, also those solved after the document was begun
    run.report("done", 1.0, 0, result.status.value)
    return result


def solve_job(document: dict[str, Any] | JobDocument, progress: ProgressCallback | None = None) -> dict[str, Any]:
    """:func:`solve` as the wire form of the result document (a JSON-compatible dict)."""
    return solve(document, progress).to_json()


# ---------------------------------------------------------------------------- stages
def _solve(problem: Problem, run: Run) -> ResultDocument:
    """The bound, then the chosen family; adds the bounds and what binds at the bound."""
    spec = run.spec
    controller = spec.controller
    fixed = isinstance(spec.payload, FixedPayload)
    max_mass = spec.payload.mass if fixed else spec.payload.max_mass
    open_loop = cache.transcription(problem, "open-loop", spec.time_limit, hold_seconds(controller))
    static = static_dlcc(problem)

    bound_settings = StageSettings.maximize(max_mass if not fixed else 1e5)
    bound_settings.w_effort = BOUND_EFFORT_WEIGHT
    bound = _maximize(open_loop, run, bound_settings, "bound", 0.0, 0.35)
    if bound is not None and bound.status in TIME_LIMIT_STATUSES:
        raise StageTimeLimit(
            f"the bound stage stopped at the time limit (time_limit = {spec.time_limit:g} s per solve) after "
            f"{bound.iterations} IPOPT iterations, before it converged: raise time_limit, or use fewer elements"
        )
    if bound is None or not bound.success:
        return _infeasible(problem, run, open_loop, 0.0 if not fixed else spec.payload.mass)
    m_open_loop = bound.payload
    if fixed and spec.payload.mass > m_open_loop * (1 + 1e-6):
        return _infeasible(problem, run, open_loop, spec.payload.mass, bound_kg=m_open_loop)

    uncertainty = uncertainty_of(spec.uncertainty)
    if isinstance(controller, HjbTrackingController):
        # with an uncertainty set the robust controller usually replaces the nominal one: its
        # perturbed-plant report waits until that is known (_robust)
        out = _tracking(problem, run, open_loop, bound, fixed, with_robustness=uncertainty.empty)
    elif isinstance(controller, OpenLoopController):
        out = _open_loop(problem, run, open_loop, bound, fixed)
    elif isinstance(controller, HjbGalerkinController):
        out = _galerkin(problem, run, bound, fixed)
    else:  # pragma: no cover
        raise ValueError(controller)
    if not uncertainty.empty and out.status == ResultStatus.succeeded:
        out = _robust(problem, run, open_loop, bound, fixed, out, uncertainty)
    out.bounds = Bounds(open_loop_dlcc_kg=m_open_loop, static_dlcc_kg=static)
    layout, rows = open_loop.layout, open_loop.rows
    limits = load_rows.binding_intervals(layout, rows, bound) + binding_rows(layout, rows, open_loop.p, bound)
    out.binding = (limits + report.binding_intervals(problem, bound))[:20]
    if out.dlcc_kg is not None and m_open_loop > 0:
        out.ratio_to_open_loop = out.dlcc_kg / m_open_loop
    return out


def hold_seconds(controller: HjbTrackingController | OpenLoopController | HjbGalerkinController) -> float:
    """How long a sampled controller holds one torque before the next can act (s): one tick,
    two with a computation delay; 0 for the continuous diagnostic."""
    if controller.hold != "zoh":
        return 0.0
    return (1 + controller.delay) / controller.rate_hz


def _maximize(
    tr: Transcription, run: Run, settings: StageSettings, stage: str, lo: float, hi: float
) -> NlpResult | None:
    """Payload maximised alone (one NLP), or bisection on feasibility solves."""
    spec = run.spec
    if isinstance(spec.payload, FixedPayload) or spec.payload.method == "nlp":
        if settings.warm is None and not settings.initial:
            settings.initial = {"w": tr.initial_guess(0.0)}
        return run.nlp(tr, settings, stage, lo, hi)
    return _bisect(tr, run, settings, stage, lo, hi)


def _bisect(
    tr: Transcription, run: Run, settings: StageSettings, stage: str, lo_f: float, hi_f: float
) -> NlpResult | None:
    """Largest feasible payload by bisection on minimum-effort feasibility solves (rel. 1e-4):
    bracket by doubling from 1 kg, then halve the bracket."""
    max_mass = settings.payload_bounds[1]

    def feasible(m: float, warm: NlpResult | None) -> NlpResult:
        initial = {} if warm else {"w": tr.initial_guess(m)}
        check = StageSettings.feasibility(m, settings.torque_margin, settings.tolerance_margin, warm, initial)
        return run.nlp(tr, check, f"{stage} (bisection m={m:.5g})", lo_f, hi_f)

    best = feasible(0.0, settings.warm)
    if not best.success:
        return best
    lo, hi = 0.0, None
    m = 1.0
    while hi is None:  # bracket by doubling
        r = feasible(min(m, max_mass), best)
        if r.success:
            lo, best = min(m, max_mass), r
            if m >= max_mass:
                return best
            m *= 2.0
        else:
            hi = min(m, max_mass)
    while hi - lo > BISECTION_RTOL * max(hi, 1e-9):
        mid = 0.5 * (lo + hi)
        r = feasible(mid, best)
        if r.success:
            lo, best = mid, r
        else:
            hi = mid
    return best


def _tracking(
    problem: Problem, run: Run, open_loop: Transcription, bound: NlpResult, fixed: bool, with_robustness: bool = True
) -> ResultDocument:
    """``hjb-tracking``: the design loop; the result is its final attempt (its perturbed-plant
    report only ``with_robustness``)."""
    loop = TrackingDesign(problem, run, open_loop, bound, fixed)
    final = loop.run_attempts()
    if final is None:
        out = report.document(
            problem,
            run,
            status=ResultStatus.infeasible if fixed else ResultStatus.failed,
            message="no design attempt produced a solvable minimum-effort problem",
        )
        out.attempts = report.attempts(loop.records)
        out.solve_seconds = run.elapsed()
        if fixed:
            out.infeasibility = _diagnose(problem, open_loop, run.spec.payload.mass, run)
        return out
    out = _controller_result(problem, run, final.table, final.checks, final.design.payload, bound, with_robustness)
    out.attempts = report.attempts(loop.records)
    out.solve_seconds = final.solve_seconds
    return out


def _open_loop(problem: Problem, run: Run, open_loop: Transcription, bound: NlpResult, fixed: bool) -> ResultDocument:
    """``open-loop``: the bound's torques (fixed payloads: the minimum-effort motion) as a table."""
    design = bound
    if fixed:
        m = run.spec.payload.mass
        design = run.nlp(open_loop, StageSettings.min_effort(m, warm=bound), "design", 0.35, 0.85)
        if not design.success:
            return _infeasible(problem, run, open_loop, m, bound_kg=bound.payload)
    table = open_loop_table(problem, design, run.spec.controller.rate_hz)
    solve_seconds = run.elapsed()
    checks = run.verify(problem, table, "verify", 0.9)
    out = _controller_result(problem, run, table, checks, design.payload, bound)
    out.solve_seconds = solve_seconds
    return out


def _galerkin(problem: Problem, run: Run, bound: NlpResult, fixed: bool) -> ResultDocument:
    """``hjb-galerkin``: Algorithm 1 from the open-loop warm start (states, and coefficients
    fitted to its torques by least squares, minimum norm)."""
    spec = run.spec
    galerkin = cache.transcription(problem, "hjb-galerkin", spec.time_limit)
    initial = {"w": galerkin.initial_guess(bound.payload, torque=bound.U, states=bound.X)}
    if fixed:
        settings = StageSettings.min_effort(spec.payload.mass, initial=initial)
    else:
        settings = StageSettings.maximize(bound.payload * 1.05 + 1e-6, initial=initial)
    r = run.nlp(galerkin, settings, "galerkin", 0.35, 0.85)
    if not r.success:
        message = f"Algorithm 1 NLP did not converge ({r.status}) from the open-loop warm start"
        out = report.document(problem, run, status=ResultStatus.failed, message=message)
        out.solve_seconds = run.elapsed()
        return out
    table = galerkin_table(problem, galerkin, r, spec.controller.rate_hz)
    solve_seconds = run.elapsed()
    checks = run.verify(problem, table, "verify", 0.9)
    out = _controller_result(problem, run, table, checks, r.payload, bound)
    out.solve_seconds = solve_seconds
    full = quadratic_basis(2 * problem.dof)
    dropped = [monomial_name(e, "x") for e, m in zip(full, reaches_torque(full, problem.dof), strict=True) if not m]
    out.notes.append(
        "Algorithm 1: the coefficients of " + ", ".join(dropped) + " multiply monomials without a velocity, "
        "so g(x)^T removes them from the torque; they are not identifiable, were left out of the NLP and "
        "are exported as 0 (reaches_torque = false)."
    )
    return out


def _robust(
    problem: Problem,
    run: Run,
    open_loop: Transcription,
    bound: NlpResult,
    fixed: bool,
    nominal: ResultDocument,
    u: Uncertainty,
) -> ResultDocument:
    """A job with ``uncertainty``: the robust bound, and (``hjb-tracking``) the robust design.

    The job then ships the robust controller: ``gains``, ``series``, ``verification`` (its
    nominal run) and ``attempts`` are the robust design's, ``dlcc_kg = robust_dlcc_kg`` its rated
    payload, and ``nominal_dlcc_kg`` is the nominal design's capacity beside it. If no robust
    attempt verifies on the whole set, the nominal controller stays the job's, ``robust_dlcc_kg``
    is null and ``robust`` says what failed."""
    controller = run.spec.controller
    max_mass = run.spec.payload.mass if fixed else run.spec.payload.max_mass
    bound_kg, corner_bounds = robust_bound_kg(problem, run, u, bound, max_mass, hold_seconds(controller))
    robust = {"uncertainty": run.spec.uncertainty.model_dump(), "corner_bounds": corner_bounds, "scenarios": []}
    nominal.robust_bound_kg, nominal.nominal_dlcc_kg = bound_kg, nominal.dlcc_kg
    nominal.robust = RobustReport.model_validate(robust)
    if not isinstance(controller, HjbTrackingController):
        nominal.notes.append("uncertainty: only the hjb-tracking family is designed for the set; robust bound only")
        return nominal
    if nominal.verification is None:  # the nominal design produced no controller
        return nominal
    loop = RobustDesign(problem, run, bound, fixed, u, hold_seconds(controller), open_loop.extra_hold_times)
    final = loop.run_attempts()
    records = report.attempts(report.slim_robust_records(loop.records))
    if final is None or not final.passed:
        robust.update(report.robust_summary(final.checks if final else None, loop.sensitivity, records))
        nominal.robust = RobustReport.model_validate(robust)
        nominal.notes.append("no robust design attempt verified on every scenario; the nominal controller is kept")
        cases = run.robustness(problem, nominal.gains.document() if nominal.gains else {})
        nominal.verification.robustness = [RobustnessCase.model_validate(c) for c in cases]
        nominal.verify_seconds = run.verify_seconds
        return nominal
    out = _controller_result(problem, run, final.table, final.checks["nominal_checks"], final.design.payload, bound,
                             with_robustness=False)  # fmt: skip
    out.attempts = records
    out.solve_seconds = final.solve_seconds
    robust.update(report.robust_summary(final.checks, loop.sensitivity, None))
    out.robust, out.robust_bound_kg = RobustReport.model_validate(robust), bound_kg
    out.nominal_dlcc_kg, out.robust_dlcc_kg = nominal.dlcc_kg, out.dlcc_kg
    return out


def _controller_result(
    problem: Problem,
    run: Run,
    table: GainTable,
    checks: dict[str, Any],
    payload: float,
    bound: NlpResult,
    with_robustness: bool = True,
) -> ResultDocument:
    """The final controller: robustness on perturbed plants (report only), then its result
    document."""
    gains = table.to_document()
    checks["robustness"] = run.robustness(problem, gains) if with_robustness else []
    return report.controller_document(problem, run, table, checks, payload, bound, gains)


def _infeasible(
    problem: Problem, run: Run, open_loop: Transcription, mass: float, bound_kg: float | None = None
) -> ResultDocument:
    """A fixed payload (or any payload) that cannot be carried, with what binds."""
    diagnosis = _diagnose(problem, open_loop, mass, run)
    out = report.infeasible_document(problem, run, diagnosis, mass, bound_kg)
    out.solve_seconds = run.elapsed()
    return out


def _diagnose(problem: Problem, open_loop: Transcription, mass: float, run: Run) -> Infeasibility:
    """Name what binds: re-solve with the torque envelope removed (minimum effort) and report
    where the needed torque leaves the envelope most."""
    settings = StageSettings.min_effort(
        mass, torque_margin=UNLIMITED_TORQUE_MARGIN, initial={"w": open_loop.initial_guess(mass)}
    )
    unlimited = run.nlp(open_loop, settings, "diagnosis", run.report.fraction, 0.95)
    return report.infeasibility(problem, unlimited, mass)
