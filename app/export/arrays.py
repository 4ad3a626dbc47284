"""The gain table as MATLAB/Octave ``.mat`` (``scipy.io.savemat``) and NumPy ``.npz`` files.

Both carry the same fields (docs/firmware.md, "Array exports"): ``time`` (T,) s,
``coefficients`` (T, m), ``u_ff`` (T, n) N m, ``x_ref`` (T, 2n) rad and rad/s, ``q_d`` (T, n) rad
(the desired path; ``x_ref``'s angles when the table has none), ``basis`` (m, 2n) exponents,
``R`` and ``R_inverse`` (n, n), and the scalars ``dof``, ``sign``, ``rate_hz``, ``delay`` (ticks),
``payload_kg``, ``tolerance`` (rad, NaN: none) and the strings ``coordinates``, ``tracking``,
``controller``, ``law``. The law is the one of :mod:`app.solver.gains.table`.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from app.solver.gains.table import GainTable

LAW = (
    "u = u_ff(t) + sign * 1/2 * R^-1 * D(q)^-1 * [sum_j c_j(t) dphi_j/dz]_velocity,"
    " phi_j(z) = prod_i z_i^basis(j, i), z = x (state) or x - x_ref(t) (error)"
)


def table_arrays(gains: dict[str, Any]) -> dict[str, Any]:
    """The fields of both formats, as numpy arrays and plain scalars/strings."""
    t = GainTable.from_document(gains)
    n = t.dof
    return {
        "time": t.time,
        "coefficients": t.coefficients,
        "u_ff": t.u_ff,
        "x_ref": t.x_ref,
        "q_d": t.x_ref[:, :n].copy() if t.q_d is None else t.q_d,
        "basis": np.asarray(t.basis, dtype=np.int32).reshape(len(t.basis), 2 * n),
        "R": t.R,
        "R_inverse": t.R_inverse,
        "dof": n,
        "sign": float(t.sign),
        "rate_hz": float(t.rate_hz),
        "delay": int(t.delay),
        "payload_kg": float(t.payload_kg),
        "tolerance": float("nan") if t.tolerance is None else float(t.tolerance),
        "coordinates": t.coordinates,
        "tracking": t.tracking,
        "controller": t.controller,
        "law": LAW,
    }


def mat_bytes(gains: dict[str, Any]) -> bytes:
    """A MATLAB 5 ``.mat`` file of :func:`table_arrays` (opens in MATLAB and Octave)."""
    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, table_arrays(gains), do_compression=True, oned_as="column")
    return buf.getvalue()


def npz_bytes(gains: dict[str, Any]) -> bytes:
    """A ``.npz`` of :func:`table_arrays` (``np.load(f)["u_ff"]``; strings as 0-d unicode arrays)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **{k: np.asarray(v) for k, v in table_arrays(gains).items()})
    return buf.getvalue()
