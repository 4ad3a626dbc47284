"""``dlcc solve`` end to end (in process): the summary table says how the controller was verified
and gives the sampled loop's spectral radius; a job without ``uncertainty`` has no robust rows.
(The robust rows themselves are checked on a real robust result in tests/web/test_as_deployed_pages.)"""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

from app.cli import app

ROOT = Path(__file__).resolve().parents[2]


def test_dlcc_solve_says_verified_as_deployed_with_the_spectral_radius(tmp_path: Path) -> None:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = 10
    doc["verification"] = {"robustness": False}
    path = tmp_path / "job.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    run = CliRunner().invoke(app, ["solve", str(path), "--out", str(out)], env={"COLUMNS": "200"})  # one line a row
    assert run.exit_code == 0, run.output
    result = json.loads((out / "result.json").read_text())
    ver = result["verification"]
    assert (ver["hold"], ver["rate_hz"], ver["delay"]) == ("zoh", 1000.0, 0)  # the schema's defaults
    assert ("verified " if ver["passed"] else "") + "as deployed at 1 kHz (zero-order hold)" in run.stdout
    rho = ver["max_spectral_radius"]
    stable = "< 1: stable" if rho < 1 else ">= 1: not stable as sampled"
    assert re.search(rf"max spectral radius of the sampled loop: {rho:.3f} \({re.escape(stable)}\)", run.stdout)
    assert "robust capacity" not in run.stdout and "nominal capacity" not in run.stdout


def test_dlcc_solve_prints_nominal_and_robust_capacity_with_an_uncertainty_set(tmp_path: Path) -> None:
    doc = json.loads((ROOT / "examples" / "seed-harmonic.json").read_text())
    doc["discretization"]["elements"] = 20
    doc["verification"] = {"robustness": False}
    doc["uncertainty"] = {"payload": 0.05, "link_mass": 0.05, "initial_angle": 0.01}
    path = tmp_path / "job.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out"
    run = CliRunner().invoke(app, ["solve", str(path), "--out", str(out)], env={"COLUMNS": "200"})
    assert run.exit_code == 0, run.output
    result = json.loads((out / "result.json").read_text())
    for key in ("nominal_dlcc_kg", "robust_dlcc_kg", "robust_bound_kg"):
        assert f"{result[key]:.4g} kg" in run.stdout, key
    assert f"{100 * result['robust_dlcc_kg'] / result['robust_bound_kg']:.2f} %" in run.stdout
    scenarios = result["robust"]["scenarios"]
    assert len(scenarios) == 8  # the corners of {payload, link mass, initial angle}, no samples asked
    for sc in scenarios:
        line = next(ln for ln in run.stdout.splitlines() if sc["case"] in ln)
        assert f"error {sc['max_tracking_error']:.4g} rad" in line
        assert ("passed" if sc["passed"] else "FAILED") in line
