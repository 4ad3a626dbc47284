"""Direct collocation NLP of the DLCC problem (Algorithms 1-3 of the paper), CasADi + IPOPT.

One transcription serves every stage of a family: the payload ``m_p`` is always a decision
variable (fixed payloads pin its bounds), the objective is ``-w_payload * m_p + w_effort *
J / J_scale`` with the two weights as NLP parameters, and the torque and tolerance
margins enter only through bounds. So the maximise stage, the margin-shrunk stage, the
minimum-effort design stage and bisection feasibility solves reuse one compiled NLP.

Decision variables, per element i and node j = 0..K (tau_0 = 0 and the K collocation roots):

* ``x_ij = (q, qdot)`` (rad, rad/s) and a final column ``x_f`` at t_f;
* ``family = "open-loop"``: ``v_ij`` = joint torques divided by the joint stall torque;
* ``family = "hjb-galerkin"``: ``v_ij`` = Galerkin coefficients c_j (divided by ``c_scale``) of
  the monomials that reach the torque (Eq. 18/26 generalised to 2n states; pure-position
  monomials are dropped: their coefficients cannot change the torque); the torque is the law of
  Eq. 12, ``u = +1/2 R^-1 g(x)^T sum c_j dphi_j/dx``.

Constraints: collocation of ``D(q) qdd + C + G = u`` at the roots, ``q' = qdot`` at the roots
and no tau^K term in ``qdot`` (so ``q' = qdot`` everywhere), continuity of states and of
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
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import fields, replace
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

from app.solver.gains.basis import quadratic_basis, reaches_torque, symbolic_monomial, velocity_gradient_matrix
from app.solver.nlp.allocation import allocation_failed
from app.solver.nlp.collocation_rows import (
    CHECKS_PER_INTERVAL,
    continuity_groups,
    dynamics_groups,
    envelope_groups,
    tolerance_groups,
)
from app.solver.nlp.feasibility import probed_solve
from app.solver.nlp.held_envelope import held_envelope_groups
from app.solver.nlp.hold_refinement import MAX_REFINEMENTS, hold_excess_times, map_duals
from app.solver.nlp.layout import Layout, Rows, Symbols
from app.solver.nlp.load_rows import limit_groups
from app.solver.nlp.motion_rows import motion_limit_groups
from app.solver.nlp.solve_profile import Journal, function_seconds
from app.solver.nlp.stage import (
    CAPPED_STATUS,
    PROBED_STATUS,
    REACHED_STATUS,
    IterationCallback,
    NlpResult,
    ProbeTest,
    StageSettings,
    ipopt_options,
)
from app.solver.nlp.stage_bounds import stage_bounds
from app.solver.nlp.structured import BlockCache, PointGroup, StructuredNlp, ones_column, select_columns
from app.solver.problem.build import Problem

GALERKIN_SIGN = 1.0  # the paper's Eq. 12 as printed
GALERKIN_RIDGE = 1e-3
MAX_BUILT_STATES = 8  # NLPs of other refinement-point sets a transcription keeps (Transcription._switch)
# attributes that are the transcription's, not one refinement state's
_PERSISTENT = frozenset({"p", "family", "time_limit", "hold_seconds", "corners", "_layouts", "_built", "_built_key",
                         "_base_key", "_fixed"})  # fmt: skip


class Transcription:
    """The collocation NLP of one problem for one family (``open-loop`` or ``hjb-galerkin``).

    Built once per family and reused by every stage (the stage settings only change bounds and
    the two objective weights). The construction runs the steps below in order; each adds its
    constraint groups in the order of ``g``: kinematics and dynamics at the roots, continuity,
    the envelope at the nodes and between them (:mod:`collocation_rows`), the held torque's
    envelope (:mod:`held_envelope`), the tolerance band between nodes, and the job's flange and
    RMS limits and motion limits when it sets them (:mod:`load_rows`, :mod:`motion_rows`).
    """

    def __init__(
        self,
        problem: Problem,
        family: str,
        time_limit: float = 600.0,
        hold_seconds: float = 0.0,
        corners: tuple[tuple[float, float], ...] = (),
        extra_hold_times: np.ndarray | None = None,
    ) -> None:
        if family not in ("open-loop", "hjb-galerkin"):
            raise ValueError(family)
        self.p = problem
        self.family = family
        self.time_limit = time_limit  # s, IPOPT wall time per solve
        self.hold_seconds = hold_seconds  # s, how long the controller holds a torque (held_envelope)
        self.corners = tuple(corners)  # (link-mass factor, payload factor) of the set's corner plants
        # s, hold points added by refinement (see refine), or carried over from another transcription
        # of the same motion (the robust design starts from the nominal design's)
        self.extra_hold_times = np.zeros(0) if extra_hold_times is None else np.asarray(extra_hold_times, dtype=float)
        self._layouts: dict[int, dict[str, slice]] = {}  # g slices of every size built so far
        self._build()
        self._built_key = self._hold_key()
        self._base_key = self._built_key
        self._built: OrderedDict[tuple[float, ...], dict[str, Any]] = OrderedDict()  # see _switch

    def _build(self) -> None:
        """Every constraint group and the objective. After :meth:`refine` only the held-torque
        groups are built again: the others (and their derivative blocks, :class:`BlockCache`)
        do not depend on the hold points and are the first build's."""
        fixed = self.__dict__.get("_fixed")
        if fixed is None:
            self._layout()
            layout, p = self.layout, self.p
            sym = self._point_functions()
            envelope, env_nodes, mid_times = envelope_groups(layout, p.arm, sym)
            head = [*dynamics_groups(layout, sym), *continuity_groups(layout), *envelope]
            tolerance, tol_times = tolerance_groups(layout)
            limits, load_limits, flange_times = limit_groups(layout, p, sym)
            motion, motion_times = motion_limit_groups(layout, p, sym, CHECKS_PER_INTERVAL)
            tail = [*tolerance, *limits, *motion]
            run, wq, H0 = self._objective(sym)
            fixed = self._fixed = {
                "layout": layout, "sym": sym, "head": head, "tail": tail, "objective": (run, wq, H0),
                "env_nodes": env_nodes, "mid_times": mid_times, "tol_times": tol_times, "load_limits": load_limits,
                "flange_times": flange_times, "motion_times": motion_times,
                "motion_groups": {gr.name: gr for gr in motion},
                "blocks": BlockCache(layout.nw, 2, [*head, *tail, run]),
            }  # fmt: skip
        self._adopt_layout(fixed["layout"])
        for name in ("env_nodes", "mid_times", "tol_times", "load_limits", "flange_times", "motion_times",
                     "motion_groups"):  # fmt: skip
            setattr(self, name, fixed[name])
        sym = fixed["sym"]
        held, self.hold_functions, self.hold_times = held_envelope_groups(
            self.layout, self.p.arm, self._rate_hz(), self.hold_seconds, self.extra_hold_times, sym, self.corners
        )
        run, wq, H0 = fixed["objective"]
        self._assemble([*fixed["head"], *held, *fixed["tail"]], run, wq, H0, sym, fixed["blocks"])

    def _rate_hz(self) -> float:
        """The controller's rate (Hz; the held torque's tick)."""
        return float(self.p.spec.controller.rate_hz)

    def _layout(self) -> None:
        """Sizes and the index layout of the decision vector ``w = (X, V, m_p)``.

        ``ix[node, state]`` and ``iv[node, control]`` index the node columns (``nodes`` element
        nodes, then ``x_f`` at t_f); ``imp`` is the payload (kg). Galerkin controls are the
        coefficients of the monomials of the full state that reach the torque.
        """
        problem = self.p
        n = problem.dof
        full = quadratic_basis(2 * n)
        self.basis = [e for e, m in zip(full, reaches_torque(full, n), strict=True) if m]
        self.c_scale = 100.0
        nv = n if self.family == "open-loop" else len(self.basis)
        self._adopt_layout(Layout.of(problem.grid, self.family, n, nv, problem.stall, problem.slope))

    def _adopt_layout(self, layout: Layout) -> None:
        """``layout`` as the transcription's, its fields also as attributes (what the designs and
        the tests read)."""
        self.layout = layout
        for f in fields(Layout):
            if f.name != "family":
                setattr(self, f.name, getattr(layout, f.name))

    def _point_functions(self) -> Symbols:
        """The torque of the raw controls, the scaled dynamics residual and the scaled envelope
        expression at one point (recursive Newton-Euler for the inverse dynamics: far fewer
        operations than the Lagrangian form)."""
        n = self.n
        q, qd, a = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        v, m, none = ca.SX.sym("v", self.nv), ca.SX.sym("m"), ca.SX.sym("c", 0)
        arm = self.p.arm
        tau = self._torque_expr(q, qd, v, m, arm.mass_matrix(q, m))
        res = arm.inverse_dynamics(q, qd, a, m) - tau
        z_env = ca.vertcat(q, qd, v, m)
        return Symbols(
            q=q,
            qd=qd,
            qdd=a,
            v=v,
            m=m,
            none=none,
            tau=tau,
            z_env=z_env,
            F_tau=ca.Function("tau", [q, qd, v, m], [tau]),
            F_dyn=ca.Function("dyn", [ca.vertcat(q, qd, a, v, m), none], [res / ca.DM(self.stall)]),
            F_env=ca.Function("env", [z_env, none], [(tau + ca.DM(self.slope) * qd) / ca.DM(self.stall)]),
        )

    def _objective(self, sym: Symbols) -> tuple[PointGroup, np.ndarray, sps.csr_matrix | None]:
        """The running cost ``(x - x_d)' Q (x - x_d) + u' R u`` at every column, its quadrature
        weights ``wq`` (s) and, for Galerkin, a constant ridge Hessian on the coefficients.

        Galerkin has more coefficients than torques per node, so the coefficients are not unique;
        the tiny ridge (it moves the payload by ~1e-6 relative) makes the reduced Hessian
        definite, which takes IPOPT from hundreds of iterations to tens. Sets ``J_scale``
        (N^2 m^2 s, the effort of the stall torques over the motion).
        """
        n, N, ncol, problem = self.n, self.N, self.ncol, self.p
        wq = np.concatenate([np.tile(self.grid.colloc.quadrature, N) * self.grid.h, [0.0]])
        xd = problem.reference.desired_state(self.times)  # (nodes+1, 2n)
        xref = ca.SX.sym("xd", 2 * n)
        dx = ca.vertcat(sym.q, sym.qd) - xref
        cost = ca.sum1(ca.DM(problem.Q) * dx**2) + ca.sum1(ca.DM(problem.R) * sym.tau**2)
        F_run = ca.Function("run", [sym.z_env, xref], [cost])
        s_all = select_columns(np.arange(ncol), ncol)
        iq, iqd, imp = self.ix[:, :n], self.ix[:, n:], np.full((1, 1), self.imp)
        parts = [(s_all, iq), (s_all, iqd), (s_all, self.iv), (ones_column(ncol), imp)]
        run = self.layout.group("run", F_run, parts, ncol, xd.T.copy())
        self.J_scale = float(np.sum(problem.R * self.stall**2) * problem.reference.duration + 1e-12)
        H0 = None
        if self.family == "hjb-galerkin":
            d = np.zeros(self.nw)
            d[self.iv.ravel()] = 2.0 * GALERKIN_RIDGE / self.iv.size
            H0 = sps.diags(d).tocsr()
            H0.eliminate_zeros()
        return run, wq, H0

    def _assemble(
        self, groups: list, run: PointGroup, wq: np.ndarray, H0: sps.csr_matrix | None, sym: Symbols,
        blocks: BlockCache,
    ) -> None:  # fmt: skip
        """The structured NLP with objective ``-w_payload m_p + w_effort J / J_scale`` (+ ridge),
        the slices of ``g`` per group, the torque at every column and the iteration callback."""
        J_scale = self.J_scale
        self.structured = StructuredNlp(
            self.nw,
            groups,
            run,
            weights=lambda p: p[1] / J_scale * ca.DM(wq).T,
            f_lin=lambda w, p: -p[0] * w[self.imp],
            H0=H0,
            n_p=2,
            blocks=blocks,
        )
        n, nv = self.n, self.nv
        Z = run.inputs(self.structured.w)  # rows: q, qdot, v, m_p at every column
        tau_all = sym.F_tau.map(self.ncol)(Z[:n, :], Z[n : 2 * n, :], Z[2 * n : 2 * n + nv, :], Z[-1, :])
        self.F_tau_all = ca.Function("tau_all", [self.structured.w], [tau_all])
        self.slices: dict[str, slice] = {}
        start = 0
        for gr in groups:
            self.slices[gr.name] = slice(start, start + gr.size)
            start += gr.size
        self.ng = start
        self._layouts[self.ng] = dict(self.slices)
        self.rows = Rows(
            slices=self.slices,
            ng=self.ng,
            env_times=self.times[self.env_nodes],
            mid_times=self.mid_times,
            tol_times=self.tol_times,
            hold_times=self.hold_times,
            flange_times=self.flange_times,
            motion_times=self.motion_times,
            groups={gr.name: gr for gr in groups},
            w=self.structured.w,
            hold_functions=self.hold_functions,
            load_limits=self.load_limits,
        )
        self.nlp = self.structured.nlp()
        self._solvers: dict[tuple[bool, float | None], tuple[Any, Journal]] = {}  # by (warm mode, tol)
        self._derivative_functions: tuple[ca.Function, ca.Function] | None = None
        self.callback = IterationCallback(self.nw, self.ng, 2)

    def _torque_expr(self, q: ca.SX, qd: ca.SX, v: ca.SX, m: ca.SX, Dq: ca.SX) -> ca.SX:
        """Joint torque (N m) of the raw controls: ``tau_s v`` or the law of Eq. 12."""
        if self.family == "open-loop":
            return ca.DM(self.stall) * v
        x = ca.vertcat(q, qd)
        phi = ca.vertcat(*[symbolic_monomial(x, e) for e in self.basis])
        W = ca.jacobian(phi, qd).T  # (n, nb): W[k, j] = dphi_j / dqdot_k
        Rinv = ca.DM(np.diag(1.0 / self.p.R))
        return GALERKIN_SIGN * 0.5 * Rinv @ ca.solve(Dq, W @ (self.c_scale * v))

    def _solver(self, warm: bool = False, tol: float | None = None) -> tuple[Any, Journal]:
        """One IPOPT instance per transcription and (warm-start mode, tolerance): building one
        costs more than a warm re-solve. Jacobian and Hessian of the Lagrangian: the exact
        block-structured ones of :mod:`structured`, without SX expansion (measured: same
        iteration time, build 0.016 s instead of 0.11 s at N = 40). With the instance, the
        journal its KKT seconds are read from (:mod:`solve_profile`)."""
        key = (warm, tol)
        if key not in self._solvers:
            if self._derivative_functions is None:  # shared by every instance
                self._derivative_functions = (self.structured.jac_g(with_g=False), self.structured.hess_lag())
            jac_g, hess_lag = self._derivative_functions
            journal = Journal()
            opts = {
                "expand": False,
                "print_time": False,
                "iteration_callback": self.callback,
                "ipopt": {**ipopt_options(self.time_limit, warm, tol), **journal.options()},
                "jac_g": jac_g,
                "hess_lag": hess_lag,
            }
            name = f"dlcc_{'warm' if warm else 'cold'}_{len(self._solvers)}"
            self._solvers[key] = (ca.nlpsol(name, "ipopt", self.nlp, opts), journal)
        return self._solvers[key]

    def bounds(self, settings: StageSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(lbw, ubw, lbg, ubg) of one stage (:func:`stage_bounds.stage_bounds`)."""
        return stage_bounds(self.layout, self.rows, self.p, settings)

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
        w0[self.imp] = payload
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

    def solve(
        self, settings: StageSettings, stage: str = "", progress: Callable[[int], None] | None = None
    ) -> NlpResult:
        """Solve one stage from ``settings.warm`` (or ``settings.initial``), then (``settings.refine``,
        bounded held torques) re-solve it with hold points added where its held torque left the
        bound between them (:func:`hold_refinement.hold_excess_times`), until none does or
        ``MAX_REFINEMENTS`` rounds; the result counts the iterations and seconds of every solve.
        ``settings.ipopt_warm`` starts the first solve in IPOPT's warm-start mode from ``warm``;
        ``settings.max_iterations`` caps the iterations of all the solves together; with
        ``settings.probe_after`` a solve that cannot carry its fixed payload stops early
        (:func:`feasibility.probed_solve`, its probe iterations counted but not charged to the cap).
        ``progress(iteration)`` is called at every IPOPT iteration and may raise :class:`Cancelled`."""
        result = probed_solve(self, settings, stage, progress, settings.ipopt_warm and settings.warm is not None, True)
        for _ in range(MAX_REFINEMENTS):
            if not result.success or not settings.refine or not self.add_hold_points(settings, result.w):
                break
            charged = result.iterations - result.probe_iterations
            left = None if settings.max_iterations is None else settings.max_iterations - charged
            again = probed_solve(self, replace(settings, warm=result, initial={}, max_iterations=left), stage, progress,
                                 warm_mode=True)  # fmt: skip
            if again.status == CAPPED_STATUS:
                again.reason = f"stopped at the stage's cap of {settings.max_iterations} IPOPT iterations"
            again.iterations += result.iterations
            again.probe_iterations += result.probe_iterations
            again.seconds += result.seconds
            again.add_profile(result)
            result = again
        return result

    def add_hold_points(self, settings: StageSettings, w: np.ndarray) -> int:
        """Add hold points where the motion ``w``'s held torque leaves its bound under ``settings``
        between them (:func:`hold_refinement.hold_excess_times`; stages bounding held torques
        only); the number added, 0 leaving the NLP as it was."""
        if not (settings.hold_drift or settings.robust_set):
            return 0
        times = hold_excess_times(self.layout, self.rows, self._rate_hz(), settings, w)
        if len(times):
            self.refine(times)
        return len(times)

    def refine(self, times: np.ndarray) -> None:
        """Add hold points at ``times`` (s), rebuild the NLP (same ``w``; later stages keep them)."""
        self._switch(np.concatenate([self.extra_hold_times, np.asarray(times, dtype=float)]))

    def reset(self) -> None:
        """Back to the hold points it was constructed with: a reused transcription (:mod:`cache`)
        then poses the same NLPs, and IPOPT takes the same iterates, as a fresh one. Kept
        refinement points from another job made later stages start on an NLP their warm start
        was not solved on (UR5 design attempt 1: 139 iterations instead of 61 + 30)."""
        self._switch(np.array(self._base_key, dtype=float))

    def _hold_key(self) -> tuple[float, ...]:
        return tuple(float(t) for t in self.extra_hold_times)

    def _switch(self, extra: np.ndarray) -> None:
        """Make the NLP with refinement points ``extra`` (s) current: restored from
        :attr:`_built` (its functions and IPOPT instances, so no rebuild) or built, the current
        one kept there (at most :data:`MAX_BUILT_STATES`, the constructed one always)."""
        key = tuple(float(t) for t in extra)
        if key == self._built_key:
            return
        self._built[self._built_key] = {k: v for k, v in self.__dict__.items() if k not in _PERSISTENT}
        state = self._built.pop(key, None)
        if state is not None:
            self.__dict__.update(state)
        else:
            self.extra_hold_times = np.asarray(extra, dtype=float)
            self._build()
        self._built_key = key
        for old in list(self._built):
            if len(self._built) <= MAX_BUILT_STATES:
                break
            if old != self._base_key:
                del self._built[old]

    def solve_once(
        self,
        settings: StageSettings,
        stage: str,
        progress: Callable[[int], None] | None,
        warm_mode: bool = False,
        probe_test: ProbeTest | None = None,
    ) -> NlpResult:
        """One IPOPT solve of a stage (``warm_mode``: IPOPT's warm-start mode, ``nlp.WARM_START``;
        ``probe_test``: started after ``settings.probe_after`` iterations, :meth:`IterationCallback.watch`)."""
        warm = settings.warm is not None
        solver, journal = self._solver(warm=warm_mode, tol=settings.tol)
        lbw, ubw, lbg, ubg = self.bounds(settings)
        if warm:
            w0 = settings.warm.w.copy()
            lam_x0, lam_g0 = settings.warm.lam_w, settings.warm.lam_g
            if len(lam_g0) != self.ng:  # another layout (refined, or the robust transcription)
                lam_g0 = map_duals(self._layouts.get(len(lam_g0)), self.slices, self.ng, lam_g0)
        else:
            w0 = settings.initial.get("w")
            if w0 is None:
                lo, hi = settings.payload_bounds
                w0 = self.initial_guess(0.5 * (lo + min(hi, 1.0)))
            lam_x0 = np.zeros(self.nw)
            lam_g0 = np.zeros(self.ng)
        w0 = np.clip(w0, lbw, ubw)
        cb = self.callback
        cb.iteration = 0
        cb.cancelled = None
        cb.handler = progress
        cb.limit, cb.capped = settings.max_iterations, False
        cb.watch(settings.probe_after, lbg, ubg, (self.imp, settings.stop_at_payload), probe_test)
        opts_p = np.array([settings.w_payload, settings.w_effort])
        t0 = time.perf_counter()
        sol = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, p=opts_p, lam_x0=lam_x0, lam_g0=lam_g0)
        seconds = time.perf_counter() - t0
        cb.handler = None
        if cb.cancelled is not None:
            raise cb.cancelled
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", 0))
        if allocation_failed(status, iterations):  # raised, so the job fails instead of reading as infeasible
            raise MemoryError(f"the {stage} solve ended {status} at iteration {iterations} with its memory exhausted")
        w = np.asarray(sol["x"]).ravel()
        result = self._result(w, sol, status, stats, seconds, stage)
        result.function_seconds = function_seconds(stats)
        result.kkt_seconds = journal.kkt_seconds(iterations)
        if cb.capped:
            result.status, result.success = CAPPED_STATUS, False
            result.reason = f"stopped at the stage's cap of {settings.max_iterations} IPOPT iterations"
        elif cb.probed or cb.reached:
            result.status, result.success = PROBED_STATUS if cb.probed else REACHED_STATUS, False
        return result

    def _result(self, w: np.ndarray, sol: dict, status: str, stats: dict, seconds: float, stage: str) -> NlpResult:
        ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        tau = np.asarray(self.F_tau_all(w)).T
        return NlpResult(
            status=status,
            success=ok,
            iterations=int(stats.get("iter_count", 0)),
            seconds=seconds,
            payload=float(w[self.imp]),
            w=w,
            lam_w=np.asarray(sol["lam_x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            X=w[self.ix],
            U=tau,
            V=w[self.iv],
            stage=stage,
        )
