"""Domain errors of the services. Each carries the HTTP status an adapter answers with (the
adapters in :mod:`app.http.errors` turn them into responses); none of them is an HTTP object."""

from __future__ import annotations

from app.schemas.errors import PublicError
from app.schemas.errors import public_error as public_error  # the services' name for it
from app.schemas.gateway import DeploymentOutcome


class ServiceError(PublicError):
    """Base class: ``status`` is the HTTP status an adapter answers with, ``detail`` (= ``reason``)
    the words."""

    status = 500

    def __init__(self, detail: str) -> None:
        super().__init__(detail)
        self.detail = detail


class NotFound(ServiceError):
    """No such job."""

    status = 404


class Conflict(ServiceError):
    """Not possible in the job's current state (no result yet, already finished, ...)."""

    status = 409


class DocumentRejected(ServiceError):
    """A job document that cannot be queued: ``problems`` is ``[(dotted field path, reason)]``."""

    status = 422

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"{field}: {reason}" for field, reason in problems))
        self.problems = problems


class DeployRefused(ServiceError):
    """A gateway operation refused before any device was touched: port off the allowlist (403),
    port busy, no gain table or unverified controller (409), a missing reason (422, ``field``)."""

    def __init__(self, status: int, reason: str, field: str = "") -> None:
        super().__init__(reason)
        self.status = status
        self.reason = reason
        self.field = field

    @property
    def outcome(self) -> DeploymentOutcome:
        return DeploymentOutcome.forbidden if self.status == 403 else DeploymentOutcome.refused


class GatewayFailure(ServiceError):
    """The device did not answer (504) or answered wrongly, or the port cannot be used (502).

    ``error_type`` names the gateway error class; ``deployment_id`` is the history row of a
    failed deploy (None elsewhere, or if the row could not be stored)."""

    def __init__(self, status: int, detail: str, error_type: str, deployment_id: int | None = None) -> None:
        super().__init__(detail)
        self.status = status
        self.error_type = error_type
        self.deployment_id = deployment_id

    @property
    def outcome(self) -> DeploymentOutcome:
        return DeploymentOutcome.timeout if self.status == 504 else DeploymentOutcome.failed
