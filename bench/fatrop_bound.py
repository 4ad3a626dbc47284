"""FATROP against IPOPT + MUMPS on the project's own bound NLP (not a test; issue 27, item 4).

The problem is the bound stage of ``dlcc solve`` (open-loop, payload maximised alone, without
the pipeline's effort tie-break ``BOUND_EFFORT_WEIGHT``, the example's elements and Radau
degree), built by the project's :class:`~app.solver.nlp.transcription.Transcription` with its bounds
(:func:`~app.solver.nlp.stage_bounds.stage_bounds`) and initial guess. Solved as:

* ``ipopt``: the project's NLP and IPOPT settings as ``dlcc solve`` runs them (exact
  block-structured derivatives, ``app.solver.nlp.stage.ipopt_options``, tol 1e-8);
* ``ipopt-perm``: the same NLP with ``w`` permuted element by element (each element's nodes, the
  payload with element 0), to see whether MUMPS (QAMD ordering) cares about the variable order;
* ``ipopt-stage``: the stage-ordered form of :mod:`bench.stage_form` (a payload copy per stage,
  rows in stage order, rows without a bound left out), same derivatives, same IPOPT settings;
  ``ipopt-stage-all`` keeps the unbounded rows (what the payload copies do alone);
* ``fatrop*``: that stage-ordered form with FATROP (manual structure: N + 1 stages of 3n + 1
  states, 3nK controls) and CasADi's derivatives of its SX expansion (``fatrop-mx``: of the MX
  graph); ``fatrop-push-auto`` lets the interface detect the structure (it finds the same); the
  variants change FATROP's own barrier options (``FATROP_VARIANTS``); ``ipopt-stage-sx`` (and
  ``ipopt-stage-ad``, of the MX graph) give IPOPT those same CasADi derivatives, so that the two
  differ only in the solver.

Prints per solver: payload (kg), status, iterations, CPU and wall seconds of the solve (build
excluded: printed once as ``build``), CPU ms per iteration, medians of ``--repeat`` interleaved
runs. ``--warm``: also a re-solve of each from its own solution (primal only for FATROP, which
takes no duals, with ``mu_init`` 1e-6; IPOPT in its warm-start mode with the duals), the
refinement re-solves' situation.

Usage: ``.venv/bin/python bench/fatrop_bound.py [examples/seed-harmonic.json] [--repeat 3] [--only a,b] [--warm]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.solver.nlp.stage import StageSettings, ipopt_options  # noqa: E402
from app.solver.nlp.structured import _dm  # noqa: E402
from app.solver.nlp.transcription import Transcription  # noqa: E402
from app.solver.pipeline import hold_seconds  # noqa: E402
from app.solver.problem.build import build_problem, validate_job  # noqa: E402
from bench.stage_form import StageForm  # noqa: E402

TOL = 1e-8  # the project's bound-stage tolerance (app.solver.nlp.stage.TOL)
FATROP_BASE = {"print_level": 0, "tolerance": TOL, "tol_acceptable": 100 * TOL, "acceptable_iter": 10, "max_iter": 3000}
PUSH = {"mu_init": 1e-2, "bound_push": 1e-4, "bound_frac": 1e-4}  # start closer to the bounds, smaller barrier
FAST = {"mu_linear_decrease_factor": 0.1, "mu_superlinear_decrease_power": 1.8}  # a faster monotone decrease
FATROP_VARIANTS: dict[str, dict[str, Any]] = {  # "expand": FATROP on the SX expansion (not an option of FATROP's)
    "fatrop-mx": {},
    "fatrop": {"expand": True},
    "fatrop-mu1e-2": {"expand": True, "mu_init": 1e-2},
    "fatrop-mu1e-4": {"expand": True, "mu_init": 1e-4},
    "fatrop-push": {"expand": True, **PUSH},
    "fatrop-push-fast": {"expand": True, **PUSH, **FAST},
}


FATROP_TIMES: list[dict] = []  # FATROP's own statistics of every solve (its time split)


class Case:
    """The bound stage of one example: the transcription, its bounds and initial guess, the
    stage-ordered form and its bounds."""

    def __init__(self, path: Path) -> None:
        spec = validate_job(json.loads(path.read_text()))
        problem = build_problem(spec)
        self.tr = Transcription(problem, "open-loop", spec.time_limit, hold_seconds(spec.controller))
        fixed = spec.payload.mode != "maximize"
        self.settings = StageSettings.maximize(spec.payload.mass if fixed else spec.payload.max_mass)
        self.lbw, self.ubw, self.lbg, self.ubg = self.tr.bounds(self.settings)
        self.w0 = np.clip(self.tr.initial_guess(0.0), self.lbw, self.ubw)
        self.form = StageForm(self.tr, self.lbg, self.ubg)
        self.form_all = StageForm(self.tr, self.lbg, self.ubg, keep_unbounded=True)
        f = self.form
        self.lbz, self.ubz, self.z0 = f.to_z(self.lbw), f.to_z(self.ubw), f.to_z(self.w0)
        self.p = np.array([1.0, 0.0])


# one solve: (start: None, or a previous result's primal(-dual) point) -> (payload kg, status,
# iterations, the primal(-dual) point)
Solve = Callable[[tuple | None], tuple[float, str, int, tuple]]


def _ipopt_call(S: Any, x0: np.ndarray, lb: np.ndarray, ub: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
                p: np.ndarray, warm: tuple | None) -> tuple[str, int, np.ndarray, np.ndarray]:  # fmt: skip
    args = {"x0": x0, "lbx": lb, "ubx": ub, "lbg": lbg, "ubg": ubg, "p": p}
    if warm is not None:
        args.update(x0=warm[0], lam_x0=warm[1], lam_g0=warm[2])
    sol = S(**args)
    st = S.stats()
    return str(st["return_status"]), int(st["iter_count"]), np.asarray(sol["x"]).ravel(), sol


def ipopt_project(case: Case) -> Solve:
    """The project's NLP as ``dlcc solve`` builds it: (cold solve, warm solve)."""
    tr = case.tr
    jac, hess = tr.structured.jac_g(), tr.structured.hess_lag()

    def make(warm: bool) -> Any:
        opts = {"expand": False, "print_time": False, "jac_g": jac, "hess_lag": hess,
                "ipopt": ipopt_options(tr.time_limit, warm)}  # fmt: skip
        return ca.nlpsol(f"proj_{warm}", "ipopt", tr.nlp, opts)

    return _ipopt_pair(make, case.w0, case.lbw, case.ubw, case.lbg, case.ubg, case.p, lambda x: x[tr.imp])


def ipopt_permuted(case: Case) -> Solve:
    """The project's NLP with ``w`` in element order (the stage form's order, one payload)."""
    tr, f = case.tr, case.form
    key = np.where(f.wz >= 0, f.wz, f.mz[0]).astype(float)
    q = np.argsort(key, kind="stable")  # w' = w[q]
    qinv = np.argsort(q)
    x = ca.MX.sym("x", tr.nw)
    p, w = tr.structured.p, x[qinv.tolist()]
    nlp = {"x": x, "p": p, "f": ca.substitute([tr.structured.f], [tr.structured.w], [w])[0],
           "g": ca.substitute([tr.structured.g], [tr.structured.w], [w])[0]}  # fmt: skip
    g, J = tr.structured.jac_g()(w, p)
    jac = ca.Function("nlp_jac_g", [x, p], [g, J[:, q.tolist()]], ["x", "p"], ["g", "jac_g_x"])
    lf, lg = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", tr.ng)
    H = tr.structured.hess_lag()(w, p, lf, lg)
    P = sps.csr_matrix((np.ones(tr.nw), (np.arange(tr.nw), q)), shape=(tr.nw, tr.nw))  # (P H P')[a, b] = H[q[a], q[b]]
    Hf = H + H.T - ca.diag(ca.diag(H))
    Hq = ca.triu(ca.mtimes(ca.mtimes(_dm(P), Hf), _dm(P.T.tocsr())))
    hess = ca.Function("nlp_hess_l", [x, p, lf, lg], [Hq], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def make(warm: bool) -> Any:
        opts = {"expand": False, "print_time": False, "jac_g": jac, "hess_lag": hess,
                "ipopt": ipopt_options(tr.time_limit, warm)}  # fmt: skip
        return ca.nlpsol(f"perm_{warm}", "ipopt", nlp, opts)

    return _ipopt_pair(make, case.w0[q], case.lbw[q], case.ubw[q], case.lbg, case.ubg, case.p,
                       lambda x: x[qinv][tr.imp])  # fmt: skip


def ipopt_stage(case: Case, exact: bool = True, expand: bool = False, every_row: bool = False) -> Solve:
    """The stage-ordered form with IPOPT: the exact structured derivatives, or CasADi's own (of
    the MX graph, or of its SX expansion with ``expand``); ``every_row``: with the unbounded rows."""
    f = case.form_all if every_row else case.form
    extra: dict[str, Any] = {}
    if exact:
        jac, hess = f.ipopt_functions()
        extra = {"jac_g": jac, "hess_lag": hess}

    def make(warm: bool) -> Any:
        opts = {"expand": expand, "print_time": False, "ipopt": ipopt_options(case.tr.time_limit, warm), **extra}
        return ca.nlpsol(f"stage_{exact}_{every_row}_{warm}", "ipopt", f.nlp(), opts)

    return _ipopt_pair(make, case.z0, case.lbz, case.ubz, f.lbg, f.ubg, case.p, lambda x: x[f.mz[0]])


def _ipopt_pair(make: Callable[[bool], Any], x0: np.ndarray, lb: np.ndarray, ub: np.ndarray, lbg: np.ndarray,
                ubg: np.ndarray, p: np.ndarray, payload: Callable[[np.ndarray], float]) -> Solve:  # fmt: skip
    """A cold IPOPT instance and one in its warm-start mode (``ipopt_options(warm=True)``)."""
    cold, warm = make(False), make(True)

    def solve(start: tuple | None = None) -> tuple[float, str, int, tuple]:
        S = warm if start is not None else cold
        status, it, x, sol = _ipopt_call(S, x0, lb, ub, lbg, ubg, p, start)
        dual = (x, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return float(payload(x)), status, it, dual

    return solve


def fatrop(case: Case, options: dict[str, Any], auto: bool = False) -> Solve:
    """The stage-ordered form with FATROP (CasADi's derivatives of the MX graph, or of its SX
    expansion with ``options["expand"]``; ``options["convexify"]``: the interface's
    ``convexify_strategy`` for the Hessian of the Lagrangian)."""
    options = dict(options)
    expand = bool(options.pop("expand", False))
    convexify = {"convexify_strategy": options.pop("convexify")} if "convexify" in options else {}
    f = case.form
    st = f.structure
    if auto:
        struct = {"structure_detection": "auto", "equality": (f.lbg == f.ubg).tolist()}
    else:
        struct = {"structure_detection": "manual", "N": st.N, "nx": st.nx, "nu": st.nu, "ng": st.ng}

    def make(opts: dict[str, Any]) -> Any:
        return ca.nlpsol("fatrop", "fatrop", f.nlp(), {**struct, **convexify, "expand": expand, "print_time": False,
                                                        "fatrop": {**FATROP_BASE, **opts}})  # fmt: skip

    cold, warm = make(options), make({**options, "mu_init": 1e-6})

    def solve(start: tuple | None = None) -> tuple[float, str, int, tuple]:
        S = warm if start is not None else cold
        sol = S(x0=case.z0 if start is None else start[0], lbx=case.lbz, ubx=case.ubz, lbg=f.lbg, ubg=f.ubg, p=case.p)
        stt = S.stats()
        x = np.asarray(sol["x"]).ravel()
        FATROP_TIMES.append(stt["fatrop"])
        return float(x[f.mz[0]]), str(stt.get("return_status")), int(stt["iter_count"]), (x,)

    return solve


def builders(case: Case) -> dict[str, Callable[[], Solve]]:
    """Every solver of the comparison by name, built on call."""
    out: dict[str, Callable[[], Solve]] = {
        "ipopt": lambda: ipopt_project(case),
        "ipopt-perm": lambda: ipopt_permuted(case),
        "ipopt-stage": lambda: ipopt_stage(case),
        "ipopt-stage-all": lambda: ipopt_stage(case, every_row=True),
        "ipopt-stage-ad": lambda: ipopt_stage(case, exact=False),
        "ipopt-stage-sx": lambda: ipopt_stage(case, exact=False, expand=True),
        "fatrop-push-auto": lambda: fatrop(case, {"expand": True, **PUSH}, auto=True),
    }
    for name, opts in FATROP_VARIANTS.items():
        out[name] = lambda o=opts: fatrop(case, o)
    return out


def timed(fn: Callable, *args: Any) -> tuple[Any, float, float]:
    """``fn(*args)``, its process CPU and wall seconds."""
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn(*args)
    return out, time.process_time() - c0, time.perf_counter() - w0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("example", nargs="?", default=str(ROOT / "examples" / "seed-harmonic.json"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="", help="comma-separated solver names (default: all)")
    ap.add_argument("--warm", action="store_true", help="also re-solve each from its own solution")
    args = ap.parse_args()
    (case, _, build_wall) = timed(Case, Path(args.example))
    f = case.form
    print(f"{Path(args.example).name}: project NLP {case.tr.nw} variables, {case.tr.ng} rows; stage form {f.nz} "
          f"variables, {len(f.perm)} rows (N = {f.N}, nx {f.ns}, nu {f.nu}); built in {build_wall:.2f} s")  # fmt: skip
    table = builders(case)
    names = [n for n in table if not args.only or n in args.only.split(",")]
    solvers, runs = {}, {n: [] for n in names}
    for n in names:
        (solvers[n], build_cpu, _) = timed(table[n])
        print(f"  build {n}: {build_cpu:.2f} s CPU")
    for _ in range(args.repeat):
        for n in names:
            (res, cpu, wall) = timed(solvers[n])
            warm = timed(solvers[n], res[3]) if args.warm else None
            runs[n].append((res, cpu, wall, warm))
    ref = runs["ipopt"][-1][0][0] if "ipopt" in runs else None
    for n in names:
        _report(n, runs[n], ref)


def _report(name: str, runs: list, ref: float | None) -> None:
    res = runs[-1][0]
    cpu = statistics.median(r[1] for r in runs)
    wall = statistics.median(r[2] for r in runs)
    it = res[2]
    rel = "" if ref is None else f" ({res[0] / ref - 1:+.1e})"
    line = (f"{name:18s} payload {res[0]:.9f} kg{rel}  {res[1]:16s} {it:5d} it  cpu {cpu:7.3f} s  wall {wall:7.3f} s"
            f"  {1e3 * cpu / max(it, 1):7.2f} ms/it")  # fmt: skip
    if runs[-1][3] is not None:
        wres = runs[-1][3][0]
        wcpu = statistics.median(r[3][1] for r in runs)
        line += f"  | warm re-solve {wres[2]} it {wcpu:.3f} s ({wres[1]}, {wres[0]:.7f} kg)"
    print(line)


if __name__ == "__main__":
    main()
