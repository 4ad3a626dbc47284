"""The gateway's firmware, transport-free: control table, commands, and the controller run.

:class:`GatewayDevice` answers decoded Protocol 2.0 packets (:meth:`GatewayDevice.handle`) with
status bytes; :mod:`app.gateway.virtual` attaches it to a pseudo-terminal. On ARM the device
builds the simulated arm from the slot's robot model (:func:`app.solver.verify.plants.independent_plant`
on the slot's planar links or its URDF blob, the same physics the solver's verification
integrates); on RUN the stored controller runs on it the way firmware runs it
(:mod:`app.gateway.run`): once per tick from the slot's own float32 rows (through the slot's compiled
C export when a C compiler is present, :mod:`app.gateway.native`), the torque held until the
next tick, the plant integrated in between, the tracking error and the envelope measured at every
integration step. A run's figures (registers 72 and 76) equal the solver's verification of the
table the device holds (its float32 rows); the envelope flag is raised only beyond the solver's
allowance (:func:`app.gateway.envelope.envelope_allowance`). The law, envelope and run record
are re-exported here (``__all__``) for the callers of the single module this once was.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable

import numpy as np

from app.export.native import NativeLaw
from app.gateway import control_table as ct
from app.gateway import protocol as p
from app.gateway.envelope import envelope, envelope_allowance, envelope_violation
from app.gateway.law import SlotController, inverse
from app.gateway.native import native_enabled, native_law
from app.gateway.run import SUBSTEPS, RunResult, SampledRun, Tick
from app.solver.verify.plants import Plant, independent_plant

__all__ = [
    "GatewayDevice",
    "RunResult",
    "SlotController",
    "envelope",
    "envelope_violation",
    "inverse",
]


class GatewayDevice:
    """Firmware model of the gateway. Thread-safe: packets may arrive while a run executes.

    Parameters: ``device_id`` (bus id 0..252), ``dof`` (joints attached), ``slot_capacity``
    (bytes), ``max_packet`` (largest instruction packet accepted, bytes on the wire),
    ``realtime`` (pace runs to wall-clock time), ``substeps`` (RK4 steps per controller tick,
    the solver's verification rule by default), ``rate_hz`` (the controller rate advertised in
    the info block), ``max_basis`` (largest basis accepted).
    """

    def __init__(
        self,
        device_id: int = 1,
        dof: int = 2,
        slot_capacity: int = 1 << 20,
        max_packet: int = 1024,
        realtime: bool = False,
        substeps: int = SUBSTEPS,
        rate_hz: int = 1000,
        max_basis: int = 255,
        native: bool | None = None,
    ) -> None:
        if not 0 <= device_id <= p.MAX_ID:
            raise ValueError(f"device id must be 0..{p.MAX_ID}")
        self.id = device_id
        self.dof = dof
        self.capacity = slot_capacity
        self.max_packet = max_packet
        self.substeps = max(1, int(substeps))
        self.max_basis = max_basis
        self.regs = bytearray(ct.REGISTER_SPACE)
        self._lock = threading.RLock()  # packets and commands
        self._tel_lock = threading.Lock()  # registers the run thread writes (never takes _lock)
        self._slot = bytearray()
        self._decoded: ct.Slot | None = None
        self._plant: tuple[int, Plant] | None = None  # (slot CRC, the arm built from its model)
        self.native = native_enabled() if native is None else native  # run the compiled export's law
        # (slot CRC, ([its compiled law or None], built event)): compiled in the background from ARM on
        self._native: tuple[int, tuple[list[NativeLaw | None], threading.Event]] | None = None
        self._pending: tuple[int, bytes] | None = None  # REG_WRITE
        self._run_thread: threading.Thread | None = None
        self._stop_run = threading.Event()
        self.last_run: RunResult | None = None
        self.commands: list[tuple[int, int]] = []  # (command, result) history, for tests/logs
        struct.pack_into("<HIBBHHIBBH", self.regs, 0, ct.MODEL_NUMBER, 0, ct.FIRMWARE_VERSION, device_id,
                         ct.LAYOUT_VERSION, max_packet, slot_capacity, dof, min(max_basis, 255), rate_hz)  # fmt: skip
        self._set_u8(ct.ADDR_REALTIME, 1 if realtime else 0)
        self._set_state(ct.STATE_EMPTY)
        self._set_u8(ct.ADDR_TEL_DOF, dof)

    # ------------------------------------------------------------------ register helpers
    def _u8(self, addr: int) -> int:
        return self.regs[addr]

    def _u32(self, addr: int) -> int:
        return struct.unpack_from("<I", self.regs, addr)[0]

    def _set_u8(self, addr: int, v: int) -> None:
        self.regs[addr] = v & 0xFF

    def _set_u32(self, addr: int, v: int) -> None:
        struct.pack_into("<I", self.regs, addr, v & 0xFFFFFFFF)

    def _set_state(self, s: int) -> None:
        self.regs[ct.ADDR_STATE] = s
        self.regs[ct.ADDR_TEL_STATE] = s

    @property
    def state(self) -> int:
        return self.regs[ct.ADDR_STATE]

    @property
    def flags(self) -> int:
        return self.regs[ct.ADDR_ERROR_FLAGS]

    def _flag(self, bits: int) -> None:
        self.regs[ct.ADDR_ERROR_FLAGS] |= bits

    @property
    def slot_bytes(self) -> bytes:
        """Current slot content (for tests and diagnostics)."""
        with self._lock:
            return bytes(self._slot)

    # ------------------------------------------------------------------ packet handling
    def handle(self, pkt: p.Packet) -> bytes | None:
        """Execute one instruction packet; returns the status packet bytes, or None (not for us,
        broadcast, or a status packet)."""
        if pkt.is_status or pkt.id not in (self.id, p.BROADCAST_ID):
            return None
        broadcast = pkt.id == p.BROADCAST_ID
        with self._lock:
            if pkt.instruction == p.PING:
                return p.encode_status(
                    self.id, 0, self.regs[0:2] + bytes([self.regs[ct.ADDR_FIRMWARE_VERSION]])
                )
            if pkt.instruction == p.READ:
                with self._tel_lock:
                    err, data = self._read(pkt.params)
            elif pkt.instruction == p.WRITE:
                err, data = self._write(pkt.params, apply=True), b""
            elif pkt.instruction == p.REG_WRITE:
                err = self._write(pkt.params, apply=False)
                if err == 0:
                    self._pending = (struct.unpack_from("<H", pkt.params)[0], bytes(pkt.params[2:]))
                data = b""
            elif pkt.instruction == p.ACTION:
                if self._pending is None:
                    err = p.ERR_INSTRUCTION
                else:
                    addr, payload = self._pending
                    self._pending = None
                    err = self._write(struct.pack("<H", addr) + payload, apply=True)
                data = b""
            else:
                err, data = p.ERR_INSTRUCTION, b""
        if broadcast:
            return None
        if self.state == ct.STATE_FAULT:
            err |= p.ERR_ALERT
        return p.encode_status(self.id, err, data)

    def nack(self, error: int = p.ERR_CRC) -> bytes:
        """Status answering a packet addressed to us that failed its CRC or was incomplete."""
        return p.encode_status(self.id, error)

    def _read(self, params: bytes) -> tuple[int, bytes]:
        if len(params) != 4:
            return p.ERR_DATA_LENGTH, b""
        addr, length = struct.unpack("<HH", params)
        if length == 0:
            return p.ERR_DATA_LENGTH, b""
        if length + 11 > max(self.max_packet, 1024) * 4:
            return p.ERR_DATA_LIMIT, b""
        if addr + length <= ct.REGISTER_SPACE:
            return 0, bytes(self.regs[addr : addr + length])
        if addr >= ct.WINDOW_BASE and addr + length <= ct.WINDOW_BASE + ct.WINDOW_SIZE:
            off = self._u32(ct.ADDR_WINDOW_OFFSET) + addr - ct.WINDOW_BASE
            if off + length > len(self._slot):
                return p.ERR_ACCESS, b""
            return 0, bytes(self._slot[off : off + length])
        return p.ERR_ACCESS, b""

    def _write(self, params: bytes, apply: bool) -> int:
        """Validate (and if ``apply``, perform) a write; returns the status error."""
        if len(params) < 3:
            return p.ERR_DATA_LENGTH
        addr = struct.unpack_from("<H", params)[0]
        data = bytes(params[2:])
        if addr >= ct.WINDOW_BASE:
            if addr + len(data) > ct.WINDOW_BASE + ct.WINDOW_SIZE:
                return p.ERR_ACCESS
            if self.state != ct.STATE_LOADING:
                return p.ERR_ACCESS
            off = self._u32(ct.ADDR_WINDOW_OFFSET) + addr - ct.WINDOW_BASE
            if off + len(data) > len(self._slot):
                return p.ERR_DATA_RANGE
            if apply:
                self._slot[off : off + len(data)] = data
            return 0
        # registers: the range must cover whole writable registers
        items: list[tuple[int, bytes]] = []
        a, i = addr, 0
        while i < len(data):
            size = ct.WRITABLE.get(a)
            if size is None:
                return p.ERR_ACCESS
            if i + size > len(data):
                return p.ERR_DATA_LENGTH
            items.append((a, data[i : i + size]))
            a, i = a + size, i + size
        for a, v in items:
            if a == ct.ADDR_COMMAND and v[0] not in ct.COMMAND_NAMES:
                return p.ERR_DATA_RANGE
            if a == ct.ADDR_REALTIME and v[0] > 1:
                return p.ERR_DATA_RANGE
            if a in (ct.ADDR_SLOT_LENGTH, ct.ADDR_WINDOW_OFFSET) and self.state == ct.STATE_RUNNING:
                return p.ERR_ACCESS
        if not apply:
            return 0
        err = 0
        for a, v in items:
            if a == ct.ADDR_COMMAND:
                err = self.command(v[0])
            else:
                self.regs[a : a + len(v)] = v
        return err

    # ------------------------------------------------------------------ commands
    def command(self, cmd: int) -> int:
        """Execute a command (CMD_*); returns the status error (0 = done)."""
        with self._lock:
            handler: Callable[[], int] = {
                ct.CMD_LOAD: self._cmd_load,
                ct.CMD_VERIFY: self._cmd_verify,
                ct.CMD_ARM: self._cmd_arm,
                ct.CMD_RUN: self._cmd_run,
                ct.CMD_STOP: self._cmd_stop,
                ct.CMD_CLEAR: self._cmd_clear,
            }[cmd]
            err = handler()
            self._set_u8(ct.ADDR_LAST_COMMAND, cmd)
            self._set_u8(ct.ADDR_LAST_RESULT, err)
            self.commands.append((cmd, err))
            return err

    def _halt(self) -> None:
        th = self._run_thread
        if th is not None and th.is_alive():
            self._stop_run.set()
            th.join()
        self._run_thread = None

    def _cmd_load(self) -> int:
        self._halt()
        length = self._u32(ct.ADDR_SLOT_LENGTH)
        self.regs[ct.ADDR_ERROR_FLAGS] = 0
        self._decoded = None
        self._set_u32(ct.ADDR_SLOT_CRC_COMPUTED, 0)
        self._set_u32(ct.ADDR_WINDOW_OFFSET, 0)
        if length == 0 or length > self.capacity:
            self._flag(ct.FLAG_TOO_LARGE)
            self._slot = bytearray()
            self._set_state(ct.STATE_EMPTY)
            return p.ERR_DATA_LIMIT
        self._slot = bytearray(length)
        self._set_state(ct.STATE_LOADING)
        return 0

    def _check_slot(self) -> int:
        """CRC and header checks; sets flags. Returns 0 or ERR_RESULT_FAIL."""
        self.regs[ct.ADDR_ERROR_FLAGS] &= ~(ct.FLAG_CRC_MISMATCH | ct.FLAG_BAD_HEADER | ct.FLAG_WRONG_DOF)
        if not self._slot:
            self._flag(ct.FLAG_NOT_ARMED)
            return p.ERR_RESULT_FAIL
        crc = ct.crc32(self._slot)
        self._set_u32(ct.ADDR_SLOT_CRC_COMPUTED, crc)
        if crc != self._u32(ct.ADDR_SLOT_CRC_EXPECTED):
            self._flag(ct.FLAG_CRC_MISMATCH)
            self._decoded = None
            return p.ERR_RESULT_FAIL
        try:
            slot = ct.decode_slot(self._slot)
        except ct.SlotFormatError:
            self._flag(ct.FLAG_BAD_HEADER)
            self._decoded = None
            return p.ERR_RESULT_FAIL
        if slot.dof != self.dof or slot.n_basis > self.max_basis:
            self._flag(ct.FLAG_WRONG_DOF)
            self._decoded = None
            return p.ERR_RESULT_FAIL
        if self._plant is None or self._plant[0] != crc:
            try:
                self._plant = (crc, independent_plant(slot.robot_document()))
            except Exception:  # a model the firmware cannot build (bad URDF, unknown joint): not armable
                self._flag(ct.FLAG_BAD_HEADER)
                self._decoded = self._plant = None
                return p.ERR_RESULT_FAIL
        self._decoded = slot
        return 0

    def _cmd_verify(self) -> int:
        if self.state == ct.STATE_RUNNING:
            return p.ERR_ACCESS
        err = self._check_slot()
        if err == 0 and self.state in (ct.STATE_LOADING, ct.STATE_FAULT):
            self._set_state(ct.STATE_VERIFIED)
        elif err:
            self._set_state(ct.STATE_LOADING if self._slot else ct.STATE_EMPTY)
        return err

    def _cmd_arm(self) -> int:
        if self.state == ct.STATE_RUNNING:
            return p.ERR_ACCESS
        err = self._check_slot()
        if err:
            self._flag(ct.FLAG_NOT_ARMED)
            if self.state != ct.STATE_EMPTY:
                self._set_state(ct.STATE_LOADING)
            return err
        self.regs[ct.ADDR_ERROR_FLAGS] &= ~ct.FLAG_NOT_ARMED
        self._set_state(ct.STATE_ARMED)
        assert self._decoded is not None and self._plant is not None
        self._start_build(self._decoded, self._plant[0])
        return 0

    def _cmd_run(self) -> int:
        if self.state == ct.STATE_RUNNING:
            return 0
        if self.state not in (ct.STATE_ARMED, ct.STATE_DONE, ct.STATE_STOPPED) or self._check_slot():
            self._flag(ct.FLAG_NOT_ARMED)
            return p.ERR_RESULT_FAIL
        assert self._decoded is not None and self._plant is not None
        self.regs[ct.ADDR_ERROR_FLAGS] &= ~(ct.FLAG_ENVELOPE | ct.FLAG_TOLERANCE | ct.FLAG_DIVERGED)
        self._stop_run.clear()
        self._set_state(ct.STATE_RUNNING)
        slot, crc, plant = self._decoded, self._plant[0], self._plant[1]
        self._run_thread = threading.Thread(
            target=self._run, args=(slot, crc, plant), name="gateway-run", daemon=True
        )
        self._run_thread.start()
        return 0

    def _cmd_stop(self) -> int:
        if self.state == ct.STATE_RUNNING:
            self._halt()
            self._set_state(ct.STATE_STOPPED)
        return 0

    def _cmd_clear(self) -> int:
        self._halt()
        self._slot = bytearray()
        self._decoded = self._plant = None
        self._pending = None
        self.regs[ct.ADDR_ERROR_FLAGS] = 0
        for a in (
            ct.ADDR_SLOT_LENGTH,
            ct.ADDR_SLOT_CRC_EXPECTED,
            ct.ADDR_SLOT_CRC_COMPUTED,
            ct.ADDR_WINDOW_OFFSET,
        ):
            self._set_u32(a, 0)
        self.regs[ct.ADDR_TELEMETRY : ct.ADDR_TELEMETRY + ct.TELEMETRY_SIZE] = bytes(ct.TELEMETRY_SIZE)
        self._set_u8(ct.ADDR_TEL_DOF, self.dof)
        self._set_state(ct.STATE_EMPTY)
        return 0

    # ------------------------------------------------------------------ the run
    def _telemetry(self, tick: Tick) -> None:
        n = min(self.dof, ct.MAX_TELEMETRY_DOF)
        pad = ct.MAX_TELEMETRY_DOF - n

        def f32s(v: np.ndarray) -> bytes:
            return struct.pack(f"<{ct.MAX_TELEMETRY_DOF}f", *(list(map(float, v[:n])) + [0.0] * pad))

        with self._tel_lock:
            struct.pack_into(
                "<Ifff", self.regs, ct.ADDR_TICK, tick.tick, tick.t, tick.worst_tracking_error,
                tick.worst_torque_violation,
            )  # fmt: skip
            self.regs[ct.ADDR_Q : ct.ADDR_Q + 32] = f32s(tick.x[: self.dof])
            self.regs[ct.ADDR_QDOT : ct.ADDR_QDOT + 32] = f32s(tick.x[self.dof :])
            self.regs[ct.ADDR_TORQUE : ct.ADDR_TORQUE + 32] = f32s(tick.torque)
            self.regs[ct.ADDR_Q_REF : ct.ADDR_Q_REF + 32] = f32s(tick.q_ref)
            self.regs[ct.ADDR_Q_D : ct.ADDR_Q_D + 32] = f32s(tick.q_d)

    def _pace(self, tick: Tick, t0: float, wall0: float) -> None:
        """Realtime: sleep until the tick's wall-clock time; else yield now and then so the serial
        thread answers promptly."""
        if self._u8(ct.ADDR_REALTIME):
            lag = (tick.t - t0) - (time.monotonic() - wall0)
            if lag > 0:
                time.sleep(lag)
        elif tick.tick % 20 == 0:
            time.sleep(0)

    def _start_build(self, slot: ct.Slot, crc: int) -> None:
        """Compile the slot's law in a thread of its own (from ARM on), so that no command waits
        for the compiler: the bus keeps answering, and a STOP during the build is served."""
        if not self.native or (self._native is not None and self._native[0] == crc):
            return
        done = threading.Event()
        holder: list[NativeLaw | None] = [None]

        def build() -> None:
            try:
                holder[0] = native_law(slot, crc)
            finally:
                done.set()

        self._native = (crc, (holder, done))
        threading.Thread(target=build, name="gateway-c-build", daemon=True).start()

    def _compiled(self, slot: ct.Slot, crc: int) -> NativeLaw | None:
        """The slot's compiled law, waited for in steps that watch for a STOP (then None: the
        run stops at its first tick), or None without a compiler: the Python law runs."""
        if not self.native:
            return None
        if self._native is None or self._native[0] != crc:
            self._start_build(slot, crc)
        holder, done = self._native[1]
        while not done.wait(0.05):
            if self._stop_run.is_set():
                return None
        return holder[0]

    def _run(self, slot: ct.Slot, crc: int, plant: Plant) -> None:
        """The run thread: build the run (with the compiled law when there is one), advance it
        tick by tick (telemetry, stop, pacing), then set the flags and the final state."""
        try:
            run = SampledRun(slot, plant, self.substeps, self._compiled(slot, crc))
        except Exception:
            with self._tel_lock:
                self._flag(ct.FLAG_DIVERGED)
                self._set_state(ct.STATE_FAULT)
            raise
        res = run.result
        self.last_run = res
        wall0 = time.monotonic()
        try:
            with self._tel_lock:
                self._set_u8(ct.ADDR_TEL_TRACKING, run.slot.tracking)
            for tick in run.ticks():
                if self._stop_run.is_set():
                    break
                self._telemetry(tick)
                self._pace(tick, run.slot.t0, wall0)
            self._finish(run)
        except Exception:  # firmware never dies silently: a fault state the host can read
            with self._tel_lock:
                self._flag(ct.FLAG_DIVERGED)
                self._set_state(ct.STATE_FAULT)
            raise
        finally:
            res.wall_s = time.monotonic() - wall0

    def _finish(self, run: SampledRun) -> None:
        """Flags and state at the end of a run (completed, stopped or diverged)."""
        res, slot = run.result, run.slot
        with self._tel_lock:
            if res.diverged:
                self._flag(ct.FLAG_DIVERGED)
            if res.worst_torque_violation > envelope_allowance(slot):
                self._flag(ct.FLAG_ENVELOPE)
            if slot.tolerance > 0 and res.worst_tracking_error > slot.tolerance:
                self._flag(ct.FLAG_TOLERANCE)
            if self.flags & ct.FLAG_DIVERGED:
                self._set_state(ct.STATE_FAULT)
            elif res.completed:
                self._set_state(ct.STATE_DONE)
            elif self._stop_run.is_set():
                self._set_state(ct.STATE_STOPPED)

    def wait_run(self, timeout: float | None = None) -> bool:
        """Block until the current run ends; True if it ended."""
        th = self._run_thread
        if th is None:
            return True
        th.join(timeout)
        return not th.is_alive()

    def shutdown(self) -> None:
        with self._lock:
            self._halt()
