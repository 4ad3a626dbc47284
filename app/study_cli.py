"""``dlcc study FILE [--workers N] [--out TABLE.csv] [--json]``: run a study locally.

FILE is the body of ``POST /api/v1/studies`` (``{"name", "base", "axes"}``). The points are
expanded and checked exactly as the API does (:func:`app.services.studies.expand`), then solved
by a pool of ``--workers`` processes; each process keeps its solver state between points
(:mod:`app.solver.cache`), so consecutive points on one process skip the builds they share.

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
from app.schemas.study import StudyPointView, StudyRequest
from app.services.errors import DocumentRejected


def solve_point(index: int, document: dict[str, Any]) -> dict[str, Any]:
    """One point in a pool process: its status and figures (kg), like the jobs' summary columns."""
    from app.solver.pipeline import solve

    result = solve(document)
    bound = result.bounds.open_loop_dlcc_kg if result.bounds else None
    return {
        "index": index,
        "status": result.status.value,
        "dlcc_kg": result.dlcc_kg,
        "open_loop_dlcc_kg": bound,
        "verified": result.verified,
        "error": None if result.status.value == "succeeded" else result.message,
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
    t = Table(title=title or "study")
    for column in ["#", *paths, "status", "DLCC (kg)", "bound (kg)"]:
        t.add_column(column)
    for p in points:
        cells = [str(p.values.get(path)) for path in paths]
        t.add_row(str(p.index), *cells, p.status.value, _fmt(p.dlcc_kg), _fmt(p.open_loop_dlcc_kg))
    return t


def _request(file: Path) -> StudyRequest:
    from app.solve_cli import _InputError, _load

    try:
        body = _load(file)
    except _InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from None
    try:
        return StudyRequest.model_validate(body)
    except ValidationError as exc:
        for field, reason in format_validation_errors(exc.errors()):
            print(f"error: {field}: {reason}", file=sys.stderr)
        raise typer.Exit(2) from None


def register(app: typer.Typer) -> None:
    @app.command()
    def study(
        file: Path = typer.Argument(..., help="Study (JSON): {name, base, axes}, as for POST /api/v1/studies."),
        workers: int = typer.Option(2, "--workers", min=1, max=64, help="Solver processes."),
        out: Path | None = typer.Option(None, "--out", help="Write the table as CSV to this file."),
        json_out: bool = typer.Option(False, "--json", help="Print the table as JSON on stdout."),
    ) -> None:
        """Run a study (a base job document over one or two axes) locally with a process pool."""
        from app.services import studies
        from app.settings import get_settings

        request = _request(file)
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
        else:
            Console().print(table(paths, views, request.name))
        if out is not None:
            out.write_text(studies.points_csv(paths, views))
            if not json_out:
                Console().print(f"wrote {out}")
        if any(v.status == JobStatus.failed for v in views):
            raise typer.Exit(1)
