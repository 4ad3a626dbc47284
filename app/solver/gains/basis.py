"""The quadratic Galerkin basis (Eq. 18 / 26) and its derivatives: the one home of monomials.

A monomial over a vector ``z`` is an exponent tuple ``e`` (``phi(z) = prod_k z_k^e_k``). The
numeric helpers work on numpy arrays; :func:`symbolic_monomial` builds the same monomial from a
CasADi symbol (the NLP and the symbolic closed loop use it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np


def quadratic_basis(dim: int) -> list[tuple[int, ...]]:
    """All second-order monomials of a ``dim``-vector, in the order of Eq. 18 / 26:
    ``z1^2, z1 z2, z2^2, z1 z3, z2 z3, z3^2, ...`` (for k: for i <= k: z_i z_k)."""
    out = []
    for k in range(dim):
        for i in range(k + 1):
            e = [0] * dim
            e[i] += 1
            e[k] += 1
            out.append(tuple(e))
    return out


def reaches_torque(basis: Sequence[Sequence[int]], dof: int) -> list[bool]:
    """Whether monomial j has a non-zero derivative with respect to some velocity component.

    Only those coefficients can change the torque, because ``g(x)^T`` keeps only the velocity
    block of ``dV/dz``; pure-position monomials are not identifiable from the torque.
    """
    return [any(e[dof + k] > 0 for k in range(dof)) for e in basis]


def monomial_name(e: Sequence[int], symbol: str = "z") -> str:
    parts = []
    for k, p in enumerate(e):
        if p == 1:
            parts.append(f"{symbol}{k + 1}")
        elif p > 1:
            parts.append(f"{symbol}{k + 1}^{p}")
    return "*".join(parts) or "1"


def velocity_gradient_matrix(basis: Sequence[Sequence[int]], dof: int) -> Callable[[np.ndarray], np.ndarray]:
    """Returns ``W(z)`` with shape (dof, n_basis): ``W[k, j] = dphi_j / dz_{dof+k}``, so that
    the bracket of the law is ``W(z) @ c``."""
    E = np.asarray(basis, dtype=int)

    def W(z: np.ndarray) -> np.ndarray:
        out = np.zeros((dof, len(E)))
        for k in range(dof):
            col = dof + k
            p = E[:, col]
            mask = p > 0
            Ek = E[mask].copy()
            Ek[:, col] -= 1
            out[k, mask] = p[mask] * np.prod(z[None, :] ** Ek, axis=1)
        return out

    return W


def symbolic_monomial(z: ca.SX | ca.MX, e: Sequence[int]) -> ca.SX | ca.MX:
    """``prod_k z[k] ** e[k]`` as a CasADi expression (1 for the zero exponent)."""
    out = 1
    for k, p in enumerate(e):
        if p:
            out = out * z[k] ** int(p)
    return out
