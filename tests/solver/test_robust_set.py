"""The uncertainty set: corners, samples, the robust bound rule, the torque sensitivity."""

from __future__ import annotations

import numpy as np
import pytest

from app.solver.robust.robust import (
    Scenario,
    Uncertainty,
    corners,
    plant_corners,
    robust_bound,
    samples,
    torque_sensitivity,
)


def test_corners_are_every_combination_of_the_non_zero_extremes():
    u = Uncertainty(payload=0.05, link_mass=0.05, initial_angle=0.01)
    cs = corners(u, dof=2)
    assert len(cs) == 8
    assert {(s.payload_factor, s.link_mass_factor, s.x0_offset) for s in cs} == {
        (p, m, x) for p in (0.95, 1.05) for m in (0.95, 1.05) for x in ((-0.01, -0.01), (0.01, 0.01))
    }
    assert corners(Uncertainty(), 3) == [Scenario("nominal")]


def test_plant_corners_drop_payload_and_friction():
    u = Uncertainty(payload=0.05, link_mass=0.05, initial_angle=0.01, viscous_friction=0.2)
    pcs = plant_corners(u, dof=2)
    assert len(pcs) == 4
    assert all(s.payload_factor == 1.0 and s.viscous_friction == 0.0 for s in pcs)


def test_samples_are_reproducible_and_inside_the_box():
    u = Uncertainty(payload=0.1, link_mass=0.05, com=0.01, initial_angle=0.02, viscous_friction=0.3, samples=50, seed=7)
    a, b = samples(u, 3), samples(u, 3)
    assert a == b and len(a) == 50
    for s in a:
        assert 0.9 <= s.payload_factor <= 1.1 and 0.95 <= s.link_mass_factor <= 1.05
        assert abs(s.com_shift) <= 0.01 and 0.0 <= s.viscous_friction <= 0.3
        assert np.all(np.abs(s.initial_offset(3)) <= 0.02)
    assert samples(Uncertainty(payload=0.1, samples=5, seed=8), 3) != samples(
        Uncertainty(payload=0.1, samples=5, seed=7), 3
    )


def test_robust_bound_is_the_smallest_corner_bound_over_one_plus_p():
    # the DESIGN reference computation: links x0.95 / x1.05 bounds 2.093 / 1.786 kg, p = 5 %
    assert robust_bound([2.093, 1.786], 0.05) == pytest.approx(1.70, abs=0.002)
    assert robust_bound([2.0, None], 0.05) is None


def test_torque_sensitivity_of_a_hanging_point_mass_is_its_gravity_change():
    # one joint holding a point mass m at radius r at rest, horizontal: tau = (m_link + m_p) g r.
    # links +-5 % and payload +-5 %: worst change = 0.05 (m_link + m_p) g r.
    g, r, m_link, m_p = 9.81, 0.5, 2.0, 1.0

    def inverse_dynamics(s: Scenario, q, qd, a, payload):
        return (m_link * s.link_mass_factor + payload) * g * r * np.cos(q) + 0 * qd

    x = np.zeros((5, 2))
    worst = torque_sensitivity(inverse_dynamics, x, np.zeros((5, 1)), m_p, Uncertainty(payload=0.05, link_mass=0.05), 1)
    assert worst[0] == pytest.approx(0.05 * (m_link + m_p) * g * r, rel=1e-12)
