"""A fine mesh converges like a coarse one: ``q' = qdot`` everywhere is imposed through a row
that stays well conditioned as the elements shrink.

Oracles: numpy's least-squares polynomial fit of the node values (the tau^K coefficient the
``leading`` row must annihilate), and IPOPT's own status and iteration count at N = 160 (the
element-start form of the same constraint ended at the acceptable level after 490 iterations).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.solver.nlp.transcription import StageSettings, Transcription
from app.solver.problem.build import build_problem, validate_job
from app.solver.problem.collocation import Collocation

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("scheme", ["radau", "legendre"])
@pytest.mark.parametrize("degree", [2, 3, 4, 5])
def test_leading_row_is_the_top_coefficient_of_the_node_polynomial(scheme: str, degree: int) -> None:
    col = Collocation(degree, scheme)
    rng = np.random.default_rng(degree)
    lower = np.polyval(rng.normal(size=degree), col.tau)  # degree K - 1
    assert abs(col.leading @ lower) <= 1e-12 * np.max(np.abs(lower))
    values = rng.normal(size=degree + 1)  # a degree-K polynomial through the nodes
    top = np.polyfit(col.tau, values, degree)[0]
    scale = np.max(np.abs([p.coeffs[0] for p in col._polys]))
    assert col.leading @ values * scale == pytest.approx(top, rel=1e-9)
    assert np.max(np.abs(col.leading)) == pytest.approx(1.0)


def test_seed_harmonic_bound_converges_at_160_elements() -> None:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = 160
    tr = Transcription(build_problem(validate_job(doc)), "open-loop")
    r = tr.solve(StageSettings.maximize(1e3, initial={"w": tr.initial_guess(0.0)}))
    assert r.status == "Solve_Succeeded"
    assert r.iterations <= 100
    n, h = tr.n, tr.grid.h
    t = (np.arange(tr.N)[:, None] + np.linspace(0.05, 0.95, 7)[None, :]).ravel() * h
    d = 1e-7
    dq = (tr.grid.interpolate(r.X, t + d)[:, :n] - tr.grid.interpolate(r.X, t - d)[:, :n]) / (2 * d)
    qd = tr.grid.interpolate(r.X, t)[:, n:]
    assert np.max(np.abs(dq - qd)) <= 1e-5 * np.max(np.abs(qd))
