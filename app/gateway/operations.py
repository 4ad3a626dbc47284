"""The gateway's operations for the services: each opens the port, does one thing, closes it.

:func:`deploy` (upload, CRC-32 verify, arm), :func:`probe` (PING and identity), :func:`run`,
:func:`stop`, :func:`telemetry`; failures raise the :class:`~app.gateway.errors.GatewayError`
family. The session itself is :class:`~app.gateway.client.GatewayClient`.
"""

from __future__ import annotations

from typing import Any

from app.gateway import control_table as ct
from app.gateway.client import GatewayClient
from app.gateway.errors import DeviceRunningError, GatewayError, SlotMismatchError


# ---------------------------------------------------------------------- API-level functions
def deploy(
    table: dict[str, Any],
    port: str,
    baudrate: int = 1_000_000,
    device_id: int = 1,
    *,
    arm: bool = True,
    timeout: float = 0.1,
    retries: int = 8,
    deadline_s: float = 120.0,
    halt_running: bool = False,
) -> dict[str, Any]:
    """Open ``port``, upload the gain-table document, verify by CRC-32, arm; close the port.

    A device that is running a controller is left alone (:class:`DeviceRunningError`) unless
    ``halt_running``, which sends STOP first. Returns the :meth:`GatewayClient.upload` report plus ``port``,
    ``baudrate``, ``device_id``. Raises :class:`GatewayError` subclasses (see module) on failure."""
    with GatewayClient(port, baudrate, device_id, timeout=timeout, retries=retries) as client:
        client.info()
        if client.status()["state"] == "running":
            if not halt_running:
                raise DeviceRunningError(
                    f"device {device_id} on {port} is running a controller; an upload would halt the arm"
                )
            client.stop()
        report = client.upload(table, arm=arm, deadline_s=deadline_s)
    return {**report, "port": port, "baudrate": baudrate, "device_id": device_id}


def probe(
    port: str, baudrate: int = 1_000_000, device_id: int = 1, *, timeout: float = 0.05, retries: int = 1
) -> dict[str, Any] | None:
    """What answers a PING at ``device_id`` on ``port``: ``{"model_number", "firmware_version",
    "is_gateway", ...info}`` or None if nothing answers (or the port cannot be opened)."""
    try:
        with GatewayClient(port, baudrate, device_id, timeout=timeout, retries=retries) as client:
            model, fw = client.ping()
            out: dict[str, Any] = {
                "model_number": model,
                "firmware_version": fw,
                "is_gateway": model == ct.MODEL_NUMBER,
            }
            if out["is_gateway"]:
                try:
                    out.update(client.info().as_dict())
                    out.update(client.status())
                except GatewayError as exc:
                    out["error"] = str(exc)
            return out
    except GatewayError:
        return None


def run(
    port: str,
    baudrate: int = 1_000_000,
    device_id: int = 1,
    *,
    realtime: bool | None = None,
    timeout: float = 0.1,
    expected_crc: int | None = None,
    expected_what: str = "",
) -> dict[str, Any]:
    """Start the armed controller; returns the status dict. With ``expected_crc`` the slot's
    CRC-32 (as the device computed it) must equal it first, else :class:`SlotMismatchError`
    (RUN is not sent); ``expected_what`` names whose CRC it is in that error (``"job X's"``)."""
    with GatewayClient(port, baudrate, device_id, timeout=timeout) as client:
        client.info()
        if expected_crc is not None:
            device_crc = client.read_u32(ct.ADDR_SLOT_CRC_COMPUTED)
            if device_crc != expected_crc:
                whose = f" ({expected_what} gain table)" if expected_what else ""
                raise SlotMismatchError(
                    f"the armed slot of device {device_id} on {port} holds controller CRC-32 {device_crc:08x}, "
                    f"expected {expected_crc:08x}{whose}; RUN was not sent: deploy that controller first"
                )
        client.run(realtime=realtime)
        return client.status()


def stop(port: str, baudrate: int = 1_000_000, device_id: int = 1, *, timeout: float = 0.1) -> dict[str, Any]:
    """Halt a run; returns the status dict."""
    with GatewayClient(port, baudrate, device_id, timeout=timeout) as client:
        client.info()
        client.stop()
        return client.status()


def telemetry(
    port: str, baudrate: int = 1_000_000, device_id: int = 1, *, timeout: float = 0.1
) -> dict[str, Any]:
    """Current telemetry dict (see :meth:`GatewayClient.telemetry`)."""
    with GatewayClient(port, baudrate, device_id, timeout=timeout) as client:
        client.info()
        return client.telemetry()
