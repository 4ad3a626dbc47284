"""What the helpers of a :class:`~app.solver.nlp.transcription.Transcription` read of it.

:class:`Layout` is the decision vector ``w = (X, V, m_p)`` and the mesh it lives on: the groups of
:mod:`collocation_rows`, :mod:`held_envelope`, :mod:`load_rows` and :mod:`motion_rows` are built
from it and the per-point :class:`Symbols`. :class:`Rows` is the constraint vector ``g`` of one
built NLP (the group slices and the times of the points they bound): :mod:`stage_bounds`, the
limits' bounds and binding rows and :mod:`hold_refinement` read it. Both are frozen; the helpers
return groups, maps, times and bounds, and the transcription keeps them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.structured import PointGroup, stack_inputs
from app.solver.problem.collocation import Grid
from app.solver.problem.load_limits import LoadLimits


@dataclass(frozen=True, eq=False)
class Layout:
    """Sizes and index layout of ``w``: ``ix[node, state]`` and ``iv[node, control]`` index the
    node columns (``nodes`` element nodes, then ``x_f`` at t_f), ``imp`` is the payload (kg).
    ``times`` (ncol,) s are the node times; ``stall`` (N m) and ``slope`` (N m s/rad) the
    envelope per joint; ``nv`` controls per node (torques open-loop, coefficients Galerkin)."""

    family: str
    grid: Grid
    n: int
    K: int
    N: int
    K1: int
    nodes: int
    ncol: int
    nv: int
    nw: int
    times: np.ndarray
    ix: np.ndarray
    iv: np.ndarray
    imp: int
    stall: np.ndarray
    slope: np.ndarray

    @classmethod
    def of(cls, grid: Grid, family: str, n: int, nv: int, stall: np.ndarray, slope: np.ndarray) -> Layout:
        K, N = grid.colloc.degree, grid.elements
        nodes = N * (K + 1)  # element nodes; column `nodes` is x_f
        nX = 2 * n * (nodes + 1)
        nV = nv * (nodes + 1)
        return cls(
            family=family,
            grid=grid,
            n=n,
            K=K,
            N=N,
            K1=K + 1,
            nodes=nodes,
            ncol=nodes + 1,
            nv=nv,
            nw=nX + nV + 1,
            times=grid.node_times,
            ix=np.arange(nX).reshape(nodes + 1, 2 * n),
            iv=nX + np.arange(nV).reshape(nodes + 1, nv),
            imp=nX + nV,
            stall=stall,
            slope=slope,
        )

    def group(
        self, name: str, F: ca.Function, parts: list[tuple[sps.spmatrix, np.ndarray]], count: int,
        c: np.ndarray | None = None,
    ) -> PointGroup:  # fmt: skip
        """``count`` points of ``F``; ``parts`` are (W, indices): the point inputs are the rows of
        ``W @ w[indices]`` stacked in the order of ``F``'s input. ``c``: per-point constants."""
        A = stack_inputs(count, self.nw, parts)
        cc = np.zeros((F.size1_in(1), count)) if c is None else c
        return PointGroup(name, F, A, np.zeros(A.shape[0]), cc)

    def element_point_maps(self, taus: np.ndarray) -> tuple[sps.csr_matrix, sps.csr_matrix, int]:
        """Value and time-derivative maps from the node columns to the points ``taus`` (in [0, 1])
        of every element, and the point count (element-major)."""
        N, K1, ncol, h = self.N, self.K1, self.ncol, self.grid.h
        col = self.grid.colloc
        L, dL = col.basis_at(taus), col.basis_derivative_at(taus) / h
        nh = len(taus)
        # element i's block: rows i nh .. (i+1) nh - 1, columns i K1 .. (i+1) K1 - 1 (exact zeros
        # of the basis are not stored)
        rows = (np.arange(N)[:, None, None] * nh + np.arange(nh)[None, :, None]) + np.zeros((1, 1, K1), dtype=int)
        cols = (np.arange(N)[:, None, None] * K1 + np.arange(K1)[None, None, :]) + np.zeros((1, nh, 1), dtype=int)

        def blocks(B: np.ndarray) -> sps.csr_matrix:
            vals = np.broadcast_to(B, (N, nh, K1))
            keep = vals != 0
            return sps.csr_matrix((vals[keep], (rows[keep], cols[keep])), shape=(N * nh, ncol))

        return blocks(L), blocks(dL), N * nh

    def time_point_maps(self, times: np.ndarray) -> tuple[sps.csr_matrix, sps.csr_matrix]:
        """Value and time-derivative maps from the node columns to the element polynomials at
        ``times`` (s), one row per time (a time on an element boundary belongs to the later one)."""
        K1, ncol, h = self.K1, self.ncol, self.grid.h
        col = self.grid.colloc
        i, tau = self.grid.locate(times)
        L, dL = col.basis_at(tau), col.basis_derivative_at(tau) / h
        rows = np.repeat(np.arange(len(times)), K1)
        cols = (i[:, None] * K1 + np.arange(K1)[None, :]).ravel()
        shape = (len(times), ncol)
        return sps.csr_matrix((L.ravel(), (rows, cols)), shape), sps.csr_matrix((dL.ravel(), (rows, cols)), shape)


@dataclass(frozen=True)
class Symbols:
    """The per-point symbols and functions every constraint group is built from (the
    transcription makes them, its helpers build their groups from them).

    ``z_env = (q, qdot, v, m_p)`` is the input of the envelope and the running cost; ``tau`` is
    the joint torque (N m) the raw controls ``v`` produce at that point.
    """

    q: ca.SX
    qd: ca.SX
    qdd: ca.SX
    v: ca.SX
    m: ca.SX
    none: ca.SX  # an empty per-point constant
    tau: ca.SX
    z_env: ca.SX
    F_tau: ca.Function  # (q, qdot, v, m_p) -> tau (N m)
    F_dyn: ca.Function  # (q, qdot, qddot, v, m_p) -> (inverse dynamics - tau) / tau_s
    F_env: ca.Function  # z_env -> (tau + k qdot) / tau_s, inside [-(1 - margin), 1 - margin]


@dataclass(frozen=True, eq=False)
class Rows:
    """The constraint vector ``g`` of one built NLP: ``slices`` of every group (``ng`` rows), the
    times (s) of the points the envelope groups bound (``env_times`` at the nodes, ``mid_times``
    between them, ``hold_times`` the held torque's), ``tol_times`` of the band between nodes,
    ``flange_times`` of the flange rows and ``motion_times`` per motion-limit group; ``groups`` by
    name, ``w`` the symbolic decision vector they are functions of, ``hold_functions`` the
    per-point held-envelope functions and ``load_limits`` what the flange and RMS rows bound."""

    slices: dict[str, slice]
    ng: int
    env_times: np.ndarray
    mid_times: np.ndarray
    tol_times: np.ndarray
    hold_times: np.ndarray
    flange_times: np.ndarray
    motion_times: dict[str, np.ndarray]
    groups: dict[str, Any]
    w: Any
    hold_functions: dict[str, ca.Function]
    load_limits: LoadLimits
