"""Deploy a job's controller to an arm gateway, and the job's deployment history.

:func:`deploy` runs, in order: the port policy (off the allowlist -> 403 before the job is even
looked at), the job lookup (404), the gate (a gain table the gateway format can hold; a
controller that passed verification, or ``force`` with a non-empty ``reason``), then the device
session (:func:`app.services.devices.session`: char device, lock, gateway errors as 502/504)
around the upload (write the slot, read back its CRC-32, arm). Every attempt on an existing job,
refused or not, is recorded in its history; the history is best effort (a failed write never
changes the answer).
"""

from __future__ import annotations

import logging
import time
from typing import Any

from app.db.deployments import list_deployments, prune_deployments, record_deployment
from app.db.models import Deployment, Job
from app.db.repo import JobStore
from app.gateway import control_table, operations
from app.gateway.ports import LOCK_WAIT_S, port_allowed
from app.schemas.gateway import DeploymentList, DeploymentOutcome, DeploymentView, DeployRequest, DeployResult
from app.services import devices, jobs
from app.services.errors import DeployRefused, GatewayFailure, NotFound
from app.settings import Settings

log = logging.getLogger("dlcc.services.deploy")

DEPLOY_TIMEOUT_S = 0.1  # per exchange attempt without any answer
DEPLOY_RETRIES = 8
DEPLOY_DEADLINE_S = 60.0  # a whole upload
HISTORY_LIMIT = 50
HISTORY_KEEP = 200  # attempts kept per job; older ones are deleted as new ones are recorded


def gate(job: Job, table: Any, request: DeployRequest) -> tuple[dict[str, Any], bool]:
    """The job's gain table (``table``, its result's ``gains`` part, read alone) and whether its
    controller is verified; raises :class:`DeployRefused` (409: nothing to deploy, unverified
    without ``force``, a table the gateway cannot hold; 422: ``force`` without a reason).
    ``job`` is read with its result summary (:meth:`JobStore.get_summary`)."""
    result = job.result_summary
    if not isinstance(result, dict):
        raise DeployRefused(409, f"job is {job.status}; it has no result to deploy")
    if not isinstance(table, dict) or not table:
        raise DeployRefused(409, f"job {job.status} without a gain table; nothing to deploy")
    verified = jobs.verified(job)
    if not verified:
        why = str(job.error or job.message or result.get("message") or "verification did not pass").strip()
        if not request.force:
            raise DeployRefused(
                409,
                f"the controller did not pass verification ({why}); send force: true and a reason to deploy it anyway",
            )
        if not (request.reason or "").strip():
            raise DeployRefused(422, "a non-empty reason is required to force an unverified controller", "reason")
    try:
        control_table.encode_slot(table)
    except Exception as exc:  # a table the gateway format cannot hold
        log.warning("gain table of job %s cannot be encoded: %s", job.id, exc)
        raise DeployRefused(409, "the gain table cannot be encoded for the gateway (logged on the server)") from exc
    return table, verified


def slot_crc(store: JobStore, job_id: str) -> int:
    """CRC-32 of the slot image of the job's gain table: what a device armed with it holds.
    Raises :class:`~app.services.errors.NotFound`, or :class:`DeployRefused` (409) without one."""
    job = jobs.get(store, job_id)
    table = store.result_part(job_id, "gains")
    if not isinstance(table, dict) or not table:
        raise DeployRefused(409, f"job {job.status} without a gain table; nothing of it can be running")
    try:
        return control_table.crc32(control_table.encode_slot(table))
    except Exception as exc:  # a table the gateway format cannot hold was never deployed
        log.warning("gain table of job %s cannot be encoded: %s", job_id, exc)
        raise DeployRefused(409, "this job's gain table cannot be encoded for the gateway") from exc


def _clean(text: str | None) -> str | None:
    return None if text is None else text.encode("utf-8", "replace").decode("utf-8")


def _record(store: JobStore, job: Job, request: DeployRequest, job_verified: bool | None, **fields: Any) -> int | None:
    """Append one attempt to the job's history; its id, or None if it could not be stored."""
    try:
        row = record_deployment(
            store,
            job_id=job.id,
            port=_clean(request.port),
            baudrate=request.baudrate,
            device_id=request.device_id,
            forced=request.force,
            reason=_clean(request.reason),
            job_verified=job_verified,
            **fields,
        )
        prune_deployments(store, job.id, HISTORY_KEEP)
        return row.id
    except Exception:  # the device outcome is the answer; the history is best effort
        log.exception("could not record a deployment of job %s", job.id)
        return None


def _upload(settings: Settings, table: dict[str, Any], request: DeployRequest) -> dict[str, Any]:
    """The upload; a running arm is halted only when forced with a reason (the row records both)."""
    halt_running = request.force and bool((request.reason or "").strip())
    with devices.session(settings, request.port, LOCK_WAIT_S):
        return operations.deploy(
            table,
            request.port,
            request.baudrate,
            request.device_id,
            arm=True,
            timeout=DEPLOY_TIMEOUT_S,
            retries=DEPLOY_RETRIES,
            deadline_s=DEPLOY_DEADLINE_S,
            halt_running=halt_running,
        )


def deploy(store: JobStore, settings: Settings, job_id: str, request: DeployRequest) -> DeployResult:
    """Upload the job's gain table to the gateway named by ``request``, verify it by CRC-32 and
    arm it. Raises :class:`DeployRefused` (403, 404 via :class:`~app.services.errors.NotFound`,
    409, 422) or :class:`GatewayFailure` (502/504, with the history row's id)."""
    if not port_allowed(request.port, settings.serial_allowlist):
        refusal = devices.forbidden(request.port)
        job = store.get(job_id, full=False)
        if job is not None:
            _record(store, job, request, None, outcome=refusal.outcome, status_code=403, error=refusal.reason)
        raise refusal
    job = store.get_summary(job_id)
    if job is None:
        raise NotFound(f"no job {job_id}")
    job_verified: bool | None = None
    t0 = time.monotonic()
    try:
        table, job_verified = gate(job, store.result_part(job_id, "gains"), request)
        report = _upload(settings, table, request)
    except DeployRefused as refusal:
        verified = jobs.verified(job) if job_verified is None else job_verified
        _record(
            store, job, request, verified, outcome=refusal.outcome, status_code=refusal.status, error=refusal.reason
        )
        raise
    except GatewayFailure as failure:
        verified = jobs.verified(job) if job_verified is None else job_verified
        failure.deployment_id = _record(
            store,
            job,
            request,
            verified,
            outcome=failure.outcome,
            status_code=failure.status,
            error=failure.detail,
            error_type=failure.error_type,
            duration_s=round(time.monotonic() - t0, 4),
        )
        log.warning("deploy of job %s to %s failed: %s", job.id, request.port, failure.detail)
        raise
    return _succeeded(store, job, request, job_verified, report)


def _succeeded(
    store: JobStore, job: Job, request: DeployRequest, job_verified: bool, report: dict[str, Any]
) -> DeployResult:
    """Record a verified upload and describe it."""
    deployment_id = _record(
        store,
        job,
        request,
        job_verified,
        outcome=DeploymentOutcome.verified,
        status_code=200,
        armed=bool(report.get("armed")),
        crc32=int(report["crc32"]),
        bytes=int(report["bytes"]),
        packets=int(report["packets"]),
        retries=int(report["retries"]),
        duration_s=float(report["duration_s"]),
    )
    log.info(
        "job %s deployed to %s id %d: crc32 %s, %d bytes%s",
        job.id,
        request.port,
        request.device_id,
        report["crc32_hex"],
        report["bytes"],
        " (FORCED: unverified)" if not job_verified else "",
    )
    return DeployResult(
        deployment_id=deployment_id,
        job_id=job.id,
        verified=bool(report["verified"]),
        armed=bool(report.get("armed")),
        crc32=int(report["crc32"]),
        crc32_hex=str(report["crc32_hex"]),
        bytes=int(report["bytes"]),
        packets=int(report["packets"]),
        retries=int(report["retries"]),
        attempts=int(report.get("attempts", 0)),
        duration_s=float(report["duration_s"]),
        chunk_bytes=int(report.get("chunk_bytes", 0)),
        port=request.port,
        baudrate=request.baudrate,
        device_id=request.device_id,
        forced=request.force,
        reason=request.reason,
        job_verified=job_verified,
        device=dict(report.get("device") or {}),
    )


def deployment_view(row: Deployment) -> DeploymentView:
    return DeploymentView(
        id=row.id,
        job_id=row.job_id,
        port=row.port,
        baudrate=row.baudrate,
        device_id=row.device_id,
        forced=bool(row.forced),
        reason=row.reason,
        job_verified=row.job_verified,
        outcome=DeploymentOutcome(row.outcome),
        status_code=row.status_code,
        armed=row.armed,
        crc32=row.crc32,
        crc32_hex=None if row.crc32 is None else f"{row.crc32:08x}",
        bytes=row.bytes,
        packets=row.packets,
        retries=row.retries,
        duration_s=row.duration_s,
        error_type=row.error_type,
        error=row.error,
        created_at=row.created_at,
    )


def history(store: JobStore, job_id: str, *, limit: int = HISTORY_LIMIT, offset: int = 0) -> DeploymentList:
    """Every attempt to deploy the job, newest first. Raises :class:`~app.services.errors.NotFound`."""
    jobs.get(store, job_id)
    rows, total = list_deployments(store, job_id, limit, offset)
    return DeploymentList(items=[deployment_view(r) for r in rows], total=total, limit=limit, offset=offset)


def recent(store: JobStore, job_id: str) -> list[dict[str, Any]]:
    """The job's latest deployments as JSON, for the first render of its page (best effort: [])."""
    try:
        rows, _ = list_deployments(store, job_id, HISTORY_LIMIT, 0)
        return [deployment_view(r).model_dump(mode="json") for r in rows]
    except Exception:  # the page renders without its history rather than fail
        log.exception("deployment history of job %s unavailable", job_id)
        return []
