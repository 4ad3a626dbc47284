"""The gain table: the exported controller, complete on its own (README, "The gain table").

Control law (joint torques, N m)::

    u(t, x) = u_ff(t) + s * 1/2 * R^-1 * g(x)^T * sum_j c_j(t) * dphi_j/dz(z)

with ``x = (q, qdot)`` (rad, rad/s), ``z = x`` (``coordinates = "state"``) or
``z = x - x_ref(t)`` (``coordinates = "error"``), ``g(x) = (0; D(q)^-1)`` so that
``g(x)^T v = D(q)^-1 v[n:]``, ``phi_j(z) = prod_k z_k^basis[j][k]``. Time series are sampled on
``time`` (uniform, ``rate_hz``) and interpolated linearly in between; before ``time[0]`` and
after ``time[-1]`` the end rows hold.

Sign convention: the standard HJB derivation gives ``u = -1/2 R^-1 g^T dV/dx``; the paper's
Eq. 12 is written with ``+``. We keep the paper's ``+`` inside the bracket and carry the sign in
``s``: ``hjb-galerkin`` tables have ``s = +1`` (the paper's law, coefficients as its NLP finds
them); ``hjb-tracking`` tables have ``s = -1`` with ``c_j(t)`` the Galerkin coefficients of the
value function ``V(z, t) = sum_j c_j(t) phi_j(z) >= 0`` obtained from the HJB (Riccati) equation.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from app.solver.gains.basis import monomial_name, reaches_torque, velocity_gradient_matrix


def as_stored(a: np.ndarray) -> np.ndarray:
    """``a`` rounded to the float32 values the gateway's controller slot stores (float64 dtype).

    The device keeps the table's rows (coefficients, ``u_ff``, ``x_ref``, ``q_d``) and ``R`` as
    float32 (slot format 2, ``app/export/slot.py``) and runs its law in double on them. Rather
    than widen the wire format to float64 (twice the slot and the upload, a protocol change, for
    figures that already agree to ~1e-5), the solver exports those arrays already rounded: the
    table it verifies is, value for value, the one the device holds, so the verification is of
    the controller as deployed and the device's figures equal the job's
    (``tests/gateway/test_as_deployed.py``: within 1e-6 relative on the seed 2R arm and the
    PUMA 560; what is left is the float32 rounding of the slot's scalars, payload rating and
    link and actuator parameters, ~1e-7 relative). Point-to-point start and goal angles are
    rounded the same way (:func:`app.solver.problem.trajectories.build_reference`). Rounding is
    idempotent: a table read back from a slot is a fixed point."""
    return np.asarray(a, dtype=float).astype(np.float32).astype(float)


@dataclass
class GainTable:
    """Numeric form of the exported controller; see the module docstring for the law."""

    dof: int
    coordinates: str  # "state" or "error"
    sign: float
    R: np.ndarray  # (dof, dof)
    basis: list[tuple[int, ...]]
    time: np.ndarray  # (T,)
    coefficients: np.ndarray  # (T, n_basis)
    u_ff: np.ndarray  # (T, dof)
    x_ref: np.ndarray  # (T, 2 dof)
    payload_kg: float
    robot: dict[str, Any]
    actuators: list[dict[str, Any]]
    controller: str = ""
    rate_hz: float = 1000.0
    q_d: np.ndarray | None = None  # (T, dof) desired path, for monitoring only (not in the law)
    tolerance: float | None = None  # rad, the tracking tolerance the table was verified against
    tracking: str = "path"  # "path": |q - q_d| at all times; "final": at the last sample only
    hold: str = "zoh"  # how the arm runs it: "zoh" (torque held between ticks) or "continuous"
    delay: int = 0  # computation delay in ticks (0 or 1), see app.solver.verify.sampled
    max_spectral_radius: float | None = None  # of the sampled error dynamics, over the samples
    feedback_design: str = ""  # how P(t) was obtained ("riccati-sweep", "frozen-care"), for the record

    def __post_init__(self) -> None:
        self._Rinv = np.linalg.inv(self.R)
        self._W = velocity_gradient_matrix(self.basis, self.dof)
        self._t0 = float(self.time[0])
        self._dt = float(self.time[1] - self.time[0]) if len(self.time) > 1 else 1.0
        self._quadratic = all(sum(e) == 2 for e in self.basis)
        if self._quadratic:
            # Precompute P(t) (symmetric) with V = z' P z, so the bracket is 2 (P z)[n:].
            dim = 2 * self.dof
            idx = []
            for j, e in enumerate(self.basis):
                nz = [k for k, p in enumerate(e) if p]
                a, b = (nz[0], nz[0]) if len(nz) == 1 else (nz[0], nz[1])
                idx.append((j, a, b))
            P = np.zeros((len(self.time), dim, dim))
            for j, a, b in idx:
                if a == b:
                    P[:, a, a] += self.coefficients[:, j]
                else:
                    P[:, a, b] += 0.5 * self.coefficients[:, j]
                    P[:, b, a] += 0.5 * self.coefficients[:, j]
            self._P = P
            # what the law interpolates at every tick, one row per sample: u_ff, x_ref and the
            # velocity rows of P (the only ones the bracket uses), so one interpolation serves all;
            # like P, fixed at construction (tables are not changed in place; replace() rebuilds)
            n = self.dof
            self._law_rows = np.hstack([self.u_ff, self.x_ref, P[:, n:, :].reshape(len(self.time), -1)])

    @property
    def R_inverse(self) -> np.ndarray:
        return self._Rinv

    def value_matrix(self, k: int) -> np.ndarray | None:
        """``P`` (2n, 2n) of ``V = z' P z`` at sample ``k`` for quadratic bases, else ``None``."""
        return self._P[k] if self._quadratic else None

    # ------------------------------------------------------------------ evaluation
    def _interp(self, t: float) -> tuple[int, float]:
        s = (t - self._t0) / self._dt
        last = len(self.time) - 1
        if s <= 0:
            return 0, 0.0
        if s >= last:
            return last - 1 if last > 0 else 0, 1.0 if last > 0 else 0.0
        i = int(s)
        return i, s - i

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(c(t), u_ff(t), x_ref(t)) by linear interpolation."""
        i, w = self._interp(t)
        j = min(i + 1, len(self.time) - 1)
        c = (1 - w) * self.coefficients[i] + w * self.coefficients[j]
        uff = (1 - w) * self.u_ff[i] + w * self.u_ff[j]
        xr = (1 - w) * self.x_ref[i] + w * self.x_ref[j]
        return c, uff, xr

    def bracket(self, t: float, x: np.ndarray) -> np.ndarray:
        """``sum_j c_j(t) dphi_j/dz`` restricted to its velocity block (dof,)."""
        return self._feedforward_and_bracket(t, x)[1]

    def _feedforward_and_bracket(self, t: float, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(u_ff(t), bracket(t, x))``, both from one interpolation of the samples."""
        n = self.dof
        i, w = self._interp(t)
        j = min(i + 1, len(self.time) - 1)
        if self._quadratic:  # one interpolation of the stacked rows (the per-tick cost)
            row = (1 - w) * self._law_rows[i] + w * self._law_rows[j]
            z = x - row[n : 3 * n] if self.coordinates == "error" else x
            return row[:n], 2.0 * (row[3 * n :].reshape(n, 2 * n) @ z)
        xr = (1 - w) * self.x_ref[i] + w * self.x_ref[j]
        z = x - xr if self.coordinates == "error" else x
        c = (1 - w) * self.coefficients[i] + w * self.coefficients[j]
        return (1 - w) * self.u_ff[i] + w * self.u_ff[j], self._W(z) @ c

    def torque(
        self, t: float, x: np.ndarray, D_inv_times: Callable[[np.ndarray, np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """Joint torques (N m). ``D_inv_times(q, v)`` must return ``D(q)^-1 v`` for the arm the
        controller runs on (the law needs ``g(x)``, i.e. the plant's own inertia matrix)."""
        uff, v = self._feedforward_and_bracket(t, x)
        return uff + self.sign * 0.5 * (self._Rinv @ D_inv_times(x[: self.dof], v))

    # ------------------------------------------------------------------ export
    def to_document(self) -> dict[str, Any]:
        return {
            "format": "dlcc-gain-table/1",
            "controller": self.controller,
            "law": "u = u_ff(t) + sign * 1/2 * R^-1 * g(x)^T * sum_j c_j(t) dphi_j/dz,"
            " g(x) = (0; D(q)^-1), z = x (state) or x - x_ref(t) (error)",
            "dof": self.dof,
            "coordinates": self.coordinates,
            "sign": self.sign,
            "R": self.R.tolist(),
            "basis": [list(e) for e in self.basis],
            "basis_names": [monomial_name(e) for e in self.basis],
            "reaches_torque": reaches_torque(self.basis, self.dof),
            "rate_hz": self.rate_hz,
            "sampled": {
                "rate_hz": self.rate_hz,
                "hold": self.hold,
                "delay": self.delay,
                "max_spectral_radius": self.max_spectral_radius,
                "feedback_design": self.feedback_design,
                "rule": "at t_k = k / rate_hz read x(t_k), compute u once, hold it until the next tick;"
                " delay 1: applied one tick later",
            },
            "interpolation": "linear",
            "time": self.time.tolist(),
            "coefficients": self.coefficients.tolist(),
            "u_ff": self.u_ff.tolist(),
            "x_ref": self.x_ref.tolist(),
            "payload_kg": self.payload_kg,
            "q_d": None if self.q_d is None else self.q_d.tolist(),
            "tolerance": self.tolerance,
            "tracking": self.tracking,
            "robot": self.robot,
            "actuators": self.actuators,
            "units": {
                "time": "s",
                "u_ff": "N m",
                "x_ref": "rad, rad/s",
                "q_d": "rad",
                "R": "1/(N m)^2",
                "tolerance": "rad",
            },
        }

    @classmethod
    def from_document(cls, doc: dict[str, Any]) -> GainTable:
        return cls(
            dof=int(doc["dof"]),
            coordinates=str(doc["coordinates"]),
            sign=float(doc["sign"]),
            R=np.asarray(doc["R"], dtype=float),
            basis=[tuple(int(p) for p in e) for e in doc["basis"]],
            time=np.asarray(doc["time"], dtype=float),
            coefficients=np.asarray(doc["coefficients"], dtype=float).reshape(len(doc["time"]), -1),
            u_ff=np.asarray(doc["u_ff"], dtype=float),
            x_ref=np.asarray(doc["x_ref"], dtype=float),
            payload_kg=float(doc["payload_kg"]),
            robot=doc["robot"],
            actuators=doc["actuators"],
            controller=str(doc.get("controller", "")),
            rate_hz=float(doc.get("rate_hz", 1000.0)),
            q_d=None if doc.get("q_d") is None else np.asarray(doc["q_d"], dtype=float),
            tolerance=None if doc.get("tolerance") is None else float(doc["tolerance"]),
            tracking=str(doc.get("tracking", "path")),
            hold=str((doc.get("sampled") or {}).get("hold", "zoh")),
            delay=int((doc.get("sampled") or {}).get("delay", 0)),
            max_spectral_radius=(doc.get("sampled") or {}).get("max_spectral_radius"),
            feedback_design=str((doc.get("sampled") or {}).get("feedback_design", "")),
        )

    def to_csv(self) -> str:
        """One row per time sample: time, c_1..c_m, u_ff_1..u_ff_n, x_ref_1..x_ref_2n.
        Header comment lines (``#``) carry the law's constants."""
        buf = io.StringIO()
        buf.write(
            f"# controller={self.controller} coordinates={self.coordinates} sign={self.sign:+g}"
            f" payload_kg={self.payload_kg:.6g} rate_hz={self.rate_hz:g} interpolation=linear\n"
        )
        buf.write("# R=" + ";".join(" ".join(f"{v:.9g}" for v in row) for row in self.R) + "\n")
        buf.write("# basis=" + " ".join(monomial_name(e) for e in self.basis) + "\n")
        w = csv.writer(buf, lineterminator="\n")
        n = self.dof
        header = (
            ["time"]
            + [f"c{j + 1}" for j in range(len(self.basis))]
            + [f"u_ff{k + 1}" for k in range(n)]
            + [f"x_ref{k + 1}" for k in range(2 * n)]
        )
        w.writerow(header)
        for i, t in enumerate(self.time):
            w.writerow(
                [f"{t:.6f}"]
                + [f"{v:.10g}" for v in self.coefficients[i]]
                + [f"{v:.10g}" for v in self.u_ff[i]]
                + [f"{v:.10g}" for v in self.x_ref[i]]
            )
        return buf.getvalue()
