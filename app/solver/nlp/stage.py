"""The IPOPT side of one NLP stage: its settings, its result and the iteration callback.

A :class:`~app.solver.nlp.transcription.Transcription` is compiled once per family; every stage
(maximise, margin-shrunk maximise, minimum-effort design, bisection feasibility, diagnosis) is
one :class:`StageSettings` (payload bounds, margins, objective weights, warm start) handed to
:meth:`Transcription.solve`, which returns an :class:`NlpResult`. Units: kg, N m, s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import casadi as ca
import numpy as np

from app.solver.errors import Cancelled

# IPOPT's warm-start mode with a small barrier parameter, for a stage that restarts from the
# primal-dual solution of a stage with the same objective and a few bounds or constraints changed
# (a refinement re-solve; a design from the last design): a cold restart from the same primal
# point walks the whole barrier path again (40-60 iterations on UR5 where this takes 5-30). The
# restart point violates the added rows (new hold points, a tighter band), and slacks pushed only
# 1e-8 inside their bounds leave the Newton step almost no room (panda's first refinement re-solve
# crawled at step sizes of 1e-5 to 1e-2 for 70 iterations); pushed 1e-3 inside, with a barrier
# parameter to match, the 6- and 7-DOF pipelines take 4-24 % fewer iterations (docs/benchmarks.md).
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-3,
    "warm_start_bound_push": 1e-3,
    "warm_start_bound_frac": 1e-3,
    "warm_start_slack_bound_push": 1e-3,
    "warm_start_slack_bound_frac": 1e-3,
    "warm_start_mult_bound_push": 1e-8,
}


TOL = 1e-8  # IPOPT's convergence tolerance (scaled NLP error) of every stage unless it says otherwise
CAPPED_STATUS = "Maximum_Iterations_Exceeded"  # a stage stopped at its StageSettings.max_iterations
PROBED_STATUS = "Stopped_For_Probe"  # a solve its stall test stopped (StageSettings.probe_after)
REACHED_STATUS = "Payload_Reached"  # a solve stopped at StageSettings.stop_at_payload
# a constraint violation (max over the rows, scaled units) this small: a point (nearly) carrying
# the payload was reached (StageSettings.stop_at_payload)
PROBE_FEASIBLE = 1e-6


def ipopt_options(time_limit: float, warm: bool = False, tol: float | None = None) -> dict[str, Any]:
    """IPOPT settings of every stage. MUMPS with the QAMD ordering (``mumps_pivot_order`` 6)
    factorises the collocation KKT systems ~20 % faster than its default at N = 160 (same
    iterates). ``time_limit``: wall time per solve (s); ``warm``: with :data:`WARM_START`;
    ``tol``: the convergence tolerance (default :data:`TOL`; acceptable level 100x it)."""
    tol = TOL if tol is None else float(tol)
    base = {
        "print_level": 0,
        "sb": "yes",
        "tol": tol,
        "acceptable_tol": 100.0 * tol,
        "acceptable_iter": 10,
        "linear_solver": "mumps",
        "mumps_pivot_order": 6,
        "mu_strategy": "adaptive",
        "max_iter": 3000,
        "max_wall_time": float(time_limit),
    }
    return {**base, **WARM_START} if warm else base


@dataclass
class NlpResult:
    """One IPOPT solve: status, the primal-dual point and its states and torques per column."""

    status: str
    success: bool
    iterations: int
    seconds: float
    payload: float  # kg
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    X: np.ndarray  # (nodes + 1, 2n)
    U: np.ndarray  # (nodes + 1, n) joint torques (N m)
    V: np.ndarray  # (nodes + 1, nv) raw control variables (scaled)
    stage: str = ""
    reason: str | None = None  # why a stage that did not succeed ended, when IPOPT's status does not say
    probe_iterations: int = 0  # of ``iterations``, those of feasibility probes (feasibility.probed_solve)
    function_seconds: float = 0.0  # of ``seconds``, in the NLP functions (solve_profile)
    kkt_seconds: float | None = 0.0  # of ``seconds``, in IPOPT's KKT solves; None when not read (solve_profile)

    def add_profile(self, other: NlpResult) -> None:
        """Count ``other``'s (an earlier solve of the same stage) function and KKT seconds too."""
        self.function_seconds += other.function_seconds
        self.kkt_seconds = (
            None if self.kkt_seconds is None or other.kkt_seconds is None else (self.kkt_seconds + other.kkt_seconds)
        )


@dataclass(frozen=True)
class MarginProfile:
    """Extra torque margin that varies along the motion (fractions of the stall torque per joint):
    piecewise linear through ``values`` (points, n) at ``times`` (s), 0 when empty. The robust
    design grows it where the verification measured a torque excess, instead of charging a
    constant margin along the whole path."""

    times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    values: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def at(self, t: np.ndarray) -> np.ndarray:
        """The extra margin at times ``t``, shape (len(t), n) (or (len(t), 1) of zeros)."""
        if len(self.times) == 0:
            return np.zeros((len(t), 1))
        return np.stack([np.interp(t, self.times, self.values[:, j]) for j in range(self.values.shape[1])], axis=1)


@dataclass
class StageSettings:
    """Bounds and weights of one NLP stage. Margins are fractions of the stall torque and of the
    tolerance, one number for every joint or one per joint (a negative torque margin widens the
    envelope). The objective is ``-w_payload m_p + w_effort J / J_scale``.

    Build them by what the stage does: :meth:`maximize`, :meth:`min_effort`, :meth:`feasibility`.
    ``warm`` restarts from a previous solve (primal and dual); otherwise ``initial["w"]`` if given.
    ``hold_drift`` (set by :meth:`holding`) bounds the envelope at the speed one controller tick
    later for the torque needed at each check point (the design stages of a sampled controller).
    """

    payload_bounds: tuple[float, float]
    torque_margin: float | np.ndarray = 0.0
    tolerance_margin: float | np.ndarray = 0.0
    w_payload: float = 1.0
    w_effort: float = 0.0
    warm: NlpResult | None = None
    initial: dict[str, np.ndarray] = field(default_factory=dict)
    hold_drift: bool = False  # also bound the envelope of a torque held over one controller tick
    robust_set: bool = False  # also bound the envelope of the corner plants (robust design)
    margin_profile: MarginProfile = field(default_factory=MarginProfile)  # time-local extra torque margin
    # add hold points where the solved held torque leaves its bound between them, and re-solve
    # (Transcription.solve); off for the margin stage, whose solution only fixes the design payload
    refine: bool = True
    # start IPOPT in its warm-start mode from ``warm``'s primal-dual point (small barrier
    # parameter): for a stage that only tightens a few bounds of the stage ``warm`` solved
    ipopt_warm: bool = False
    tol: float | None = None  # IPOPT's convergence tolerance of this stage (None: TOL)
    # fraction of each motion limit kept free (a number, or by quantity: "acceleration", "jerk",
    # "torque_rate"); 0 at the bound, the design loop's for its stages (motion_rows.motion_bounds)
    motion_margin: float | dict[str, float] = 0.0
    # IPOPT iterations the stage may take over all its solves (refinement re-solves included);
    # reaching it stops the stage unsolved (CAPPED_STATUS, with a reason). None: IPOPT's max_iter
    max_iterations: int | None = None
    # a fixed-payload solve not converged after this many IPOPT iterations has its payload tested on
    # the same NLP and is stopped if out of reach (feasibility.probed_solve); None: never. The
    # test's iterations are not charged against ``max_iterations``
    probe_after: int | None = None
    # False: only the refinement re-solves are probed (the first NLP is known to carry the payload)
    probe_first: bool = True
    # stop at the first iterate carrying this payload (kg) with every row within PROBE_FEASIBLE:
    # the probe's test, which such a point answers (feasibility._test_settings)
    stop_at_payload: float | None = None

    def holding(self) -> StageSettings:
        """The same stage with the held-torque envelope bounded (zero-order-hold controllers)."""
        self.hold_drift = True
        return self

    @classmethod
    def maximize(
        cls,
        max_payload: float,
        torque_margin: float | np.ndarray = 0.0,
        tolerance_margin: float | np.ndarray = 0.0,
        warm: NlpResult | None = None,
        initial: dict[str, np.ndarray] | None = None,
    ) -> StageSettings:
        """The payload (kg) maximised alone over ``[0, max_payload]``."""
        return cls((0.0, max_payload), torque_margin, tolerance_margin, 1.0, 0.0, warm, initial or {})

    @classmethod
    def min_effort(
        cls,
        payload: float,
        torque_margin: float | np.ndarray = 0.0,
        tolerance_margin: float | np.ndarray = 0.0,
        warm: NlpResult | None = None,
        initial: dict[str, np.ndarray] | None = None,
    ) -> StageSettings:
        """The minimum-effort motion at a fixed ``payload`` (kg)."""
        return cls((payload, payload), torque_margin, tolerance_margin, 0.0, 1.0, warm, initial or {})

    @classmethod
    def feasibility(
        cls,
        payload: float,
        torque_margin: float | np.ndarray = 0.0,
        tolerance_margin: float | np.ndarray = 0.0,
        warm: NlpResult | None = None,
        initial: dict[str, np.ndarray] | None = None,
    ) -> StageSettings:
        """Whether ``payload`` (kg) can be carried: a minimum-effort solve read only for its
        success (the effort objective keeps the problem well posed)."""
        return cls.min_effort(payload, torque_margin, tolerance_margin, warm, initial)


class ProbeTest(Protocol):
    """What a watched solve still running after ``probe_after`` iterations asks
    (feasibility.PayloadTest)."""

    def start(self) -> None:
        """Begin the test (it may answer at once)."""

    def verdict(self) -> bool | None:
        """True: stop the solve; False: let it run on unwatched; None: no answer yet."""


class IterationCallback(ca.Callback):
    """IPOPT iteration callback: forwards the iteration count; a Cancelled raised by the
    user's progress function stops IPOPT (User_Requested_Stop) and is re-raised after. With a
    ``limit``, IPOPT is also stopped once it has taken that many iterations (``capped``). A watch
    (:meth:`watch`) with a ``probe_test`` starts that test after ``probe_after`` iterations, and
    IPOPT goes on until the test says stop (``probed``)."""

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np_ = nx, ng, np_
        self.handler = None
        self.iteration = 0
        self.cancelled: Cancelled | None = None
        self.limit: int | None = None  # iterations this solve may take
        self.capped = False
        self.probe_after: int | None = None  # iterations after which a watched solve starts its test
        self.lbg = self.ubg = np.zeros(0)
        self.probed = self.reached = False
        self.reach: tuple[int, float | None] = (0, None)
        self.probe_test: ProbeTest | None = None
        self.testing = False  # a started stall test has not answered yet
        self._g = ca.nlpsol_out().index("g")
        self.construct("iteration_callback", {"enable_fd": False})

    def watch(
        self,
        probe_after: int | None,
        lbg: np.ndarray,
        ubg: np.ndarray,
        reach: tuple[int, float | None] = (0, None),
        probe_test: ProbeTest | None = None,
    ) -> None:
        """Watch the next solve: ``probe_test`` (:class:`ProbeTest`) is started after ``probe_after``
        iterations (None: never); ``reach = (index, value)``: stop it (``reached``) at the first
        iterate whose variable ``index`` is at least ``value`` with every row within
        :data:`PROBE_FEASIBLE` of ``lbg``/``ubg``."""
        self.probe_after, self.lbg, self.ubg = probe_after, lbg, ubg
        self.reach, self.probe_test, self.testing = reach, probe_test, False
        self.probed = self.reached = False

    def _reached(self, x: Any, g: Any) -> bool:
        """Whether the iterate ``x`` (constraints ``g``) carries the watched payload (``reach``)."""
        index, target = self.reach
        if float(np.asarray(x).ravel()[index]) < target:
            return False
        g = np.asarray(g).ravel()
        violation = max(0.0, float(np.max(self.lbg - g, initial=0.0)), float(np.max(g - self.ubg, initial=0.0)))
        return violation <= PROBE_FEASIBLE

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

    def eval(self, arg: list) -> list[int]:
        self.iteration += 1  # IPOPT calls back at iteration 0 too: iteration - 1 taken so far
        if self.handler is not None and self.cancelled is None:
            try:
                self.handler(self.iteration)
            except Cancelled as exc:
                self.cancelled = exc
        if self.limit is not None and self.iteration > self.limit:
            self.capped = True
        if self.reach[1] is not None and self._reached(arg[0], arg[self._g]):
            self.reached = True
        if self.probe_after is not None and self.iteration > self.probe_after and self.probe_test is not None:
            self.probe_after, self.testing = None, True
            self.probe_test.start()
        if self.testing:
            verdict = self.probe_test.verdict()
            if verdict is not None:
                self.testing, self.probed = False, verdict
        return [1 if self.cancelled is not None or self.capped or self.probed or self.reached else 0]
