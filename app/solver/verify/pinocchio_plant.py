"""The verification plant of every arm but the closed-form 2R: a pinocchio model (another library
than the NLP's model) with the payload body on one joint and viscous and Coulomb friction per
joint; its forward dynamics (ABA), mass matrix (CRBA) and the analytic ABA derivatives the sampled
loop's linearisation takes (:func:`app.solver.verify.sampled.linearised_plant`). Built by
:mod:`app.solver.verify.plants` (planar chains and URDF arms). Units: rad, rad/s, N m, kg.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class PinocchioPlant:
    """A pinocchio model with the payload body on ``payload_joint``: its centre of mass at
    ``payload_point`` (m, in that joint's frame) and, for ``m_p`` kg, the inertia
    ``m_p payload_inertia`` about it (``payload_inertia`` per kg, m^2, that joint frame's axes;
    ``None``: a point mass), added to the joint's body as ``pin.Inertia``; ``q_index`` maps our
    joints to pinocchio's (continuous joints take ``(cos, sin)`` in pinocchio's configuration)."""

    def __init__(
        self,
        model: pin.Model,
        joint_ids: list[int],
        payload_joint: int,
        payload_point: np.ndarray,
        friction: np.ndarray,
        coulomb: np.ndarray | None = None,
        coulomb_width: np.ndarray | None = None,
        payload_inertia: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.dof = len(joint_ids)
        self._joints = [model.joints[j] for j in joint_ids]
        self._v_index = np.array([jm.idx_v for jm in self._joints])
        self._payload_joint = payload_joint
        self._payload_point = np.asarray(payload_point, dtype=float)
        self._payload_inertia = np.zeros((3, 3)) if payload_inertia is None else np.asarray(payload_inertia, float)
        self._base_inertia = model.inertias[payload_joint].copy()
        self._payload = None
        self.friction = friction  # viscous b (N m s/rad)
        self.coulomb = np.zeros(self.dof) if coulomb is None else np.asarray(coulomb, dtype=float)  # fc (N m)
        self.coulomb_width = np.ones(self.dof) if coulomb_width is None else np.asarray(coulomb_width, dtype=float)
        # our joints' places in pinocchio's configuration: angles written directly, continuous
        # joints as (cos q, sin q) (every call of the simulation builds one configuration)
        continuous = np.array([jm.nq == 2 for jm in self._joints], dtype=bool)
        q_index = np.array([jm.idx_q for jm in self._joints], dtype=int)
        self._plain, self._plain_q = np.flatnonzero(~continuous), q_index[~continuous]
        self._round, self._round_q = np.flatnonzero(continuous), q_index[continuous]
        self._lower = np.tril_indices(model.nv, -1)
        self._all_joints = np.array_equal(self._v_index, np.arange(model.nv))
        self._set_payload(0.0)

    def _set_payload(self, mp: float) -> None:
        if mp != self._payload:
            point = pin.Inertia(float(mp), self._payload_point, float(mp) * self._payload_inertia)
            self.model.inertias[self._payload_joint] = self._base_inertia + point
            self._payload = mp

    def _config(self, q: np.ndarray, qdot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        cfg = np.zeros(self.model.nq)
        vel = np.zeros(self.model.nv)
        cfg[self._plain_q] = q[self._plain]
        if len(self._round):
            angle = q[self._round]
            cfg[self._round_q], cfg[self._round_q + 1] = np.cos(angle), np.sin(angle)
        if qdot is not None:
            vel[self._v_index] = qdot
        return cfg, vel

    def _joint_torque(self, tau: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """The torque that moves the joints (N m): ``tau - b qdot - fc tanh(qdot / w)``."""
        out = tau - self.friction * qdot
        if self.coulomb.any():
            out -= self.coulomb * np.tanh(qdot / self.coulomb_width)
        return out

    def mass_matrix(self, q: np.ndarray, payload_kg: float) -> np.ndarray:
        self._set_payload(payload_kg)
        cfg, _ = self._config(q)
        M = pin.crba(self.model, self.data, cfg).copy()  # pinocchio fills the upper triangle
        M[self._lower] = M.T[self._lower]
        return M if self._all_joints else M[np.ix_(self._v_index, self._v_index)]

    def forward_dynamics(self, q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, payload_kg: float) -> np.ndarray:
        self._set_payload(payload_kg)
        cfg, vel = self._config(q, qdot)
        t = np.zeros(self.model.nv)
        t[self._v_index] = self._joint_torque(np.asarray(tau, dtype=float), np.asarray(qdot, dtype=float))
        return pin.aba(self.model, self.data, cfg, vel, t)[self._v_index].copy()

    def dynamics_jacobians_many(
        self, x: np.ndarray, tau: np.ndarray, payload_kg: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """At every row of ``x = (q, qdot)`` (T, 2n) and ``tau`` (T, n): ``d qddot / d x`` (T, n, 2n)
        and ``d qddot / d tau = D(q)^-1`` (T, n, n), by pinocchio's analytic ABA derivatives
        (one call per row where central differences take 4n forward dynamics), the friction's
        ``d tau / d qdot = -b - fc / w (1 - tanh^2(qdot / w))`` added through ``D^-1``."""
        self._set_payload(payload_kg)
        x, tau = np.asarray(x, dtype=float), np.asarray(tau, dtype=float)
        T, n = len(x), self.dof
        J = np.zeros((T, n, 2 * n))
        Minv = np.zeros((T, n, n))
        idx = np.ix_(self._v_index, self._v_index)
        t = np.zeros(self.model.nv)
        for k in range(T):
            cfg, vel = self._config(x[k, :n], x[k, n:])
            qdot = x[k, n:]
            t[self._v_index] = self._joint_torque(tau[k], qdot)
            pin.computeABADerivatives(self.model, self.data, cfg, vel, t)
            d = self.data
            Mk = np.asarray(d.Minv)[idx]
            slope = self.friction + self.coulomb / self.coulomb_width * (1.0 - np.tanh(qdot / self.coulomb_width) ** 2)
            J[k, :, :n] = np.asarray(d.ddq_dq)[idx]
            J[k, :, n:] = np.asarray(d.ddq_dv)[idx] - Mk * slope[None, :]
            Minv[k] = Mk
        return J, Minv
