"""The upload procedure of a controller slot over a :class:`~app.gateway.link.Link`, the
session interface :class:`~app.gateway.client.GatewayClient` implements
(``docs/gateway-protocol.md``): PING and check the model, read the info block and check layout
version, joints and capacity; LOAD; WRITE the slot in chunks sized to the device's packet limit
(halved after a failed attempt, sized by :class:`_ChunkSizer` from the observed fault rate);
write the expected CRC-32; VERIFY; read back the device's CRC-32; ARM.

Every WRITE is idempotent (same bytes to the same addresses), so resending is always safe;
``deadline_s`` bounds the whole upload.
"""

from __future__ import annotations

import math
import time
from typing import Any

from app.gateway import control_table as ct
from app.gateway import protocol as p
from app.gateway.errors import (
    DeviceError,
    GatewayError,
    NoAnswerError,
    TableTooLargeError,
    UploadTimeoutError,
    VerificationError,
    WrongDofError,
)
from app.gateway.link import DeviceInfo, Link, LinkStats

PACKET_OVERHEAD = 23  # bytes of request and status framing around one WRITE's data


def upload(
    client: Link,
    table: dict[str, Any] | bytes,
    *,
    arm: bool = True,
    deadline_s: float | None = 120.0,
    chunk_bytes: int | None = None,
    min_chunk: int = 16,
) -> dict[str, Any]:
    """Upload a gain-table document (or ready slot bytes), verify it by CRC-32 and arm it.

    Returns the report described at :meth:`GatewayClient.upload`; raises a
    :class:`GatewayError` subclass on any failure."""
    t0 = time.monotonic()
    stats0 = LinkStats(**client.stats.__dict__)
    client.deadline = None if deadline_s is None else t0 + deadline_s
    try:
        data = table if isinstance(table, bytes | bytearray) else ct.encode_slot(table)
        crc = ct.crc32(data)
        info = client.info()
        max_chunk = _check_fits(data, info, min_chunk)
        client.write_u32(ct.ADDR_SLOT_LENGTH, len(data))
        client.command(ct.CMD_LOAD)
        chunk = write_slot(client, data, info, min(max_chunk, chunk_bytes or max_chunk), min_chunk)
        _verify_crc(client, crc)
        armed = False
        if arm:
            client.command(ct.CMD_ARM)
            armed = client.status()["state"] == "armed"
    finally:
        client.deadline = None
    return {
        "verified": True,
        "armed": armed,
        "crc32": crc,
        "crc32_hex": f"{crc:08x}",
        "bytes": len(data),
        "packets": client.stats.packets - stats0.packets,
        "retries": client.stats.retries - stats0.retries,
        "attempts": client.stats.attempts - stats0.attempts,
        "duration_s": round(time.monotonic() - t0, 4),
        "chunk_bytes": chunk,
        "device": {**info.as_dict(), "port": client.port_name},
    }


def _check_fits(data: bytes, info: DeviceInfo, min_chunk: int) -> int:
    """Refuse a slot for another arm or too large for the device; the largest chunk (bytes)."""
    dof = data[8] if len(data) > 8 else 0
    if dof != info.dof:
        raise WrongDofError(f"controller has {dof} joints; the arm on this gateway has {info.dof}")
    if len(data) > info.slot_capacity:
        raise TableTooLargeError(f"controller slot is {len(data)} bytes; the device holds at most {info.slot_capacity}")
    max_chunk = info.max_packet - p.FRAME_OVERHEAD - 3  # instruction + address
    if max_chunk < min_chunk:
        raise GatewayError(f"device packet limit {info.max_packet} is too small")
    return max_chunk


def write_slot(client: Link, data: bytes, info: DeviceInfo, chunk: int, min_chunk: int) -> int:
    """WRITE ``data`` into the slot through the device's window; returns the final chunk size.

    A lost or corrupted WRITE is resent with a smaller chunk (fewer bytes exposed to the fault);
    the upload is abandoned after ``client.retries + 6`` consecutive failures at the smallest
    chunk."""
    window = 0
    client.write_u32(ct.ADDR_WINDOW_OFFSET, 0)
    pos = 0
    fails = 0  # consecutive failed attempts at this position
    # A resend is never longer than the failed attempt before it, so a late answer to that one
    # covers it and the client needs no link barrier first (GatewayClient._covered).
    last_n = len(data)
    sizer = _ChunkSizer(min_chunk, chunk)
    while pos < len(data):
        n = min(sizer.size() >> min(fails, 8), len(data) - pos, last_n)
        n = max(n, min(min_chunk, len(data) - pos))
        if not (window <= pos and pos + n <= window + ct.WINDOW_SIZE):
            window = pos
            client.write_u32(ct.ADDR_WINDOW_OFFSET, window)
        params = p.write_params(ct.WINDOW_BASE + pos - window, data[pos : pos + n])
        while p.encoded_length(p.WRITE, params) > info.max_packet and n > min_chunk:
            n = max(min_chunk, n - 8)  # byte stuffing made it too long
            params = p.write_params(ct.WINDOW_BASE + pos - window, data[pos : pos + n])
        t_att = time.monotonic()
        try:
            client.transact(p.WRITE, params, expect_len=0, retries=0)
        except UploadTimeoutError:
            raise
        except NoAnswerError as exc:
            sizer.record(len(params) + PACKET_OVERHEAD, time.monotonic() - t_att, ok=False)
            fails += 1
            last_n = n
            client.stats.retries += 1
            if fails > client.retries + 6 and n <= min_chunk:
                raise NoAnswerError(
                    f"upload abandoned at byte {pos} of {len(data)}: {fails} consecutive failed "
                    f"attempts, the last with {n}-byte chunks (link too unreliable or device gone)"
                ) from exc
            continue
        sizer.record(len(params) + PACKET_OVERHEAD, time.monotonic() - t_att, ok=True)
        fails, last_n = 0, len(data)
        pos += n
    return sizer.size()


def _verify_crc(client: Link, crc: int) -> None:
    """Give the device the host's CRC-32, VERIFY, and read back the device's own."""
    client.write_u32(ct.ADDR_SLOT_CRC_EXPECTED, crc)
    try:
        client.command(ct.CMD_VERIFY)
    except DeviceError as exc:
        device_crc = client.read_u32(ct.ADDR_SLOT_CRC_COMPUTED)
        raise VerificationError(
            f"slot CRC-32 mismatch after upload: host {crc:#010x}, device {device_crc:#010x} ({exc})"
        ) from exc
    device_crc = client.read_u32(ct.ADDR_SLOT_CRC_COMPUTED)
    if device_crc != crc:
        raise VerificationError(f"slot CRC-32 mismatch: host {crc:#010x}, device {device_crc:#010x}")


class _ChunkSizer:
    """Chooses the WRITE chunk that minimises the expected time per byte on a lossy link.

    Estimates the per-byte fault rate ``p`` (decayed counts of failed attempts over bytes
    exposed, with a weak prior of 1e-5) and the mean times of a successful and a failed attempt,
    then picks ``L`` minimising ``(T_ok + (1/P - 1) T_fail) / L`` with ``P = (1 - p)^(L + 23)``
    (23 bytes of request and status overhead, :data:`PACKET_OVERHEAD`)."""

    def __init__(self, min_chunk: int, max_chunk: int) -> None:
        self.min, self.max = min_chunk, max_chunk
        self.fails, self.exposed = 0.05, 5000.0
        self.t_ok, self.t_fail = 0.001, 0.01
        self._size = max_chunk
        self._cands = sorted({*range(min_chunk, max_chunk + 1, 8), max_chunk})

    def record(self, exposed: int, dt: float, ok: bool) -> None:
        self.fails *= 0.995
        self.exposed *= 0.995
        self.exposed += exposed
        if ok:
            self.t_ok = 0.9 * self.t_ok + 0.1 * dt
        else:
            self.fails += 1
            self.t_fail = 0.8 * self.t_fail + 0.2 * dt
        p_hat = min(0.5, self.fails / self.exposed)
        lq = math.log1p(-p_hat)
        best, best_cost = self.max, math.inf
        for L in self._cands:
            P = math.exp(lq * (L + PACKET_OVERHEAD))
            cost = (self.t_ok + (1.0 / P - 1.0) * self.t_fail) / L
            if cost < best_cost:
                best, best_cost = L, cost
        self._size = best

    def size(self) -> int:
        return self._size
