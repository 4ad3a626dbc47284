"""The gain table's law (``GainTable.torque``) against the law written out from its definition.

The table evaluates quadratic bases through the stacked rows ``(u_ff, x_ref, P[n:, :])``
interpolated once per call; here the same law is computed term by term from the monomials
(``d phi_j / d qdot_k = e_jk z^(e_j - 1_k)``), the coefficients interpolated on their own, and
``D(q)^-1`` by ``np.linalg.solve`` on pinocchio's mass matrix of the same arm.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.solver.gains.basis import quadratic_basis
from app.solver.gains.table import GainTable
from app.solver.verify.plants import _planar_pinocchio, independent_plant, solve_mass

ROBOT = {
    "type": "planar",
    "links": [
        {"length": 0.8, "com": 0.35, "mass": 2.1, "inertia": 0.11},
        {"length": 0.6, "com": 0.27, "mass": 1.3, "inertia": 0.05},
    ],
    "gravity": 9.81,
}


def random_table(coordinates: str, seed: int = 4, samples: int = 21, rate_hz: float = 100.0) -> GainTable:
    rng = np.random.default_rng(seed)
    basis = quadratic_basis(4)
    return GainTable(
        dof=2,
        coordinates=coordinates,
        sign=-1.0,
        R=np.diag([0.7, 1.9]),
        basis=basis,
        time=np.arange(samples) / rate_hz,
        coefficients=rng.normal(size=(samples, len(basis))) * 5.0,
        u_ff=rng.normal(size=(samples, 2)) * 3.0,
        x_ref=rng.normal(size=(samples, 4)),
        payload_kg=0.8,
        robot=ROBOT,
        actuators=[{"stall_torque": 50.0, "no_load_speed": 10.0}] * 2,
        rate_hz=rate_hz,
    )


def law_by_definition(table: GainTable, t: float, x: np.ndarray, D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(u, the feedback part of u) at ``(t, x)``."""
    s = np.clip((t - table.time[0]) * table.rate_hz, 0.0, len(table.time) - 1.0)
    i = min(int(s), len(table.time) - 2)
    w = s - i

    def lerp(a: np.ndarray) -> np.ndarray:
        return (1 - w) * a[i] + w * a[i + 1]

    z = x - lerp(table.x_ref) if table.coordinates == "error" else x
    c = lerp(table.coefficients)
    grad = np.zeros(2)
    for cj, e in zip(c, table.basis, strict=True):
        for k in range(2):
            p = e[2 + k]
            if p:
                reduced = list(e)
                reduced[2 + k] -= 1
                grad[k] += cj * p * np.prod(z ** np.array(reduced))
    feedback = table.sign * 0.5 * np.linalg.solve(table.R, np.linalg.solve(D, grad))
    return lerp(table.u_ff) + feedback, feedback


@pytest.mark.parametrize("coordinates", ["error", "state"])
def test_quadratic_law_equals_its_definition(coordinates: str) -> None:
    table = random_table(coordinates)
    links = [(lk["length"], lk["com"], lk["mass"], lk["inertia"]) for lk in ROBOT["links"]]
    oracle = _planar_pinocchio(links, ROBOT["gravity"], np.zeros(2))
    plant = independent_plant(ROBOT)
    rng = np.random.default_rng(11)
    for t in [-0.05, 0.0, 0.013, 0.1, 0.1049, 0.2, 0.31]:  # before, on, between samples, after
        x = rng.normal(size=4)
        D = oracle.mass_matrix(x[:2], table.payload_kg)
        got = table.torque(t, x, lambda q, v: solve_mass(plant, q, table.payload_kg, v))
        want, feedback = law_by_definition(table, t, x, D)
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11)
        assert np.max(np.abs(feedback)) > 1e-2  # the feedback part is really compared
