"""Host side of the gateway: a Protocol 2.0 client on pyserial; its upload runs :mod:`app.gateway.upload`.

Every exchange is one instruction packet and one status packet, with bounded retries: an
attempt fails on no answer within ``timeout`` seconds, on a corrupted or truncated answer (no
valid packet ``gap_s`` after the last byte received) or on a CRC-error status. Writes are
idempotent (same bytes to the same addresses), so resending is always safe. ``deadline_s``
bounds a whole upload. Upload procedure (``docs/gateway-protocol.md``): PING and check the
model, read the info block and check layout version, joints, capacity; LOAD; WRITE the slot in
chunks sized to the device's packet limit (halved after a failed attempt, grown back after a run
of successes); write the expected CRC-32; VERIFY; read back the device's CRC-32; ARM.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from typing import Any

import serial

from app.gateway import control_table as ct
from app.gateway import protocol as p
from app.gateway.errors import (
    ArmRefusedError,
    DeviceError,
    DeviceRunningError,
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
from app.gateway.link import DeviceInfo, LinkStats
from app.gateway.upload import upload as upload_slot

__all__ = [
    "ArmRefusedError",
    "DeviceError",
    "DeviceInfo",
    "DeviceRunningError",
    "SlotMismatchError",
    "GatewayClient",
    "GatewayError",
    "LayoutMismatchError",
    "LinkStats",
    "NoAnswerError",
    "PortError",
    "TableTooLargeError",
    "UploadTimeoutError",
    "VerificationError",
    "WrongDofError",
    "WrongModelError",
]


#: READ lengths of the link barrier (:meth:`GatewayClient._settle`), shortest first; a barrier
#: never uses a length a late answer to an earlier barrier may still carry, nor one the client
#: otherwise reads.
SYNC_LENGTHS = (2, 5, 6, 7, 8, 9, 10, 11, 12)


class GatewayClient:
    """Protocol 2.0 client for one device on one serial port.

    ``timeout`` (s) per attempt without any answer, ``gap_s`` (s) of silence after a partial or
    corrupted answer before the attempt is declared failed, ``retries`` resends per packet.
    """

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        device_id: int = 1,
        *,
        timeout: float = 0.1,
        gap_s: float = 0.004,
        retries: int = 8,
    ) -> None:
        if not 0 <= device_id <= p.MAX_ID:
            raise ValueError(f"device id must be 0..{p.MAX_ID}")
        self.port_name = port
        self.baudrate = baudrate
        self.device_id = device_id
        self.timeout = timeout
        self.gap_s = gap_s
        self.retries = retries
        self.stats = LinkStats()
        self.parser = p.PacketParser(max_length=65535)
        #: time.monotonic() (s) after which a transaction raises UploadTimeoutError; None: no bound
        self.deadline: float | None = None
        self._in_flight: list[tuple[int, bytes]] = []  # (instruction, params) maybe still answered
        self._stale_sync: set[int] = set()  # barrier lengths whose late answers may arrive
        try:  # exclusive: a second opener (another program, another host process) is refused
            self.ser = serial.Serial(
                port, baudrate=baudrate, timeout=0.002, write_timeout=max(1.0, timeout * 10), exclusive=True
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortError(f"cannot open {port}: {exc}") from exc

    def close(self) -> None:
        try:
            self.ser.close()
        except Exception:  # closing must not raise
            pass

    def __enter__(self) -> GatewayClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ transactions
    def _attempt(self, wire: bytes, accept: Callable[[p.Packet], bool]) -> p.Packet | None:
        """Send ``wire`` once; the first status from our id that ``accept`` takes, or None.

        Statuses ``accept`` refuses are stale answers to earlier packets: skipped, and the
        attempt goes on waiting for its own answer."""
        ser = self.ser
        ser.reset_input_buffer()
        self.parser.reset()
        self.parser.stats.crc_errors = 0
        ser.write(wire)
        self.stats.attempts += 1
        self.stats.bytes_sent += len(wire)
        start = time.monotonic()
        end = start + self.timeout
        if self.deadline is not None:
            end = min(end, self.deadline)
        last_rx: float | None = None
        nacked = False
        while True:
            now = time.monotonic()
            if now >= end:
                return None
            if last_rx is not None and (self.parser.pending or nacked or self.parser.stats.crc_errors):
                if now - last_rx >= self.gap_s:
                    return None
            data = ser.read(max(1, ser.in_waiting))
            if not data:
                continue
            last_rx = time.monotonic()
            for pkt in self.parser.feed(data):
                if not pkt.is_status or pkt.id != self.device_id:
                    continue
                if pkt.error is not None and pkt.error & 0x7F == p.ERR_CRC:
                    nacked = True  # the device saw a corrupted packet; a valid answer may follow
                    continue
                if accept(pkt):
                    return pkt
            if self.parser.bad_ids:
                self.parser.bad_ids.clear()

    def _settle(self) -> None:
        """Make sure no answer to an earlier packet is still on its way (a barrier).

        Protocol 2.0 statuses carry no sequence number: every WRITE is answered by the same
        empty status, so after an attempt that got no answer in time, a late answer to it would
        be taken as the answer to the next packet, and a lost WRITE counted as done. The barrier
        READs a length that no other pending packet asks for; the device answers in order and
        the link keeps order, so once that answer arrives every earlier answer has arrived (and
        been flushed or skipped) before it."""
        length = next((n for n in SYNC_LENGTHS if n not in self._stale_sync), SYNC_LENGTHS[-1])
        wire = p.encode_instruction(self.device_id, p.READ, p.read_params(0, length))

        def is_barrier(pkt: p.Packet) -> bool:
            return pkt.error is not None and pkt.error & 0x7F == 0 and len(pkt.params) == length

        for attempt in range(self.retries + 1):
            self._check_deadline()
            if attempt:
                self.stats.retries += 1
            if self._attempt(wire, is_barrier) is not None:
                self._in_flight.clear()
                # answered on a resend: that barrier's later copies may still answer
                self._stale_sync = {length} if attempt else set()
                return
        self._stale_sync.add(length)
        raise NoAnswerError(
            f"no valid answer from id {self.device_id} on {self.port_name} to READ (link barrier) "
            f"after {self.retries + 1} attempts (timeout {self.timeout} s each)"
        )

    def _covered(self, instruction: int, params: bytes) -> bool:
        """True if every packet that may still be answered is a WRITE to the same address whose
        data starts with this WRITE's: a late answer to one of them then stands for this one
        (the upload resends a failed chunk shorter, at the same address)."""
        if instruction != p.WRITE or len(params) < 2:
            return False
        return all(
            inst == p.WRITE and q[:2] == params[:2] and q[2:].startswith(params[2:])
            for inst, q in self._in_flight
        )

    def _check_deadline(self) -> None:
        if self.deadline is not None and time.monotonic() >= self.deadline:
            raise UploadTimeoutError(f"deadline passed talking to id {self.device_id} on {self.port_name}")

    def transact(
        self,
        instruction: int,
        params: bytes = b"",
        *,
        expect_len: int | None = None,
        retries: int | None = None,
    ) -> p.Packet:
        """Send one instruction and return its status packet (retrying on loss/corruption).

        While an earlier packet may still be answered, a link barrier (:meth:`_settle`) goes
        first, unless every such packet does at least what this one does (:meth:`_covered`).
        Raises :class:`NoAnswerError` after ``retries`` failed resends, :class:`UploadTimeoutError`
        when the upload deadline passes, :class:`DeviceError` if the status carries an error."""
        wire = p.encode_instruction(self.device_id, instruction, params)
        retries = self.retries if retries is None else retries

        def is_answer(pkt: p.Packet) -> bool:  # an error-free status must have the expected length
            ok = pkt.error is not None and pkt.error & 0x7F == 0
            return not ok or expect_len is None or len(pkt.params) == expect_len

        if self._in_flight and not self._covered(instruction, params):
            self._settle()
        clean = not self._in_flight
        for attempt in range(retries + 1):
            self._check_deadline()
            if attempt:
                self.stats.retries += 1
            self._in_flight.append((instruction, bytes(params)))  # until its answer is known in
            pkt = self._attempt(wire, is_answer)
            if pkt is None:
                continue
            if clean and attempt == 0:  # (on a resend it may be the late answer to the first copy)
                self._in_flight.clear()
            self.stats.packets += 1
            if pkt.error and pkt.error & 0x7F:
                raise DeviceError(
                    f"device {self.device_id} answered {p.INSTRUCTION_NAMES.get(instruction, instruction)} "
                    f"with {p.describe_error(pkt.error)}",
                    pkt.error,
                )
            return pkt
        raise NoAnswerError(
            f"no valid answer from id {self.device_id} on {self.port_name} to "
            f"{p.INSTRUCTION_NAMES.get(instruction, instruction)} after {retries + 1} attempts "
            f"(timeout {self.timeout} s each)"
        )

    def ping(self) -> tuple[int, int]:
        """(model number, firmware version)."""
        pkt = self.transact(p.PING, expect_len=3)
        model, fw = struct.unpack("<HB", pkt.params[:3])
        return model, fw

    def read(self, address: int, length: int) -> bytes:
        return self.transact(p.READ, p.read_params(address, length), expect_len=length).params

    def write(self, address: int, data: bytes) -> None:
        self.transact(p.WRITE, p.write_params(address, data), expect_len=0)

    def reg_write(self, address: int, data: bytes) -> None:
        self.transact(p.REG_WRITE, p.write_params(address, data), expect_len=0)

    def action(self) -> None:
        self.transact(p.ACTION, expect_len=0)

    def read_u8(self, address: int) -> int:
        return self.read(address, 1)[0]

    def read_u32(self, address: int) -> int:
        return struct.unpack("<I", self.read(address, 4))[0]

    def write_u32(self, address: int, value: int) -> None:
        self.write(address, struct.pack("<I", value & 0xFFFFFFFF))

    # ------------------------------------------------------------------ device level
    def info(self) -> DeviceInfo:
        """Ping, check the model and layout version, read the info block."""
        model, fw = self.ping()
        if model != ct.MODEL_NUMBER:
            raise WrongModelError(
                f"device {self.device_id} on {self.port_name} is model {model:#06x}, "
                f"not a DLCC gateway ({ct.MODEL_NUMBER:#06x})"
            )
        raw = self.read(0, ct.INFO_SIZE)
        model, _mi, fw, dev_id, layout, max_packet, cap, dof, max_basis, rate = struct.unpack(
            "<HIBBHHIBBH", raw
        )
        if layout != ct.LAYOUT_VERSION:
            raise LayoutMismatchError(
                f"device control-table layout is version {layout}; this client speaks {ct.LAYOUT_VERSION}"
            )
        return DeviceInfo(model, fw, dev_id, layout, max_packet, cap, dof, max_basis, rate)

    def status(self) -> dict[str, Any]:
        raw = self.read(ct.ADDR_STATE, 4)
        state, flags, last_cmd, last_res = raw
        return {
            "state": ct.STATE_NAMES.get(state, str(state)),
            "state_code": state,
            "flags": ct.flag_names(flags),
            "flags_code": flags,
            "last_command": ct.COMMAND_NAMES.get(last_cmd, ""),
            "last_result": last_res,
        }

    def command(self, cmd: int) -> None:
        """Execute a command; raises :class:`DeviceError` (with the error flags) if refused."""
        try:
            self.write(ct.ADDR_COMMAND, bytes([cmd]))
        except DeviceError as exc:
            flags = self._flags_quiet()
            cls = ArmRefusedError if cmd == ct.CMD_ARM else DeviceError
            raise cls(
                f"device refused {ct.COMMAND_NAMES[cmd]}: {p.describe_error(exc.error)}"
                + (f" ({', '.join(ct.flag_names(flags))})" if flags else ""),
                exc.error,
                flags,
            ) from exc

    def _flags_quiet(self) -> int:
        try:
            return self.read_u8(ct.ADDR_ERROR_FLAGS)
        except GatewayError:
            return 0

    def run(self, realtime: bool | None = None) -> None:
        if realtime is not None:
            self.write(ct.ADDR_REALTIME, bytes([1 if realtime else 0]))
        self.command(ct.CMD_RUN)

    def stop(self) -> None:
        self.command(ct.CMD_STOP)

    def telemetry(self) -> dict[str, Any]:
        """Current telemetry: time (s), q (rad), qdot (rad/s), torque (N m), q_ref (rad, x_ref's
        position part), q_d (rad, the desired path), worst tracking error so far (rad, against q_d;
        "path": over all ticks, "final": at the last sample only), worst envelope violation (N m),
        tracking mode, state, flags."""
        raw = self.read(ct.ADDR_TELEMETRY, ct.TELEMETRY_SIZE)
        tick, t, worst, viol = struct.unpack_from("<Ifff", raw, 0)
        state, dof = raw[ct.ADDR_TEL_STATE - ct.ADDR_TELEMETRY], raw[ct.ADDR_TEL_DOF - ct.ADDR_TELEMETRY]
        tracking = raw[ct.ADDR_TEL_TRACKING - ct.ADDR_TELEMETRY]
        n = min(dof, ct.MAX_TELEMETRY_DOF)

        def vec(addr: int) -> list[float]:
            return list(struct.unpack_from(f"<{n}f", raw, addr - ct.ADDR_TELEMETRY))

        flags = self.read_u8(ct.ADDR_ERROR_FLAGS)
        return {
            "tick": tick,
            "time": t,
            "q": vec(ct.ADDR_Q),
            "qdot": vec(ct.ADDR_QDOT),
            "torque": vec(ct.ADDR_TORQUE),
            "q_ref": vec(ct.ADDR_Q_REF),
            "q_d": vec(ct.ADDR_Q_D),
            "tracking": ct.TRACKING_NAMES.get(tracking, str(tracking)),
            "worst_tracking_error": worst,
            "worst_torque_violation": viol,
            "state": ct.STATE_NAMES.get(state, str(state)),
            "flags": ct.flag_names(flags),
        }

    def wait_run(self, timeout: float = 60.0, poll_s: float = 0.05) -> dict[str, Any]:
        """Poll telemetry until the run leaves RUNNING (or ``timeout`` s); returns the last one."""
        end = time.monotonic() + timeout
        while True:
            tel = self.telemetry()
            if tel["state"] != "running" or time.monotonic() >= end:
                return tel
            time.sleep(poll_s)

    # ------------------------------------------------------------------ upload
    def upload(
        self,
        table: dict[str, Any] | bytes,
        *,
        arm: bool = True,
        deadline_s: float | None = 120.0,
        chunk_bytes: int | None = None,
        min_chunk: int = 16,
    ) -> dict[str, Any]:
        """Upload a gain-table document (or ready slot bytes), verify it by CRC-32 and arm it.

        Returns ``{"verified", "armed", "crc32", "crc32_hex", "bytes", "packets", "retries",
        "attempts", "duration_s", "chunk_bytes", "device"}``. Raises a :class:`GatewayError`
        subclass on any failure; a device never arms a slot whose CRC does not match. The
        procedure is :func:`app.gateway.upload.upload`."""
        return upload_slot(self, table, arm=arm, deadline_s=deadline_s, chunk_bytes=chunk_bytes, min_chunk=min_chunk)
