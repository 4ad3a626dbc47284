"""How much solver time a job asks for, estimated from its document before anything runs.

The service refuses a job (``DLCC_MAX_JOB_WORK``) or a study (``DLCC_MAX_STUDY_WORK``, the sum
over its points) whose estimate is over the cap, naming the field that contributes most. The
estimate is in CPU seconds of one core and is deliberately simple, so that a user can redo it:

* **solves**: the open-loop bound plus two stages per design attempt (:func:`planned_solves`, times
  the bisection steps), plus, with an ``uncertainty`` box, one open-loop bound per corner plant
  and a robust design carrying every corner; each solve costs
  :data:`SOLVE_SECONDS` x elements x collocation points x joints^3 (the KKT factorisation grows
  with the mesh and with the cube of the joint count);
* **verification runs**: the nominal as-deployed run, the four perturbed plants when
  ``verification.robustness`` is on, and every corner and random sample of the uncertainty box;
  each costs :data:`VERIFY_SECONDS` x gain-table rows x joints^2.

Every design attempt the document allows is counted, so the figure is an upper estimate: for
``examples/seed-harmonic.json`` 21 s against ~7 s measured, for ``examples/ur5.json`` 5.6 min
against ~1.2 min.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.schemas.controller import HjbTrackingController
from app.schemas.job import JobDocument
from app.schemas.payload import MaximizePayload

SOLVE_SECONDS = 1.0e-3  # s per (element x collocation point x joint^3) of one NLP solve
VERIFY_SECONDS = 6.0e-4  # s per (gain-table row x joint^2) of one as-deployed run
ROBUSTNESS_CASES = 4  # the report-only perturbed plants of verification.robustness


@dataclass(frozen=True)
class Work:
    """A job's estimated work: ``solves`` NLP solves of ``solve_seconds`` in all, ``runs``
    verification runs of ``verify_seconds`` in all (CPU seconds)."""

    solves: int
    solve_seconds: float
    runs: int
    verify_seconds: float

    @property
    def seconds(self) -> float:
        return self.solve_seconds + self.verify_seconds

    @property
    def biggest_field(self) -> str:
        """The field to change to cut the estimate most."""
        return "discretization.elements" if self.solve_seconds >= self.verify_seconds else "controller.rate_hz"


def planned_solves(job: JobDocument) -> int:
    """NLP solves a job may run at most: the open-loop bound, then two stages (margin, design)
    per design attempt; bisection multiplies each by its bracketing and halving steps."""
    # only the tracking design retries (backing off the payload); the other controllers design once
    attempts = job.controller.max_attempts if isinstance(job.controller, HjbTrackingController) else 1
    stages = 1 + 2 * attempts
    payload = job.payload
    if isinstance(payload, MaximizePayload) and payload.method == "bisection":
        from app.solver.pipeline import BISECTION_RTOL

        steps = 1 + math.ceil(math.log2(max(payload.max_mass, 1.0))) + 1 + math.ceil(-math.log2(BISECTION_RTOL))
        return stages * steps
    return stages


def _corners(job: JobDocument) -> tuple[int, int]:
    """(corner plants of the robust bound, corners of the whole box) of the job's uncertainty."""
    u = job.uncertainty
    if u is None:
        return 0, 0
    plant = sum(1 for v in (u.link_mass, u.com, u.initial_angle) if v)
    box = plant + sum(1 for v in (u.payload, u.viscous_friction) if v)
    return (2**plant if plant else 0), (2**box if box else 0)


def job_work(job: JobDocument, joints: int, rows: int) -> Work:
    """The estimate of ``job`` (``joints``: its DOF; ``rows``: its gain-table rows)."""
    mesh = job.discretization.elements * job.discretization.degree
    per_solve = SOLVE_SECONDS * mesh * joints**3
    plant_corners, box_corners = _corners(job)
    solves = planned_solves(job)
    solve_seconds = solves * per_solve
    if plant_corners:
        solves += plant_corners
        solve_seconds += plant_corners * per_solve + 2 * plant_corners * per_solve  # bounds, then the robust design
    samples = job.uncertainty.samples if job.uncertainty is not None else 0
    runs = 1 + (ROBUSTNESS_CASES if job.verification.robustness else 0) + box_corners + samples
    return Work(solves, solve_seconds, runs, runs * VERIFY_SECONDS * rows * joints**2)


def hours(seconds: float) -> str:
    """``seconds`` in words for a refusal (``3.2 h``, ``41 min``, ``12 s``)."""
    if seconds >= 3600:
        return f"{seconds / 3600:.3g} h"
    if seconds >= 60:
        return f"{seconds / 60:.3g} min"
    return f"{seconds:.3g} s"
