"""Orthogonal collocation on finite elements (Eq. 16-17, Algorithm 3 of the paper).

Each element ``[t_i, t_i + h]`` carries K + 1 nodes at ``tau = 0, tau_1..tau_K`` (Radau or
Legendre roots on (0, 1]); states and controls (or Galerkin coefficients) are Lagrange
polynomials through them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Collocation:
    degree: int
    scheme: str  # "radau" or "legendre"

    @cached_property
    def tau(self) -> np.ndarray:
        """Node positions in the unit element, tau[0] = 0, then the K collocation roots."""
        return np.array([0.0] + list(ca.collocation_points(self.degree, self.scheme)))

    @cached_property
    def _polys(self) -> list[np.poly1d]:
        tau = self.tau
        polys = []
        for j in range(len(tau)):
            p = np.poly1d([1.0])
            for r in range(len(tau)):
                if r != j:
                    p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            polys.append(p)
        return polys

    @cached_property
    def derivative(self) -> np.ndarray:
        """C[r, j-1] = d ell_r / d tau at tau_j, j = 1..K: x'(tau_j) = sum_r C[r, j-1] x_r."""
        K = self.degree
        C = np.zeros((K + 1, K))
        for r, p in enumerate(self._polys):
            dp = np.polyder(p)
            for j in range(1, K + 1):
                C[r, j - 1] = dp(self.tau[j])
        return C

    @cached_property
    def leading(self) -> np.ndarray:
        """L[r]: the tau^K coefficient of ``sum_r L[r] x_r`` is zero exactly when the element
        polynomial has degree < K (the Lagrange basis' leading coefficients, scaled to max 1)."""
        lead = np.array([p.coeffs[0] for p in self._polys])
        return lead / np.max(np.abs(lead))

    @cached_property
    def end(self) -> np.ndarray:
        """D[r] = ell_r(1): x(element end) = sum_r D[r] x_r."""
        return np.array([p(1.0) for p in self._polys])

    @cached_property
    def quadrature(self) -> np.ndarray:
        """B[j] = integral_0^1 ell_j: integral of a node-interpolated quantity over the element / h."""
        return np.array([np.polyint(p)(1.0) for p in self._polys])

    def basis_at(self, tau: np.ndarray) -> np.ndarray:
        """Lagrange basis values, shape (len(tau), K + 1)."""
        tau = np.asarray(tau, dtype=float)
        return np.stack([p(tau) for p in self._polys], axis=-1)

    def basis_derivative_at(self, tau: np.ndarray) -> np.ndarray:
        """d ell_r / d tau at ``tau``, shape (len(tau), K + 1)."""
        tau = np.asarray(tau, dtype=float)
        return np.stack([np.polyder(p)(tau) for p in self._polys], axis=-1)

    def basis_second_derivative_at(self, tau: np.ndarray) -> np.ndarray:
        """d^2 ell_r / d tau^2 at ``tau``, shape (len(tau), K + 1)."""
        tau = np.asarray(tau, dtype=float)
        return np.stack([np.polyder(p, 2)(tau) for p in self._polys], axis=-1)

    def between_nodes(self, per_interval: int) -> np.ndarray:
        """``per_interval`` evenly spaced points strictly inside each gap between consecutive
        nodes (1: the midpoints), shape (K * per_interval,)."""
        f = np.arange(1, per_interval + 1) / (per_interval + 1)
        return (self.tau[:-1, None] + (self.tau[1:] - self.tau[:-1])[:, None] * f[None, :]).ravel()

    @property
    def end_is_node(self) -> bool:
        """Radau's last root is tau = 1, so an element's end is one of its nodes."""
        return abs(self.tau[-1] - 1.0) < 1e-12


@dataclass(frozen=True)
class Grid:
    """Uniform mesh of N elements over [0, duration] and the node times."""

    elements: int
    duration: float
    colloc: Collocation

    @property
    def h(self) -> float:
        return self.duration / self.elements

    @cached_property
    def node_times(self) -> np.ndarray:
        """Times of all nodes, element by element, shape (N * (K + 1),), then tf."""
        K1 = self.colloc.degree + 1
        t = (np.arange(self.elements)[:, None] + self.colloc.tau[None, :]) * self.h
        return np.concatenate([t.reshape(self.elements * K1), [self.duration]])

    def locate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element index and local tau for each time (the last element is closed at tf)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.minimum((t / self.h).astype(int), self.elements - 1)
        return i, t / self.h - i

    def interpolate(self, node_values: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Evaluate node values (N * (K + 1) [+ 1], d) as the piecewise Lagrange polynomial at ``t``."""
        K1 = self.colloc.degree + 1
        vals = node_values[: self.elements * K1].reshape(self.elements, K1, -1)
        i, tau = self.locate(t)
        L = self.colloc.basis_at(tau)  # (T, K+1)
        return np.einsum("tk,tkd->td", L, vals[i])

    def interpolate_derivative(self, node_values: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Time derivative of the piecewise polynomial (right-continuous at element starts)."""
        K1 = self.colloc.degree + 1
        vals = node_values[: self.elements * K1].reshape(self.elements, K1, -1)
        i, tau = self.locate(t)
        L = self.colloc.basis_derivative_at(tau) / self.h
        return np.einsum("tk,tkd->td", L, vals[i])
