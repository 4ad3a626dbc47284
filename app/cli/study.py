"""``dlcc study FILE [--workers N] [--out TABLE.csv] [--json]``: run a study locally.

FILE is the body of ``POST /api/v1/studies`` (``{"name", "base", "axes"}``). The points are
expanded and checked exactly as the API does (:func:`app.services.studies.expand`), then solved
by a pool of ``--workers`` processes; each process keeps its solver state between points
(:mod:`app.solver.nlp.cache`), so consecutive points on one process skip the builds they share.

``dlcc load-diagram JOB.json --along OFFSETS [--across OFFSETS]``: the study of a load diagram
(:func:`app.services.studies.load_diagram`: the payload's centre of mass swept along the tool
axis and across it), run the same way, one row per offset with what binds there; ``--emit``
prints the study (the body of ``POST /api/v1/studies``) instead of running it.

Exit codes: 0 every point ran (any status but ``failed``), 1 a point failed, 2 invalid input (one
line per error, naming the field and the reason, on stderr).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import typer
from pydantic import ValidationError
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from app.schemas import format_validation_errors
from app.schemas.result import JobStatus
from app.schemas.study import StudyPointView, StudyRequest, axis_label, is_load_diagram
from app.services.errors import DocumentRejected


def solve_point(index: int, document: dict[str, Any]) -> dict[str, Any]:
    """One point in a pool process: its status and figures (kg), like the jobs' summary columns,
    and what binds (:func:`app.services.studies.binding_names`)."""
    from app.services.studies import binding_names
    from app.solver.pipeline import solve

    result = solve(document)
    bound = result.bounds.open_loop_dlcc_kg if result.bounds else None
    wire = result.model_dump(mode="json", by_alias=True, include={"binding", "infeasibility"})
    return {
        "index": index,
        "status": result.status.value,
        "dlcc_kg": result.dlcc_kg,
        "open_loop_dlcc_kg": bound,
        "verified": result.verified,
        "error": None if result.status.value == "succeeded" else result.message,
        "binding": binding_names(wire.get("binding"), (wire.get("infeasibility") or {}).get("binding")),
    }


def run_points(documents: list[dict[str, Any]], workers: int, on_done: Any = None) -> list[dict[str, Any]]:
    """Solve ``documents`` on ``workers`` processes (``spawn``: no state forked from this one);
    ``on_done(row)`` after each. Rows come back in the order of ``documents``."""
    rows: list[dict[str, Any] | None] = [None] * len(documents)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_share_cores, initargs=(workers,)
    ) as pool:
        futures = [pool.submit(solve_point, i, d) for i, d in enumerate(documents)]
        for future in as_completed(futures):
            row = future.result()
            rows[row["index"]] = row
            if on_done is not None:
                on_done(row)
    return [r for r in rows if r is not None]


def _share_cores(workers: int) -> None:
    """Pool initializer: the ``workers`` points solved at once share the cores
    (:func:`app.solver.parallel.share_cores`)."""
    from app.solver.parallel import share_cores

    os.environ.update(share_cores(workers))


def _fmt(v: float | None) -> str:
    return "—" if v is None else f"{v:.4g}"


def table(paths: list[str], points: list[StudyPointView], title: str) -> Table:
    """One row per point: its axis values (headed by :func:`axis_label`), status, verified
    capacity and open-loop bound (kg), and what binds."""
    t = Table(title=title or "study")
    for column in ["#", *(axis_label(p) for p in paths), "status", "DLCC (kg)", "bound (kg)", "binding"]:
        t.add_column(column)
    for p in points:
        cells = [str(p.values.get(path)) for path in paths]
        t.add_row(str(p.index), *cells, p.status.value, _fmt(p.dlcc_kg), _fmt(p.open_loop_dlcc_kg),
                  "; ".join(p.binding) or "—")  # fmt: skip
    return t


def diagram_lines(paths: list[str], points: list[StudyPointView]) -> list[str]:
    """A load diagram's table as one line per offset: ``payload centre of mass along tool x =
    0.1 m: DLCC 0.8 kg, bound 0.891 kg (succeeded); binds: torque upper limit joint 1``."""
    out = []
    for p in points:
        where = ", ".join(f"{axis_label(path).removesuffix(' (m)')} = {p.values.get(path)} m" for path in paths)
        binds = "; ".join(p.binding) or "—"
        out.append(
            f"{where}: DLCC {_fmt(p.dlcc_kg)} kg, bound {_fmt(p.open_loop_dlcc_kg)} kg ({p.status.value}); "
            f"binds: {binds}"
        )
    return out


def _read(file: Path, base: bool = False) -> Any:
    """The JSON of ``file``; its job document's ``robot.urdf_file`` read in (the document itself, or
    a study's ``base``), relative to ``file``."""
    from app.cli.inputs import InputError, load_json, read_urdf_file

    try:
        doc = load_json(file)
        if not base:
            return read_urdf_file(doc, file.parent)
        if isinstance(doc, dict) and isinstance(doc.get("base"), dict):
            doc = {**doc, "base": read_urdf_file(doc["base"], file.parent)}
        return doc
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None


def _invalid(exc: ValidationError) -> typer.Exit:
    for field, reason in format_validation_errors(exc.errors()):
        print(f"error: {field}: {reason}", file=sys.stderr)
    return typer.Exit(2)


def _request(file: Path) -> StudyRequest:
    body = _read(file, base=True)
    try:
        return StudyRequest.model_validate(body)
    except ValidationError as exc:
        raise _invalid(exc) from None


def offsets(text: str, option: str) -> dict[str, Any]:
    """``--along``/``--across``: offsets (m) as ``a,b,c`` (a list) or ``start:stop:num`` (``num``
    evenly spaced, both ends included), as the values of a study axis. Raises ``typer.Exit(2)``
    naming the option."""
    words = text.replace(" ", "")
    try:
        if ":" in words:
            start, stop, num = words.split(":")
            return {"start": float(start), "stop": float(stop), "num": int(num)}
        return {"values": [float(w) for w in words.split(",")]}
    except ValueError:
        print(f"error: {option}: expected offsets in m as a,b,c or start:stop:num, got {text!r}", file=sys.stderr)
        raise typer.Exit(2) from None


def _run(request: StudyRequest, workers: int, out: Path | None, json_out: bool) -> None:
    """Expand and check ``request`` as the API does, solve its points on the pool, print the
    table (or JSON) and write the CSV; exit 2 for an invalid study, 1 when a point failed."""
    from app.services import studies
    from app.settings import get_settings

    try:
        points = studies.expand(request, get_settings())
    except DocumentRejected as exc:
        for field, reason in exc.problems:
            print(f"error: {field}: {reason}", file=sys.stderr)
        raise typer.Exit(2) from None
    err = Console(stderr=True)
    columns = (TextColumn("[bold]study"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err, disable=json_out) as bar:
        task = bar.add_task("study", total=len(points))
        rows = run_points([p.document for p in points], workers, lambda _row: bar.advance(task))
    views = [
        StudyPointView(values=p.values, job_id="", **{**r, "status": JobStatus(r["status"])})
        for p, r in zip(points, rows, strict=True)
    ]
    paths = [a.path for a in request.axes]
    if json_out:
        sys.stdout.write(json.dumps([v.model_dump(mode="json", exclude={"job_id"}) for v in views]) + "\n")
    elif is_load_diagram(paths):
        for line in diagram_lines(paths, views):
            sys.stdout.write(line + "\n")
    else:
        Console().print(table(paths, views, request.name))
    if out is not None:
        out.write_text(studies.points_csv(paths, views))
        if not json_out:
            Console().print(f"wrote {out}")
    if any(v.status == JobStatus.failed for v in views):
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    @app.command(epilog="Example: dlcc study examples/studies/seed-harmonic-duration.json --workers 2 --out table.csv")
    def study(
        file: Path = typer.Argument(..., help="Study (JSON): {name, base, axes}, as for POST /api/v1/studies."),
        workers: int = typer.Option(2, "--workers", min=1, max=64, help="Solver processes."),
        out: Path | None = typer.Option(None, "--out", help="Write the table as CSV to this file."),
        json_out: bool = typer.Option(False, "--json", help="Print the table as JSON on stdout."),
    ) -> None:
        """Run a study (a base job document over one or two axes) locally with a process pool."""
        _run(_request(file), workers, out, json_out)

    @app.command(
        "load-diagram",
        epilog="Example: dlcc load-diagram examples/seed-harmonic.json --along 0:0.3:4 --across=-0.1,0,0.1",
    )
    def load_diagram(
        file: Path = typer.Argument(..., help="Job document (JSON), the base of every point."),
        along: str | None = typer.Option(
            None,
            "--along",
            help="Centre-of-mass offsets from the tool point along the tool axis (m): a,b,c or start:stop:num. "
            "Planar arms: payload.com.0 (along the last link); urdf/library arms: payload.com.2 (tool z).",
        ),
        across: str | None = typer.Option(
            None,
            "--across",
            help="Offsets across the tool axis (m), same forms. Planar arms: payload.com.1 (normal to the link, "
            "in the plane); urdf/library arms: payload.com.0 (tool x). With --along: a grid over both.",
        ),
        name: str = typer.Option("", "--name", help="Study name; default 'load diagram: <the job's name>'."),
        workers: int = typer.Option(2, "--workers", min=1, max=64, help="Solver processes."),
        out: Path | None = typer.Option(None, "--out", help="Write the table as CSV to this file."),
        json_out: bool = typer.Option(False, "--json", help="Print the table as JSON on stdout."),
        emit: bool = typer.Option(
            False, "--emit", help="Print the study (the body of POST /api/v1/studies) and exit without solving."
        ),
    ) -> None:
        """Load diagram: capacity against the payload's centre-of-mass offset, with what binds at each offset."""
        from app.services import studies

        base = _read(file)
        if not isinstance(base, dict):
            print(f"error: {file}: expected a job document (a JSON object)", file=sys.stderr)
            raise typer.Exit(2)
        specs = [None if text is None else offsets(text, option) for text, option in ((along, "--along"),
                                                                                    (across, "--across"))]  # fmt: skip
        try:
            request = studies.load_diagram(base, specs[0], specs[1], name)
        except ValidationError as exc:
            raise _invalid(exc) from None
        except ValueError as exc:
            print(f"error: --along/--across: {exc}", file=sys.stderr)
            raise typer.Exit(2) from None
        if emit:
            sys.stdout.write(json.dumps(request.model_dump(mode="json", exclude_unset=True), indent=1) + "\n")
            return
        _run(request, workers, out, json_out)
