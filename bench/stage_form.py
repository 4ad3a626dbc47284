"""The project's bound NLP rewritten stage by stage, for FATROP and for IPOPT (a bench helper).

:class:`StageForm` takes a built :class:`~app.solver.nlp.transcription.Transcription` and poses
the same NLP in the form an OCP solver needs: per element i a stage with the state
``s_i = (x_i0, v_i0, m_i)`` (the element's first node and the payload) and the control
``u_i = (x_ij, v_ij)``, j = 1..K (its collocation roots), then a terminal stage
``s_N = (x_f, v_f, m_N)``. The payload becomes one copy per stage tied by ``m_{i+1} = m_i``, so
no row couples two stages but the gap-closing ones ``s_{i+1} - (x_iK, v_iK, m_i) = 0`` (the
project's continuity rows, written ``start - end``). Every other row is the project's own point
function of the same linear images of the node columns, each reading its stage's payload copy, so
the two NLPs have the same solutions (the payload to solver precision). Rows are ordered stage
by stage (the gap-closing rows of stage i, then the path rows of stage i), as FATROP requires;
rows without a bound in the stage being solved (``lbg = -inf``, ``ubg = inf``) are left out
unless ``keep_unbounded``.

Two ways to evaluate it: :meth:`StageForm.nlp` (the plain MX graph; FATROP and IPOPT then take
CasADi's automatic derivatives of it) and :meth:`StageForm.ipopt_functions` (the project's exact
block-structured Jacobian and Hessian of :mod:`app.solver.nlp.structured`, permuted).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.structured import AffineGroup, PointGroup, StructuredNlp, SummedGroup, _dm
from app.solver.nlp.transcription import Transcription

GAP_GROUPS = ("cont_x", "cont_v")  # the project's continuity rows: node i+1,0 minus the end of element i


@dataclass
class Structure:
    """FATROP's manual structure: stage count ``N`` and per stage (N + 1) nx, nu, ng."""

    N: int
    nx: list[int]
    nu: list[int]
    ng: list[int]


class StageForm:
    """The stage-ordered NLP of one transcription's bound stage (see the module docstring)."""

    def __init__(self, tr: Transcription, lbg: np.ndarray, ubg: np.ndarray, keep_unbounded: bool = False) -> None:
        self.tr = tr
        self.keep_unbounded = keep_unbounded  # keep the rows without a bound (IPOPT only; FATROP skips them)
        lay = tr.layout
        self.n, self.N, self.K, self.K1 = lay.n, lay.N, lay.K, lay.K1
        self.ns = 3 * self.n + 1  # state (q, qdot, v, m)
        self.nu = 3 * self.n * self.K  # control: the K roots' (q, qdot, v)
        self.nz = self.N * (self.ns + self.nu) + self.ns
        self._index()
        groups = [self._remap(gr) for gr in tr.structured.groups]
        gap_m = self._payload_gaps()
        run = self._remap(tr.structured.objective)
        m0 = int(self.mz[0])
        self.structured = StructuredNlp(
            self.nz, [*groups, gap_m], run, weights=tr.structured.weights,
            f_lin=lambda z, p: -p[0] * z[m0], n_p=2,
        )  # fmt: skip
        ng0 = tr.structured.ng
        self.lbg_full = np.concatenate([lbg, np.zeros(self.N)])
        self.ubg_full = np.concatenate([ubg, np.zeros(self.N)])
        names = [gr.name for gr in groups] + ["cont_m"]
        sizes = [gr.size for gr in groups] + [self.N]
        assert sum(sizes) == ng0 + self.N
        self.perm, self.structure = self._order(names, sizes)
        self.lbg, self.ubg = self.lbg_full[self.perm], self.ubg_full[self.perm]

    # ------------------------------------------------------------------ the variables
    def _index(self) -> None:
        """``wz[i]``: where w[i] sits in z (the payload: ``mz[stage]``); ``col_stage[c]`` per node column."""
        lay, n, K1 = self.tr.layout, self.n, self.K1
        wz = np.full(lay.nw, -1)
        self.mz = np.zeros(self.N + 1, dtype=int)
        self.col_stage = np.zeros(lay.ncol, dtype=int)
        stride = self.ns + self.nu
        for i in range(self.N + 1):
            base = i * stride
            cols = [lay.nodes] if i == self.N else list(range(i * K1, (i + 1) * K1))
            for j, c in enumerate(cols):  # node j: state if j == 0 else control slot j - 1
                off = base if j == 0 else base + self.ns + (j - 1) * 3 * n
                wz[lay.ix[c]] = off + np.arange(2 * n)
                wz[lay.iv[c]] = off + 2 * n + np.arange(n)
                self.col_stage[c] = i
            self.mz[i] = base + 3 * n
        self.wz = wz
        self.stage_of_z = np.minimum(np.arange(self.nz) // stride, self.N)

    def to_z(self, w: np.ndarray, fill_payload: float | None = None) -> np.ndarray:
        """A project vector (``w``, ``lbw``, ``ubw``) in the stage order, the payload copied."""
        z = np.zeros(self.nz)
        keep = self.wz >= 0
        z[self.wz[keep]] = w[keep]
        z[self.mz] = w[self.tr.layout.imp] if fill_payload is None else fill_payload
        return z

    def from_z(self, z: np.ndarray) -> np.ndarray:
        """The project vector of a stage-ordered one (payload of stage 0)."""
        w = np.zeros(self.tr.layout.nw)
        keep = self.wz >= 0
        w[keep] = z[self.wz[keep]]
        w[self.tr.layout.imp] = z[self.mz[0]]
        return w

    def _map_rows(self, M: sps.csr_matrix, point_rows: int) -> sps.csr_matrix:
        """``M`` (rows over w) over z: each block of ``point_rows`` rows (one point) reads the
        payload copy of the stage of its other columns."""
        imp = self.tr.layout.imp
        C = sps.coo_matrix(M)
        point, is_m = C.row // point_rows, C.col == imp
        npt = M.shape[0] // point_rows
        zs = self.stage_of_z[self.wz[C.col[~is_m]]]
        hi, lo = np.full(npt, -1), np.full(npt, self.N + 1)
        np.maximum.at(hi, point[~is_m], zs)
        np.minimum.at(lo, point[~is_m], zs)
        reads_m = np.zeros(npt, dtype=bool)
        reads_m[point[is_m]] = True
        if np.any(reads_m & (hi != lo)):
            raise ValueError("a point reading the payload spans two stages, or reads nothing else")
        cols = np.where(is_m, self.mz[np.maximum(hi[point], 0)], self.wz[np.where(is_m, 0, C.col)])
        return sps.csr_matrix((C.data, (C.row, cols)), shape=(M.shape[0], self.nz))

    def _remap(self, gr: PointGroup | AffineGroup | SummedGroup) -> PointGroup | AffineGroup:
        """One of the project's groups over z (same point function, same constants)."""
        if isinstance(gr, AffineGroup):
            return AffineGroup(gr.name, self._map_rows(gr.G, 1), gr.c)
        if isinstance(gr, SummedGroup):
            raise NotImplementedError("summed groups (RMS limits) couple every stage")
        return PointGroup(gr.name, gr.F, self._map_rows(gr.A, gr.nz), gr.b, gr.c)

    def _payload_gaps(self) -> AffineGroup:
        """``m_{i+1} - m_i`` for i = 0..N-1."""
        rows = np.repeat(np.arange(self.N), 2)
        cols = np.stack([self.mz[1:], self.mz[:-1]], axis=1).ravel()
        vals = np.tile([1.0, -1.0], self.N)
        return AffineGroup("cont_m", sps.csr_matrix((vals, (rows, cols)), shape=(self.N, self.nz)), np.zeros(self.N))

    # ------------------------------------------------------------------ the rows
    def _order(self, names: list[str], sizes: list[int]) -> tuple[np.ndarray, Structure]:
        """The stage order of the rows (kept ones) and FATROP's structure."""
        J = self._jacobian_pattern()
        start = np.cumsum([0, *sizes])
        sl = {nm: slice(start[k], start[k + 1]) for k, nm in enumerate(names)}
        bounded = np.isfinite(self.lbg_full) | np.isfinite(self.ubg_full) | self.keep_unbounded
        first = np.full(J.shape[0], self.N + 1)
        Jc = sps.coo_matrix(J)
        np.minimum.at(first, Jc.row, self.stage_of_z[Jc.col])
        gap = np.zeros(J.shape[0], dtype=bool)
        for nm in (*GAP_GROUPS, "cont_m"):
            gap[sl[nm]] = True
        n, order, ng = self.n, [], []
        for k in range(self.N + 1):
            if k < self.N:  # s_{k+1} = (x, v, m): the rows of element k in each gap group
                order += list(range(sl["cont_x"].start + 2 * n * k, sl["cont_x"].start + 2 * n * (k + 1)))
                order += list(range(sl["cont_v"].start + n * k, sl["cont_v"].start + n * (k + 1)))
                order.append(sl["cont_m"].start + k)
            path = np.flatnonzero(~gap & bounded & (first == k))
            order += path.tolist()
            ng.append(len(path))
        perm = np.array(order)
        assert len(np.unique(perm)) == len(perm)
        structure = Structure(self.N, [self.ns] * (self.N + 1), [self.nu] * self.N + [0], ng)
        return perm, structure

    def _jacobian_pattern(self) -> sps.csr_matrix:
        jac = self.structured.jac_g()
        sp = jac.sparsity_out(1)
        r, c = sp.get_triplet()
        return sps.csr_matrix((np.ones(len(r)), (r, c)), shape=sp.shape)

    # ------------------------------------------------------------------ the NLPs
    def nlp(self) -> dict[str, ca.MX]:
        """x, p, f and the stage-ordered g (MX): for CasADi's own derivatives."""
        s = self.structured
        return {"x": s.w, "p": s.p, "f": s.f, "g": s.g[self.perm.tolist()]}

    def ipopt_functions(self) -> tuple[ca.Function, ca.Function]:
        """The exact block-structured ``jac_g`` and ``hess_lag`` of the stage-ordered rows."""
        s = self.structured
        jac, hess = s.jac_g(), s.hess_lag()
        z, p = s.w, s.p
        g, J = jac(z, p)
        rows = self.perm.tolist()
        jac_g = ca.Function("nlp_jac_g", [z, p], [g[rows], J[rows, :]], ["x", "p"], ["g", "jac_g_x"])
        lam_f, lam = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(rows))
        S = sps.csr_matrix((np.ones(len(rows)), (self.perm, np.arange(len(rows)))), shape=(s.ng, len(rows)))
        H = hess(z, p, lam_f, ca.mtimes(_dm(S), lam))
        hess_lag = ca.Function("nlp_hess_l", [z, p, lam_f, lam], [H], ["x", "p", "lam_f", "lam_g"],
                               ["triu_hess_gamma_x_x"])  # fmt: skip
        return jac_g, hess_lag
