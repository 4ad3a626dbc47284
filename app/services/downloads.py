"""Gain-table downloads (``/gains`` as JSON and as CSV), rendered once per job and streamed
from disk.

A result never changes once written, so each download is a file under
``<data_dir>/downloads/<job id>/`` (:func:`app.services.file_cache.cached_file`): the worker
writes the JSON one right after it stores the result (:func:`prerender`, from the result it
holds, with no database read; the CSV needs the solver's gain-table code, which the worker's
supervising process does not load). An API process that finds no file (the CSV, another data
directory, a result stored before this) renders it on first request from the gain table alone,
in a :class:`~app.services.file_cache.HeavyReads` slot, and every later request streams the
file. The JSON file holds the same bytes the API's JSON encoder gives the stored table.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Literal

from app.db.repo import JobStore
from app.services import jobs
from app.services.file_cache import HeavyReads, cached_file

log = logging.getLogger("dlcc.downloads")

VERSION = "v1"  # bump when a download's format changes: old files are then ignored
Format = Literal["json", "csv"]


def gains_path(data_dir: Path, job_id: str, fmt: Format) -> Path:
    return Path(data_dir) / "downloads" / job_id / f"{VERSION}-gains.{fmt}"


def render_gains(table: dict[str, Any], fmt: Format) -> bytes:
    """The download's bytes: compact JSON (as ``JSONResponse`` writes it) or the table's CSV
    (:meth:`app.solver.gains.table.GainTable.to_csv`)."""
    if fmt == "json":
        return json.dumps(table, ensure_ascii=False, allow_nan=False, indent=None, separators=(",", ":")).encode()
    from app.solver.gains.table import GainTable

    return GainTable.from_document(table).to_csv().encode()


def gains_file(store: JobStore, data_dir: Path, heavy: HeavyReads, job_id: str, fmt: Format) -> Path:
    """The download file of a finished job's gain table. Raises :class:`NotFound`,
    :class:`Conflict` (no result or no table) or :class:`Busy` (no render slot in time)."""
    jobs.finished(store, job_id)  # a light read: the job exists and has a result
    return cached_file(gains_path(data_dir, job_id, fmt), lambda: render_gains(jobs.gains(store, job_id), fmt), heavy)


def prerender(data_dir: Path, job_id: str, result: dict[str, Any] | None) -> None:
    """Write the JSON download of a just-stored result (nothing without a gain table). A failure
    is logged, never raised: the API renders a missing file on first request."""
    table = (result or {}).get("gains")
    if not isinstance(table, dict) or not table:
        return
    try:
        cached_file(gains_path(data_dir, job_id, "json"), lambda: render_gains(table, "json"))
    except Exception:
        log.warning("job %s: could not write the gain-table download", job_id, exc_info=True)
