"""The controller as firmware (``controller.zip``, :mod:`app.export.bundle`), rendered once per
job and streamed from disk like the gain-table downloads (:mod:`app.services.downloads`).

A controller that did not pass its verification is refused (409, with the reason) unless
``force``; a forced archive records that reason in its header and is a file of its own."""

from __future__ import annotations

from pathlib import Path

from app.db.repo import JobStore
from app.services import jobs
from app.services.downloads import VERSION
from app.services.errors import Conflict
from app.services.file_cache import HeavyReads, cached_file


def controller_path(data_dir: Path, job_id: str, forced: bool) -> Path:
    return Path(data_dir) / "downloads" / job_id / f"{VERSION}-controller{'-forced' if forced else ''}.zip"


def controller_file(store: JobStore, data_dir: Path, heavy: HeavyReads, job_id: str, force: bool) -> Path:
    """The archive of a finished job's controller. Raises :class:`NotFound`, :class:`Conflict`
    (no result, no gain table, unverified without ``force``, a table over the export's limits)
    or :class:`Busy` (no render slot in time)."""
    from app.export.bundle import controller_zip
    from app.export.limits import ExportRefused, unverified_reason

    job = jobs.finished(store, job_id)
    why = unverified_reason(job.result_summary)
    if why and not force:
        raise Conflict(f"{why}; add ?force=true to download it anyway (the reason is recorded in the export)")

    def render() -> bytes:
        try:
            return controller_zip(jobs.gains(store, job_id), forced=why)
        except ExportRefused as exc:
            raise Conflict(str(exc)) from None

    return cached_file(controller_path(data_dir, job_id, bool(why)), render, heavy)
