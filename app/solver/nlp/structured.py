"""Block-structured NLP derivatives for collocation problems (CasADi functions for IPOPT).

A collocation NLP is a few groups of small, identical per-point functions of linear images of
the decision vector ``w``: the dynamics residual at every collocation root is a function of
(q, qdot, qddot, control, payload) at that root, where qddot is a fixed linear combination of the
element's node velocities, and so on. Letting CasADi differentiate the whole expanded graph
(``nlpsol(..., {"expand": True})``) colours and sweeps ~10^5 scalar operations for the Jacobian
and the Hessian of the Lagrangian; for the seed 2R problem that build alone costs more than all
the IPOPT iterations of a job. Here each point function is differentiated once, symbolically, on
its own handful of inputs, and the global Jacobian and Hessian are assembled from the per-point
blocks through constant sparse matrices:

    g_k = F(z_k, c_k),  z_k = A_k w + b_k        (one group, points k = 0..count-1)
    dg/dw          = blockdiag(dF/dz (z_k)) A
    d2(lam'g)/dw2  = sum_k A_k' [d2(lam_k' F)/dz2 (z_k)] A_k

with the nonzeros of the global matrices a fixed sparse linear map (``P``) of the stacked
nonzeros of the per-point blocks. Affine groups are ``G w + c`` with a constant Jacobian.

Nothing here knows about robots or the DLCC problem; ``transcription`` describes its groups.
The result is checked against CasADi's own automatic derivatives in the tests.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.nlp.compiled import compiled


@dataclass
class PointGroup:
    """``count`` evaluations of ``F(z, c)``; output stacked point-major (all of point 0 first).

    ``A`` is (count * nz, nw) and ``b`` (count * nz,): the rows k*nz .. k*nz+nz-1 give z_k.
    ``c`` is (nc, count): per-point constants (not differentiated).
    """

    name: str
    F: ca.Function  # SX: (z[nz], c[nc]) -> out[ng]
    A: sps.csr_matrix
    b: np.ndarray
    c: np.ndarray

    @property
    def count(self) -> int:
        return self.c.shape[1]

    @property
    def nz(self) -> int:
        return self.F.size1_in(0)

    @property
    def size(self) -> int:
        return self.F.size1_out(0) * self.count

    def inputs(self, w: ca.MX) -> ca.MX:
        """The point inputs ``A w + b`` as (nz, count). One expression per ``w``: ``g`` and its
        Jacobian then share it, so one evaluation of both forms ``A w`` once."""
        cached = self.__dict__.get("_inputs")
        if cached is not None and cached[0] is w:
            return cached[1]
        z = ca.reshape(ca.mtimes(_dm(self.A), w) + ca.DM(self.b), self.nz, self.count)
        self.__dict__["_inputs"] = (w, z)
        return z

    def value(self, w: ca.MX) -> ca.MX:
        return ca.vec(self.F.map(self.count)(self.inputs(w), ca.DM(self.c)))


@dataclass
class AffineGroup:
    """``G w + c``."""

    name: str
    G: sps.csr_matrix
    c: np.ndarray

    @property
    def size(self) -> int:
        return self.G.shape[0]

    def value(self, w: ca.MX) -> ca.MX:
        return ca.mtimes(_dm(self.G), w) + ca.DM(self.c)


@dataclass
class SummedGroup:
    """``sum_k weights[k] F(z_k, c_k)``: one row per output of ``points.F`` (an integral over the
    motion, e.g. a mean square), with the exact Jacobian and Hessian of its point group."""

    name: str
    points: PointGroup
    weights: np.ndarray  # (count,)

    @property
    def size(self) -> int:
        return self.points.F.size1_out(0)

    def summation(self) -> sps.csr_matrix:
        """The constant (size, count * size) map from the stacked point outputs to the sums."""
        return sps.csr_matrix(sps.kron(np.asarray(self.weights, dtype=float)[None, :], sps.eye(self.size)))

    def value(self, w: ca.MX) -> ca.MX:
        return ca.mtimes(_dm(self.summation()), self.points.value(w))


Group = PointGroup | AffineGroup | SummedGroup


def select_columns(columns: np.ndarray, ncol: int) -> sps.csr_matrix:
    """``W`` of a part read at single columns: point k = column ``columns[k]``."""
    cnt = len(columns)
    return sps.csr_matrix((np.ones(cnt), (np.arange(cnt), columns)), shape=(cnt, ncol))


def ones_column(count: int) -> sps.csr_matrix:
    """``W`` of a part every one of ``count`` points reads from one column (e.g. the payload)."""
    return sps.csr_matrix(np.ones((count, 1)))


def identity_function(d: int) -> ca.Function:
    """z -> z, size d (no per-point constants)."""
    z = ca.SX.sym("z", d)
    return ca.Function("identity", [z, ca.SX.sym("c", 0)], [z])


def difference_function(d: int) -> ca.Function:
    """z = (a, b) -> a - b, both of size d (no per-point constants)."""
    z = ca.SX.sym("z", 2 * d)
    return ca.Function("difference", [z, ca.SX.sym("c", 0)], [z[:d] - z[d:]])


def stack_inputs(count: int, nw: int, parts: list[tuple[sps.spmatrix, np.ndarray]]) -> sps.csr_matrix:
    """``A`` of a point group whose input z_k is the concatenation of ``parts``.

    Each part is ``(W, idx)``: ``W`` (count, ncols) gives every point as a linear combination of
    columns (nodes), ``idx`` (ncols, d) the indices in ``w`` of the part's d components at each
    column; part p of point k is then ``sum_col W[k, col] * w[idx[col, :]]``.
    """
    dims = [idx.shape[1] for _, idx in parts]
    nz = sum(dims)
    rows, cols, vals = [], [], []
    off = 0
    for (W, idx), d in zip(parts, dims, strict=True):
        Wc = sps.coo_matrix(W)
        for i in range(d):
            rows.append(Wc.row * nz + off + i)
            cols.append(idx[Wc.col, i])
            vals.append(Wc.data)
        off += d
    A = sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(count * nz, nw))
    A.sum_duplicates()
    return A


class BlockCache:
    """Derivative blocks of groups that several NLPs share (a transcription's groups other than
    the refined hold points, rebuilt with every refinement round): the Jacobian block of such a
    group and its Hessian term as a function of its multipliers, built once on the shared
    symbols ``w`` (nw,) and ``p`` (n_p,). Only the groups in ``groups`` are kept, so the
    cache stays as large as they are."""

    def __init__(self, nw: int, n_p: int, groups: list[Group | PointGroup]) -> None:
        self.w = ca.MX.sym("w", nw)
        self.p = ca.MX.sym("p", n_p)
        self._groups = {id(gr): gr for gr in groups}
        for gr in groups:  # a summed group's Hessian is its point group's
            if isinstance(gr, SummedGroup):
                self._groups[id(gr.points)] = gr.points
        self._entries: dict[tuple[str, int], object] = {}

    def get(self, kind: str, group: object, make: Callable[[], object]) -> object:
        """``make()`` for ``group`` (kind ``jac`` or ``hess``), built once if the cache keeps it."""
        if self._groups.get(id(group)) is not group:
            return make()
        key = (kind, id(group))
        if key not in self._entries:
            self._entries[key] = make()
        return self._entries[key]


class StructuredNlp:
    """g, the Jacobian of g and the Hessian of the Lagrangian of an NLP

        min f(w, p) = f_lin(w, p) + sum_k mu_k(p) R(z_k, c_k) + 1/2 w' H0 w   s.t. g(w) = groups

    where ``f_lin`` is linear in w, the objective's point part ``R`` is a scalar point group
    ``objective`` with weights ``mu_k(p) = weights(p)[k]``, and ``H0`` a constant (e.g. a ridge).
    ``blocks``: the derivative blocks of the groups it keeps come from there (and ``w``, ``p``
    are its symbols), built on first use.
    """

    def __init__(
        self,
        nw: int,
        groups: list[Group],
        objective: PointGroup | None,
        weights: Callable[[ca.MX], ca.MX],  # p -> (1, count) objective weight per point
        f_lin: Callable[[ca.MX, ca.MX], ca.MX],  # (w, p) -> scalar, linear in w
        H0: sps.spmatrix | None = None,
        n_p: int = 0,
        blocks: BlockCache | None = None,
    ) -> None:
        self.nw = nw
        self.groups = groups
        self.objective = objective
        self.blocks = BlockCache(nw, n_p, []) if blocks is None else blocks
        self.w, self.p = self.blocks.w, self.blocks.p
        w, p = self.w, self.p
        self.g = ca.vertcat(*[gr.value(w) for gr in groups])
        self.ng = self.g.shape[0]
        f = f_lin(w, p)
        if objective is not None:
            run = objective.F.map(objective.count)(objective.inputs(w), ca.DM(objective.c))
            f = f + ca.mtimes(weights(p), ca.vec(run))
        H0t = None
        if H0 is not None:
            H0c = sps.csc_matrix(H0)
            f = f + 0.5 * ca.bilin(_dm(H0c), w, w)
            H0t = sps.triu(H0c).tocsc()
        self.f = f
        self.weights = weights
        self._H0t = H0t

    # ------------------------------------------------------------------ Jacobian
    def jac_g(self, with_g: bool = True) -> ca.Function:
        """(g, dg/dw) of (w, p). ``with_g=False`` gives a structurally zero ``g`` output: IPOPT's
        interface asks this function only for the Jacobian (g comes from its own function), and
        forming g again cost ~45 % of each call (seed N = 40: 0.047 -> 0.026 s per bound solve)."""
        w, p = self.w, self.p

        def block(gr: Group) -> ca.MX | ca.DM:
            if isinstance(gr, AffineGroup):
                return _dm(gr.G)
            if isinstance(gr, SummedGroup):
                return ca.mtimes(_dm(gr.summation()), _point_jacobian(gr.points, w, self.nw))
            return _point_jacobian(gr, w, self.nw)

        J = ca.vertcat(*[self.blocks.get("jac", gr, lambda gr=gr: block(gr)) for gr in self.groups])
        g = self.g if with_g else ca.MX(self.ng, 1)
        return ca.Function("nlp_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # ------------------------------------------------------------------ Hessian
    def hess_lag(self) -> ca.Function:
        w, p = self.w, self.p
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.ng)
        terms = []
        start = 0
        items: list[tuple[PointGroup, ca.MX]] = []
        for gr in self.groups:
            if isinstance(gr, PointGroup):
                lam = ca.reshape(lam_g[start : start + gr.size], gr.F.size1_out(0), gr.count)
                items.append((gr, lam))
            elif isinstance(gr, SummedGroup):  # point k's multipliers: weights[k] x the sums'
                items.append((gr.points, ca.mtimes(lam_g[start : start + gr.size], ca.DM(gr.weights).T)))
            start += gr.size
        if self.objective is not None:
            items.append((self.objective, lam_f * self.weights(p)))
        for gr, lam in items:
            term = self.blocks.get("hess", gr, lambda gr=gr: self._hessian_term(gr))
            if term is not None:
                terms.append(term(w, lam))
        if self._H0t is not None:
            terms.append(lam_f * _dm(self._H0t))
        H = terms[0] if terms else ca.MX(self.nw, self.nw)
        for t in terms[1:]:
            H = H + t
        if H.sparsity() != ca.Sparsity(self.nw, self.nw) and not H.sparsity().is_triu():
            raise AssertionError("Hessian assembly is not upper triangular")
        return ca.Function(
            "nlp_hess_l", [w, p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )

    def nlp(self) -> dict[str, ca.MX]:
        return {"x": self.w, "p": self.p, "f": self.f, "g": self.g}

    def _hessian_term(self, gr: PointGroup) -> ca.Function | None:
        """``(w, lam) -> sum_k A_k' d2(lam_k' F)/dz2 A_k`` of one point group (``lam``: its
        multipliers, (outputs, count)); None when ``F`` is affine."""
        lam = ca.MX.sym("lam", gr.F.size1_out(0), gr.count)
        term = _point_hessian(gr, lam, self.w, self.nw)
        return None if term is None else ca.Function(f"hess_{gr.name}", [self.w, lam], [term])


def _point_jacobian(gr: PointGroup, w: ca.MX, nw: int) -> ca.MX:
    """``blockdiag(dF/dz (z_k)) A`` of one point group, as a sparse MX."""
    z = ca.SX.sym("z", gr.nz)
    c = ca.SX.sym("c", gr.F.size1_in(1))
    J = ca.jacobian(gr.F(z, c), z)
    rr, cc = J.sparsity().get_triplet()
    Jnz = compiled(ca.Function(f"jnz_{gr.name}", [z, c], [ca.vertcat(*J.nonzeros()) if J.nnz() else ca.SX(0, 1)]))
    vals = ca.vec(Jnz.map(gr.count)(gr.inputs(w), ca.DM(gr.c)))
    ng_k = gr.F.size1_out(0)
    k = np.repeat(np.arange(gr.count), len(rr))
    e = np.tile(np.arange(len(rr)), gr.count)
    out_row = k * ng_k + np.tile(np.asarray(rr), gr.count)
    a_row = k * gr.nz + np.tile(np.asarray(cc), gr.count)
    src = k * len(rr) + e
    r, col, coef, s = _jacobian_entries(out_row, a_row, src, gr.A)
    return _assemble(r, col, coef, s, (gr.size, nw), vals)


def _point_hessian(gr: PointGroup, lam: ca.MX, w: ca.MX, nw: int) -> ca.MX | None:
    z = ca.SX.sym("z", gr.nz)
    c = ca.SX.sym("c", gr.F.size1_in(1))
    lk = ca.SX.sym("l", gr.F.size1_out(0))
    H = ca.hessian(ca.dot(lk, gr.F(z, c)), z)[0]
    if H.nnz() == 0:
        return None
    ra, cb = H.sparsity().get_triplet()
    Hnz = compiled(ca.Function(f"hnz_{gr.name}", [z, c, lk], [ca.vertcat(*H.nonzeros())]))
    vals = ca.vec(Hnz.map(gr.count)(gr.inputs(w), ca.DM(gr.c), lam))
    ne = len(ra)
    k = np.repeat(np.arange(gr.count), ne)
    a_row = k * gr.nz + np.tile(np.asarray(ra), gr.count)
    b_row = k * gr.nz + np.tile(np.asarray(cb), gr.count)
    src = k * ne + np.tile(np.arange(ne), gr.count)
    r, cc, coef, s = _hessian_entries(a_row, b_row, src, gr.A)
    return _assemble(r, cc, coef, s, (nw, nw), vals)


def _assemble(
    rows: np.ndarray, cols: np.ndarray, coef: np.ndarray, src: np.ndarray, shape: tuple[int, int], vals: ca.MX
) -> ca.MX:
    """The sparse matrix with entries ``M[rows[i], cols[i]] += coef[i] * vals[src[i]]``."""
    nrow, ncol = shape
    key = cols.astype(np.int64) * nrow + rows  # column-major = CasADi's nonzero order
    uniq, pos = np.unique(key, return_inverse=True)
    P = sps.csr_matrix((coef, (pos, src)), shape=(len(uniq), vals.shape[0]))
    sp = ca.Sparsity.triplet(nrow, ncol, (uniq % nrow).astype(int).tolist(), (uniq // nrow).astype(int).tolist())
    return ca.MX(sp, ca.mtimes(_dm(P), vals))


def _jacobian_entries(
    out_row: np.ndarray, a_row: np.ndarray, src: np.ndarray, A: sps.csr_matrix
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Entry (out_row, col) += vals[src] * A[a_row, col] for every nonzero of A's row."""
    req, pos = _expand(a_row, A.indptr)
    return out_row[req], A.indices[pos], A.data[pos], src[req]


def _hessian_entries(
    a_row: np.ndarray, b_row: np.ndarray, src: np.ndarray, A: sps.csr_matrix
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Entry (c1, c2) += vals[src] * A[a_row, c1] * A[b_row, c2], kept where c1 <= c2 (triu)."""
    i1, p1 = _expand(a_row, A.indptr)
    i2, p2 = _expand(b_row[i1], A.indptr)  # every nonzero of row a paired with every one of row b
    r, c = A.indices[p1[i2]], A.indices[p2]
    coef = A.data[p1[i2]] * A.data[p2]
    s = src[i1[i2]]
    keep = r <= c
    return r[keep], c[keep], coef[keep], s[keep]


def _expand(rows: np.ndarray, indptr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every nonzero of the requested CSR rows: (index into ``rows``, position in the CSR arrays)."""
    starts = indptr[rows]
    counts = indptr[rows + 1] - starts
    req = np.repeat(np.arange(len(rows)), counts)
    offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    return req, starts[req] + offs


def _dm(M: sps.spmatrix) -> ca.DM:
    """scipy sparse -> CasADi DM with the same structural nonzeros."""
    Mc = sps.csc_matrix(M)
    Mc.sort_indices()
    sp = ca.Sparsity(Mc.shape[0], Mc.shape[1], Mc.indptr.astype(int).tolist(), Mc.indices.astype(int).tolist())
    return ca.DM(sp, Mc.data.astype(float).tolist())  # a list converts ~2x faster than an array


def affine(group: PointGroup) -> AffineGroup:
    """The same group as ``G w + c`` (``F`` must be affine in z; checked)."""
    z = ca.SX.sym("z", group.nz)
    c = ca.SX.sym("c", group.F.size1_in(1))
    out = group.F(z, c)
    J = ca.jacobian(out, z)
    if ca.depends_on(J, z):
        raise ValueError(f"group {group.name!r} is not affine in its inputs")
    rr, cc = J.sparsity().get_triplet()
    Jf = ca.Function("J", [c], [ca.vertcat(*J.nonzeros()) if J.nnz() else ca.SX(0, 1), ca.substitute(out, z, 0 * z)])
    cnt, ng, nz = group.count, group.F.size1_out(0), group.nz
    vals, f0 = (np.asarray(x) for x in Jf.map(cnt)(ca.DM(group.c)))
    k = np.repeat(np.arange(cnt), len(rr))
    rows = k * ng + np.tile(np.asarray(rr, dtype=int), cnt)
    cols = k * nz + np.tile(np.asarray(cc, dtype=int), cnt)
    B = sps.csr_matrix((vals.T.ravel(), (rows, cols)), shape=(cnt * ng, cnt * nz))
    G = sps.csr_matrix(B @ group.A)
    G.eliminate_zeros()
    return AffineGroup(group.name, G, f0.T.ravel() + B @ group.b)
