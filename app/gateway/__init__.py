"""Arm gateway: Dynamixel Protocol 2.0 wire protocol, the control table and controller slot, a
pyserial client that uploads a verified gain table, and a virtual gateway (simulated arm) on a
pseudo-terminal. See ``docs/gateway-protocol.md``.

Entry points for the services (:mod:`app.services.devices`, :mod:`app.services.deploy`):
:func:`deploy`, :func:`probe`, :func:`run`, :func:`stop`, :func:`telemetry` (all open and close
the port themselves) and the :class:`GatewayError` family (:mod:`app.gateway.errors`). Port
policy (allowlist, character device, lock): :mod:`app.gateway.ports`.
"""

from app.gateway.client import (
    ArmRefusedError,
    DeviceError,
    DeviceRunningError,
    GatewayClient,
    GatewayError,
    LayoutMismatchError,
    NoAnswerError,
    PortError,
    SlotMismatchError,
    TableTooLargeError,
    UploadTimeoutError,
    VerificationError,
    WrongDofError,
    WrongModelError,
)
from app.gateway.operations import deploy, probe, run, stop, telemetry

__all__ = [
    "ArmRefusedError",
    "DeviceError",
    "DeviceRunningError",
    "GatewayClient",
    "GatewayError",
    "LayoutMismatchError",
    "NoAnswerError",
    "PortError",
    "SlotMismatchError",
    "TableTooLargeError",
    "UploadTimeoutError",
    "VerificationError",
    "WrongDofError",
    "WrongModelError",
    "deploy",
    "probe",
    "run",
    "stop",
    "telemetry",
]
