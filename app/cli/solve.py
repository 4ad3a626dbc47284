"""``dlcc solve FILE [--json] [--out DIR]``: run the pipeline on one job document.

Exit codes: 0 solved (any status but ``failed``), 1 failed, 2 invalid input (one line per
error, naming the field and the reason, on stderr).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from app.cli.inputs import InputError, document_errors, load_json, read_urdf_file
from app.schemas.result import ResultDocument
from app.services.as_deployed import capacities, check_how, scenario_rows, spectral_words, verified_how
from app.solver.gains.table import GainTable
from app.solver.progress import Progress as SolverProgress


def _fmt(v: Any, unit: str = "", digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}g}{(' ' + unit) if unit else ''}"
    return f"{v}{(' ' + unit) if unit else ''}"


def summary_table(result: ResultDocument | dict[str, Any]) -> Table:
    """The figures of a result document (typed, or as ``solve_job`` returns it), one row each."""
    r = result if isinstance(result, ResultDocument) else ResultDocument.from_json(result)
    t = Table(title=r.name or "DLCC result", show_header=False)
    t.add_column("quantity", style="bold")
    t.add_column("value")
    v = r.verification
    t.add_row("status", r.status.value)
    t.add_row("controller", r.controller)
    t.add_row("DLCC (verified)", _fmt(r.dlcc_kg, "kg"))
    t.add_row("open-loop bound", _fmt(r.bounds.open_loop_dlcc_kg, "kg"))
    t.add_row("static-holding bound", _fmt(r.bounds.static_dlcc_kg, "kg"))
    if r.ratio_to_open_loop is not None:
        t.add_row("verified / open-loop", f"{100 * r.ratio_to_open_loop:.2f} %")
    if r.nlp_dlcc_kg is not None and r.controller == "hjb-galerkin":
        t.add_row("Algorithm 1 NLP payload", _fmt(r.nlp_dlcc_kg, "kg"))
    if v is not None:
        t.add_row("verification", "passed" if v.passed else "FAILED")
        t.add_row("worst tracking error", _fmt(v.max_tracking_error, "rad") + f" (tolerance {v.tolerance})")
        t.add_row("worst torque violation", _fmt(v.max_torque_violation, "N m"))
        for c in v.robustness:
            t.add_row(
                f"  {c.case}",
                f"error {_fmt(c.max_tracking_error, 'rad')}, violation {_fmt(c.max_torque_violation, 'N m')}",
            )
    _deployed_rows(t, r)
    _robust_rows(t, r)
    t.add_row("solve time", _fmt(r.solve_seconds, "s", 3))
    t.add_row("verify time", _fmt(r.verify_seconds, "s", 3))
    t.add_row("message", r.message)
    return t


def _deployed_rows(t: Table, r: ResultDocument) -> None:
    """How the controller was verified (as deployed or continuous) and its sampled loop's spectral radius."""
    v = r.verification
    how = verified_how(v) if r.verified else check_how(v)
    if how:
        t.add_row("verified how" if r.verified else "checked how", how)
    rho = spectral_words(v)
    if rho:
        t.add_row("sampled loop", rho)


def _robust_rows(t: Table, r: ResultDocument) -> None:
    """Nominal and robust capacity side by side, then one line per plant of the uncertainty set."""
    cap = capacities(r)
    if cap is None:
        return
    t.add_row("nominal capacity", _fmt(cap["nominal_kg"], "kg"))
    t.add_row("robust capacity", _fmt(cap["robust_kg"], "kg") + " (every plant of the uncertainty set)")
    t.add_row("robust bound", _fmt(cap["robust_bound_kg"], "kg"))
    if cap["ratio"] is not None:
        t.add_row("robust / robust bound", f"{100 * cap['ratio']:.2f} %")
    for c in scenario_rows(r):
        t.add_row(
            f"  {c.case}",
            f"error {_fmt(c.max_tracking_error, 'rad')},"
            f" violation {_fmt(c.max_torque_violation, 'N m')},"
            f" {'passed' if c.passed else 'FAILED'}",
        )


def write_outputs(result: dict[str, Any], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "result.json"]
    files[0].write_text(json.dumps(result, indent=1))
    if result.get("gains"):
        (out / "gains.json").write_text(json.dumps(result["gains"], indent=1))
        (out / "gains.csv").write_text(GainTable.from_document(result["gains"]).to_csv())
        files += [out / "gains.json", out / "gains.csv"]
    return files


def apply_overrides(doc: Any, assignments: list[str]) -> Any:
    """``doc`` with each ``PATH=VALUE`` of ``--set`` applied in order (the study axis path syntax;
    VALUE read as JSON when it parses, else as a string). Raises :class:`InputError`."""
    from app.services.studies import override

    for item in assignments:
        path, sep, text = item.partition("=")
        if not sep or not path.strip():
            raise InputError(f"--set {item}: expected PATH=VALUE, e.g. --set trajectory.duration=1.2")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        if not isinstance(doc, dict):
            raise InputError("--set: the job document must be a JSON object")
        try:
            doc = override(doc, path.strip(), value)
        except ValueError as exc:
            raise InputError(f"--set {path.strip()}: {exc}") from None
    return doc


SOLVE_EPILOG = (
    "Example: dlcc solve examples/seed-harmonic.json --set trajectory.duration=1.2 --set tolerance=0.05 --out out/"
)


def register(app: typer.Typer) -> None:
    @app.command(short_help="Compute, design and verify the DLCC of a job.", epilog=SOLVE_EPILOG)
    def solve(
        file: Path = typer.Argument(..., help="Job document (JSON), e.g. examples/seed-harmonic.json."),
        json_out: bool = typer.Option(False, "--json", help="Print only the result document on stdout."),
        out: Path | None = typer.Option(
            None, "--out", help="Write result.json, gains.json, gains.csv here, e.g. --out out/."
        ),
        assignments: list[str] = typer.Option(
            [],
            "--set",
            metavar="PATH=VALUE",
            help="Override a field before solving (repeatable; VALUE as JSON), e.g. --set trajectory.duration=1.2.",
        ),
        urdf: Path | None = typer.Option(
            None, "--urdf", help="Read robot.urdf from this file (a urdf robot), e.g. --urdf arm.urdf."
        ),
    ) -> None:
        """Compute the DLCC of a job document, design and verify its controller."""
        err = Console(stderr=True)
        try:
            doc = apply_overrides(read_urdf_file(load_json(file), file.parent, urdf), assignments)
        except InputError as exc:
            print(f"error: {exc}", file=sys.stderr)
            raise typer.Exit(2) from None
        errors = document_errors(doc)
        if errors:
            for field, reason in errors:
                print(f"error: {field}: {reason}", file=sys.stderr)
            raise typer.Exit(2)
        from app.solver.pipeline import solve_job

        if json_out:
            result = solve_job(doc)
            sys.stdout.write(json.dumps(result) + "\n")
        else:
            with Progress(
                TextColumn("[bold]{task.fields[stage]:<22}"),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f}%"),
                TextColumn("{task.fields[detail]}"),
                TimeElapsedColumn(),
                console=err,
                transient=False,
            ) as bar:
                task = bar.add_task("solve", total=1.0, stage="start", detail="")

                def on_progress(p: SolverProgress) -> None:
                    bar.update(task, completed=p.fraction, stage=p.stage[:22], detail=p.message[:40])

                result = solve_job(doc, on_progress)
            Console().print(summary_table(result))
        if out is not None:
            files = write_outputs(result, out)
            if not json_out:
                Console().print("wrote " + ", ".join(str(f) for f in files))
        if result["status"] == "failed":
            raise typer.Exit(1)
