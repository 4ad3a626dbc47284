"""The result document of a run, and the words and figures in it.

Builds the :class:`~app.schemas.result.ResultDocument` (README, "The result document"): the
common fields of every outcome (:func:`document`), the verified or failed controller
(:func:`controller_document`), what binds at the open-loop capacity (:func:`binding_intervals`),
why a fixed payload cannot be carried (:func:`infeasibility`), the messages, and the time series
of the verification simulation (:func:`series`). Nothing here solves an NLP or simulates.
Units: kg, s, rad, N m; joints are numbered from 1.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from app.schemas.gains import GainTableDocument
from app.schemas.result import (
    Attempt,
    BindingInterval,
    BindingPoint,
    Bounds,
    Infeasibility,
    NominalVerification,
    ResultDocument,
    ResultStatus,
)
from app.schemas.series import Series
from app.solver.gains.table import GainTable
from app.solver.nlp.intervals import MAX_BINDING_INTERVALS, intervals
from app.solver.nlp.stage import NlpResult
from app.solver.problem.build import Problem
from app.solver.problem.static_bound import static_dlcc
from app.solver.run import Run
from app.solver.verify.verification import Simulation

FORMAT = "dlcc-result/1"
SERIES_POINTS = 400  # about this many samples of the verification simulation


def document(problem: Problem, run: Run, *, status: ResultStatus | str, message: str) -> ResultDocument:
    """The fields every result has; the outcome-specific ones are set by the caller."""
    spec = run.spec
    notes = list(run.notes)
    if problem.robot_note:
        notes.append(problem.robot_note)
    return ResultDocument(
        format=FORMAT,
        status=ResultStatus(status),
        name=spec.name,
        controller=spec.controller.type,
        payload_mode=spec.payload.mode,
        verify_seconds=run.verify_seconds,
        bounds=Bounds(open_loop_dlcc_kg=None, static_dlcc_kg=static_dlcc(problem)),
        message=message,
        notes=notes,
        stages=run.stages,
        spec=spec.model_dump(mode="json"),
        versions={"casadi": ca.__version__},
    )


def controller_document(
    problem: Problem,
    run: Run,
    table: GainTable,
    checks: dict[str, Any],
    payload: float,
    bound: NlpResult,
    gains: dict[str, Any],
) -> ResultDocument:
    """The result of a controller that was verified (``checks`` with its robustness cases):
    ``dlcc_kg`` is ``payload`` if it passed, else ``None``; the status is ``succeeded`` either
    way (the verification says whether it holds)."""
    passed = bool(checks["passed"])
    out = document(problem, run, status=ResultStatus.succeeded, message=verification_words(checks, problem.tolerance))
    galerkin = run.spec.controller.type == "hjb-galerkin"
    out.dlcc_kg = payload if passed else None
    out.nlp_dlcc_kg = payload if galerkin else bound.payload
    out.design_payload_kg = payload
    out.verification = NominalVerification.model_validate(checks)
    out.verify_seconds = run.verify_seconds
    out.gains = GainTableDocument.model_validate(gains)
    out.series = Series.model_validate(series(problem, run.last_simulation, table))
    return out


def attempts(records: list[dict[str, Any]]) -> list[Attempt]:
    """The design attempts (records built by :mod:`app.solver.design.tracking`) as typed entries."""
    return [Attempt.model_validate(r) for r in records]


def infeasible_document(
    problem: Problem, run: Run, diagnosis: Infeasibility, mass: float, bound_kg: float | None
) -> ResultDocument:
    """A fixed payload of ``mass`` kg that cannot be carried; ``bound_kg`` the open-loop
    capacity if it was computed (the payload exceeds it)."""
    if bound_kg is not None:
        diagnosis.reason = (
            f"a payload of {mass:g} kg exceeds the open-loop capacity of this path, {bound_kg:.4g} kg; "
            + diagnosis.reason
        )
    out = document(problem, run, status=ResultStatus.infeasible, message=diagnosis.reason)
    out.infeasibility = diagnosis
    out.bounds.open_loop_dlcc_kg = bound_kg if bound_kg is not None else (0.0 if mass == 0 else None)
    return out


# ---------------------------------------------------------------------------- words
def verification_words(checks: dict[str, Any], tolerance: float) -> str:
    """The message of a verified controller: its worst figures, or what failed."""
    if checks["passed"]:
        return (
            f"verified: worst tracking error {checks['max_tracking_error']:.4g} rad (tolerance {tolerance:g}),"
            f" worst torque violation {checks['max_torque_violation']:.3g} N m"
        )
    return "the controller does not pass independent verification: " + failure_words(checks, tolerance)


def failure_words(checks: dict[str, Any], tolerance: float) -> str:
    """Where a failed verification leaves the tolerance band and the torque envelope."""
    if checks.get("max_tracking_error") is None:
        return checks.get("message", "simulation failed")
    parts = []
    if checks["max_tracking_error"] > tolerance:
        parts.append(
            f"tracking error reaches {checks['max_tracking_error']:.4g} rad"
            f" at t = {checks.get('max_tracking_error_time', 0):.3f} s"
            f" (tolerance {tolerance:g})"
        )
    if checks["max_torque_violation"] > checks.get("torque_limit", 0):
        parts.append(
            f"joint {checks.get('max_torque_violation_joint')} torque leaves its envelope by"
            f" {checks['max_torque_violation']:.3g} N m at t = {checks.get('max_torque_violation_time', 0):.3f} s"
        )
    return "; ".join(parts) or "see figures"


UNLIMITED_TORQUE_WORDS = (
    "the path cannot be followed within the tolerance and joint limits even with unlimited "
    "torque (check the joint limits, the final state and the tolerance)"
)


# ---------------------------------------------------------------------------- what binds
def infeasibility(problem: Problem, unlimited: NlpResult, mass: float) -> Infeasibility:
    """What binds for a ``mass`` kg payload: from the minimum-effort solve with the torque
    envelope removed (``unlimited``), where the needed torque leaves the envelope, per joint and
    side at its worst instant, largest excess first."""
    if not unlimited.success:
        return Infeasibility(reason=UNLIMITED_TORQUE_WORDS, binding=[])
    t = problem.grid.node_times
    lo, hi = problem.envelope(unlimited.X[:, problem.dof :])
    over = np.maximum(unlimited.U - hi, 0.0)
    under = np.maximum(lo - unlimited.U, 0.0)
    binding = []
    for k in range(problem.dof):
        for side, excess, limit in (("upper", over[:, k], hi[:, k]), ("lower", under[:, k], lo[:, k])):
            if excess.max() > 1e-6:
                i = int(np.argmax(excess))
                binding.append(
                    BindingPoint(
                        constraint=f"torque {side} limit",
                        joint=k + 1,
                        time=float(t[i]),
                        needed_torque=float(unlimited.U[i, k]),
                        limit=float(limit[i]),
                        excess=float(excess[i]),
                    )
                )
    binding.sort(key=lambda b: -b.excess)
    if not binding:
        return Infeasibility(
            reason="infeasible only in combination of constraints; no single torque limit stands out", binding=[]
        )
    b = binding[0]
    reason = (
        f"joint {b.joint} needs {b.needed_torque:.4g} N m at t = {b.time:.3f} s where its "
        f"{b.constraint.split()[1]} envelope allows {b.limit:.4g} N m "
        f"(short by {b.excess:.3g} N m) with a {mass:g} kg payload"
    )
    return Infeasibility(reason=reason, binding=binding)


def binding_intervals(problem: Problem, bound: NlpResult) -> list[BindingInterval]:
    """Constraints active at the open-loop capacity (what limits the payload), merged into time
    intervals per joint and kind: a torque within 1e-4 of the stall torque of its envelope, and
    (paths) a tracking deviation within 1e-4 relative of the tolerance. At most 20."""
    n = problem.dof
    t = problem.grid.node_times
    lo, hi = problem.envelope(bound.X[:, n:])
    tol_e = 1e-4 * problem.stall
    rows = []
    for k in range(n):
        for name, active in (
            ("torque upper limit", bound.U[:, k] >= hi[:, k] - tol_e[k]),
            ("torque lower limit", bound.U[:, k] <= lo[:, k] + tol_e[k]),
        ):
            rows += intervals(t, active, name, k)
    if problem.reference.kind == "path":
        q_d, _, _ = problem.reference.sample(t)
        deviation = np.abs(bound.X[:, :n] - q_d)
        for k in range(n):
            rows += intervals(t, deviation[:, k] >= problem.tolerance * (1 - 1e-4), "tracking tolerance", k)
    return rows[:MAX_BINDING_INTERVALS]


# ---------------------------------------------------------------------------- series
ARM_FRAMES = 6  # instants at which the series carries the arm's joint positions (3-D drawing)


def arm_frames(problem: Problem, t: np.ndarray, q: np.ndarray) -> dict[str, Any]:
    """The arm's joint and tool positions (m, base frame) at ``ARM_FRAMES`` instants of the run, so
    pages draw a spatial arm without building its model (the worker has it already)."""
    picks = np.unique(np.linspace(0, len(t) - 1, ARM_FRAMES).round().astype(int))
    return {
        "time": [float(t[i]) for i in picks],
        "points": [np.asarray(problem.arm.link_points(q[i]), dtype=float).tolist() for i in picks],
    }


def series(problem: Problem, sim: Simulation, table: GainTable) -> dict[str, Any]:
    """About 400 samples of the verification simulation (always with its last point): states,
    desired states, the table's reference (error-coordinate and open-loop tables), torques and
    their envelope, and the tool point."""
    n = problem.dof
    step = max(1, int(round(len(sim.t) / SERIES_POINTS)))
    idx = np.arange(0, len(sim.t), step)
    if idx[-1] != len(sim.t) - 1:
        idx = np.append(idx, len(sim.t) - 1)
    t = sim.t[idx]
    q_d, qd_d, _ = problem.reference.sample(t)
    x = sim.x[idx]
    tool = np.asarray(problem.arm.tool_position.map(len(t))(x[:, :n].T)).T
    tool_d = np.asarray(problem.arm.tool_position.map(len(t))(q_d.T)).T
    ref = np.array([table.sample(ti)[2] for ti in t])
    spatial = tool.shape[1] == 3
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
        "tool_xyz": tool.tolist() if spatial else None,
        "tool_xyz_d": tool_d.tolist() if spatial else None,
        "arm_frames": arm_frames(problem, t, x[:, :n]) if spatial else None,
        "units": {"time": "s", "q": "rad", "qdot": "rad/s", "torque": "N m", "tool_xy": "m", "tool_xyz": "m"},
    }


SCENARIO_KEYS = (
    "case",
    "payload_kg",
    "passed",
    "max_tracking_error",
    "max_torque_violation",
    "max_torque_violation_joint",
    "max_torque_violation_time",
    "max_spectral_radius",
    "leaves_tolerance_at",
    "message",
    "error_series",
)


def robust_summary(
    checks: dict[str, Any] | None, sensitivity: np.ndarray, records: list[Attempt] | None
) -> dict[str, Any]:
    """The ``robust`` block's design part: every scenario's figures (compact), whether all
    passed, the worst figures over them, and the torque sensitivity the margins were sized from."""
    cases = (checks or {}).get("scenarios", [])
    out: dict[str, Any] = {
        "scenarios": [{k: c.get(k) for k in SCENARIO_KEYS} for c in cases],
        "passed": bool(checks and checks.get("passed")),
        "worst_tracking_error": (checks or {}).get("worst_max_tracking_error"),
        "worst_torque_violation": (checks or {}).get("worst_max_torque_violation"),
        "worst_spectral_radius": (checks or {}).get("worst_max_spectral_radius"),
        "torque_sensitivity": [float(v) for v in sensitivity],
        "design": "one motion whose inverse dynamics stay inside the envelope for every vertex of the mass box (also "
        "over a held tick), tolerance margin grown by initial_angle, torque margins grown where a run left the "
        "envelope; every scenario verified as deployed (torque_sensitivity: worst-case torque change, N m)",
    }
    if records is not None:
        out["attempts"] = [a.model_dump(mode="json") for a in records]
    return out


def slim_robust_records(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Robust attempts as attempt records: the worst-case figures, without the nested nominal
    figures and scenario list (those are in ``robust.scenarios``), plus how many scenarios passed."""
    out = []
    for r in records:
        checks = r.get("verification")
        if checks is not None:
            cases = checks.get("scenarios", [])
            checks = {k: v for k, v in checks.items() if k not in ("scenarios", "nominal_checks", "violation_profile")}
            checks["scenarios_passed"] = sum(bool(c.get("passed")) for c in cases)
            checks["scenarios_total"] = len(cases)
            r = {**r, "verification": checks}
        out.append(r)
    return out
