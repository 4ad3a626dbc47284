"""The firmware's control law, computed from a decoded slot's own float32 rows (README, "The gain table")::

    u = u_ff(t) + s * 1/2 * R^-1 * D(q)^-1 * [sum_j c_j(t) dphi_j/dz]_velocity-block

with ``z = x`` or ``z = x - x_ref(t)``. Torques in N m, angles in rad, time in s. The device
evaluates it once per controller tick, at row ``i`` of the table (:meth:`SlotController.tick_torque`);
:meth:`SlotController.torque` interpolates the rows linearly at any time (end rows hold), the
gain-table document's semantics.
"""

from __future__ import annotations

import numpy as np

from app.export.slot import Slot


class SlotController:
    """The control law of a slot; arithmetic in double on the slot's float32 data."""

    def __init__(self, slot: Slot) -> None:
        self.slot = slot
        n = self.n = slot.dof
        rows = slot.law_rows.astype(np.float64)
        self.Rinv = np.linalg.inv(slot.R.astype(np.float64))
        self.sign = float(slot.sign)
        self.t0 = slot.t0
        self.dt = slot.sample_period
        self.last = slot.n_samples - 1
        E = slot.basis.astype(int)
        m = self.m = E.shape[0]
        self.error_coords = slot.coordinates == 1
        # for velocity component k: multiplier and reduced exponents of d phi_j / d z_{n+k}
        self._grad: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for k in range(n):
            col = n + k
            mask = np.nonzero(E[:, col] > 0)[0]
            Ek = E[mask].copy()
            mult = Ek[:, col].astype(float)
            Ek[:, col] -= 1
            self._grad.append((mask, mult, Ek))
        self.quadratic = bool(np.all(E.sum(axis=1) == 2))
        if self.quadratic:
            # bracket = M(t) z with M (n x 2n) linear in c(t): precomputed per row at arm time,
            # and interpolated linearly like the coefficients themselves.
            M = np.zeros((slot.n_samples, n, 2 * n))
            for k, (mask, mult, Ek) in enumerate(self._grad):
                for jj, j in enumerate(mask):
                    i = int(np.argmax(Ek[jj]))  # the remaining first-order factor z_i
                    M[:, k, i] += mult[jj] * rows[:, j]
            self._lin = np.hstack([M.reshape(slot.n_samples, -1), rows[:, m:]])
            self._off = 2 * n * n
        else:
            self._lin = rows
            self._off = m

    def _row(self, t: float) -> np.ndarray:
        s = (t - self.t0) / self.dt
        if s <= 0:
            return self._lin[0]
        if s >= self.last:
            return self._lin[self.last]
        i = int(s)
        w = s - i
        return (1.0 - w) * self._lin[i] + w * self._lin[i + 1]

    def x_ref(self, t: float) -> np.ndarray:
        """Reference state (rad, rad/s) at time t (linear interpolation; end rows hold)."""
        return self._row(t)[self._off + self.n :]

    def x_ref_row(self, i: int) -> np.ndarray:
        """Reference state (rad, rad/s) of row ``i``."""
        return self._lin[min(max(i, 0), self.last)][self._off + self.n :]

    def bracket(self, r: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Velocity block of sum_j c_j dphi_j/dz for an interpolated row r."""
        n = self.n
        if self.quadratic:
            return r[: 2 * n * n].reshape(n, 2 * n) @ z
        c = r[: self.m]
        v = np.zeros(n)
        for k, (mask, mult, Ek) in enumerate(self._grad):
            if len(mask):
                v[k] = np.dot(c[mask] * mult, np.prod(z[None, :] ** Ek, axis=1))
        return v

    def _law(self, r: np.ndarray, x: np.ndarray, D: np.ndarray | None, D_inv: np.ndarray | None) -> np.ndarray:
        n, off = self.n, self._off
        z = x - r[off + n :] if self.error_coords else x
        v = self.bracket(r, z)
        g_v = D_inv @ v if D_inv is not None else np.linalg.solve(D, v)
        return r[off : off + n] + self.sign * 0.5 * (self.Rinv @ g_v)

    def torque(self, t: float, x: np.ndarray, D_inv: np.ndarray) -> np.ndarray:
        """Law torque (N m) at time t, state x, given the inverse of the model's D(q)."""
        return self._law(self._row(t), x, None, D_inv)

    def tick_torque(self, i: int, x: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Law torque (N m) at controller tick ``i`` (the table's row ``i``, end row beyond the
        grid) for state ``x``, given the model's ``D(q)`` (kg m^2)."""
        return self._law(self._lin[min(max(i, 0), self.last)], x, D, None)


def inverse(D: np.ndarray) -> np.ndarray:
    """Inverse of a small SPD matrix (closed form for 2 x 2)."""
    if D.shape == (2, 2):
        a, b, c, d = D[0, 0], D[0, 1], D[1, 0], D[1, 1]
        det = a * d - b * c
        return np.array([[d, -b], [-c, a]]) / det
    return np.linalg.inv(D)
