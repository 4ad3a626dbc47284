"""Direct collocation NLP of the DLCC problem (Algorithms 1-3 of the paper), CasADi + IPOPT.

One transcription serves every stage of a family: the payload ``m_p`` is always a decision
variable (fixed payloads pin its bounds), the objective is ``-w_payload * m_p / m_scale +
w_effort * J / J_scale`` with the two weights as NLP parameters, and the torque and tolerance
margins enter only through bounds. So the maximise stage, the margin-shrunk stage, the
minimum-effort design stage and bisection feasibility solves reuse one compiled NLP.

Decision variables, per element i and node j = 0..K (tau_0 = 0 and the K collocation roots):

* ``x_ij = (q, qdot)`` (rad, rad/s) and a final column ``x_f`` at t_f;
* ``family = "open-loop"``: ``v_ij`` = joint torques divided by the joint stall torque;
* ``family = "hjb-galerkin"``: ``v_ij`` = Galerkin coefficients c_j (divided by ``c_scale``) of
  the monomials that reach the torque (Eq. 18/26 generalised to 2n states; pure-position
  monomials are dropped: their coefficients cannot change the torque); the torque is the law of
  Eq. 12, ``u = +1/2 R^-1 g(x)^T sum c_j dphi_j/dx``.

Constraints: collocation of ``D(q) qdd + C + G = u`` at the roots, continuity of states and of
the control/coefficient polynomials at element boundaries, ``x(0) = x_0``, optional final state,
joint limits, torque envelope ``-tau_s (1 - margin) <= u + k qdot <= tau_s (1 - margin)`` at every
node and between nodes, tolerance ``|q - q_d| <= eps (1 - margin)`` at every node and midpoint
(paths) or at t_f (point-to-point); margins per joint. The running cost
``(x - x_d)' Q (x - x_d) + u' R u`` is integrated with the collocation quadrature, which is the
Mayer form of Eq. 13-14 discretised by the same collocation.

Every constraint group and the running cost are described as per-point functions of linear images
of the decision vector (:mod:`structured`), which gives IPOPT the exact Jacobian and Hessian of
the Lagrangian without differentiating the whole expanded graph.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.basis import quadratic_basis, reaches_torque, symbolic_monomial, velocity_gradient_matrix
from app.solver.errors import Cancelled
from app.solver.problem import Problem
from app.solver.progress import Progress
from app.solver.structured import PointGroup, StructuredNlp, affine, stack_inputs

GALERKIN_SIGN = 1.0  # the paper's Eq. 12 as printed
GALERKIN_RIDGE = 1e-3
CHECKS_PER_INTERVAL = 1  # envelope and tolerance checks between consecutive nodes


@dataclass
class NlpResult:
    status: str
    success: bool
    iterations: int
    seconds: float
    payload: float
    objective: float
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    X: np.ndarray  # (nodes + 1, 2n)
    U: np.ndarray  # (nodes + 1, n) joint torques (N m)
    V: np.ndarray  # (nodes + 1, nv) raw control variables (scaled)
    stage: str = ""


@dataclass
class StageSettings:
    """Bounds and weights of one NLP stage. Margins are fractions of the stall torque and of the
    tolerance, one number for every joint or one per joint."""

    payload_bounds: tuple[float, float]
    torque_margin: float | np.ndarray = 0.0
    tolerance_margin: float | np.ndarray = 0.0
    w_payload: float = 1.0
    w_effort: float = 0.0
    warm: NlpResult | None = None
    initial: dict[str, np.ndarray] = field(default_factory=dict)


class _IterationCallback(ca.Callback):
    """IPOPT iteration callback: forwards the iteration count; a Cancelled raised by the
    user's progress function stops IPOPT (User_Requested_Stop) and is re-raised after."""

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np_ = nx, ng, np_
        self.handler = None
        self.iteration = 0
        self.cancelled: Cancelled | None = None
        self.construct("iteration_callback", {"enable_fd": False})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if n == "lam_p":
            return ca.Sparsity.dense(self.np_)
        return ca.Sparsity(0, 0)

    def eval(self, arg):  # noqa: ANN001
        self.iteration += 1
        if self.handler is not None and self.cancelled is None:
            try:
                self.handler(self.iteration)
            except Cancelled as exc:
                self.cancelled = exc
        return [1 if self.cancelled is not None else 0]


class Transcription:
    """The collocation NLP of one problem for one family (``open-loop`` or ``hjb-galerkin``)."""

    def __init__(self, problem: Problem, family: str, time_limit: float = 600.0) -> None:
        if family not in ("open-loop", "hjb-galerkin"):
            raise ValueError(family)
        self.p = problem
        self.family = family
        self.time_limit = time_limit
        n = problem.dof
        self.n = n
        grid = problem.grid
        self.grid = grid
        col = grid.colloc
        K, N = col.degree, grid.elements
        K1 = K + 1
        self.K, self.N, self.K1 = K, N, K1
        self.nodes = N * K1  # element nodes; column `nodes` is x_f
        self.times = grid.node_times  # (nodes + 1,)
        self.m_scale = 1.0
        self.stall = problem.stall
        self.slope = problem.slope

        # Galerkin basis: monomials of the full state that reach the torque.
        full = quadratic_basis(2 * n)
        mask = reaches_torque(full, n)
        self.basis_full = full
        self.basis = [e for e, m in zip(full, mask, strict=True) if m]
        self.c_scale = 100.0
        nv = n if family == "open-loop" else len(self.basis)
        self.nv = nv

        nX = 2 * n * (self.nodes + 1)
        nV = nv * (self.nodes + 1)
        nw = nX + nV + 1
        self.ix = np.arange(nX).reshape(self.nodes + 1, 2 * n)  # [node, state]
        self.iv = nX + np.arange(nV).reshape(self.nodes + 1, nv)
        self.imp = nX + nV
        self.nw = nw

        # ---------------------------------------------------------------- point functions
        q = ca.SX.sym("q", n)
        qd = ca.SX.sym("qd", n)
        a = ca.SX.sym("qdd", n)
        v = ca.SX.sym("v", nv)
        m = ca.SX.sym("m")
        none = ca.SX.sym("c", 0)
        arm = problem.arm
        Dq = arm.mass_matrix(q, m)
        tau = self._torque_expr(q, qd, v, m, Dq)
        self.F_tau = ca.Function("tau", [q, qd, v, m], [tau])
        res = arm.inverse_dynamics(q, qd, a, m) - tau  # recursive Newton-Euler: far fewer operations
        z_dyn = ca.vertcat(q, qd, a, v, m)
        F_dyn = ca.Function("dyn", [z_dyn, none], [res / ca.DM(self.stall)])
        z_env = ca.vertcat(q, qd, v, m)
        F_env = ca.Function("env", [z_env, none], [(tau + ca.DM(self.slope) * qd) / ca.DM(self.stall)])

        # ---------------------------------------------------------------- point maps
        # W matrices give every point of a group as a linear combination of the node columns.
        C = col.derivative  # (K1, K)
        h = grid.h
        ncol = self.nodes + 1
        roots = np.array([i * K1 + 1 + j for i in range(N) for j in range(K)])
        NK = N * K
        sel_roots = _select(roots, ncol)
        d_roots = sps.lil_matrix((NK, ncol))  # time derivative at the roots
        for i in range(N):
            for j in range(K):
                d_roots[i * K + j, i * K1 : (i + 1) * K1] = C[:, j] / h
        d_roots = d_roots.tocsr()
        iq, iqd = self.ix[:, :n], self.ix[:, n:]
        imp = np.full((1, 1), self.imp)
        ones = lambda cnt: sps.csr_matrix(np.full((cnt, 1), self.m_scale))  # noqa: E731 - m_p = m_scale * w[imp]
        groups: list = []

        def point_group(name, F, parts, cnt, c=None):  # noqa: ANN001, ANN202
            A = stack_inputs(cnt, nw, parts)
            cc = np.zeros((F.size1_in(1), cnt)) if c is None else c
            return PointGroup(name, F, A, np.zeros(A.shape[0]), cc)

        # q' = qdot at the roots (affine)
        F_kin = _difference(n)
        groups.append(affine(point_group("kin", F_kin, [(d_roots, iq), (sel_roots, iqd)], NK)))
        # D(q) qdd + C + G = u at the roots
        groups.append(
            point_group(
                "dyn",
                F_dyn,
                [(sel_roots, iq), (sel_roots, iqd), (d_roots, iqd), (sel_roots, self.iv), (ones(NK), imp)],
                NK,
            )
        )
        # The torque at t = 0 (node tau_0 of element 0) enters no collocation equation; pin it to
        # the dynamics there (state-polynomial acceleration at tau = 0) so the exported u_ff(t)
        # is the consistent one rather than an arbitrary point inside the envelope.
        C0 = np.array([np.polyder(pr)(0.0) for pr in col._polys])
        d0 = sps.lil_matrix((1, ncol))
        d0[0, :K1] = C0 / h
        s0 = _select(np.array([0]), ncol)
        groups.append(
            point_group("dyn0", F_dyn, [(s0, iq), (s0, iqd), (d0.tocsr(), iqd), (s0, self.iv), (ones(1), imp)], 1)
        )
        # continuity: start of element i+1 (or x_f) equals end of element i
        E_start = sps.lil_matrix((N, ncol))
        E_end = sps.lil_matrix((N, ncol))
        for i in range(N):
            E_start[i, (i + 1) * K1 if i < N - 1 else self.nodes] = 1.0
            E_end[i, i * K1 : (i + 1) * K1] = col.end
        E_start, E_end = E_start.tocsr(), E_end.tocsr()
        groups.append(affine(point_group("cont_x", _difference(2 * n), [(E_start, self.ix), (E_end, self.ix)], N)))
        groups.append(affine(point_group("cont_v", _difference(nv), [(E_start, self.iv), (E_end, self.iv)], N)))

        # envelope at every distinct node (Radau: element starts after the first coincide with the
        # previous element's last root, and x_f with the last root)
        if col.end_is_node:
            env_nodes = [0] + [i * K1 + j for i in range(N) for j in range(1, K1)]
        else:
            env_nodes = list(range(self.nodes + 1))
        self.env_nodes = np.array(env_nodes)
        ne = len(env_nodes)
        se = _select(self.env_nodes, ncol)
        env = point_group("env", F_env, [(se, iq), (se, iqd), (se, self.iv), (ones(ne), imp)], ne)
        groups.append(affine(env) if family == "open-loop" else env)

        # envelope between nodes: the torque the plant needs to follow the state polynomial
        # (open-loop: inverse dynamics; Galerkin: the law with interpolated coefficients)
        # (open-loop also at tau = 0, where the element's own acceleration is an extrapolation)
        inner = col.between_nodes(CHECKS_PER_INTERVAL)
        mids = np.concatenate([[0.0], inner]) if family == "open-loop" else inner
        self.mid_times = ((np.arange(N)[:, None] + mids[None, :]) * h).ravel()
        nm = len(mids)
        Lm = col.basis_at(mids)  # (nm, K1)
        dLm = col.basis_derivative_at(mids) / h
        W_mid = sps.lil_matrix((N * nm, ncol))
        dW_mid = sps.lil_matrix((N * nm, ncol))
        for i in range(N):
            W_mid[i * nm : (i + 1) * nm, i * K1 : (i + 1) * K1] = Lm
            dW_mid[i * nm : (i + 1) * nm, i * K1 : (i + 1) * K1] = dLm
        W_mid, dW_mid = W_mid.tocsr(), dW_mid.tocsr()
        if family == "open-loop":
            tau_mid = arm.inverse_dynamics(q, qd, a, m)
            z_mid = ca.vertcat(q, qd, a, m)
            F_mid = ca.Function("env_mid", [z_mid, none], [(tau_mid + ca.DM(self.slope) * qd) / ca.DM(self.stall)])
            parts = [(W_mid, iq), (W_mid, iqd), (dW_mid, iqd), (ones(N * nm), imp)]
        else:
            z_mid = ca.vertcat(q, qd, a, v, m)
            F_mid = ca.Function("env_mid", [z_mid, none], [F_env(z_env, none)])
            parts = [(W_mid, iq), (W_mid, iqd), (dW_mid, iqd), (W_mid, self.iv), (ones(N * nm), imp)]
        groups.append(point_group("env_mid", F_mid, parts, N * nm))
        # the tolerance band between nodes too (the state polynomial can bulge out of it)
        groups.append(affine(point_group("tol_mid", _identity(n), [(W_mid, iq)], N * nm)))

        # ---------------------------------------------------------------- objective
        Bq = col.quadrature
        wq = np.concatenate([np.tile(Bq, N) * h, [0.0]])  # quadrature weight per column
        xd = problem.reference.desired_state(self.times)  # (nodes+1, 2n)
        Qd, Rd = problem.Q, problem.R
        xref = ca.SX.sym("xd", 2 * n)
        dx = ca.vertcat(q, qd) - xref
        F_run = ca.Function("run", [z_env, xref], [ca.sum1(ca.DM(Qd) * dx**2) + ca.sum1(ca.DM(Rd) * tau**2)])
        s_all = _select(np.arange(ncol), ncol)
        run = point_group(
            "run", F_run, [(s_all, iq), (s_all, iqd), (s_all, self.iv), (ones(ncol), imp)], ncol, xd.T.copy()
        )
        self.J_scale = float(np.sum(Rd * self.stall**2) * problem.reference.duration + 1e-12)
        J_scale = self.J_scale
        H0 = None
        if family == "hjb-galerkin":
            # n torques per node, more coefficients than that: the coefficients are not unique.
            # A tiny ridge term (it moves the payload by ~1e-6 relative) makes the reduced Hessian
            # definite, which takes IPOPT from hundreds of iterations to tens.
            d = np.zeros(nw)
            d[self.iv.ravel()] = 2.0 * GALERKIN_RIDGE / nV
            H0 = sps.diags(d).tocsr()
            H0.eliminate_zeros()
        # objective: -w_payload * m_p + w_effort * J / J_scale (+ ridge)
        self.structured = StructuredNlp(
            nw,
            groups,
            run,
            weights=lambda p: p[1] / J_scale * ca.DM(wq).T,
            f_lin=lambda w, p: -p[0] * w[self.imp],
            H0=H0,
            n_p=2,
        )
        st = self.structured
        w = st.w
        Z = run.inputs(w)  # rows: q, qdot, v, m_p at every column
        self.F_J = ca.Function("J", [w], [ca.mtimes(ca.DM(wq).T, ca.vec(F_run.map(ncol)(Z, ca.DM(run.c))))])
        tau_all = self.F_tau.map(ncol)(Z[:n, :], Z[n : 2 * n, :], Z[2 * n : 2 * n + nv, :], Z[-1, :])
        self.F_tau_all = ca.Function("tau_all", [w], [tau_all])

        # ---------------------------------------------------------------- assemble
        self.slices: dict[str, slice] = {}
        start = 0
        for gr in groups:
            self.slices[gr.name] = slice(start, start + gr.size)
            start += gr.size
        self.ng = start
        self.nlp = st.nlp()
        self._solver_obj: Any = None
        self.callback = _IterationCallback(self.nw, self.ng, 2)
        self.build_seconds = 0.0

    # ------------------------------------------------------------------ pieces
    def _torque_expr(self, q: ca.SX, qd: ca.SX, v: ca.SX, m: ca.SX, Dq: ca.SX) -> ca.SX:
        n = self.n
        if self.family == "open-loop":
            return ca.DM(self.stall) * v
        x = ca.vertcat(q, qd)
        phi = ca.vertcat(*[symbolic_monomial(x, e) for e in self.basis])
        W = ca.jacobian(phi, qd).T  # (n, nb): W[k, j] = dphi_j / dqdot_k
        Rinv = ca.DM(np.diag(1.0 / self.p.R))
        return GALERKIN_SIGN * 0.5 * Rinv @ ca.solve(Dq, W @ (self.c_scale * v)) + 0 * n

    def _solver(self) -> Any:
        """One IPOPT instance per transcription (building it costs more than a warm re-solve).
        Later stages restart from the previous primal solution; IPOPT's own warm-start mode did
        not reduce iterations here.

        The Jacobian and the Hessian of the Lagrangian are the block-structured ones of
        :mod:`structured` (exact, and built in milliseconds instead of CasADi differentiating the
        whole expanded graph), evaluated without SX expansion (measured: same iteration time,
        build 0.016 s instead of 0.11 s at N = 40). MUMPS with the QAMD ordering
        (``mumps_pivot_order`` 6) factorises the collocation KKT systems ~20 % faster than its
        default at N = 160 (same iterates)."""
        if self._solver_obj is None:
            t0 = time.perf_counter()
            opts = {
                "expand": False,
                "print_time": False,
                "iteration_callback": self.callback,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": 1e-8,
                    "acceptable_tol": 1e-6,
                    "acceptable_iter": 10,
                    "linear_solver": "mumps",
                    "mumps_pivot_order": 6,
                    "mu_strategy": "adaptive",
                    "max_iter": 3000,
                    "max_wall_time": float(self.time_limit),
                },
            }
            opts["jac_g"] = self.structured.jac_g()
            opts["hess_lag"] = self.structured.hess_lag()
            self._solver_obj = ca.nlpsol("dlcc", "ipopt", self.nlp, opts)
            self.build_seconds += time.perf_counter() - t0
        return self._solver_obj

    # ------------------------------------------------------------------ bounds & guesses
    def bounds(self, s: StageSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        p = self.p
        n = self.n
        lbw = np.full(self.nw, -np.inf)
        ubw = np.full(self.nw, np.inf)
        ref = p.reference
        qd_ref, _, _ = ref.sample(self.times)
        eps = p.tolerance * (1.0 - np.broadcast_to(np.asarray(s.tolerance_margin, dtype=float), (n,)))  # per joint
        # joint limits (Omega)
        for k, lim in enumerate(p.arm.limits):
            if lim.position is not None:
                lbw[self.ix[:, k]] = lim.position[0]
                ubw[self.ix[:, k]] = lim.position[1]
            if lim.velocity is not None:
                lbw[self.ix[:, n + k]] = -lim.velocity
                ubw[self.ix[:, n + k]] = lim.velocity
        if ref.kind == "path":
            lbw[self.ix[:, :n]] = np.maximum(lbw[self.ix[:, :n]], qd_ref - eps)
            ubw[self.ix[:, :n]] = np.minimum(ubw[self.ix[:, :n]], qd_ref + eps)
        x0 = ref.x0
        lbw[self.ix[0]] = x0
        ubw[self.ix[0]] = x0
        if p.final_state == "desired":
            xf = ref.x_goal if ref.kind == "point-to-point" else ref.desired_state(np.array([ref.duration]))[0]
            lbw[self.ix[-1]] = xf
            ubw[self.ix[-1]] = xf
        lbw[self.imp] = s.payload_bounds[0] / self.m_scale
        ubw[self.imp] = s.payload_bounds[1] / self.m_scale
        lbg = np.zeros(self.ng)
        ubg = np.zeros(self.ng)
        sl = self.slices["tol_mid"]
        if ref.kind == "path":
            q_mid = ref.sample(self.mid_times)[0]
            lbg[sl] = (q_mid - eps).ravel()
            ubg[sl] = (q_mid + eps).ravel()
        else:
            lbg[sl], ubg[sl] = -np.inf, np.inf
        lim = np.broadcast_to(1.0 - np.asarray(s.torque_margin, dtype=float), (n,))  # per joint
        for name in ("env", "env_mid"):
            sl = self.slices[name]
            count = (sl.stop - sl.start) // n
            lbg[sl] = -np.tile(lim, count)  # point-major: joint i of point k at k * n + i
            ubg[sl] = np.tile(lim, count)
        return lbw, ubw, lbg, ubg

    def initial_guess(
        self, payload: float, torque: np.ndarray | None = None, states: np.ndarray | None = None
    ) -> np.ndarray:
        """Reference states and inverse-dynamics torques along them (or the given arrays)."""
        p = self.p
        w0 = np.zeros(self.nw)
        qdd = None
        if states is None:
            q, qd, qdd = p.reference.sample(self.times)
            states = np.hstack([q, qd])
        w0[self.ix] = states
        if torque is None and qdd is None:
            raise ValueError("torque is required with explicit states")
        if torque is None:
            ID = p.arm.inverse_dynamics.map(len(self.times))
            torque = np.asarray(ID(q.T, qd.T, qdd.T, payload)).T
        w0[self.iv] = self.controls_for_torque(states, torque, payload)
        w0[self.imp] = payload / self.m_scale
        return w0

    def controls_for_torque(self, states: np.ndarray, torque: np.ndarray, payload: float) -> np.ndarray:
        """Raw control variables realising ``torque`` at ``states``: scaled torque (open-loop) or
        the least-squares (minimum-norm) Galerkin coefficients, node by node."""
        if self.family == "open-loop":
            return torque / self.stall
        n = self.n
        out = np.zeros((len(states), self.nv))
        Dfun = self.p.arm.mass_matrix
        for k, (x, u) in enumerate(zip(states, torque, strict=True)):
            W = velocity_gradient_matrix(self.basis, n)(x)  # (n, nb)
            D = np.asarray(Dfun(x[:n], payload))
            rhs = 2.0 * (self.p.R * (D @ u)) / GALERKIN_SIGN  # W c = 2 R D u
            c, *_ = np.linalg.lstsq(W, rhs, rcond=None)
            out[k] = c / self.c_scale
        return out

    # ------------------------------------------------------------------ solve
    def solve(self, s: StageSettings, stage: str = "", progress=None) -> NlpResult:  # noqa: ANN001
        warm = s.warm is not None
        solver = self._solver()
        lbw, ubw, lbg, ubg = self.bounds(s)
        if warm:
            w0 = s.warm.w.copy()
            lam_x0, lam_g0 = s.warm.lam_w, s.warm.lam_g
        else:
            w0 = s.initial.get("w")
            if w0 is None:
                w0 = self.initial_guess(0.5 * (s.payload_bounds[0] + min(s.payload_bounds[1], 1.0)))
            lam_x0 = np.zeros(self.nw)
            lam_g0 = np.zeros(self.ng)
        w0 = np.clip(w0, lbw, ubw)
        cb = self.callback
        cb.iteration = 0
        cb.cancelled = None
        cb.handler = progress
        opts_p = np.array([s.w_payload, s.w_effort])
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, p=opts_p, lam_x0=lam_x0, lam_g0=lam_g0)
        seconds = time.perf_counter() - t0
        cb.handler = None
        if cb.cancelled is not None:
            raise cb.cancelled
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        w = np.asarray(sol["x"]).ravel()
        return self._result(w, sol, status, stats, seconds, stage)

    def _result(self, w: np.ndarray, sol: dict, status: str, stats: dict, seconds: float, stage: str) -> NlpResult:
        ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        tau = np.asarray(self.F_tau_all(w)).T
        return NlpResult(
            status=status,
            success=ok,
            iterations=int(stats.get("iter_count", 0)),
            seconds=seconds,
            payload=float(w[self.imp] * self.m_scale),
            objective=float(sol["f"]),
            w=w,
            lam_w=np.asarray(sol["lam_x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            X=w[self.ix],
            U=tau,
            V=w[self.iv],
            stage=stage,
        )

    def max_violations(self, r: NlpResult, s: StageSettings) -> dict[str, float]:
        """Largest constraint violations of a returned point (for diagnosing failures)."""
        g = np.asarray(ca.Function("g", [self.nlp["x"], self.nlp["p"]], [self.nlp["g"]])(r.w, [0, 0])).ravel()
        lbw, ubw, lbg, ubg = self.bounds(s)
        out = {}
        for name, sl in self.slices.items():
            gv = g[sl]
            out[name] = float(np.max(np.maximum(0, np.maximum(gv - ubg[sl], lbg[sl] - gv)), initial=0.0))
        out["bounds"] = float(np.max(np.maximum(0, np.maximum(r.w - ubw, lbw - r.w))))
        return out


def progress_adapter(progress, stage: str, lo: float, hi: float, max_iter: int):  # noqa: ANN001, ANN201
    """Maps IPOPT iterations of one stage onto [lo, hi] of the pipeline's progress."""
    if progress is None:
        return None

    def handler(iteration: int) -> None:
        frac = lo + (hi - lo) * min(1.0, iteration / max(1, max_iter))
        progress(Progress(stage=stage, fraction=frac, iteration=iteration, message=f"IPOPT iteration {iteration}"))

    return handler


def _select(columns: np.ndarray, ncol: int) -> sps.csr_matrix:
    """Point k = column ``columns[k]``."""
    cnt = len(columns)
    return sps.csr_matrix((np.ones(cnt), (np.arange(cnt), columns)), shape=(cnt, ncol))


def _identity(d: int) -> ca.Function:
    z = ca.SX.sym("z", d)
    return ca.Function("identity", [z, ca.SX.sym("c", 0)], [z])


def _difference(d: int) -> ca.Function:
    """z = (a, b) -> a - b, both of size d."""
    z = ca.SX.sym("z", 2 * d)
    return ca.Function("difference", [z, ca.SX.sym("c", 0)], [z[:d] - z[d:]])
