"""Fixtures of the export tests: a result's export written to disk and compiled, and the
job's own as-deployed verification run (the states the C law is fed, and the oracle's figures)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.export.c_library import CLibrary, c_library
from app.export.native import NativeLaw, build, compiler
from app.schemas.job import JobDocument
from app.solver.gains.table import GainTable
from app.solver.problem.build import Problem, build_problem
from app.solver.verify.sampled import SUBSTEPS, Simulation, controller_law
from app.solver.verify.verification import verify_table


@dataclass
class Exported:
    """A result, its export compiled twice (double, float32), and its verification run."""

    name: str
    result: dict[str, Any]
    problem: Problem
    directory: Path
    library: CLibrary
    double: NativeLaw
    single: NativeLaw
    figures: dict[str, Any]
    sim: Simulation

    @property
    def gains(self) -> dict[str, Any]:
        return self.result["gains"]

    def tick_states(self) -> np.ndarray:
        """The verification run's state at every controller tick (the law's inputs), (K, 2n)."""
        return self.sim.x[: len(self.sim.x) - 1 : SUBSTEPS]

    def python_torques(self) -> np.ndarray:
        """The solver's law (:func:`controller_law`, what the verification ran) at every tick."""
        table = GainTable.from_document(self.gains)
        law = controller_law(table)
        return np.array([law(k / table.rate_hz, x) for k, x in enumerate(self.tick_states())])

    def verify(self, law: Any = None) -> dict[str, Any]:
        v = self.problem.spec.verification
        fig, _ = verify_table(self.gains, self.problem.reference, self.problem.tolerance,
                              torque_tolerance=v.torque_tolerance, law=law)  # fmt: skip
        return fig


def export(name: str, result: dict[str, Any], directory: Path) -> Exported:
    if compiler() is None:
        pytest.skip("no C compiler (cc) on this machine")
    lib = c_library(result["gains"])
    directory.mkdir(parents=True, exist_ok=True)
    for fname, text in lib.files.items():
        (directory / fname).write_text(text)
    n = int(result["gains"]["dof"])
    double = NativeLaw(build(directory), n)
    single = NativeLaw(build(directory, float32=True), n, float32=True)
    problem = build_problem(JobDocument.model_validate(result["spec"]))
    fig, sim = verify_table(result["gains"], problem.reference, problem.tolerance,
                            torque_tolerance=problem.spec.verification.torque_tolerance)  # fmt: skip
    return Exported(name, result, problem, directory, lib, double, single, fig, sim)
