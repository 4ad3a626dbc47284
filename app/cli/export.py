"""``dlcc export JOB_OR_RESULT [--c DIR] [--mat FILE] [--npz FILE]``: the verified controller as
a C99 library and as MATLAB/NumPy arrays (docs/firmware.md).

``JOB_OR_RESULT`` is a ``result.json`` written by ``dlcc solve --out`` (``format``
``dlcc-result/1``), or a job document, solved first. A controller that did not pass its
verification (a failed, infeasible or unverified result) is refused with the reason unless
``--force``, which records that reason in the export's header. Exit codes: 0 written, 1 the solve
of a job failed, 2 refused or invalid input (one line naming the field and the reason).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from app.export.limits import MAX_BYTES, MAX_ROWS, ExportRefused, Limits, require_gains, unverified_reason

EXPORT_EPILOG = (
    "Example: dlcc solve examples/seed-harmonic.json --out out/ && dlcc export out/result.json --c firmware/"
    " && make -C firmware"
)


def _fail(message: str) -> typer.Exit:
    print(f"error: {message}", file=sys.stderr)
    return typer.Exit(2)


def _result_of(path: Path) -> dict[str, Any]:
    from app.cli.inputs import InputError, document_errors, load_json

    try:
        doc = load_json(path)
    except InputError as exc:
        raise _fail(str(exc)) from None
    if not isinstance(doc, dict):
        raise _fail(f"{path}: not a result or job document (a JSON object)")
    if doc.get("format") == "dlcc-result/1":
        return doc
    errors = document_errors(doc)
    if errors:
        for field, reason in errors:
            print(f"error: {field}: {reason}", file=sys.stderr)
        raise typer.Exit(2)
    from app.solver.pipeline import solve_job

    print("solving the job first ...", file=sys.stderr)
    result = solve_job(doc)
    if result["status"] == "failed":
        print(f"error: the solve failed: {result.get('message')}", file=sys.stderr)
        raise typer.Exit(1)
    return result


def export(
    source: Path = typer.Argument(..., metavar="JOB_OR_RESULT", help="result.json of dlcc solve --out, or a job."),
    c_dir: Path | None = typer.Option(None, "--c", metavar="DIR", help="Write the C99 library here."),
    mat: Path | None = typer.Option(None, "--mat", metavar="FILE", help="Write the table as a MATLAB .mat file."),
    npz: Path | None = typer.Option(None, "--npz", metavar="FILE", help="Write the table as a NumPy .npz file."),
    force: bool = typer.Option(False, "--force", help="Export a controller that did not pass verification."),
    max_rows: int = typer.Option(MAX_ROWS, "--max-rows", min=1, help="Largest table accepted (rows)."),
    max_bytes: int = typer.Option(MAX_BYTES, "--max-bytes", min=1, help="Largest C table accepted (bytes of flash)."),
) -> None:
    """Export a verified controller: C99 firmware library, .mat, .npz."""
    if c_dir is None and mat is None and npz is None:
        raise _fail("--c, --mat or --npz: nothing to write; give at least one")
    result = _result_of(source)
    try:
        gains = require_gains(result)
    except ExportRefused as exc:
        raise _fail(str(exc)) from None
    why = unverified_reason(result)
    if why and not force:
        raise _fail(f"status: {why}; pass --force to export it anyway (recorded in the export)")
    written: list[str] = []
    try:
        if c_dir is not None:
            from app.export.c_library import c_library

            lib = c_library(gains, limits=Limits(max_rows, max_bytes), forced=why)
            c_dir.mkdir(parents=True, exist_ok=True)
            for name, text in lib.files.items():
                (c_dir / name).write_text(text)
            written.append(f"{c_dir}/ ({', '.join(lib.files)}; table {lib.table_bytes} bytes)")
        if mat is not None:
            from app.export.arrays import mat_bytes

            mat.write_bytes(mat_bytes(gains))
            written.append(str(mat))
        if npz is not None:
            from app.export.arrays import npz_bytes

            npz.write_bytes(npz_bytes(gains))
            written.append(str(npz))
    except ExportRefused as exc:
        raise _fail(str(exc)) from None
    except OSError as exc:
        raise _fail(f"{exc.filename}: cannot write ({exc.strerror})") from None
    if why:
        print(f"warning: exported UNVERIFIED ({why})", file=sys.stderr)
    print("wrote " + ", ".join(written))


def register(app: typer.Typer) -> None:
    """Add ``export`` to the ``dlcc`` command."""
    app.command("export", short_help="Export a verified controller (C99, .mat, .npz).", epilog=EXPORT_EPILOG)(export)
