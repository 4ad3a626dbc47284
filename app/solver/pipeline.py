"""The DLCC pipeline: job document -> result document (DESIGN sections 2-4).

Stages, for every job:

1. ``bound``: open-loop DLCC (torque as decision variable, payload maximised alone), the upper
   bound for every controller; also the static-holding bound (no NLP).
2. the chosen family:

   * ``hjb-tracking`` (default): for attempt k = 0, 1, ...: re-solve the bound with explicit
     torque and tolerance margins (``margin``), back the payload off by ``payload_backoff``, design
     the minimum-effort motion at that payload (``design``), get the error-coordinate HJB
     coefficients from the Riccati equation (``riccati``), export the gain table and verify it
     (``verify``); the first attempt that verifies is the result; margins double each attempt.
   * ``open-loop``: the bound's own torque history as a pure feedforward table.
   * ``hjb-galerkin``: Algorithm 1 (full-state basis, coefficients as NLP unknowns), warm-started
     from a least-squares fit of the coefficients to the open-loop torques, payload maximised.

3. independent verification of the exported table (and perturbed plants for the final one).

``dlcc_kg`` is the payload of the controller as verified, or ``None`` if its verification fails.
"""

from __future__ import annotations

import math
import time
from typing import Any

import casadi as ca
import numpy as np

from app.schemas import (
    FixedPayload,
    HjbGalerkinController,
    HjbTrackingController,
    JobDocument,
    OpenLoopController,
)
from app.solver.basis import monomial_name, quadratic_basis, reaches_torque
from app.solver.controllers import galerkin_table, open_loop_table, tracking_table
from app.solver.errors import Cancelled
from app.solver.gains import GainTable
from app.solver.problem import Problem, build_problem, job_errors, validate_job
from app.solver.progress import Progress, ProgressCallback
from app.solver.static_bound import static_dlcc
from app.solver.transcription import NlpResult, StageSettings, Transcription
from app.solver.verification import robustness, verify_table

__all__ = ["solve_job", "validate_job", "job_errors"]

FORMAT = "dlcc-result/1"


class _Reporter:
    """Monotone progress over the pipeline; forwards to the user's callback."""

    def __init__(self, callback: ProgressCallback | None) -> None:
        self.callback = callback
        self.fraction = 0.0

    def __call__(self, stage: str, fraction: float, iteration: int = 0, message: str = "") -> None:
        self.fraction = max(self.fraction, min(1.0, fraction))
        if self.callback is not None:
            self.callback(Progress(stage, self.fraction, iteration, message))

    def ipopt(self, stage: str, lo: float, hi: float):  # noqa: ANN201
        def handler(iteration: int) -> None:
            frac = lo + (hi - lo) * (1.0 - math.exp(-iteration / 40.0))
            self(stage, frac, iteration, f"{stage}: IPOPT iteration {iteration}")

        return handler


class _Run:
    """State of one pipeline run (kept out of the module namespace for clarity)."""

    def __init__(self, spec: JobDocument, progress: ProgressCallback | None) -> None:
        self.spec = spec
        self.report = _Reporter(progress)
        self.stages: list[dict[str, Any]] = []
        self.verify_seconds = 0.0
        self.notes: list[str] = []
        self.last_sim = None

    def nlp(self, tr: Transcription, s: StageSettings, stage: str, lo: float, hi: float) -> NlpResult:
        self.report(stage, lo, 0, f"{stage}: solving")
        r = tr.solve(s, stage, self.report.ipopt(stage, lo, hi))
        self.stages.append(
            {
                "stage": stage,
                "family": tr.family,
                "status": r.status,
                "iterations": r.iterations,
                "seconds": round(r.seconds, 4),
                "payload_kg": r.payload,
            }
        )
        return r


def solve_job(document: dict[str, Any] | JobDocument, progress: ProgressCallback | None = None) -> dict[str, Any]:
    """Run the whole pipeline. Raises ``pydantic.ValidationError``/``SpecError`` for invalid
    documents (callers validate first); every other outcome is a result document."""
    spec = validate_job(document)
    t0 = time.perf_counter()
    problem = build_problem(spec)
    run = _Run(spec, progress)
    try:
        result = _solve(problem, run, t0)
    except Cancelled as exc:
        result = _base(problem, run, status="cancelled", message=str(exc) or "cancelled")
        result["solve_seconds"] = time.perf_counter() - t0 - run.verify_seconds
    except Exception as exc:  # noqa: BLE001 - a failed job must say why, never crash the caller
        result = _base(problem, run, status="failed", message=f"{type(exc).__name__}: {exc}")
        result["solve_seconds"] = time.perf_counter() - t0 - run.verify_seconds
    run.report("done", 1.0, 0, result["status"])
    return result


# ---------------------------------------------------------------------------- stages
def _solve(problem: Problem, run: _Run, t0: float) -> dict[str, Any]:
    spec = run.spec
    ctrl = spec.controller
    fixed = isinstance(spec.payload, FixedPayload)
    max_mass = spec.payload.mass if fixed else spec.payload.max_mass
    ol = Transcription(problem, "open-loop", spec.time_limit)
    static = static_dlcc(problem)

    bound = _maximize(ol, run, StageSettings(payload_bounds=(0.0, max_mass if not fixed else 1e5)), "bound", 0.0, 0.35)
    if bound is None or not bound.success:
        return _infeasible(problem, run, ol, 0.0 if not fixed else spec.payload.mass, t0, bound)
    m_ol = bound.payload
    if fixed and spec.payload.mass > m_ol * (1 + 1e-6):
        return _infeasible(problem, run, ol, spec.payload.mass, t0, None, bound_kg=m_ol)

    if isinstance(ctrl, HjbTrackingController):
        out = _tracking(problem, run, ol, bound, fixed, t0)
    elif isinstance(ctrl, OpenLoopController):
        out = _open_loop(problem, run, ol, bound, fixed, t0)
    elif isinstance(ctrl, HjbGalerkinController):
        out = _galerkin(problem, run, bound, fixed, t0)
    else:  # pragma: no cover
        raise ValueError(ctrl)
    out["bounds"] = {"open_loop_dlcc_kg": m_ol, "static_dlcc_kg": static}
    out["binding"] = _binding(problem, ol, bound)
    if out.get("dlcc_kg") is not None and m_ol > 0:
        out["ratio_to_open_loop"] = out["dlcc_kg"] / m_ol
    return out


def _maximize(tr: Transcription, run: _Run, s: StageSettings, stage: str, lo: float, hi: float) -> NlpResult | None:
    """Payload maximised alone (one NLP), or bisection on feasibility solves."""
    spec = run.spec
    if isinstance(spec.payload, FixedPayload) or spec.payload.method == "nlp":
        if s.warm is None and not s.initial:
            s.initial = {"w": tr.initial_guess(0.0)}
        return run.nlp(tr, s, stage, lo, hi)
    return _bisect(tr, run, s, stage, lo, hi)


def _bisect(tr: Transcription, run: _Run, s: StageSettings, stage: str, lo_f: float, hi_f: float) -> NlpResult | None:
    """Largest feasible payload by bisection on minimum-effort feasibility solves (rel. 1e-4)."""
    max_mass = s.payload_bounds[1]

    def feasible(m: float, warm: NlpResult | None) -> NlpResult:
        st = StageSettings(
            (m, m),
            s.torque_margin,
            s.tolerance_margin,
            0.0,
            1.0,
            warm,
            {} if warm else {"w": tr.initial_guess(m)},
        )
        return run.nlp(tr, st, f"{stage} (bisection m={m:.5g})", lo_f, hi_f)

    best = feasible(0.0, s.warm)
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
    while hi - lo > 1e-4 * max(hi, 1e-9):
        mid = 0.5 * (lo + hi)
        r = feasible(mid, best)
        if r.success:
            lo, best = mid, r
        else:
            hi = mid
    return best


def _tracking(problem: Problem, run: _Run, ol: Transcription, bound: NlpResult, fixed: bool, t0: float) -> dict:
    ctrl: HjbTrackingController = run.spec.controller  # type: ignore[assignment]
    attempts = []
    warm = bound
    final = None
    n_att = ctrl.max_attempts
    n = problem.dof
    tm, em = np.full(n, ctrl.torque_margin), np.full(n, ctrl.tolerance_margin)  # per joint
    beta = ctrl.payload_backoff
    solvable = None  # margins of the last attempt whose margin stage solved
    for k in range(n_att):
        if k > 0:
            # double first (cheap in payload); on the last attempt grow by what was measured
            last = final[2] if final and k == n_att - 1 else None
            tm, em, beta = _next_margins(problem, tm, em, beta, last)
        span = 0.45 / n_att
        base = 0.35 + span * k
        if fixed:
            m_design = run.spec.payload.mass
            m_margin = None
        else:
            shrunk = run.nlp(
                ol,
                StageSettings((0.0, bound.payload), tm, em, 1.0, 0.0, warm),
                f"margin #{k + 1}",
                base,
                base + span / 3,
            )
            for retry in range(2):
                # margins that leave no feasible motion: halve their growth since the last
                # solvable ones (part of this attempt; near-infeasible arms need this)
                if shrunk.success or solvable is None:
                    break
                tm, em = 0.5 * (tm + solvable[0]), 0.5 * (em + solvable[1])
                shrunk = run.nlp(
                    ol,
                    StageSettings((0.0, bound.payload), tm, em, 1.0, 0.0, warm),
                    f"margin #{k + 1} (growth halved{' again' if retry else ''})",
                    base,
                    base + span / 3,
                )
            if not shrunk.success:
                attempts.append({"attempt": k + 1, **_margins_record(tm, em), "status": shrunk.status})
                continue
            warm = shrunk
            solvable = (tm.copy(), em.copy())
            m_margin = shrunk.payload
            m_design = shrunk.payload * (1.0 - beta)
        design = run.nlp(
            ol,
            StageSettings((m_design, m_design), tm, em, 0.0, 1.0, warm),
            f"design #{k + 1}",
            base + span / 3,
            base + 2 * span / 3,
        )
        if not design.success:
            attempts.append(
                {
                    "attempt": k + 1,
                    **_margins_record(tm, em),
                    "design_payload_kg": m_design,
                    "status": design.status,
                }
            )
            continue
        run.report(f"riccati #{k + 1}", base + 2 * span / 3, 0, "HJB (Riccati) coefficients")
        table = tracking_table(problem, design, ctrl)
        solve_seconds = time.perf_counter() - t0 - run.verify_seconds
        fig = _verify(problem, run, table, f"verify #{k + 1}", base + span)
        attempts.append(
            {
                "attempt": k + 1,
                **_margins_record(tm, em),
                "payload_backoff": beta,
                "margin_payload_kg": m_margin,
                "design_payload_kg": m_design,
                "status": design.status,
                "verification": fig,
            }
        )
        final = (design, table, fig, solve_seconds)
        if fig["passed"]:
            break
    if final is None:
        out = _base(
            problem,
            run,
            status="infeasible" if fixed else "failed",
            message="no design attempt produced a solvable minimum-effort problem",
        )
        out["attempts"] = attempts
        out["solve_seconds"] = time.perf_counter() - t0 - run.verify_seconds
        if fixed:
            out["infeasibility"] = _diagnose(problem, ol, run.spec.payload.mass, run)
        return out
    design, table, fig, solve_seconds = final
    out = _finish(problem, run, table, fig, design.payload, bound, design_payload=design.payload)
    out["attempts"] = attempts
    out["solve_seconds"] = solve_seconds
    return out


def _margins_record(tm: np.ndarray, em: np.ndarray) -> dict[str, Any]:
    """An attempt's margins: the largest (one number, as in the job document) and per joint."""
    return {
        "torque_margin": float(np.max(tm)),
        "tolerance_margin": float(np.max(em)),
        "torque_margins": [float(v) for v in tm],
        "tolerance_margins": [float(v) for v in em],
    }


def _next_margins(
    problem: Problem, tm: np.ndarray, em: np.ndarray, beta: float, fig: dict | None
) -> tuple[np.ndarray, np.ndarray, float]:
    """Per-joint margins for the next design attempt.

    Without figures: all doubled (cheap in payload; a slightly larger margin often removes a
    small overshoot, which does not scale with the margin). With the last verification's
    figures (used for the last attempt): grown joint by joint by what was measured, a torque
    overshoot of v N m on joint j gives joint j the torque margin ``m_j + 1.5 v / tau_s,j``, a
    tracking overshoot likewise its tolerance margin, and joints that stayed inside keep theirs:
    one light wrist that overshoots does not shrink the band of the joints that carry the
    payload, and a margin that would make the problem infeasible is not forced on every joint.
    """
    if fig and fig.get("torque_violation_per_joint") is not None:
        viol = np.asarray(fig["torque_violation_per_joint"], dtype=float)
        over = np.maximum(0.0, np.asarray(fig["tracking_error_per_joint"], dtype=float) - problem.tolerance)
        if np.any(viol > 0) or np.any(over > 0):
            tm2 = np.where(viol > 0, tm + 1.5 * viol / problem.stall, tm)
            em2 = np.where(over > 0, em + 1.5 * over / problem.tolerance, em)
            return np.minimum(0.45, tm2), np.minimum(0.85, em2), min(0.45, 2 * beta)
    return np.minimum(0.45, 2 * tm), np.minimum(0.85, 2 * em), min(0.45, 2 * beta)


def _open_loop(problem: Problem, run: _Run, ol: Transcription, bound: NlpResult, fixed: bool, t0: float) -> dict:
    rate = run.spec.controller.rate_hz
    design = bound
    if fixed:
        m = run.spec.payload.mass
        design = run.nlp(ol, StageSettings((m, m), 0.0, 0.0, 0.0, 1.0, bound), "design", 0.35, 0.85)
        if not design.success:
            return _infeasible(problem, run, ol, m, t0, design, bound_kg=bound.payload)
    table = open_loop_table(problem, design, rate)
    solve_seconds = time.perf_counter() - t0 - run.verify_seconds
    fig = _verify(problem, run, table, "verify", 0.9)
    out = _finish(problem, run, table, fig, design.payload, bound, design_payload=design.payload)
    out["solve_seconds"] = solve_seconds
    return out


def _galerkin(problem: Problem, run: _Run, bound: NlpResult, fixed: bool, t0: float) -> dict:
    spec = run.spec
    gal = Transcription(problem, "hjb-galerkin", spec.time_limit)
    # warm start: open-loop states, coefficients fitted to its torques (least squares, min norm)
    w0 = gal.initial_guess(bound.payload, torque=bound.U, states=bound.X)
    if fixed:
        m = spec.payload.mass
        s = StageSettings((m, m), 0.0, 0.0, 0.0, 1.0, None, {"w": w0})
    else:
        s = StageSettings((0.0, bound.payload * 1.05 + 1e-6), 0.0, 0.0, 1.0, 0.0, None, {"w": w0})
    r = run.nlp(gal, s, "galerkin", 0.35, 0.85)
    if not r.success:
        out = _base(
            problem,
            run,
            status="failed",
            message=f"Algorithm 1 NLP did not converge ({r.status}) from the open-loop warm start",
        )
        out["solve_seconds"] = time.perf_counter() - t0 - run.verify_seconds
        return out
    table = galerkin_table(problem, gal, r, spec.controller.rate_hz)
    solve_seconds = time.perf_counter() - t0 - run.verify_seconds
    fig = _verify(problem, run, table, "verify", 0.9)
    out = _finish(problem, run, table, fig, r.payload, bound, design_payload=r.payload)
    out["solve_seconds"] = solve_seconds
    full = quadratic_basis(2 * problem.dof)
    dropped = [monomial_name(e, "x") for e, m in zip(full, reaches_torque(full, problem.dof), strict=True) if not m]
    out["notes"].append(
        "Algorithm 1: the coefficients of " + ", ".join(dropped) + " multiply monomials without a velocity, "
        "so g(x)^T removes them from the torque; they are not identifiable, were left out of the NLP and "
        "are exported as 0 (reaches_torque = false)."
    )
    return out


# ---------------------------------------------------------------------------- verification
def _verify(problem: Problem, run: _Run, table: GainTable, stage: str, fraction: float) -> dict[str, Any]:
    v = run.spec.verification
    run.report(stage, fraction - 0.02, 0, "simulating the exported gain table")
    t = time.perf_counter()
    fig, sim = verify_table(
        table.to_document(),
        problem.reference,
        problem.tolerance,
        rtol=v.rtol,
        torque_tolerance=v.torque_tolerance,
        sample_rate=max(1000.0, table.rate_hz),
    )
    run.verify_seconds += time.perf_counter() - t
    run.last_sim = sim
    fig["tolerance"] = problem.tolerance
    fig["torque_limit"] = v.torque_tolerance * float(np.max(problem.stall))
    fig["rtol"] = v.rtol
    fig["method"] = "scipy solve_ivp RK45, controller from the exported gain table"
    return fig


def _finish(
    problem: Problem,
    run: _Run,
    table: GainTable,
    fig: dict,
    payload: float,
    bound: NlpResult,
    design_payload: float,
) -> dict[str, Any]:
    v = run.spec.verification
    doc = table.to_document()
    if v.robustness:
        t = time.perf_counter()
        run.report("robustness", 0.92, 0, "perturbed plants")
        fig["robustness"] = robustness(doc, problem.reference, problem.tolerance, v.rtol, v.torque_tolerance)
        run.verify_seconds += time.perf_counter() - t
    else:
        fig["robustness"] = []
    passed = bool(fig["passed"])
    status = "succeeded"
    msg = (
        f"verified: worst tracking error {fig['max_tracking_error']:.4g} rad (tolerance {problem.tolerance:g}),"
        f" worst torque violation {fig['max_torque_violation']:.3g} N m"
        if passed
        else "the controller does not pass independent verification: " + _fail_words(fig, problem.tolerance)
    )
    out = _base(problem, run, status=status, message=msg)
    out.update(
        {
            "dlcc_kg": payload if passed else None,
            "nlp_dlcc_kg": bound.payload if run.spec.controller.type != "hjb-galerkin" else payload,
            "design_payload_kg": design_payload,
            "verification": fig,
            "verify_seconds": run.verify_seconds,
            "gains": doc,
            "series": _series(problem, run.last_sim, table),
        }
    )
    if run.spec.controller.type == "hjb-galerkin":
        out["nlp_dlcc_kg"] = payload
    return out


def _fail_words(fig: dict, tol: float) -> str:
    if fig.get("max_tracking_error") is None:
        return fig.get("message", "simulation failed")
    parts = []
    if fig["max_tracking_error"] > tol:
        parts.append(
            f"tracking error reaches {fig['max_tracking_error']:.4g} rad"
            f" at t = {fig.get('max_tracking_error_time', 0):.3f} s"
            f" (tolerance {tol:g})"
        )
    if fig["max_torque_violation"] > fig.get("torque_limit", 0):
        parts.append(
            f"joint {fig.get('max_torque_violation_joint')} torque leaves its envelope by"
            f" {fig['max_torque_violation']:.3g} N m at t = {fig.get('max_torque_violation_time', 0):.3f} s"
        )
    return "; ".join(parts) or "see figures"


def _series(problem: Problem, sim, table: GainTable) -> dict[str, Any]:  # noqa: ANN001
    n = problem.dof
    step = max(1, int(round(len(sim.t) / 400)))
    idx = np.arange(0, len(sim.t), step)
    if idx[-1] != len(sim.t) - 1:
        idx = np.append(idx, len(sim.t) - 1)
    t = sim.t[idx]
    q_d, qd_d, _ = problem.reference.sample(t)
    x = sim.x[idx]
    tool = np.asarray(problem.arm.tool_position.map(len(t))(x[:, :n].T)).T
    tool_d = np.asarray(problem.arm.tool_position.map(len(t))(q_d.T)).T
    ref = np.array([table.sample(ti)[2] for ti in t])
    return {
        "time": t.tolist(),
        "q": x[:, :n].tolist(),
        "qdot": x[:, n:].tolist(),
        "q_d": q_d.tolist(),
        "qdot_d": qd_d.tolist(),
        "q_ref": ref[:, :n].tolist() if table.coordinates == "error" or table.controller == "open-loop" else None,
        "torque": sim.u[idx].tolist(),
        "torque_min": sim.u_min[idx].tolist(),
        "torque_max": sim.u_max[idx].tolist(),
        "tool_xy": tool[:, :2].tolist(),
        "tool_xy_d": tool_d[:, :2].tolist(),
        "tool_xyz": tool.tolist() if tool.shape[1] == 3 else None,
        "tool_xyz_d": tool_d.tolist() if tool.shape[1] == 3 else None,
        "units": {"time": "s", "q": "rad", "qdot": "rad/s", "torque": "N m", "tool_xy": "m", "tool_xyz": "m"},
    }


# ---------------------------------------------------------------------------- documents
def _base(problem: Problem, run: _Run, *, status: str, message: str) -> dict[str, Any]:
    spec = run.spec
    notes = list(run.notes)
    if problem.robot_note:
        notes.append(problem.robot_note)
    return {
        "format": FORMAT,
        "status": status,
        "name": spec.name,
        "controller": spec.controller.type,
        "payload_mode": spec.payload.mode,
        "dlcc_kg": None,
        "nlp_dlcc_kg": None,
        "design_payload_kg": None,
        "solve_seconds": None,
        "verify_seconds": run.verify_seconds,
        "verification": None,
        "bounds": {"open_loop_dlcc_kg": None, "static_dlcc_kg": static_dlcc(problem)},
        "infeasibility": None,
        "binding": [],
        "message": message,
        "notes": notes,
        "stages": run.stages,
        "spec": spec.model_dump(mode="json"),
        "series": None,
        "gains": None,
        "versions": {"casadi": ca.__version__},
    }


def _infeasible(
    problem: Problem,
    run: _Run,
    ol: Transcription,
    mass: float,
    t0: float,
    attempt: NlpResult | None,
    bound_kg: float | None = None,
) -> dict[str, Any]:
    diag = _diagnose(problem, ol, mass, run)
    if bound_kg is not None:
        diag["reason"] = (
            f"a payload of {mass:g} kg exceeds the open-loop capacity of this path, {bound_kg:.4g} kg; "
            + diag["reason"]
        )
    out = _base(problem, run, status="infeasible", message=diag["reason"])
    out["infeasibility"] = diag
    out["bounds"]["open_loop_dlcc_kg"] = bound_kg if bound_kg is not None else (0.0 if mass == 0 else None)
    out["solve_seconds"] = time.perf_counter() - t0 - run.verify_seconds
    return out


def _diagnose(problem: Problem, ol: Transcription, mass: float, run: _Run) -> dict[str, Any]:
    """Name what binds: re-solve with the torque envelope removed (minimum effort) and report
    where the needed torque leaves the envelope most."""
    s = StageSettings((mass, mass), -1e6, 0.0, 0.0, 1.0, None, {"w": ol.initial_guess(mass)})
    r = run.nlp(ol, s, "diagnosis", run.report.fraction, 0.95)
    if not r.success:
        return {
            "reason": "the path cannot be followed within the tolerance and joint limits even with unlimited "
            "torque (check the joint limits, the final state and the tolerance)",
            "binding": [],
        }
    n = problem.dof
    t = problem.grid.node_times
    lo = -problem.stall - problem.slope * r.X[:, n:]
    hi = problem.stall - problem.slope * r.X[:, n:]
    over = np.maximum(r.U - hi, 0.0)
    under = np.maximum(lo - r.U, 0.0)
    binding = []
    for k in range(n):
        for name, excess, limit in (("upper", over[:, k], hi[:, k]), ("lower", under[:, k], lo[:, k])):
            if excess.max() > 1e-6:
                i = int(np.argmax(excess))
                binding.append(
                    {
                        "constraint": f"torque {name} limit",
                        "joint": k + 1,
                        "time": float(t[i]),
                        "needed_torque": float(r.U[i, k]),
                        "limit": float(limit[i]),
                        "excess": float(excess[i]),
                    }
                )
    binding.sort(key=lambda b: -b["excess"])
    if binding:
        b = binding[0]
        reason = (
            f"joint {b['joint']} needs {b['needed_torque']:.4g} N m at t = {b['time']:.3f} s where its "
            f"{b['constraint'].split()[1]} envelope allows {b['limit']:.4g} N m "
            f"(short by {b['excess']:.3g} N m) with a {mass:g} kg payload"
        )
    else:
        reason = "infeasible only in combination of constraints; no single torque limit stands out"
    return {"reason": reason, "binding": binding}


def _binding(problem: Problem, ol: Transcription, bound: NlpResult) -> list[dict[str, Any]]:
    """Constraints active at the open-loop capacity (what limits the payload), merged into
    time intervals per joint and kind."""
    n = problem.dof
    t = problem.grid.node_times
    qd = bound.X[:, n:]
    lo = -problem.stall - problem.slope * qd
    hi = problem.stall - problem.slope * qd
    tol_e = 1e-4 * problem.stall
    rows = []
    for k in range(n):
        for name, active in (
            ("torque upper limit", bound.U[:, k] >= hi[:, k] - tol_e[k]),
            ("torque lower limit", bound.U[:, k] <= lo[:, k] + tol_e[k]),
        ):
            rows += _intervals(t, active, name, k)
    if problem.reference.kind == "path":
        q_d, _, _ = problem.reference.sample(t)
        dev = np.abs(bound.X[:, :n] - q_d)
        for k in range(n):
            rows += _intervals(t, dev[:, k] >= problem.tolerance * (1 - 1e-4), "tracking tolerance", k)
    return rows[:20]


def _intervals(t: np.ndarray, active: np.ndarray, name: str, k: int) -> list[dict[str, Any]]:
    out = []
    i = 0
    while i < len(t):
        if active[i]:
            j = i
            while j + 1 < len(t) and active[j + 1]:
                j += 1
            out.append({"constraint": name, "joint": k + 1, "from": float(t[i]), "to": float(t[j])})
            i = j + 1
        else:
            i += 1
    return out
