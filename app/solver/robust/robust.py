"""Model error and a robust capacity: the scenario set, the robust bound, the design margins.

A real arm's masses are known to a few per cent, its payload is only roughly what the rating
says, and it starts a little off the path. The job field ``uncertainty`` describes that set:

* ``payload`` p (fraction): the real payload is anywhere in ``[1 - p, 1 + p] x`` the rated one;
* ``link_mass`` (fraction): every link mass and rotational inertia x ``1 -/+ link_mass``;
* ``com`` (m): every link's centre of mass moved ``-/+ com`` along its link;
* ``initial_angle`` (rad): the arm starts at ``q_d(0) -/+ initial_angle`` (every joint);
* ``viscous_friction`` (N m s/rad, >= 0): unmodelled joint friction ``b qdot``, in ``[0, b]``, on
  top of the actuators' nominal friction (``ActuatorSpec.viscous``, ``coulomb``), which the NLP's
  model, the plants and the feedforward all carry;
* ``samples``: random plants drawn uniformly inside that box (``seed``), besides the corners.

Corners are the combinations of the extreme values of the parameters that are non-zero
(at most ``2^5 = 32``). The initial-angle offset moves every joint the same way; the random
samples draw a sign and size per joint.

**Robust bound.** No single controller can carry more than the smallest open-loop bound over the
plants it must serve, and the real payload may be ``1 + p`` times the rating::

    robust_bound_kg = min over plant corners (link mass, com, initial angle) of the open-loop
                      bound, / (1 + p).

(The friction corners are left out of the bound: the NLP model carries the actuators' nominal
friction, not this unmodelled friction on top of it; so are centre-of-mass shifts of URDF arms,
which the NLP's URDF model cannot move. Leaving corners out only makes the minimum larger, so it
stays a valid upper bound.)

**Robust design** (:mod:`tracking`): the same design loop as the nominal controller, with torque
margins sized from the worst-case torque change along the motion (:func:`torque_sensitivity`:
the inverse dynamics of every corner plant along the designed motion, against the nominal one),
a tolerance margin that leaves room for the initial offset, and verification on every scenario;
the next attempt grows each joint's margins by the worst overshoot over the scenarios.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from app.solver.parallel import forked_map
from app.solver.problem.build import Problem
from app.solver.robots.arms import PlanarArm
from app.solver.verify.plants import forward_dynamics_many, independent_plant, mass_matrices
from app.solver.verify.verification import verify_table


@dataclass(frozen=True)
class Uncertainty:
    """The numeric form of the job's ``uncertainty`` field (units in the module docstring)."""

    payload: float = 0.0
    link_mass: float = 0.0
    com: float = 0.0
    initial_angle: float = 0.0
    viscous_friction: float = 0.0
    samples: int = 0
    seed: int = 0

    @property
    def empty(self) -> bool:
        return not any((self.payload, self.link_mass, self.com, self.initial_angle, self.viscous_friction))


@dataclass(frozen=True)
class Scenario:
    """One plant of the set: factors and offsets applied to the nominal model."""

    name: str
    payload_factor: float = 1.0
    link_mass_factor: float = 1.0
    com_shift: float = 0.0  # m, along each link
    x0_offset: tuple[float, ...] = field(default_factory=tuple)  # rad per joint (empty = none)
    viscous_friction: float = 0.0  # N m s/rad

    def initial_offset(self, dof: int) -> np.ndarray:
        return np.zeros(dof) if not self.x0_offset else np.asarray(self.x0_offset, dtype=float)

    @property
    def plant_key(self) -> tuple[float, float, tuple[float, ...]]:
        """What the open-loop bound depends on (the payload factor and friction do not enter it)."""
        return (self.link_mass_factor, self.com_shift, self.x0_offset)


def _label(parts: list[str]) -> str:
    return ", ".join(parts) if parts else "nominal"


def corners(u: Uncertainty, dof: int) -> list[Scenario]:
    """Every combination of the extreme values of the non-zero parameters."""
    axes: list[list[tuple[str, dict]]] = []
    if u.payload:
        axes.append(
            [
                (f"payload -{u.payload:.3g}", {"payload_factor": 1 - u.payload}),
                (f"payload +{u.payload:.3g}", {"payload_factor": 1 + u.payload}),
            ]
        )
    if u.link_mass:
        axes.append(
            [
                (f"links -{u.link_mass:.3g}", {"link_mass_factor": 1 - u.link_mass}),
                (f"links +{u.link_mass:.3g}", {"link_mass_factor": 1 + u.link_mass}),
            ]
        )
    if u.com:
        axes.append([(f"com -{u.com:.3g} m", {"com_shift": -u.com}), (f"com +{u.com:.3g} m", {"com_shift": u.com})])
    if u.initial_angle:
        a = u.initial_angle
        axes.append([(f"q0 -{a:.3g} rad", {"x0_offset": (-a,) * dof}), (f"q0 +{a:.3g} rad", {"x0_offset": (a,) * dof})])
    if u.viscous_friction:
        axes.append(
            [("no friction", {}), (f"friction {u.viscous_friction:.3g}", {"viscous_friction": u.viscous_friction})]
        )
    out = []
    for combo in itertools.product(*axes):
        kwargs: dict = {}
        for _, k in combo:
            kwargs.update(k)
        out.append(Scenario(_label([name for name, _ in combo]), **kwargs))
    return out


def samples(u: Uncertainty, dof: int) -> list[Scenario]:
    """``u.samples`` plants drawn uniformly inside the box (reproducible from ``u.seed``)."""
    rng = np.random.default_rng(u.seed)
    out = []
    for i in range(u.samples):
        pf, lf, cs = (
            1 + u.payload * rng.uniform(-1, 1),
            1 + u.link_mass * rng.uniform(-1, 1),
            u.com * rng.uniform(-1, 1),
        )
        x0 = tuple(float(v) for v in u.initial_angle * rng.uniform(-1, 1, dof)) if u.initial_angle else ()
        out.append(Scenario(f"sample {i + 1}", pf, lf, cs, x0, u.viscous_friction * float(rng.uniform(0, 1))))
    return out


def scenarios(u: Uncertainty, dof: int) -> list[Scenario]:
    """Corners, then random samples: every plant the robust controller must serve."""
    return corners(u, dof) + samples(u, dof)


def plant_corners(u: Uncertainty, dof: int, planar: bool = True) -> list[Scenario]:
    """The distinct corner plants of the open-loop bound (payload factor and friction removed;
    centre-of-mass shifts too for URDF arms)."""
    seen: dict = {}
    for s in corners(replace(u, payload=0.0, viscous_friction=0.0, com=u.com if planar else 0.0), dof):
        seen.setdefault(s.plant_key, s)
    return list(seen.values())


def robust_bound(corner_bounds: list[float | None], payload: float) -> float | None:
    """``min(corner bounds) / (1 + p)``; ``None`` when some corner has no feasible motion."""
    if not corner_bounds or any(b is None for b in corner_bounds):
        return None
    return min(corner_bounds) / (1.0 + payload)  # type: ignore[type-var]


def torque_sensitivity(
    inverse_dynamics, x: np.ndarray, a: np.ndarray, payload: float, u: Uncertainty, dof: int
) -> np.ndarray:
    """Worst-case torque change (N m, per joint) along a motion over the scenario corners.

    ``inverse_dynamics(scenario, q, qdot, qddot, payload) -> tau`` (arrays of shape (T, n)) is
    the model of each corner plant; ``x`` (T, 2n) and ``a`` (T, n) the designed motion. The result
    is ``max_t max_corners |tau_c(t) - tau_nominal(t)|``: the torque the feedback must find on
    top of the feedforward when the plant is that corner, i.e. the torque margin it needs.
    """
    q, qd = x[:, :dof], x[:, dof:]
    nominal = inverse_dynamics(Scenario("nominal"), q, qd, a, payload)
    worst = np.zeros(dof)
    for s in corners(replace(u, initial_angle=0.0), dof):
        tau = inverse_dynamics(s, q, qd, a, payload * s.payload_factor) + s.viscous_friction * qd
        worst = np.maximum(worst, np.max(np.abs(tau - nominal), axis=0))
    return worst


def mass_corners(u: Uncertainty) -> tuple[tuple[float, float], ...]:
    """(link-mass factor, payload factor) at the vertices of the mass box: the corner plants the
    robust design's NLP keeps inside the envelope (``held_envelope``: ``env_set``)."""
    links = (1 - u.link_mass, 1 + u.link_mass) if u.link_mass else (1.0,)
    payloads = (1 - u.payload, 1 + u.payload) if u.payload else (1.0,)
    return tuple((f, p) for f in links for p in payloads if (f, p) != (1.0, 1.0))


def uncertainty_of(spec: object) -> Uncertainty:
    """The numeric form of a job's ``uncertainty`` field (``None``: the empty set)."""
    if spec is None:
        return Uncertainty()
    return Uncertainty(**spec.model_dump())  # type: ignore[attr-defined]


def perturbed_problem(problem: Problem, s: Scenario) -> Problem:
    """The NLP problem of a corner plant: link masses and inertias scaled, (planar) centres of
    mass moved along their links, the arm starting ``x0_offset`` off the path."""
    arm = problem.arm.scaled(s.link_mass_factor)
    if s.com_shift:
        if not isinstance(arm, PlanarArm):
            raise ValueError("centre-of-mass shifts of the NLP model are for planar arms only")
        arm = replace(arm, links=tuple(replace(lk, com=lk.com + s.com_shift) for lk in arm.links))
    reference = problem.reference
    if s.x0_offset:
        reference = replace(reference, initial_offset=s.initial_offset(problem.dof))
    return replace(problem, arm=arm, reference=reference)


def plant_inverse_dynamics(robot_doc: dict, actuators: list[dict] | None = None):
    """``(scenario, q, qdot, qddot, payload) -> tau`` (arrays (T, n), N m) of the independent plant
    of each scenario, with the joints' nominal friction of ``actuators`` (the scenario's
    unmodelled friction is not in it: :func:`torque_sensitivity` adds it), for the design margins."""
    plants: dict = {}

    def inverse_dynamics(s: Scenario, q: np.ndarray, qd: np.ndarray, a: np.ndarray, payload: float) -> np.ndarray:
        key = (s.link_mass_factor, s.com_shift)
        if key not in plants:
            plants[key] = independent_plant(
                robot_doc, actuators=actuators, link_mass_factor=s.link_mass_factor, com_shift=s.com_shift
            )
        plant = plants[key]
        free = a - forward_dynamics_many(plant, q, qd, np.zeros_like(a), payload)  # tau = D (qdd - fd(q, qd, 0))
        return (mass_matrices(plant, q, payload) @ free[:, :, None])[:, :, 0]

    return inverse_dynamics


def verify_scenarios(
    gains: dict, problem: Problem, cases: list[Scenario], torque_tolerance: float
) -> list[dict]:
    """Every scenario run as deployed on its independent plant (side by side in forked processes,
    :func:`parallel.forked_map`); one figures dict each, with ``case`` (its name) and the
    scenario's ``payload_kg``."""
    rated = float(gains["payload_kg"])

    def one(s: Scenario) -> dict:
        checks, sim = verify_table(
            gains,
            problem.reference,
            problem.tolerance,
            plant_payload=rated * s.payload_factor,
            mass_factor=s.link_mass_factor,
            com_shift=s.com_shift,
            viscous_friction=s.viscous_friction,
            x0_offset=s.initial_offset(problem.dof),
            torque_tolerance=torque_tolerance,
            spectral_radius=False,  # the nominal table's radius is the figure; each would cost a run
        )
        series = {"error_series": error_series(sim, problem), "violation_series": violation_series(sim, problem)}
        return {"case": s.name, "payload_kg": rated * s.payload_factor, **checks, **series}

    return forked_map(one, cases)


PROFILE_BINS = 400  # time bins of the measured torque excess (see violation_series)


def violation_series(sim: object, problem: Problem) -> np.ndarray:
    """The torque excess outside the envelope (N m, >= 0) binned in time: (PROFILE_BINS, n), the
    largest excess of each joint in each of ``PROFILE_BINS`` equal bins of the motion."""
    n, duration = problem.dof, problem.reference.duration
    out = np.zeros((PROFILE_BINS, n))
    t, v = sim.t, sim.violation  # type: ignore[attr-defined]
    if v is None or len(t) == 0:
        return out
    b = np.minimum((np.asarray(t) / duration * PROFILE_BINS).astype(int), PROFILE_BINS - 1)
    np.maximum.at(out, b, np.asarray(v))
    return out


def error_series(sim: object, problem: Problem, points: int = 200) -> dict[str, list[float]]:
    """The worst joint's tracking error ``max_k |q_k - q_d,k|`` (rad) over time (s), thinned to
    about ``points`` samples (for the error-tube plot over the scenarios)."""
    t, x = sim.t, sim.x  # type: ignore[attr-defined]
    if len(t) == 0:
        return {"time": [], "error": []}
    idx = np.unique(np.linspace(0, len(t) - 1, min(points, len(t))).round().astype(int))
    q_d = problem.reference.sample(t[idx])[0]
    err = np.max(np.abs(x[idx, : problem.dof] - q_d), axis=1)
    return {"time": [float(v) for v in t[idx]], "error": [float(v) for v in err]}


def worst_case(nominal: dict, cases: list[dict]) -> dict:
    """The nominal figures with the worst of every scenario folded in: ``passed`` only if every
    run passed, per-joint maxima over all of them (what the next design attempt grows its
    margins by), and the scenario list under ``scenarios``."""
    runs = [nominal, *cases]
    out = dict(nominal)
    out["nominal_checks"] = nominal
    out["passed"] = all(bool(r.get("passed")) for r in runs)
    for key in ("tracking_error_per_joint", "torque_violation_per_joint"):
        rows = [r[key] for r in runs if r.get(key) is not None]
        if rows:
            out[key] = [float(v) for v in np.max(np.asarray(rows, dtype=float), axis=0)]
    for key in ("max_tracking_error", "max_torque_violation", "max_spectral_radius"):
        values = [r[key] for r in runs if r.get(key) is not None]
        out[f"worst_{key}"] = max(values) if values else None
    out["scenarios"] = cases
    return out
