"""Operations on an arm gateway: list the allowlisted ports (and what answers a PING on each),
run, stop, telemetry, and the device session every operation (deploy included) goes through.

A session checks the port against ``DLCC_SERIAL_ALLOWLIST`` before anything is opened (403), then
that it is a character device (502), takes the device's lock (:func:`app.gateway.ports.port_lock`;
busy -> 409) and maps every gateway exception to a :class:`GatewayFailure`: no answer / deadline
passed -> 504; a device that answered wrongly or a port that cannot be used -> 502.
"""

from __future__ import annotations

import logging
import os
import stat
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

from app import gateway
from app.gateway import operations
from app.gateway.ports import LOCK_WAIT_S, PortBusy, expand_allowlist, matching_patterns, port_allowed, port_lock
from app.schemas.gateway import GatewayTarget, PortList, PortView, RunRequest
from app.services.errors import DeployRefused, GatewayFailure
from app.settings import Settings

log = logging.getLogger("dlcc.services.gateway")

PROBE_WORKERS = 8
PROBE_TIMEOUT_S = 0.2  # per PING attempt in the port listing (a loaded host answers late)
PROBE_RETRIES = 1
PROBE_LOCK_WAIT_S = 0.5  # a listing waits this long for a device held by a short operation


def classify(exc: BaseException, port: str) -> GatewayFailure:
    """The failure an adapter reports for a gateway exception raised while using ``port``."""
    import serial

    name = type(exc).__name__
    if isinstance(exc, gateway.NoAnswerError):  # includes UploadTimeoutError
        return GatewayFailure(504, f"gateway did not answer: {exc}", name)
    if isinstance(exc, gateway.PortError):
        return GatewayFailure(502, f"cannot use serial port: {exc}", name)
    if isinstance(exc, gateway.GatewayError):
        return GatewayFailure(502, f"gateway error: {exc}", name)
    if isinstance(exc, serial.SerialException | OSError):
        return GatewayFailure(502, f"serial I/O error on {port}: {exc}", name)
    log.error("unexpected gateway failure on %s", port, exc_info=exc)
    return GatewayFailure(502, f"unexpected gateway failure on {port} ({name}; logged on the server)", name)


def forbidden(port: str) -> DeployRefused:
    return DeployRefused(403, f"port {port!r} is not on DLCC_SERIAL_ALLOWLIST")


def check_port(port: str, settings: Settings) -> None:
    """403 unless allowlisted; then 502 unless it is an existing character device. Opens nothing."""
    if not port_allowed(port, settings.serial_allowlist):
        raise forbidden(port)
    try:
        mode = os.stat(port).st_mode
    except OSError as exc:
        raise GatewayFailure(502, f"cannot use serial port {port}: {exc.strerror or exc}", "PortError") from exc
    if not stat.S_ISCHR(mode):
        raise GatewayFailure(502, f"cannot use serial port {port}: not a character device", "PortError")


@contextmanager
def session(settings: Settings, port: str, wait_s: float = LOCK_WAIT_S) -> Iterator[None]:
    """Port policy, the device lock, and gateway exceptions as :class:`GatewayFailure`."""
    check_port(port, settings)
    try:
        with port_lock(settings, port, wait_s):
            try:
                yield
            except (DeployRefused, GatewayFailure, gateway.DeviceRunningError, gateway.SlotMismatchError):
                raise
            except Exception as exc:  # every gateway failure becomes a 502/504
                raise classify(exc, port) from exc
    except PortBusy as exc:
        raise DeployRefused(409, f"port {port} is busy with another gateway operation; try again") from exc
    except gateway.DeviceRunningError as exc:
        raise DeployRefused(409, f"{exc}; stop it first, or send force: true and a reason") from exc
    except gateway.SlotMismatchError as exc:
        raise DeployRefused(409, str(exc)) from exc


def _call(
    settings: Settings, target: GatewayTarget, fn: Callable[..., dict[str, Any]], **kwargs: Any
) -> dict[str, Any]:
    with session(settings, target.port):
        out = fn(target.port, target.baudrate, target.device_id, **kwargs)
    return {**out, "port": target.port, "baudrate": target.baudrate, "device_id": target.device_id}


def run(
    settings: Settings, target: RunRequest, expected_crc: int | None = None, expected_what: str = ""
) -> dict[str, Any]:
    """Command RUN (the device re-checks the slot's CRC); returns the device status. With
    ``expected_crc`` a slot holding another controller is refused (409, naming the armed CRC-32
    and the expected one, ``expected_what``'s) before RUN is sent."""
    return _call(
        settings,
        target,
        operations.run,
        realtime=target.realtime,
        expected_crc=expected_crc,
        expected_what=expected_what,
    )


def stop(settings: Settings, target: GatewayTarget) -> dict[str, Any]:
    """Command STOP; returns the device status."""
    return _call(settings, target, operations.stop)


def telemetry(settings: Settings, target: GatewayTarget) -> dict[str, Any]:
    """Current telemetry (see :meth:`app.gateway.GatewayClient.telemetry` for units)."""
    return _call(settings, target, operations.telemetry)


def _probe(settings: Settings, port: str, baudrate: int, device_id: int) -> tuple[bool, dict[str, Any] | None]:
    """``(busy, answer)`` for one device (opened through ``port``)."""
    try:
        with port_lock(settings, port, wait_s=PROBE_LOCK_WAIT_S):
            try:
                answer = operations.probe(port, baudrate, device_id, timeout=PROBE_TIMEOUT_S, retries=PROBE_RETRIES)
                return False, answer
            except Exception:  # a listing never fails on one port
                log.exception("probe of %s failed", port)
                return False, None
    except PortBusy:
        return True, None


def _busy(settings: Settings, port: str) -> bool:
    """Whether another operation holds the device's lock (the device itself is not opened)."""
    try:
        with port_lock(settings, port, wait_s=0.0):
            return False
    except PortBusy:
        return True


def ports(settings: Settings, baudrate: int, device_id: int, probe: bool = False) -> PortList:
    """The existing character devices named by the allowlist; with ``probe`` each is sent a
    PING at ``device_id`` (nothing is opened otherwise). Names of the same device (symlinks)
    share one probe, sent through an exact allowlist entry when one names the device; a device
    busy with another operation is not probed (``busy``)."""
    names = expand_allowlist(settings.serial_allowlist)
    exact = set(settings.serial_allowlist)
    devices: dict[str, str] = {}  # real path -> the name it is probed through
    for name in sorted(names, key=lambda n: n not in exact):  # exact entries first
        devices.setdefault(os.path.realpath(name), name)
    answers = {real: (_busy(settings, name), None) for real, name in devices.items()}
    if devices and probe:
        with ThreadPoolExecutor(max_workers=min(PROBE_WORKERS, len(devices))) as pool:
            found = pool.map(lambda p: _probe(settings, p, baudrate, device_id), devices.values())
            answers = dict(zip(devices, found, strict=True))
    views = []
    for name in names:
        real = os.path.realpath(name)
        busy, answer = answers[real]
        patterns = matching_patterns(name, settings.serial_allowlist)
        views.append(PortView(port=name, realpath=real, patterns=patterns, busy=busy, answer=answer))
    return PortList(allowlist=list(settings.serial_allowlist), baudrate=baudrate, device_id=device_id, ports=views)
