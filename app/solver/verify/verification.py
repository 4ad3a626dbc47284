"""Independent verification: the exported gain table run AS DEPLOYED on an independent plant.

Nothing from the NLP is used here except the gain-table document: the controller is rebuilt
with :meth:`GainTable.from_document`, its ``g(x)`` uses the robot and payload the table was
designed for (what a controller on the arm would know), and the plant is an independent model
(:mod:`plants`: closed form or pinocchio, no code shared with the NLP's model) with the payload,
link masses, centres of mass and friction of the case being checked (the joints' nominal friction
from the table's ``actuators``, plus a case's unmodelled ``viscous_friction`` on top). By default the law runs as
the arm runs it (:mod:`sampled`): sampled at the table's rate, the torque computed once per tick
and held (zero-order hold), with the table's computation delay; ``hold = "continuous"`` keeps
the old continuous-time law (solve_ivp RK45, ``rtol <= 1e-8``) as a diagnostic.

Figures (rad, N m):

* ``max_tracking_error``: max over every integration step and joint of ``|q - q_d(t)|`` for
  paths; for point-to-point the final-point error ``max_k |q_k(t_f) - q_goal,k|``;
* ``max_torque_violation``: max over every integration step and joint of the distance of the
  commanded (held) torque outside the speed-dependent envelope at the actual speed (0 inside);
* ``max_spectral_radius``: the largest, over the table samples, spectral radius of the one-tick
  transition of the error dynamics linearised along the table's reference (see
  :func:`sampled.spectral_radii`);
* ``passed``: error <= tolerance, violation <= ``torque_tolerance`` x the largest stall torque
  (default :data:`ENVELOPE_ALLOWANCE`) and spectral radius < 1;
* ``tracking_error_per_joint``, ``torque_violation_per_joint``: the same maxima joint by joint
  (the pipeline grows each joint's design margins by its own overshoot);
* ``hold``, ``rate_hz``, ``delay``: how the table was run;
* ``utilisation``: rows ``{quantity, joint, worst, limit, ratio, unit}`` of the run's worst
  acceleration, jerk and torque rate (:mod:`motion_figures`) against the job's motion limits;
  ``passed`` is also False when a row is over its limit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.solver.gains.table import GainTable
from app.solver.parallel import forked_map
from app.solver.problem.load_limits import LoadLimits
from app.solver.problem.trajectories import Reference
from app.solver.robots.actuators import ENVELOPE_ALLOWANCE
from app.solver.robots.models import actuators_from_spec
from app.solver.verify.motion_figures import motion_rows
from app.solver.verify.plants import independent_plant
from app.solver.verify.sampled import SUBSTEPS, Simulation, simulate_continuous, simulate_zoh, table_spectral_radii
from app.solver.verify.utilisation import apply_row_limits, utilisation_rows

__all__ = ["Simulation", "figures", "robustness", "verify_table", "ROBUSTNESS_CASES"]


def figures(sim: Simulation, reference: Reference, tolerance: float, torque_limit: float) -> dict[str, Any]:
    n = reference.dof
    if len(sim.t) == 0:
        return {
            "max_tracking_error": None,
            "max_torque_violation": None,
            "passed": False,
            "message": f"simulation stopped early: {sim.message}",
        }
    q_d, _, _ = reference.sample(sim.t)
    q = sim.x[:, :n]
    if reference.kind == "point-to-point":
        per_joint = np.abs(q[-1] - reference.x_goal[:n])
        err = float(np.max(per_joint))
        where = reference.duration
        first_exit = None
    else:
        dev = np.abs(q - q_d)
        per_joint = np.max(dev, axis=0)
        outside = np.flatnonzero(np.max(dev, axis=1) > tolerance)
        first_exit = float(sim.t[outside[0]]) if outside.size else None
        k = int(np.argmax(np.max(dev, axis=1)))
        err = float(np.max(dev))
        where = float(sim.t[k])
    if sim.violation is not None:
        viol = sim.violation
    else:
        viol = np.maximum(0.0, np.maximum(sim.u - sim.u_max, sim.u_min - sim.u))
    v = float(np.max(viol)) if viol.size else 0.0
    if not sim.success:  # stopped early (diverged): figures over what was simulated
        err = max(err, float(np.max(np.abs(q[-1] - q_d[-1]))))
    passed = bool(sim.success and np.isfinite(err) and err <= tolerance and v <= torque_limit)
    out = {
        "max_tracking_error": err,
        "max_tracking_error_time": where,
        "leaves_tolerance_at": first_exit,
        "max_torque_violation": v,
        "passed": passed,
        "tracking_error_per_joint": [float(e) for e in per_joint],
        "torque_violation_per_joint": [float(e) for e in (np.max(viol, axis=0) if viol.size else np.zeros(n))],
    }
    if v > 0:
        i, j = np.unravel_index(int(np.argmax(viol)), viol.shape)
        out["max_torque_violation_joint"] = int(j) + 1
        out["max_torque_violation_time"] = float(sim.t[i])
    if not sim.success:
        out["message"] = f"simulation stopped early: {sim.message}"
        out["simulated_until"] = float(sim.t[-1])
    return out


def verify_table(
    gains_doc: dict[str, Any],
    reference: Reference,
    tolerance: float,
    *,
    plant_payload: float | None = None,
    mass_factor: float = 1.0,
    com_shift: float = 0.0,
    viscous_friction: float = 0.0,
    x0_offset: float = 0.0,
    rtol: float = 1e-8,
    torque_tolerance: float = ENVELOPE_ALLOWANCE,
    sample_rate: float = 1000.0,
    hold: str | None = None,
    delay: int | None = None,
    rate_hz: float | None = None,
    spectral_radius: bool = True,
    load_limits: LoadLimits | None = None,
    motion_limits: dict[str, Any] | None = None,
    law: Callable[[float, np.ndarray], np.ndarray] | None = None,
) -> tuple[dict[str, Any], Simulation]:
    """Run a gain-table document on the (possibly perturbed) independent plant; figures and run.

    ``hold``, ``delay`` and ``rate_hz`` default to the table's own (``sampled`` in the document;
    ZOH, no delay, the table's rate); ``sample_rate`` (Hz) and ``rtol`` only matter for the
    continuous diagnostic (its output grid and solve_ivp tolerance). ``spectral_radius=False``
    skips the sampled-loop spectral radius (reported as None, not part of ``passed``). ``law``
    ``(t_k, x) -> u`` (N m) runs another implementation of the table's law in the as-deployed
    loop (the exported C library; ZOH only; the spectral radius stays the table's).
    ``load_limits``: the job's flange and RMS limits, measured into ``utilisation``
    (:func:`utilisation.utilisation_rows`); ``motion_limits`` (per quantity, one value per joint or
    None; ``MotionLimits.document()``): the limits the run's acceleration, jerk and torque rate are
    checked against (:func:`motion_figures.motion_rows`). A row over its limit fails ``passed``."""
    table = GainTable.from_document(gains_doc)
    hold = hold or table.hold
    delay = table.delay if delay is None else int(delay)
    rate = float(rate_hz or table.rate_hz)
    plant = independent_plant(
        table.robot,
        actuators=table.actuators,
        link_mass_factor=mass_factor,
        com_shift=com_shift,
        viscous_friction=viscous_friction,
    )
    actuators = actuators_from_spec(table.actuators)
    payload = table.payload_kg if plant_payload is None else plant_payload
    n = plant.dof
    x0 = reference.x0.copy()
    x0[:n] += x0_offset
    if hold == "continuous":
        steps = max(2, int(round(reference.duration * sample_rate)) + 1)
        t_out = np.linspace(0.0, reference.duration, steps)
        sim = simulate_continuous(table, plant, payload, actuators, x0, reference.duration, t_out, rtol=rtol)
    else:
        sim = simulate_zoh(table, plant, payload, actuators, x0, reference.duration, rate_hz=rate, delay=delay, law=law)
    limit = torque_tolerance * max(a.joint_stall_torque for a in actuators)
    fig = figures(sim, reference, tolerance, limit)
    x_lin = None if np.any(table.x_ref) else _ticks_of(sim, table)
    if not spectral_radius:
        radius = None  # not asked for (scenario runs: the nominal table's radius is the figure)
    elif x_lin is not None and len(x_lin) != len(table.time):
        radius = float("inf")  # stopped early: no motion to linearise along
    else:
        radius = float(np.max(table_spectral_radii(table, plant, payload, rate_hz=rate, hold=hold, delay=delay,
                                                   x_lin=x_lin)))  # fmt: skip
    fig.update({"hold": hold, "rate_hz": rate, "delay": delay, "max_spectral_radius": radius})
    fig["simulation"] = (
        f"as deployed: law sampled at {rate:g} Hz, torque held between ticks (zero-order hold), delay {delay},"
        f" classical RK4 with {SUBSTEPS} steps per tick on the independent plant ({type(plant).__name__})"
        if hold == "zoh"
        else f"continuous-time law (diagnostic), scipy solve_ivp RK45 rtol {rtol:g} on the independent plant"
    )
    fig["passed"] = bool(fig["passed"] and (radius is None or radius < 1.0))
    gear = np.array([a.gear_ratio for a in actuators])
    step = SUBSTEPS if hold == "zoh" else 1
    rows = utilisation_rows(sim, table.robot, plant, payload, load_limits, gear)
    fig.setdefault("utilisation", []).extend([*rows, *motion_rows(sim, plant, payload, motion_limits, step)])
    apply_row_limits(fig)
    return fig, sim


def _ticks_of(sim: Simulation, table: GainTable) -> np.ndarray:
    """The simulated state at the table's sample times (for tables without a reference)."""
    if len(sim.t) == 0 or sim.t[-1] < table.time[-1] - 1e-9:
        return np.zeros((0, 2 * table.dof))
    return np.stack([np.interp(table.time, sim.t, sim.x[:, j]) for j in range(sim.x.shape[1])], axis=1)


ROBUSTNESS_CASES = (
    ("payload +5%", {"payload_factor": 1.05}),
    ("link masses +5%", {"mass_factor": 1.05}),
    ("link masses -5%", {"mass_factor": 0.95}),
    ("initial angles +0.01 rad", {"x0_offset": 0.01}),
)


def robustness(
    gains_doc: dict[str, Any],
    reference: Reference,
    tolerance: float,
    rtol: float = 1e-8,
    torque_tolerance: float = ENVELOPE_ALLOWANCE,
) -> list[dict[str, Any]]:
    """The perturbed plants, each run as deployed (the table's hold, rate and delay), side by side
    in forked processes (:func:`parallel.forked_map`)."""
    m = float(gains_doc["payload_kg"])

    def one(named: tuple[str, dict[str, float]]) -> dict[str, Any]:
        name, case = named
        fig, _ = verify_table(
            gains_doc,
            reference,
            tolerance,
            plant_payload=m * case.get("payload_factor", 1.0),
            mass_factor=case.get("mass_factor", 1.0),
            x0_offset=case.get("x0_offset", 0.0),
            rtol=rtol,
            torque_tolerance=torque_tolerance,
        )
        return {"case": name, **fig}

    return forked_map(one, list(ROBUSTNESS_CASES))
