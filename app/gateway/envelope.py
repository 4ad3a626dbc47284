"""The torque envelope of a slot's actuators, and the one envelope rule shared with the solver.

Speed-dependent joint envelope (Eq. 19-22), N m::

    u_max = r * ( tau_s - tau_s/omega_s * r * qdot)
    u_min = r * (-tau_s - tau_s/omega_s * r * qdot)

with stall torque ``tau_s`` (N m) and no-load speed ``omega_s`` (rad/s) at the motor, gear ratio
``r`` and joint speed ``qdot`` (rad/s). A joint whose actuator the slot leaves unspecified (stall
torque or speed 0) is not checked. The device raises its envelope flag only when the torque
leaves the envelope by more than :func:`envelope_allowance` (``ENVELOPE_ALLOWANCE`` x the largest
joint stall torque), the solver's rule, so it never flags a table the solver calls verified.
"""

from __future__ import annotations

import numpy as np

from app.export.slot import Slot
from app.solver.robots.actuators import ENVELOPE_ALLOWANCE


def envelope(slot: Slot, qdot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(u_min, u_max, known)`` (N m, N m, bool) at joint speeds ``qdot`` (rad/s; shape (..., n))."""
    a = slot.actuators.astype(float)
    tau_s, omega_s, r = a[:, 0], a[:, 1], a[:, 2]
    known = (tau_s > 0) & (omega_s > 0) & (r > 0)
    slope = np.where(known, tau_s / np.where(known, omega_s, 1.0), 0.0)
    motor_speed = r * np.asarray(qdot, dtype=float)
    u_max = r * (tau_s - slope * motor_speed)
    u_min = r * (-tau_s - slope * motor_speed)
    return u_min, u_max, known


def envelope_violation(slot: Slot, qdot: np.ndarray, tau: np.ndarray) -> float:
    """Largest amount (N m) by which the joint torques ``tau`` leave :func:`envelope` at joint
    speeds ``qdot`` (0 if inside, or for joints without a specified actuator). ``qdot`` and
    ``tau`` may be stacks of points, shape (..., n)."""
    u_min, u_max, known = envelope(slot, qdot)
    v = np.maximum(0.0, np.maximum(tau - u_max, u_min - tau))
    return float(np.max(np.where(known, v, 0.0), initial=0.0))


def envelope_allowance(slot: Slot) -> float:
    """Envelope violation (N m) tolerated as numerical noise: ``ENVELOPE_ALLOWANCE`` x the largest
    joint stall torque ``r * tau_s`` of the slot's specified actuators (0 if none)."""
    a = slot.actuators.astype(float)
    known = (a[:, 0] > 0) & (a[:, 1] > 0) & (a[:, 2] > 0)
    return ENVELOPE_ALLOWANCE * float(np.max(np.where(known, a[:, 0] * a[:, 2], 0.0), initial=0.0))
