"""The block-structured Jacobian and Hessian handed to IPOPT against CasADi's own automatic
differentiation of the same NLP (the oracle), on planar and URDF arms, both NLP families."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from app.solver.nlp.transcription import Transcription
from app.solver.pipeline import hold_seconds
from app.solver.problem.build import build_problem, validate_job

ROOT = Path(__file__).resolve().parents[2]


def _doc(name: str, elements: int) -> dict:
    doc = copy.deepcopy(json.loads((ROOT / "examples" / name).read_text()))
    doc["discretization"]["elements"] = elements
    return doc


def _autodiff(tr: Transcription):
    w, p, f, g = (tr.nlp[k] for k in ("x", "p", "f", "g"))
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", tr.ng)
    J = ca.Function("J", [w, p], [g, ca.jacobian(g, w)])
    H = ca.Function("H", [w, p, lf, lg], [ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    return J, H


CASES = [
    ("seed-harmonic.json", "open-loop", 5, {}),
    ("seed-harmonic.json", "hjb-galerkin", 4, {}),
    ("seed-point-to-point.json", "open-loop", 4, {"scheme": "legendre"}),
    ("puma560.json", "open-loop", 3, {}),
]


def _assert_equal_to_autodiff(tr: Transcription) -> None:
    J_auto, H_auto = _autodiff(tr)
    J_ours, H_ours = tr.structured.jac_g(), tr.structured.hess_lag()
    rng = np.random.default_rng(3)
    for _ in range(3):
        w0 = tr.initial_guess(0.8) + 0.05 * rng.standard_normal(tr.nw)
        p0 = rng.uniform(0.1, 2.0, 2)
        lam, sigma = rng.standard_normal(tr.ng), float(rng.uniform(0.1, 2.0))
        g_a, Ja = J_auto(w0, p0)
        g_o, Jo = J_ours(w0, p0)
        Ha, Ho = H_auto(w0, p0, sigma, lam), H_ours(w0, p0, sigma, lam)
        assert np.allclose(np.asarray(g_o), np.asarray(g_a), rtol=0, atol=1e-12)
        scale_j = float(ca.mmax(ca.fabs(Ja)))
        scale_h = float(ca.mmax(ca.fabs(Ha)))
        assert float(ca.mmax(ca.fabs(ca.densify(Jo - Ja)))) <= 1e-11 * scale_j
        assert float(ca.mmax(ca.fabs(ca.densify(Ho - Ha)))) <= 1e-11 * scale_h
        assert Ho.sparsity().is_triu()
    # the structural patterns cover the automatic ones (IPOPT gets every nonzero)
    assert Jo.nnz() >= Ja.nnz() and Ho.nnz() >= Ha.nnz()


@pytest.mark.parametrize(("name", "family", "elements", "disc"), CASES)
def test_structured_derivatives_equal_automatic_ones(name, family, elements, disc) -> None:
    doc = _doc(name, elements)
    doc["discretization"].update(disc)
    _assert_equal_to_autodiff(Transcription(build_problem(validate_job(doc)), family))


@pytest.mark.parametrize(("name", "elements"), [("seed-harmonic.json", 5), ("puma560.json", 3)])
def test_a_refined_nlp_keeps_the_other_groups_blocks_and_its_derivatives_equal_automatic_ones(name, elements) -> None:
    """A refinement round builds the held-torque rows again and keeps every other group with its
    derivative blocks (structured.BlockCache): the refined NLP's Jacobian and Hessian, assembled
    from kept and new blocks with the multipliers of the rows after the grown group shifted,
    against CasADi's automatic derivatives of that NLP."""
    spec = validate_job(_doc(name, elements))
    problem = build_problem(spec)
    tr = Transcription(problem, "open-loop", hold_seconds=hold_seconds(spec.controller))
    before = {gr.name: gr for gr in tr.structured.groups}
    tr.structured.jac_g(), tr.structured.hess_lag()  # the first NLP's blocks, as its first solve builds them
    tr.refine(np.array([0.137, 0.61]) * problem.reference.duration)
    after = {gr.name: gr for gr in tr.structured.groups}
    assert after.keys() == before.keys() and after["env_hold"].count > before["env_hold"].count
    assert all(after[k] is before[k] for k in before if k != "env_hold")
    assert list(after).index("env_hold") < len(after) - 1  # rows after it: their multipliers moved
    _assert_equal_to_autodiff(tr)
