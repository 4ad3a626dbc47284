"""What the gateway client and the upload procedure share: the device's info block
(:class:`DeviceInfo`), the link counters (:class:`LinkStats`) and :class:`Link`, the session
interface the upload procedure (:mod:`app.gateway.upload`) drives.

:class:`~app.gateway.client.GatewayClient` implements :class:`Link` over pyserial; the upload
depends on this module only, so the client imports the upload and never the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from app.gateway import protocol as p


@dataclass
class DeviceInfo:
    """The device's info block (``docs/gateway-protocol.md``): identity, control-table layout
    version, largest packet (bytes), slot capacity (bytes), joints, basis size, loop rate (Hz)."""

    model_number: int
    firmware_version: int
    id: int
    layout_version: int
    max_packet: int
    slot_capacity: int
    dof: int
    max_basis: int
    rate_hz: int

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class LinkStats:
    """Counters of one link since it was opened."""

    packets: int = 0  # instruction packets that got their status
    attempts: int = 0
    retries: int = 0  # failed attempts that were resent
    bytes_sent: int = 0


class Link(Protocol):
    """One device session: transactions with bounded retries and the device-level reads and
    commands the upload needs.

    ``deadline`` is a :func:`time.monotonic` time (s) after which every transaction raises
    :class:`~app.gateway.errors.UploadTimeoutError` (None: no bound); ``retries`` is the number
    of resends per packet; ``stats`` counts packets, attempts and retries."""

    port_name: str
    retries: int
    stats: LinkStats
    deadline: float | None

    def transact(
        self, instruction: int, params: bytes = b"", *, expect_len: int | None = None, retries: int | None = None
    ) -> p.Packet: ...

    def info(self) -> DeviceInfo: ...

    def status(self) -> dict[str, Any]: ...

    def command(self, cmd: int) -> None: ...

    def read_u32(self, address: int) -> int: ...

    def write_u32(self, address: int, value: int) -> None: ...
