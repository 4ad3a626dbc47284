"""Studies: expand a base job document over its axes into ordinary jobs, track them, cancel them,
and read the table (one row per point: values, job, status, verified capacity, bound, and what
binds).

Expansion (:func:`expand`) is shared by the API and ``dlcc study``: each axis path is resolved
against the base document (``*`` becomes every list index), every combination of values is
written into a copy of the base, and each copy is checked by :func:`app.services.validation.check`
(the API runs those checks in its checker processes, with their time cap).
Every problem names the axis (``axes.0.path``) or the point (``points.3.trajectory.duration``)
and the reason; nothing is stored unless every point is valid.

A load diagram (:func:`load_diagram`) is a study whose axes are components of the payload's
centre of mass (``payload.com.0`` ...): capacity against the offset along the tool axis and
across it.

Points are queued on the same :class:`~app.services.queue.JobQueue` as single jobs (after the commit),
so any worker on any machine picks them up; a message lost between the commit and the queue is
recovered by the workers' sweeper, as for single jobs.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydantic import ValidationError

from app.db.models import TERMINAL_STATUSES, JobStatus, Study
from app.db.studies import PointRow, StudyStore
from app.schemas.job import JobDocument
from app.schemas.study import (
    COM_PATH,
    StudyAxis,
    StudyPointView,
    StudyRequest,
    StudyStatus,
    StudySummary,
    StudyView,
)
from app.schemas.suggest import closest
from app.services import validation
from app.services.errors import Conflict, DocumentRejected, NotFound, public_error
from app.services.jobs import cancel as cancel_job
from app.services.queue import JobQueue
from app.services.work import hours
from app.settings import Settings

log = logging.getLogger("dlcc.services")

MAX_REPORTED_POINTS = 20  # invalid points reported in one refusal

Segment = str | int


@dataclass(frozen=True)
class Point:
    """One expanded point: ``values`` ``{axis path: value}`` and its job document."""

    values: dict[str, Any]
    document: dict[str, Any]


# ---------------------------------------------------------------------------- expansion
def axis_values(axis: StudyAxis) -> list[Any]:
    """The axis's values: as given, or ``num`` evenly spaced from ``start`` to ``stop`` (both
    included; integral values as integers, so integer fields such as ``elements`` accept them)."""
    if axis.values is not None:
        return list(axis.values)
    raw = np.linspace(float(axis.start), float(axis.stop), int(axis.num))  # type: ignore[arg-type]
    out: list[Any] = []
    for v in raw:
        v = float(round(float(v), 12))
        out.append(int(v) if v.is_integer() else v)
    return out


def resolve(path: str, full: Any) -> list[list[Segment]]:
    """The concrete paths ``path`` addresses in the document ``full`` (every field present,
    defaults included): ``*`` becomes every index of the list there. Raises ``ValueError`` with
    the reason (``no field 'trajectory.durration'``)."""
    targets: list[list[Segment]] = [[]]
    done: list[str] = []
    for seg in path.split("."):
        here = ".".join([*done, seg])
        nxt: list[list[Segment]] = []
        for t in targets:
            node = _walk(full, t)
            if isinstance(node, dict):
                if seg not in node:
                    meant = closest(seg, node)
                    raise ValueError(f"no field '{here}'" + (f"; did you mean `{meant}`?" if meant else ""))
                if node[seg] is None and len(done) + 1 < len(path.split(".")):
                    raise ValueError(f"'{here}' is not set in the base document")
                nxt.append([*t, seg])
            elif isinstance(node, list):
                if seg == "*":
                    nxt.extend([*t, i] for i in range(len(node)))
                elif seg.isdigit() and int(seg) < len(node):
                    nxt.append([*t, int(seg)])
                else:
                    raise ValueError(f"no element '{here}' (the list has {len(node)} elements)")
            else:
                raise ValueError(f"no field '{here}' ('{'.'.join(done)}' is a value, not an object or list)")
        if not nxt:
            raise ValueError(f"'{here}' addresses no element (the list is empty)")
        targets = nxt
        done.append(seg)
    return targets


def _walk(node: Any, segs: list[Segment]) -> Any:
    for s in segs:
        node = node[s]
    return node


def _assign(sparse: dict[str, Any], full: dict[str, Any], segs: list[Segment], value: Any) -> None:
    """Set ``value`` at ``segs`` in ``sparse`` (the base as the user wrote it), copying from
    ``full`` the parts of the path the user left to their defaults."""
    node: Any = sparse
    full_node: Any = full
    for s in segs[:-1]:
        full_node = full_node[s]
        if isinstance(node, dict) and (s not in node or node[s] is None):
            node[s] = copy.deepcopy(full_node)
        node = node[s]
    node[segs[-1]] = copy.deepcopy(value)


def override(document: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A copy of ``document`` with ``value`` at ``path`` (the axis path syntax: dotted fields, list
    indices, ``*`` for every element), as ``dlcc solve --set`` applies it. Paths are resolved
    against the document with its defaults filled in when it is valid, else as written. Raises
    ``ValueError`` naming the path and the reason."""
    out = copy.deepcopy(document)
    try:
        full = JobDocument.model_validate(document).model_dump(mode="json")
    except ValidationError:
        full = document
    for segs in resolve(path, full):
        _assign(out, full, segs, value)
    return out


def expand(request: StudyRequest, settings: Settings) -> list[Point]:
    """Every point of the study, each checked here (:func:`app.services.validation.check`; the
    API checks them in its checker processes instead: :func:`points_of` then
    :func:`point_problems`). Raises :class:`DocumentRejected` with every problem (axis paths
    first; then up to :data:`MAX_REPORTED_POINTS` invalid points)."""
    points = points_of(request, settings)
    problems = point_problems(points, [validation.check(p.document, settings).problems for p in points])
    problems = problems or work_problems(points, settings)
    if problems:
        raise DocumentRejected(problems)
    return points


def points_of(request: StudyRequest, settings: Settings) -> list[Point]:
    """Every point of the study, unchecked. Raises :class:`DocumentRejected` for bad axes."""
    sparse = request.base.model_dump(mode="json", exclude_unset=True)
    full = request.base.model_dump(mode="json")
    targets, problems = [], []
    for k, axis in enumerate(request.axes):
        try:
            targets.append(resolve(axis.path, full))
        except ValueError as exc:
            problems.append((f"axes.{k}.path", str(exc)))
    paths = [a.path for a in request.axes]
    if len(set(paths)) != len(paths):
        problems.append(("axes", "two axes have the same path"))
    values = [axis_values(a) for a in request.axes]
    total = int(np.prod([len(v) for v in values]))
    if total > settings.max_study_points:
        problems.append(("axes", f"{total} points; this service accepts at most {settings.max_study_points} per study"))
    if problems:
        raise DocumentRejected(problems)
    points = []
    for combo in itertools.product(*values):
        doc = copy.deepcopy(sparse)
        for concrete, value in zip(targets, combo, strict=True):
            for segs in concrete:
                _assign(doc, full, segs, value)
        points.append(Point(dict(zip(paths, combo, strict=True)), doc))
    return points


def work_problems(points: list[Point], settings: Settings) -> list[tuple[str, str]]:
    """The study's estimated solver time, the sum over its (valid) points, against
    ``DLCC_MAX_STUDY_WORK`` (:mod:`app.services.work`)."""
    total = sum(validation.estimated_work(JobDocument.model_validate(p.document)).seconds for p in points)
    if total <= settings.max_study_work:
        return []
    return [
        (
            "axes",
            f"{len(points)} points would take about {hours(total)} of solver time in all; this service accepts at "
            f"most {hours(settings.max_study_work)} per study (fewer points, or a lighter base document)",
        )
    ]


def point_problems(points: list[Point], found_per_point: list[list[tuple[str, str]]]) -> list[tuple[str, str]]:
    """The points' problems (``found_per_point``, one list per point) as the study's: each field
    prefixed ``points.N.`` and each reason with the point's axis values."""
    problems: list[tuple[str, str]] = []
    bad = 0
    for i, (point, found) in enumerate(zip(points, found_per_point, strict=True)):
        if not found:
            continue
        bad += 1
        if bad <= MAX_REPORTED_POINTS:
            where = ", ".join(f"{p} = {v}" for p, v in point.values.items())
            problems += [(f"points.{i}.{field}", f"at {where}: {reason}") for field, reason in found]
    if bad > MAX_REPORTED_POINTS:
        problems.append(("points", f"{bad} points are invalid; the first {MAX_REPORTED_POINTS} are listed"))
    return problems


# ---------------------------------------------------------------------------- load diagrams
PLANAR_ROBOT_TYPES = ("planar", "preset")


def com_components(base: dict[str, Any]) -> tuple[int, int, int]:
    """``(along, across, length)`` of ``payload.com`` for the base document's robot: planar arms
    ``(0, 1, 2)`` (x along the last link, y normal to it in the plane); urdf and library arms
    ``(2, 0, 3)`` (the tool link's z, the flange axis, and its x)."""
    robot = base.get("robot") if isinstance(base, dict) else None
    kind = robot.get("type", "planar") if isinstance(robot, dict) else "planar"
    return (0, 1, 2) if kind in PLANAR_ROBOT_TYPES else (2, 0, 3)


def load_diagram(
    base: dict[str, Any], along: dict[str, Any] | None, across: dict[str, Any] | None, name: str = ""
) -> StudyRequest:
    """The study of a load diagram: ``base`` (a job document as JSON) with its payload's centre of
    mass swept along the tool axis (``along``) and/or across it (``across``), each the values of a
    :class:`StudyAxis` without its path (``{"values": [m, ...]}`` or ``{"start", "stop", "num"}``,
    offsets in m from the tool point). The base's ``payload.com`` is kept for the components not
    swept (zeros when it has none). Raises ``pydantic.ValidationError`` for a bad base or axis and
    ``ValueError`` when neither axis is given."""
    if along is None and across is None:
        raise ValueError("give the offsets along the tool axis, across it, or both")
    i_along, i_across, length = com_components(base)
    doc = copy.deepcopy(base)
    payload = doc.get("payload")
    if not isinstance(payload, dict):
        payload = doc["payload"] = {"mode": "maximize"}
    com = payload.get("com")
    if not (isinstance(com, list) and len(com) == length):
        payload["com"] = [0.0] * length
    axes = [{"path": f"{COM_PATH}.{i}", **spec} for i, spec in ((i_along, along), (i_across, across)) if spec]
    title = name or str(base.get("name") or "")
    return StudyRequest.model_validate({"name": f"load diagram: {title}"[:200] if title else "load diagram",
                                        "base": doc, "axes": axes})  # fmt: skip


def binding_names(binding: Any, infeasible: Any = None) -> list[str]:
    """What limits the payload at a point, one name per constraint and joint (``torque upper
    limit joint 2``), the one active longest first: the result's ``binding`` (constraints active
    at the open-loop capacity, as time intervals; equal spans keep the result's order), or for an
    infeasible point its ``infeasibility.binding`` (where the needed torque leaves the envelope,
    largest excess first). Malformed entries are skipped."""
    for rows, timed in ((binding, True), (infeasible, False)):
        spans: dict[str, float] = {}
        for row in rows if isinstance(rows, list) else []:
            if not (isinstance(row, dict) and isinstance(row.get("constraint"), str)):
                continue
            joint = row.get("joint")
            name = f"{row['constraint']} joint {joint}" if isinstance(joint, int) else row["constraint"]
            start, stop = row.get("from"), row.get("to")
            span = float(stop) - float(start) if timed and isinstance(start, int | float) and isinstance(
                stop, int | float) else 0.0  # fmt: skip
            spans[name] = spans.get(name, 0.0) + max(span, 0.0)
        if spans:
            return sorted(spans, key=lambda name: -spans[name])  # stable: ties in the result's order
    return []


def job_name(name: str, values: dict[str, Any]) -> str:
    words = ", ".join(f"{p}={v}" for p, v in values.items())
    return f"{name} [{words}]"[:200] if name else f"study [{words}]"[:200]


# ---------------------------------------------------------------------------- service
def create(
    store: StudyStore, queue: JobQueue, settings: Settings, request: StudyRequest, points: list[Point] | None = None
) -> Study:
    """Expand (unless given the checked ``points``), store the study with one queued job per point
    (one transaction), then queue the jobs. Raises :class:`DocumentRejected`."""
    points = expand(request, settings) if points is None else points
    spec = request.model_dump(mode="json", exclude_unset=True, exclude={"name"})
    rows = [(p.values, p.document, job_name(request.name, p.values)) for p in points]
    study = store.create(request.name, spec, rows)
    for job_id in store.job_ids(study.id):
        try:
            queue.enqueue(job_id)
            store.jobs.mark_enqueued(job_id)
        except Exception:
            log.exception("study %s: job %s stored but not enqueued; the sweeper will pick it up", study.id, job_id)
    return study


def get(store: StudyStore, study_id: str) -> Study:
    study = store.get(study_id)
    if study is None:
        raise NotFound(f"no study {study_id}")
    return study


def point_view(row: PointRow) -> StudyPointView:
    return StudyPointView(
        index=row.index,
        values=row.values,
        job_id=row.job_id,
        status=JobStatus(row.status),
        dlcc_kg=row.dlcc_kg,
        open_loop_dlcc_kg=row.open_loop_dlcc_kg,
        verified=row.verified,
        error=public_error(row.error),
        binding=binding_names(row.binding, row.infeasible_binding),
    )


def summary(study: Study, rows: list[PointRow]) -> StudySummary:
    """Status, progress (done/total) and counts per job status of a study."""
    counts = {s.value: 0 for s in JobStatus}
    for r in rows:
        counts[r.status] = counts.get(r.status, 0) + 1
    done = sum(n for s, n in counts.items() if s in TERMINAL_STATUSES)
    if study.cancel_requested:
        status = StudyStatus.cancelled
    elif done == study.total:
        status = StudyStatus.finished
    elif counts[JobStatus.queued] == study.total:
        status = StudyStatus.queued
    else:
        status = StudyStatus.running
    return StudySummary(
        id=study.id,
        name=study.name,
        status=status,
        done=done,
        total=study.total,
        counts=counts,
        axes=[StudyAxis.model_validate(a) for a in study.spec.get("axes", [])],
        created_at=study.created_at,
        updated_at=study.updated_at,
    )


def view(store: StudyStore, study_id: str) -> StudyView:
    """The study with its table. Raises :class:`NotFound`."""
    study = get(store, study_id)
    rows = store.points(study_id)
    return StudyView(**summary(study, rows).model_dump(), points=[point_view(r) for r in rows])


def listing(store: StudyStore, *, limit: int, offset: int) -> tuple[list[StudySummary], int]:
    items, total = store.list(limit, offset)
    return [summary(s, store.points(s.id)) for s in items], total


def cancel(store: StudyStore, study_id: str) -> StudyView:
    """Cancel every unfinished point through the jobs' own cancel path (queued ones at once,
    running ones stopped by their supervisor). Like a job's cancel: raises :class:`NotFound`, or
    :class:`Conflict` for a study whose points have all ended (cancelling again is a no-op)."""
    study = get(store, study_id)
    if not study.cancel_requested and summary(study, store.points(study_id)).status == StudyStatus.finished:
        raise Conflict("study already finished: every point has ended")
    store.mark_cancel(study_id)
    for row in store.points(study_id):
        if row.status in (JobStatus.queued, JobStatus.running):
            cancel_job(store.jobs, row.job_id)
    return view(store, study_id)


TABLE_FIGURES = ("job_id", "status", "dlcc_kg", "open_loop_dlcc_kg", "verified", "binding")


def table_csv(view: StudyView) -> str:
    """The table as CSV: ``index``, one column per axis path, then :data:`TABLE_FIGURES` (kg;
    ``binding``: the point's :func:`binding_names` joined by ``; ``)."""
    return points_csv([a.path for a in view.axes], view.points)


def points_csv(paths: list[str], points: list[StudyPointView]) -> str:
    """:func:`table_csv` of any list of points (``dlcc study --out``)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["index", *(inert_text(path) for path in paths), *TABLE_FIGURES])
    for p in points:
        cells = [_cell(p.values.get(path)) for path in paths]
        figures = [
            p.job_id,
            p.status.value,
            _cell(p.dlcc_kg),
            _cell(p.open_loop_dlcc_kg),
            _cell(p.verified),
            "; ".join(p.binding),
        ]
        writer.writerow([p.index, *cells, *figures])
    return out.getvalue()


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def inert_text(text: str) -> str:
    """``text`` as a spreadsheet shows it and never runs it: a cell starting with ``= + - @``, a
    tab or a carriage return is read as a formula by Excel and LibreOffice (``=HYPERLINK(...)``),
    so it gets a leading ``'`` (OWASP, "CSV Injection"). Numbers are written by :func:`_cell`
    and never pass through here, so a negative value stays a number."""
    return "'" + text if text.startswith(FORMULA_STARTS) else text


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list):
        return " ".join(repr(float(x)) if isinstance(x, int | float) else inert_text(str(x)) for x in v)
    if isinstance(v, int | float):
        return repr(v)
    return inert_text(str(v))
