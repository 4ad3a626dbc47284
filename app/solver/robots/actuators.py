"""Speed-dependent torque envelope of a DC actuator (Eq. 19-22 of the paper).

At the motor, ``u_max = tau_s - (tau_s/omega_s) * omega`` and
``u_min = -tau_s - (tau_s/omega_s) * omega`` with ``omega`` the motor speed (rad/s, signed).
With a gear ratio ``r`` (motor speed = r x joint speed, joint torque = r x motor torque) the joint
envelope is ``r * (±tau_s - (tau_s/omega_s) * r * qdot)``. Torques in N m, speeds in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.schemas.robot import DEFAULT_COULOMB_WIDTH

# The one envelope rule (issue 11): a commanded torque may leave the envelope by at most this
# fraction of the largest joint stall torque, i.e. numerical noise. Solver verification, the
# tests' independent re-simulation and the gateway's device model all use it.
ENVELOPE_ALLOWANCE = 1e-6


@dataclass(frozen=True)
class Actuator:
    """A DC actuator and the friction of its joint.

    Friction, at the joint (N m), opposing the joint speed ``qdot`` (rad/s):
    ``tau_f = viscous * qdot + coulomb * tanh(qdot / coulomb_width)``. It is part of the torque
    the motor delivers, ``tau = D qdd + C + G + tau_f``, which is what the envelope bounds."""

    stall_torque: float  # N m at the motor
    no_load_speed: float  # rad/s at the motor
    gear_ratio: float = 1.0
    viscous: float = 0.0  # N m s/rad at the joint, >= 0
    coulomb: float = 0.0  # N m at the joint, >= 0
    coulomb_width: float = DEFAULT_COULOMB_WIDTH  # rad/s, > 0: the tanh smoothing speed of the Coulomb term

    @property
    def has_friction(self) -> bool:
        return self.viscous > 0 or self.coulomb > 0

    @property
    def joint_stall_torque(self) -> float:
        return self.gear_ratio * self.stall_torque

    @property
    def slope(self) -> float:
        """d(u_limit)/d(qdot) at the joint, (N m)/(rad/s), positive number."""
        return self.gear_ratio**2 * self.stall_torque / self.no_load_speed

    def limits(self, qdot):  # works on floats, numpy arrays and CasADi symbols
        """(u_min, u_max) at joint speed ``qdot``."""
        ts = self.joint_stall_torque
        return -ts - self.slope * qdot, ts - self.slope * qdot


def envelope(actuators: list[Actuator], qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised joint envelope for an array of speeds with shape (..., n)."""
    qdot = np.asarray(qdot, dtype=float)
    ts = np.array([a.joint_stall_torque for a in actuators])
    k = np.array([a.slope for a in actuators])
    return -ts - k * qdot, ts - k * qdot


def violation(actuators: list[Actuator], qdot: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Amount (N m, >= 0) by which ``tau`` leaves the envelope, same shape as ``tau``."""
    lo, hi = envelope(actuators, qdot)
    return np.maximum(0.0, np.maximum(tau - hi, lo - tau))


def envelope_limit(actuators: list[Actuator], allowance: float = ENVELOPE_ALLOWANCE) -> float:
    """Allowed envelope violation (N m): ``allowance`` x the largest joint stall torque."""
    return allowance * max(a.joint_stall_torque for a in actuators)
