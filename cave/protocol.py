"""The cluster's wire protocol: a pure codec, ``encode(message) -> bytes``, ``decode(bytes)``.

Every message is one ZeroMQ frame: a fixed 24-byte little-endian header, then a typed body.

Header (``<4sBBHQd``)::

    offset size field
    0      4    magic b"CAVE"
    4      1    protocol version (1)
    5      1    message type: 1 HELLO, 2 FRAME, 3 READY, 4 SWAP, 5 BYE, 6 SAMPLE
    6      2    flags (per type, below)
    8      8    frame number (u64)
    16     8    master send time, s (f64, the sender's time.monotonic())

Bodies (all little-endian; ``str`` = u8 byte length + UTF-8, at most 64 bytes, printable)::

    HELLO   str name, u8 role (1 wall, 2 tracker, 3 monitor)
            flags bit0 (walls): the wall already receives the master's messages, so it can
            take part in the barrier; the master sends HELLO "master" as a heartbeat while it
            waits for walls
    BYE     str name
    SWAP    (empty)
    READY   u32 digest, f64 render_ms, str wall name, u16 n_entries, then per entry:
            u16 object index, u8 eye (0 left, 1 right, 2 centre), u32 classification digest
            (one entry per object and eye the wall classified: walls that both classified the
            same object for the same eye must agree). ``digest`` is the CRC-32 of the entries.
            flags bit0: a frustum was kept (an eye was unusable), bit1: the frame was stale
    SAMPLE  f64 t, f64 pos[3], f64 quat[4] (x, y, z, w), u32 buttons, u8 n_axes,
            f64 axes[n_axes], str sensor
    FRAME   f64 sample_time, f64 head_pos[3], f64 head_quat[4], f64 eye_left[3],
            f64 eye_right[3], f64 wand_pos[3], f64 wand_quat[4], u32 wand_buttons,
            u8 parity (0 left eye / 1 right eye shown this frame, for frame-sequential walls),
            u8 head_valid, u16 n_objects, then per object:
            f64 model[16] (row-major 4x4, object -> CAVE), u8 suppressed (0 none, 1 left,
            2 right), u8 object flags (bit0 switching, bit1 grabbed), u16 reserved (0),
            f64 omega (rad/s)
            flags bit0: the tracking is stale (no head sample for ``tracking.stale_s``): the
            poses are the last good ones, held

The decoder rejects wrong magic, version, type or length, non-finite numbers, non-unit
quaternions, bad strings and out-of-range enums with :class:`ProtocolError`; it never uses
pickle or eval.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from cave.errors import CaveError
from cave.samples import SampleError, TrackerSample

MAGIC = b"CAVE"
VERSION = 1
HEADER = struct.Struct("<4sBBHQd")
HELLO, FRAME, READY, SWAP, BYE, SAMPLE = 1, 2, 3, 4, 5, 6
TYPE_NAMES = {HELLO: "HELLO", FRAME: "FRAME", READY: "READY", SWAP: "SWAP", BYE: "BYE", SAMPLE: "SAMPLE"}
ROLE_WALL, ROLE_TRACKER, ROLE_MONITOR = 1, 2, 3
MAX_NAME = 64
MAX_OBJECTS = 1024
MAX_AXES = 16
READY_KEPT_FRUSTUM, READY_STALE = 1, 2
HELLO_RECEIVING = 1
#: BYE flag from the master: the run is finished, walls started for it may exit.
SESSION_OVER = 1
#: FRAME flag: the tracking is stale (no head sample for ``tracking.stale_s``); the poses are the
#: last good ones, held.
FRAME_TRACKING_STALE = 1
SUPPRESSED = ("none", "left", "right")

_FRAME_FIXED = struct.Struct("<d3d4d3d3d3d4dIBBH")
_OBJECT = struct.Struct("<16dBBHd")
_READY = struct.Struct("<Id")
_ENTRY = struct.Struct("<HBI")
EYE_CODES = {"left": 0, "right": 1, "centre": 2}
_SAMPLE = struct.Struct("<d3d4dIB")


class ProtocolError(CaveError, ValueError):
    """A message that does not follow this protocol (the text says what and where)."""


@dataclass(frozen=True)
class ObjectState:
    model: tuple[float, ...]  # 16 values, row-major
    suppressed: str = "none"  # eye without highlight: "none", "left" or "right"
    switching: bool = False
    grabbed: bool = False
    omega: float = 0.0

    @property
    def matrix(self) -> np.ndarray:
        return np.array(self.model, dtype=np.float64).reshape(4, 4)


@dataclass(frozen=True)
class Frame:
    sample_time: float
    head_pos: tuple[float, float, float]
    head_quat: tuple[float, float, float, float]
    eye_left: tuple[float, float, float]
    eye_right: tuple[float, float, float]
    wand_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wand_quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    wand_buttons: int = 0
    parity: int = 0
    head_valid: bool = True
    objects: tuple[ObjectState, ...] = ()

    def eye(self, which: str) -> np.ndarray:
        left, right = np.array(self.eye_left), np.array(self.eye_right)
        return {"left": left, "right": right, "centre": 0.5 * (left + right)}[which]


@dataclass(frozen=True)
class Hello:
    name: str
    role: int = ROLE_WALL


@dataclass(frozen=True)
class Bye:
    name: str


@dataclass(frozen=True)
class Ready:
    name: str
    digest: int
    render_ms: float
    entries: tuple[tuple[int, int, int], ...] = ()  # (object index, eye 0/1/2, digest)


@dataclass(frozen=True)
class Swap:
    pass


@dataclass(frozen=True)
class Message:
    """A decoded message: the header fields and the typed body."""

    body: Hello | Bye | Ready | Swap | Frame | TrackerSample
    frame: int = 0
    send_time: float = 0.0
    flags: int = 0
    kind: int = field(default=0)

    def __post_init__(self) -> None:
        if not self.kind:
            object.__setattr__(self, "kind", _kind_of(self.body))


def _kind_of(body) -> int:
    for cls, kind in (
        (Hello, HELLO),
        (Bye, BYE),
        (Ready, READY),
        (Swap, SWAP),
        (Frame, FRAME),
        (TrackerSample, SAMPLE),
    ):
        if isinstance(body, cls):
            return kind
    raise ProtocolError(f"cannot encode a {type(body).__name__}")


# -------------------------------------------------------------------------------------------
# Encoding


def _str(text: str) -> bytes:
    raw = text.encode("utf-8")
    if not raw or len(raw) > MAX_NAME or not text.isprintable():
        raise ProtocolError(f"name {text!r} must be 1..{MAX_NAME} printable UTF-8 bytes")
    return bytes([len(raw)]) + raw


def _finite(values, what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError(f"{what}: non-finite value")


def encode(message: Message) -> bytes:
    """Bytes of one message (header + body); raises :class:`ProtocolError` on bad content."""
    b = message.body
    if not (0 <= message.frame < 1 << 64 and 0 <= message.flags < 1 << 16):
        raise ProtocolError(f"frame {message.frame} or flags {message.flags} out of range")
    _finite([message.send_time], "send_time")
    if isinstance(b, Hello):
        body = _str(b.name) + bytes([b.role])
    elif isinstance(b, Bye):
        body = _str(b.name)
    elif isinstance(b, Swap):
        body = b""
    elif isinstance(b, Ready):
        _finite([b.render_ms], "READY render_ms")
        if len(b.entries) > MAX_OBJECTS * 3:
            raise ProtocolError(f"READY: {len(b.entries)} entries, at most {MAX_OBJECTS * 3}")
        entries = b"".join(_ENTRY.pack(o, e, d & 0xFFFFFFFF) for o, e, d in b.entries)
        if any(e > 2 for _, e, _ in b.entries):
            raise ProtocolError("READY: eye codes are 0, 1 or 2")
        body = (
            _READY.pack(b.digest & 0xFFFFFFFF, b.render_ms)
            + _str(b.name)
            + struct.pack("<H", len(b.entries))
            + entries
        )
    elif isinstance(b, TrackerSample):
        try:
            b.validate()
        except SampleError as exc:
            raise ProtocolError(str(exc)) from None
        if len(b.axes) > MAX_AXES:
            raise ProtocolError(f"SAMPLE: {len(b.axes)} axes, at most {MAX_AXES}")
        body = (
            _SAMPLE.pack(b.t, *b.pos, *b.quat, b.buttons, len(b.axes))
            + struct.pack(f"<{len(b.axes)}d", *b.axes)
            + _str(b.sensor)
        )
    elif isinstance(b, Frame):
        body = _encode_frame(b)
    else:
        raise ProtocolError(f"cannot encode a {type(b).__name__}")
    return HEADER.pack(MAGIC, VERSION, message.kind, message.flags, message.frame, message.send_time) + body


def _encode_frame(f: Frame) -> bytes:
    if len(f.objects) > MAX_OBJECTS:
        raise ProtocolError(f"FRAME: {len(f.objects)} objects, at most {MAX_OBJECTS}")
    fixed = (f.sample_time, *f.head_pos, *f.head_quat, *f.eye_left, *f.eye_right, *f.wand_pos, *f.wand_quat)
    _finite(fixed, "FRAME")
    parts = [
        _FRAME_FIXED.pack(
            *fixed, f.wand_buttons & 0xFFFFFFFF, f.parity & 1, int(f.head_valid), len(f.objects)
        )
    ]
    for i, o in enumerate(f.objects):
        if len(o.model) != 16:
            raise ProtocolError(f"FRAME object {i}: model must hold 16 values")
        _finite((*o.model, o.omega), f"FRAME object {i}")
        flags = int(o.switching) | (int(o.grabbed) << 1)
        parts.append(_OBJECT.pack(*o.model, SUPPRESSED.index(o.suppressed), flags, 0, o.omega))
    return b"".join(parts)


# -------------------------------------------------------------------------------------------
# Decoding


def _read_str(data: bytes, at: int, what: str) -> tuple[str, int]:
    if at >= len(data):
        raise ProtocolError(f"{what}: missing name")
    n = data[at]
    raw = data[at + 1 : at + 1 + n]
    if n == 0 or n > MAX_NAME or len(raw) != n:
        raise ProtocolError(f"{what}: bad name length {n}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError(f"{what}: name is not UTF-8") from None
    if not text.isprintable():
        raise ProtocolError(f"{what}: name is not printable")
    return text, at + 1 + n


def _unit(q, what: str) -> None:
    n = math.sqrt(sum(v * v for v in q))
    if abs(n - 1.0) > 1e-3:
        raise ProtocolError(f"{what}: quaternion norm {n:.6g}, not 1")


def _end(data: bytes, at: int, what: str) -> None:
    if at != len(data):
        raise ProtocolError(f"{what}: {len(data) - at} unexpected trailing bytes")


def decode(data: bytes) -> Message:
    """Parse one message; raises :class:`ProtocolError` for anything malformed."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ProtocolError(f"expected bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < HEADER.size:
        raise ProtocolError(f"message of {len(data)} bytes is shorter than the {HEADER.size}-byte header")
    magic, version, kind, flags, frame, send_time = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic {magic!r} (expected {MAGIC!r})")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}, this cave speaks {VERSION}")
    if kind not in TYPE_NAMES:
        raise ProtocolError(f"unknown message type {kind}")
    if not math.isfinite(send_time):
        raise ProtocolError("non-finite send time")
    what = TYPE_NAMES[kind]
    at = HEADER.size
    body: Hello | Bye | Swap | Ready | TrackerSample | Frame
    if kind == HELLO:
        name, at = _read_str(data, at, what)
        if at >= len(data) or data[at] not in (ROLE_WALL, ROLE_TRACKER, ROLE_MONITOR):
            raise ProtocolError("HELLO: missing or unknown role")
        body = Hello(name, data[at])
        at += 1
    elif kind == BYE:
        name, at = _read_str(data, at, what)
        body = Bye(name)
    elif kind == SWAP:
        body = Swap()
    elif kind == READY:
        if len(data) < at + _READY.size:
            raise ProtocolError(f"READY: body of {len(data) - at} bytes is too short")
        digest, render_ms = _READY.unpack_from(data, at)
        _check(math.isfinite(render_ms), "READY: non-finite render time")
        name, at = _read_str(data, at + _READY.size, what)
        _check(len(data) >= at + 2, "READY: missing entry count")
        (count,) = struct.unpack_from("<H", data, at)
        at += 2
        _check(len(data) == at + count * _ENTRY.size, f"READY: length does not match {count} entries")
        entries = tuple(_ENTRY.unpack_from(data, at + k * _ENTRY.size) for k in range(count))
        _check(all(e <= 2 for _, e, _ in entries), "READY: bad eye code")
        at += count * _ENTRY.size
        body = Ready(name, digest, render_ms, entries)
    elif kind == SAMPLE:
        body, at = _decode_sample(data, at)
    else:
        body, at = _decode_frame(data, at)
    _end(data, at, what)
    return Message(body, frame, send_time, flags, kind)


def _check(ok: bool, text: str) -> None:
    if not ok:
        raise ProtocolError(text)


def _decode_sample(data: bytes, at: int) -> tuple[TrackerSample, int]:
    if len(data) < at + _SAMPLE.size:
        raise ProtocolError(f"SAMPLE: body of {len(data) - at} bytes is too short")
    v = _SAMPLE.unpack_from(data, at)
    at += _SAMPLE.size
    n_axes = v[9]
    _check(n_axes <= MAX_AXES and len(data) >= at + 8 * n_axes, f"SAMPLE: bad axis count {n_axes}")
    axes = struct.unpack_from(f"<{n_axes}d", data, at)
    at += 8 * n_axes
    sensor, at = _read_str(data, at, "SAMPLE")
    sample = TrackerSample(v[0], sensor, v[1:4], v[4:8], v[8], axes)
    try:
        sample.validate()
    except SampleError as exc:
        raise ProtocolError(f"SAMPLE: {exc}") from None
    return sample, at


def _decode_frame(data: bytes, at: int) -> tuple[Frame, int]:
    if len(data) < at + _FRAME_FIXED.size:
        raise ProtocolError(f"FRAME: body of {len(data) - at} bytes is too short")
    v = _FRAME_FIXED.unpack_from(data, at)
    at += _FRAME_FIXED.size
    _finite(v[:21], "FRAME")
    buttons, parity, head_valid, count = v[21:25]
    _check(parity in (0, 1) and head_valid in (0, 1), "FRAME: parity and head_valid must be 0 or 1")
    _check(count <= MAX_OBJECTS, f"FRAME: {count} objects, at most {MAX_OBJECTS}")
    _check(len(data) == at + count * _OBJECT.size, f"FRAME: length does not match {count} objects")
    _unit(v[4:8], "FRAME head")
    _unit(v[17:21], "FRAME wand")
    objects = []
    for i in range(count):
        o = _OBJECT.unpack_from(data, at)
        at += _OBJECT.size
        _finite((*o[:16], o[19]), f"FRAME object {i}")
        _check(o[16] < 3 and o[17] < 4 and o[18] == 0, f"FRAME object {i}: bad eye or flags")
        _check(o[12:16] == (0.0, 0.0, 0.0, 1.0), f"FRAME object {i}: model matrix is not affine")
        objects.append(ObjectState(tuple(o[:16]), SUPPRESSED[o[16]], bool(o[17] & 1), bool(o[17] & 2), o[19]))
    frame = Frame(
        v[0], v[1:4], v[4:8], v[8:11], v[11:14], v[14:17], v[17:21],
        buttons, parity, bool(head_valid), tuple(objects),
    )  # fmt: skip
    return frame, at
