"""The gateway's control table (layout version 2): registers, commands, states and flags.

Addresses are bytes in the Protocol 2.0 address space; multi-byte values are little-endian.
The full, normative description is ``docs/gateway-protocol.md``; this module is its code form.

Info block (read-only)::

    0   u16  model_number          MODEL_NUMBER (0xDC01)
    2   u32  model_info            0
    6   u8   firmware_version
    7   u8   id                    the device's bus id
    8   u16  layout_version        LAYOUT_VERSION (2)
    10  u16  max_packet            largest instruction packet the device accepts (bytes, on the wire)
    12  u32  slot_capacity         bytes available for one controller slot
    16  u8   dof                   joints attached to this gateway
    17  u8   max_basis             largest number of basis functions
    18  u16  rate_hz               controller rate the device runs (Hz)

Status and upload block::

    32  u8   state                 STATE_* (read-only)
    33  u8   error_flags           FLAG_* bit set (read-only; cleared by CLEAR / LOAD)
    34  u8   last_command          last command executed
    35  u8   last_result           0 ok, else the status error it answered with
    36  u32  slot_length           RW: bytes of the slot being loaded (write before LOAD)
    40  u32  slot_crc_expected     RW: CRC-32 the host computed over the slot
    44  u32  slot_crc_computed     R : CRC-32 the device computed at VERIFY / ARM
    48  u32  window_offset         RW: slot byte offset mapped at WINDOW_BASE
    52  u8   command               W : CMD_* (executed on write; the status tells the outcome)
    53  u8   realtime              RW: 1 = pace the simulated run to wall-clock time

Telemetry block (read-only, updated at every controller tick while running)::

    64  u32  tick                  controller ticks executed
    68  f32  time                  s, controller time
    72  f32  worst_tracking_error  rad, against the slot's q_d as the solver measures it:
                                   tracking "path": max over ticks so far of max_k |q_k - q_d,k|;
                                   "final": max_k |q_k - q_d,k| at the last sample (0 before)
    76  f32  worst_torque_violation N m, max amount the law's torque left the speed-dependent
                                   envelope of the slot's actuators so far
    80  u8   state                 copy of 32
    81  u8   dof
    82  u8   tracking              0 path, 1 final (copy of the slot's)
    84  f32[8] q                   rad
    116 f32[8] qdot                rad/s
    148 f32[8] torque              N m (as computed by the law; not saturated)
    180 f32[8] q_ref               rad, position part of x_ref(t) (the law's reference)
    212 f32[8] q_d                 rad, the desired path the error is measured against

Slot window: addresses ``WINDOW_BASE .. WINDOW_BASE + WINDOW_SIZE - 1`` map to slot bytes
``window_offset + (address - WINDOW_BASE)``; writes are accepted only in state LOADING.

The slot format (what the window holds) is :mod:`app.export.slot`; its names are re-exported
here, so ``control_table`` stays the one import of the device's interface.
"""

from __future__ import annotations

from app.export import slot as _slot

# the slot format, re-exported
COL_Q_D = _slot.COL_Q_D
COORDINATES = _slot.COORDINATES
MAX_DELAY_TICKS = _slot.MAX_DELAY_TICKS
MAX_MODEL_BYTES = _slot.MAX_MODEL_BYTES
SLOT_FORMAT = _slot.SLOT_FORMAT
SLOT_MAGIC = _slot.SLOT_MAGIC
TRACKING = _slot.TRACKING
TRACKING_NAMES = _slot.TRACKING_NAMES
Slot = _slot.Slot
SlotFormatError = _slot.SlotFormatError
crc32 = _slot.crc32
decode_slot = _slot.decode_slot
encode_slot = _slot.encode_slot
header_size = _slot.header_size
row_width = _slot.row_width
slot_size = _slot.slot_size
slot_to_document = _slot.slot_to_document

MODEL_NUMBER = 0xDC01
FIRMWARE_VERSION = 1
LAYOUT_VERSION = 2
MAX_TELEMETRY_DOF = 8

# Info block
ADDR_MODEL_NUMBER = 0
ADDR_MODEL_INFO = 2
ADDR_FIRMWARE_VERSION = 6
ADDR_ID = 7
ADDR_LAYOUT_VERSION = 8
ADDR_MAX_PACKET = 10
ADDR_SLOT_CAPACITY = 12
ADDR_DOF = 16
ADDR_MAX_BASIS = 17
ADDR_RATE_HZ = 18
INFO_SIZE = 20

# Status / upload block
ADDR_STATE = 32
ADDR_ERROR_FLAGS = 33
ADDR_LAST_COMMAND = 34
ADDR_LAST_RESULT = 35
ADDR_SLOT_LENGTH = 36
ADDR_SLOT_CRC_EXPECTED = 40
ADDR_SLOT_CRC_COMPUTED = 44
ADDR_WINDOW_OFFSET = 48
ADDR_COMMAND = 52
ADDR_REALTIME = 53
STATUS_SIZE = 22  # 32..53

# Telemetry block
ADDR_TELEMETRY = 64
ADDR_TICK = 64
ADDR_TIME = 68
ADDR_WORST_ERROR = 72
ADDR_WORST_VIOLATION = 76
ADDR_TEL_STATE = 80
ADDR_TEL_DOF = 81
ADDR_TEL_TRACKING = 82
ADDR_Q = 84
ADDR_QDOT = ADDR_Q + 4 * MAX_TELEMETRY_DOF
ADDR_TORQUE = ADDR_QDOT + 4 * MAX_TELEMETRY_DOF
ADDR_Q_REF = ADDR_TORQUE + 4 * MAX_TELEMETRY_DOF
ADDR_Q_D = ADDR_Q_REF + 4 * MAX_TELEMETRY_DOF
TELEMETRY_SIZE = ADDR_Q_D + 4 * MAX_TELEMETRY_DOF - ADDR_TELEMETRY  # 180 bytes

REGISTER_SPACE = 256  # addresses 0..255 are registers
WINDOW_BASE = 0x8000
WINDOW_SIZE = 0x8000

# Writable registers: address -> size
WRITABLE = {
    ADDR_SLOT_LENGTH: 4,
    ADDR_SLOT_CRC_EXPECTED: 4,
    ADDR_WINDOW_OFFSET: 4,
    ADDR_COMMAND: 1,
    ADDR_REALTIME: 1,
}

# Commands
CMD_LOAD = 1  # start an upload: slot_length must be set; invalidates the slot
CMD_VERIFY = 2  # compute the CRC-32, parse the header; state VERIFIED or FAULT
CMD_ARM = 3  # refused unless the CRC matches and the header is valid for this device
CMD_RUN = 4  # refused unless ARMED (or DONE/STOPPED: re-run); no-op while RUNNING
CMD_STOP = 5  # halt a run; state STOPPED
CMD_CLEAR = 6  # erase the slot and flags; state EMPTY
COMMAND_NAMES = {
    CMD_LOAD: "load",
    CMD_VERIFY: "verify",
    CMD_ARM: "arm",
    CMD_RUN: "run",
    CMD_STOP: "stop",
    CMD_CLEAR: "clear",
}

# States
STATE_EMPTY = 0
STATE_LOADING = 1
STATE_VERIFIED = 2
STATE_ARMED = 3
STATE_RUNNING = 4
STATE_DONE = 5
STATE_STOPPED = 6
STATE_FAULT = 7
STATE_NAMES = {
    STATE_EMPTY: "empty",
    STATE_LOADING: "loading",
    STATE_VERIFIED: "verified",
    STATE_ARMED: "armed",
    STATE_RUNNING: "running",
    STATE_DONE: "done",
    STATE_STOPPED: "stopped",
    STATE_FAULT: "fault",
}

# Error flags
FLAG_CRC_MISMATCH = 0x01
FLAG_BAD_HEADER = 0x02
FLAG_TOO_LARGE = 0x04
FLAG_WRONG_DOF = 0x08
FLAG_ENVELOPE = 0x10  # the law's torque left the actuator envelope during the run
FLAG_TOLERANCE = 0x20  # tracking error exceeded the slot's tolerance during the run
FLAG_DIVERGED = 0x40  # the simulated plant produced non-finite values; run aborted
FLAG_NOT_ARMED = 0x80  # RUN/ARM refused: slot not verified
FLAG_NAMES = {
    FLAG_CRC_MISMATCH: "crc_mismatch",
    FLAG_BAD_HEADER: "bad_header",
    FLAG_TOO_LARGE: "too_large",
    FLAG_WRONG_DOF: "wrong_dof",
    FLAG_ENVELOPE: "envelope_violated",
    FLAG_TOLERANCE: "tolerance_exceeded",
    FLAG_DIVERGED: "diverged",
    FLAG_NOT_ARMED: "not_armed",
}

assert ADDR_TELEMETRY + TELEMETRY_SIZE <= REGISTER_SPACE


def flag_names(flags: int) -> list[str]:
    return [name for bit, name in FLAG_NAMES.items() if flags & bit]
