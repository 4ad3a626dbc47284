"""The controller slot (slot format 2): gain-table document <-> the bytes the gateway stores.

Layout (little-endian; ``n = dof``, ``m = n_basis``, ``T = n_samples``; normative description in
``docs/gateway-protocol.md`` section 3)::

    0   4s   magic b"DLGT"
    4   u16  slot_format (2)
    6   u16  header_size (bytes, multiple of 4; rows start here)
    8   u8   dof
    9   u8   coordinates           0 state (z = x), 1 error (z = x - x_ref(t))
    10  u8   interpolation         0 linear
    11  u8   tracking              0 path (error at every sample), 1 final (last sample only)
    12  u16  n_basis
    14  u8   columns               bit 0: rows carry q_d (else q_d = x_ref's position part)
    15  u8   delay                 computation delay, controller ticks (0 or 1; the document's
                                   ``sampled.delay``)
    16  u32  n_samples
    20  f32  sign                  s in u = u_ff + s/2 R^-1 g(x)^T sum_j c_j dphi_j/dz
    24  f64  sample_period         s (the controller tick)
    32  f64  t0                    s, time of row 0
    40  f32  payload_kg            payload rating the controller was designed for
    44  f32  gravity               m/s^2 (planar: along -y; a URDF arm: |g|, informational)
    48  f32  tolerance             rad (0 = not given)
    52  u32  model_bytes           bytes of the robot-model blob after the rows (0 = none)
    56  f32[n*n]   R               row-major, 1/(N m)^2
    ..  u8[m*2n]   basis exponents, one row of 2n exponents per monomial
    ..  f32[n*4]   links: length (m), com (m), mass (kg), inertia (kg m^2); zeros with a blob
    ..  f32[n*3]   actuators: stall_torque (N m), no_load_speed (rad/s), gear_ratio
    ..  pad to a multiple of 4
    header_size:  T rows of f32[m + 3n (+ n)]: c_1..c_m, u_ff_1..u_ff_n, x_ref_1..x_ref_2n
                  (, q_d_1..q_d_n if columns bit 0)
    ..  u8[model_bytes]  zlib-compressed UTF-8 JSON of the table's robot document, then zero
                         padding to a multiple of 4

A planar arm is carried by its ``links`` rows (``model_bytes = 0``; slots written before the
blob existed read unchanged), and by the blob as well when it carries a payload body
(``payload_body``, which the rows cannot hold); any other robot (a URDF arm) by the blob, so the
device can build the plant and the law's ``D(q)`` from the table alone. The slot CRC-32 covers every byte.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

SLOT_FORMAT = 2
SLOT_MAGIC = b"DLGT"
MAX_MODEL_BYTES = 1 << 20  # compressed robot document
MAX_MODEL_TEXT = 4 << 20  # the same, decompressed (a URDF is at most 1 MB in a job document)
MAX_DELAY_TICKS = 1

_HEAD = struct.Struct("<4sHHBBBBHBBIfddfffI")  # 56 bytes
assert _HEAD.size == 56

COORDINATES = {"state": 0, "error": 1}
TRACKING = {"path": 0, "final": 1}
TRACKING_NAMES = {v: k for k, v in TRACKING.items()}
COL_Q_D = 0x01  # slot header "columns" bit: rows carry q_d


class SlotFormatError(ValueError):
    """The slot bytes (or the document) do not describe a valid controller."""


@dataclass
class Slot:
    """A decoded controller slot; arrays are float32 as stored on the device."""

    dof: int
    coordinates: int
    sign: float
    sample_period: float
    t0: float
    payload_kg: float
    gravity: float
    tolerance: float
    R: np.ndarray  # (n, n) float32
    basis: np.ndarray  # (m, 2n) uint8
    links: np.ndarray  # (n, 4) float32: length, com, mass, inertia
    actuators: np.ndarray  # (n, 3) float32: stall torque, no-load speed, gear ratio
    rows: np.ndarray  # (T, m + 3n) or (T, m + 4n) with q_d; float32
    tracking: int = 0  # TRACKING: 0 path, 1 final
    has_q_d: bool = False
    delay: int = 0  # controller ticks between reading the state and applying its torque
    model: dict[str, Any] | None = None  # the robot document of the model blob, if any

    @property
    def n_basis(self) -> int:
        return int(self.basis.shape[0])

    @property
    def n_samples(self) -> int:
        return int(self.rows.shape[0])

    @property
    def coefficients(self) -> np.ndarray:
        return self.rows[:, : self.n_basis]

    @property
    def u_ff(self) -> np.ndarray:
        m = self.n_basis
        return self.rows[:, m : m + self.dof]

    @property
    def x_ref(self) -> np.ndarray:
        m = self.n_basis
        return self.rows[:, m + self.dof : m + 3 * self.dof]

    @property
    def law_rows(self) -> np.ndarray:
        """(T, m + 3n): the columns the control law uses (c, u_ff, x_ref)."""
        return self.rows[:, : self.n_basis + 3 * self.dof]

    @property
    def q_d(self) -> np.ndarray:
        """(T, n) desired path the tracking error is measured against (rad): the stored q_d
        columns, or x_ref's position part for a table that carries none."""
        m, n = self.n_basis, self.dof
        if self.has_q_d:
            return self.rows[:, m + 3 * n : m + 4 * n]
        return self.rows[:, m + n : m + 2 * n]

    @property
    def tracking_mode(self) -> str:
        return TRACKING_NAMES.get(self.tracking, "path")

    @property
    def duration(self) -> float:
        return self.sample_period * (self.n_samples - 1)

    def robot_document(self) -> dict[str, Any]:
        """The table's robot document: the model blob's, or the planar arm rebuilt from the
        slot's float32 link parameters."""
        if self.model is not None:
            return self.model
        return {
            "type": "planar",
            "links": [
                {"length": float(r[0]), "com": float(r[1]), "mass": float(r[2]), "inertia": float(r[3])}
                for r in self.links.astype(float)
            ],
            "gravity": float(self.gravity),
        }


def header_size(dof: int, n_basis: int) -> int:
    n, m = dof, n_basis
    size = _HEAD.size + 4 * n * n + m * 2 * n + 4 * n * 4 + 4 * n * 3
    return (size + 3) // 4 * 4


def row_width(dof: int, n_basis: int, has_q_d: bool = True) -> int:
    """float32 values per row: c (m), u_ff (n), x_ref (2n), and q_d (n) if carried."""
    return n_basis + (4 if has_q_d else 3) * dof


def slot_size(dof: int, n_basis: int, n_samples: int, has_q_d: bool = True, model_bytes: int = 0) -> int:
    """Bytes of a slot for the given shape (``model_bytes``: the compressed robot blob)."""
    rows = header_size(dof, n_basis) + 4 * n_samples * row_width(dof, n_basis, has_q_d)
    return rows + (model_bytes + 3) // 4 * 4


@dataclass
class _Table:
    """The arrays of a gain-table document, checked for shape (float64)."""

    n: int
    coordinates: int
    basis: np.ndarray
    time: np.ndarray
    rows: np.ndarray  # (T, m + 3n (+ n))
    R: np.ndarray
    sign: float
    has_q_d: bool
    tracking: int
    tolerance: float
    delay: int
    payload_kg: float
    robot: dict[str, Any]
    actuators: list[dict[str, Any]]


def _read_document(doc: dict[str, Any]) -> _Table:
    """Parse the document's fields into arrays; any missing or ill-shaped field is a
    :class:`SlotFormatError` naming it."""
    try:
        n = int(doc["dof"])
        basis = np.asarray(doc["basis"], dtype=int)
        time = np.asarray(doc["time"], dtype=float)
        T = len(time)
        m = basis.shape[0] if basis.ndim == 2 else 0
        cols = [
            np.asarray(doc["coefficients"], dtype=float).reshape(T, m),
            np.asarray(doc["u_ff"], dtype=float).reshape(T, n),
            np.asarray(doc["x_ref"], dtype=float).reshape(T, 2 * n),
        ]
        if doc.get("q_d") is not None:
            cols.append(np.asarray(doc["q_d"], dtype=float).reshape(T, n))
        table = _Table(
            n=n,
            coordinates=COORDINATES[str(doc["coordinates"])],
            basis=basis,
            time=time,
            rows=np.hstack(cols),
            R=np.asarray(doc["R"], dtype=float).reshape(n, n),
            sign=float(doc["sign"]),
            has_q_d=len(cols) == 4,
            tracking=TRACKING[str(doc.get("tracking") or "path")],
            tolerance=float(doc.get("tolerance") or 0.0),
            delay=int((doc.get("sampled") or {}).get("delay") or 0),
            payload_kg=float(doc.get("payload_kg", 0.0)),
            robot=dict(doc["robot"]),
            actuators=list(doc.get("actuators") or []),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise SlotFormatError(f"gain table document is incomplete or malformed: {exc}") from exc
    if doc.get("interpolation", "linear") != "linear":
        raise SlotFormatError("only linear interpolation is supported by the device")
    return table


def _check_table(t: _Table) -> float:
    """Validate the table's dimensions and grid; returns the sample period (s)."""
    n, m, T = t.n, t.basis.shape[0] if t.basis.ndim == 2 else 0, len(t.time)
    if m == 0 or t.basis.shape[1] != 2 * n or t.basis.min() < 0 or t.basis.max() > 255:
        raise SlotFormatError("basis must be one exponent vector of length 2*dof per monomial")
    if T < 2:
        raise SlotFormatError("the time grid needs at least two samples")
    if not (np.isfinite(t.tolerance) and t.tolerance >= 0):
        raise SlotFormatError("tolerance must be a finite, non-negative angle (rad)")
    if not 0 <= t.delay <= MAX_DELAY_TICKS:
        raise SlotFormatError(f"delay must be 0..{MAX_DELAY_TICKS} controller ticks")
    period = float(t.time[-1] - t.time[0]) / (T - 1)
    if period <= 0 or np.max(np.abs(np.diff(t.time) - period)) > 1e-6 * max(1.0, period) + 1e-9:
        raise SlotFormatError("the time grid must be uniform")
    if T > 0xFFFFFFFF or m > 0xFFFF or n > 255:
        raise SlotFormatError("table dimensions exceed the slot format")
    if not np.all(np.isfinite(t.rows.astype("<f4"))):
        raise SlotFormatError("the table contains non-finite values")
    return period


def _robot_model(robot: dict[str, Any], n: int) -> tuple[np.ndarray, float, bytes]:
    """``(links rows (n, 4), gravity (m/s^2), model blob)`` of a robot document: a planar arm in
    the links rows (no blob), a URDF arm in the compressed blob (links rows zero)."""
    kind = robot.get("type", "planar")
    if kind == "planar":
        links = robot.get("links")
        if not isinstance(links, list) or len(links) != n:
            count = len(links) if isinstance(links, list) else "no"
            raise SlotFormatError(f"robot has {count} links but the table has dof={n}")
        try:
            rows = np.asarray([[lk["length"], lk["com"], lk["mass"], lk["inertia"]] for lk in links], dtype=float)
        except (KeyError, TypeError, ValueError) as exc:
            raise SlotFormatError(f"robot links are incomplete or malformed: {exc}") from exc
        return rows, float(robot.get("gravity", 9.81)), _blob(robot) if robot.get("payload_body") else b""
    if kind != "urdf":
        raise SlotFormatError("the gain table's robot must be a planar or urdf document (presets resolved)")
    _check_urdf_document(robot, n)
    blob = _blob(robot)
    gravity = float(np.linalg.norm(np.asarray(robot.get("gravity", (0.0, 0.0, -9.81)), dtype=float)))
    return np.zeros((n, 4)), gravity, blob


def _blob(robot: dict[str, Any]) -> bytes:
    """The compressed robot document of the model blob."""
    blob = zlib.compress(json.dumps(robot, separators=(",", ":"), sort_keys=True).encode(), 9)
    if len(blob) > MAX_MODEL_BYTES:
        raise SlotFormatError(f"the robot model takes {len(blob)} bytes compressed, at most {MAX_MODEL_BYTES}")
    return blob


def _check_urdf_document(robot: dict[str, Any], n: int) -> None:
    joints = robot.get("joints")
    if not isinstance(robot.get("urdf"), str) or not robot["urdf"] or not isinstance(robot.get("tool"), str):
        raise SlotFormatError("a urdf robot needs its 'urdf' text and 'tool' link")
    if not isinstance(joints, list) or len(joints) != n:
        count = len(joints) if isinstance(joints, list) else "no"
        raise SlotFormatError(f"robot has {count} joints but the table has dof={n}")


def _actuator_rows(actuators: list[dict[str, Any]], n: int) -> np.ndarray:
    rows = []
    for k in range(n):
        a = actuators[k] if k < len(actuators) else {}
        rows.append([a.get("stall_torque", 0.0), a.get("no_load_speed", 0.0), a.get("gear_ratio", 1.0)])
    return np.asarray(rows, dtype=float)


def encode_slot(doc: dict[str, Any]) -> bytes:
    """Serialise a gain-table document (``GainTable.to_document()``, README "The gain table") into slot
    bytes. Raises :class:`SlotFormatError` for documents the device format cannot carry."""
    t = _read_document(doc)
    period = _check_table(t)
    links, gravity, blob = _robot_model(t.robot, t.n)
    n, m = t.n, t.basis.shape[0]
    hsize = header_size(n, m)
    head = _HEAD.pack(
        SLOT_MAGIC, SLOT_FORMAT, hsize, n, t.coordinates, 0, t.tracking, m,
        COL_Q_D if t.has_q_d else 0, t.delay, len(t.time), t.sign, period, float(t.time[0]),
        t.payload_kg, gravity, t.tolerance, len(blob),
    )  # fmt: skip
    header = b"".join(
        [
            head,
            t.R.astype("<f4").tobytes(),
            t.basis.astype(np.uint8).tobytes(),
            links.astype("<f4").tobytes(),
            _actuator_rows(t.actuators, n).astype("<f4").tobytes(),
        ]
    )
    header += b"\x00" * (hsize - len(header))
    model = blob + b"\x00" * ((-len(blob)) % 4)
    return header + t.rows.astype("<f4").tobytes() + model


def _decode_model(data: bytes, n: int) -> dict[str, Any]:
    """The robot document of a model blob; checked against the slot's dof."""
    try:
        inflate = zlib.decompressobj()
        text = inflate.decompress(data, MAX_MODEL_TEXT)
        if inflate.unconsumed_tail or not inflate.eof:
            raise SlotFormatError("the robot model blob is truncated or too large")
        robot = json.loads(text.decode())
    except (zlib.error, UnicodeDecodeError, ValueError) as exc:
        raise SlotFormatError(f"the robot model blob is not compressed JSON: {exc}") from exc
    if not isinstance(robot, dict):
        raise SlotFormatError("the robot model blob is not a robot document")
    if robot.get("type") == "urdf":
        _check_urdf_document(robot, n)
    else:
        _robot_model(robot, n)
    return robot


def decode_slot(data: bytes | bytearray | memoryview) -> Slot:
    """Parse slot bytes (as the device does before arming). Raises :class:`SlotFormatError`."""
    data = bytes(data)
    if len(data) < _HEAD.size:
        raise SlotFormatError("slot shorter than its header")
    magic, fmt, hsize, n, coords, interp, tracking, m, columns, delay, T = _HEAD.unpack_from(data, 0)[:11]
    sign, period, t0, payload, gravity, tol, model_bytes = _HEAD.unpack_from(data, 0)[11:]
    if magic != SLOT_MAGIC or fmt != SLOT_FORMAT:
        raise SlotFormatError("bad slot magic or format version")
    if n < 1 or m < 1 or T < 2 or coords not in (0, 1) or interp != 0:
        raise SlotFormatError("slot header fields out of range")
    if tracking not in TRACKING_NAMES or columns & ~COL_Q_D or delay > MAX_DELAY_TICKS:
        raise SlotFormatError("slot header fields out of range")
    has_q_d = bool(columns & COL_Q_D)
    if hsize != header_size(n, m):
        raise SlotFormatError("slot header size inconsistent with dof and basis size")
    if model_bytes > MAX_MODEL_BYTES:
        raise SlotFormatError("robot model blob larger than the format allows")
    size = slot_size(n, m, T, has_q_d, model_bytes)
    if len(data) != size:
        raise SlotFormatError(f"slot is {len(data)} bytes, header describes {size}")
    if not (period > 0 and np.isfinite(period) and np.isfinite(t0)):
        raise SlotFormatError("bad sample period")
    if not (np.isfinite(tol) and tol >= 0):
        raise SlotFormatError("bad tolerance")
    off = _HEAD.size
    R = np.frombuffer(data, "<f4", n * n, off).reshape(n, n)
    off += 4 * n * n
    basis = np.frombuffer(data, np.uint8, m * 2 * n, off).reshape(m, 2 * n)
    off += m * 2 * n
    links = np.frombuffer(data, "<f4", n * 4, off).reshape(n, 4)
    acts = np.frombuffer(data, "<f4", n * 3, off + 16 * n).reshape(n, 3)
    width = row_width(n, m, has_q_d)
    rows = np.frombuffer(data, "<f4", T * width, hsize).reshape(T, width)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(rows)) and np.all(np.isfinite(links))):
        raise SlotFormatError("non-finite values in the slot")
    if abs(np.linalg.det(R.astype(float))) < 1e-30:
        raise SlotFormatError("R is singular")
    end = hsize + 4 * T * width
    model = _decode_model(data[end : end + model_bytes], n) if model_bytes else None
    return Slot(
        n, coords, float(sign), float(period), float(t0), float(payload), float(gravity), float(tol),
        R, basis, links, acts, rows, int(tracking), has_q_d, int(delay), model,
    )  # fmt: skip


def slot_to_document(slot: Slot) -> dict[str, Any]:
    """A gain-table document with the slot's (float32-rounded) content, for round-trip checks and
    for verifying exactly the controller the device holds."""
    T = slot.n_samples
    time = slot.t0 + slot.sample_period * np.arange(T)
    return {
        "format": "dlcc-gain-table/1",
        "dof": slot.dof,
        "coordinates": "error" if slot.coordinates == 1 else "state",
        "sign": slot.sign,
        "R": slot.R.astype(float).tolist(),
        "basis": slot.basis.astype(int).tolist(),
        "rate_hz": 1.0 / slot.sample_period,
        "sampled": {"rate_hz": 1.0 / slot.sample_period, "hold": "zoh", "delay": slot.delay},
        "interpolation": "linear",
        "time": time.tolist(),
        "coefficients": slot.coefficients.astype(float).tolist(),
        "u_ff": slot.u_ff.astype(float).tolist(),
        "x_ref": slot.x_ref.astype(float).tolist(),
        "q_d": slot.q_d.astype(float).tolist() if slot.has_q_d else None,
        "tolerance": slot.tolerance if slot.tolerance > 0 else None,
        "tracking": slot.tracking_mode,
        "payload_kg": slot.payload_kg,
        "robot": slot.robot_document(),
        "actuators": [
            {"stall_torque": float(a[0]), "no_load_speed": float(a[1]), "gear_ratio": float(a[2])}
            for a in slot.actuators.astype(float)
        ],
    }


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32/ISO-HDLC (zlib) of the slot bytes."""
    return zlib.crc32(data) & 0xFFFFFFFF
