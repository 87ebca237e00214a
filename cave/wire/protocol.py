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
            flags bit0 (``SWAP_STATS``): f32 barrier_wait_ms (FRAME published -> this SWAP),
            f32 ready_spread_ms (first to last READY of this frame), f32 swap_spread_ms (the
            spread of the walls' swap times of the last frame whose swaps are known, on the
            master's clock; -1 unknown), u8 n, then n bytes (n may be 0) UTF-8: the wall whose
            READY came last (what a wall's statistics overlay shows)
    READY   u32 digest, f64 render_ms, str wall name, u16 n_entries, then per entry:
            u16 object index, u8 eye (0 left, 1 right, 2 centre), u32 classification digest
            (one entry per object and eye the wall classified: walls that both classified the
            same object for the same eye must agree). ``digest`` is the CRC-32 of the entries.
            flags bit0: a frustum was kept (an eye was unusable), bit1: the frame was stale
            flags bit2 (``READY_TIMING``, set by the encoder when the READY has any of it): the
            entries are followed by u8 mask (bit0 received_t, bit1 swap_t, bit2 gpu_t given),
            f64 received_t (when the FRAME arrived), u64 swap_frame, f64 swap_t (when the
            wall's swap of frame ``swap_frame`` returned), f64 gpu_t (when the GL finished
            drawing that frame: a GL_TIMESTAMP query mapped onto the wall's clock), all on the
            wall's own monotonic clock (0 where not given); with the header's send time they
            are the wall's half of the master's clock exchange (``cluster.clock``). A READY
            without the flag (an older wall) decodes as before, with these fields None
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
            flags bit1 (``FRAME_EXTENDED``, set by the encoder when the frame has any of it):
            the objects are followed by the extension block
              f64 navigation[16] (row-major 4x4, world -> CAVE; identity without navigation),
              u8 n_viewers, per extra viewer: str name, u8 head_valid, f64 eye_left[3],
                f64 eye_right[3], then per object (n_objects of them): u8 suppressed,
                u8 flags (bit0 switching), u16 reserved (0), f64 omega
              u32 n, then n bytes of application payload: UTF-8 JSON, one object
                (``cave.app``: {"app", "v", "clock", "state", "events"}), at most ``MAX_PAYLOAD``
                bytes; strict JSON (no NaN or Infinity), empty (n = 0) when there is no
                application. ``clock`` (issue 24; a payload without it, from an older master,
                still decodes: the walls then use ``sample_time``, dt 0 and the seed of session
                seed 0) is {"t": the master's frame time, "dt": its delta time (s, >= 0),
                "seed": the frame's random seed, 0 <= seed < 2**63}: every wall's application
                sees the same t, dt and random draws (``cave.app.AppFrame.rng``)

The decoder rejects wrong magic, version, type or length, non-finite numbers, non-unit
quaternions, bad strings and out-of-range enums with :class:`ProtocolError`; it never uses
pickle or eval.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace

import numpy as np

from cave.errors import CaveError
from cave.files.jsonlines import BadLineError, strict_json
from cave.geometry.samples import SampleError, TrackerSample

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
#: READY flag: the wall's timing block (FRAME arrival, last swap, GL completion) follows the entries.
READY_TIMING = 4
#: SWAP flag: the barrier's figures for the walls' statistics overlay follow the header.
SWAP_STATS = 1
HELLO_RECEIVING = 1
#: BYE flag from the master: the run is finished, walls started for it may exit.
SESSION_OVER = 1
#: FRAME flag: the tracking is stale (no head sample for ``tracking.stale_s``); the poses are the
#: last good ones, held.
FRAME_TRACKING_STALE = 1
#: FRAME flag: the extension block (navigation, extra viewers, application payload) follows.
FRAME_EXTENDED = 2
#: The largest application payload a FRAME may carry (bytes); ``app.max_payload_bytes`` is lower.
MAX_PAYLOAD = 1 << 19
MAX_VIEWERS = 8
IDENTITY = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0)
SUPPRESSED = ("none", "left", "right")

_FRAME_FIXED = struct.Struct("<d3d4d3d3d3d4dIBBH")
_OBJECT = struct.Struct("<16dBBHd")
_READY = struct.Struct("<Id")
_ENTRY = struct.Struct("<HBI")
_TIMING = struct.Struct("<BdQdd")
_SWAP_STATS = struct.Struct("<fffB")
EYE_CODES = {"left": 0, "right": 1, "centre": 2}
_SAMPLE = struct.Struct("<d3d4dIB")
_NAV = struct.Struct("<16d")
_VIEWER = struct.Struct("<B3d3d")
_VIEWER_OBJECT = struct.Struct("<BBHd")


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
class ViewerObject:
    """One object's eye-switch state for an extra viewer (the FRAME's own objects are the main viewer's)."""

    suppressed: str = "none"
    switching: bool = False
    omega: float = 0.0


@dataclass(frozen=True)
class ViewerState:
    """An extra viewer's eyes (CAVE frame, m) and its eye-switch state of every object."""

    name: str
    eye_left: tuple[float, float, float]
    eye_right: tuple[float, float, float]
    head_valid: bool = True
    objects: tuple[ViewerObject, ...] = ()

    def eye(self, which: str) -> np.ndarray:
        left, right = np.array(self.eye_left), np.array(self.eye_right)
        return {"left": left, "right": right, "centre": 0.5 * (left + right)}[which]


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
    #: world -> CAVE (row-major 4x4): where the navigation has put the world; the objects' model
    #: matrices above already include it (they map object -> CAVE)
    navigation: tuple[float, ...] = IDENTITY
    viewers: tuple[ViewerState, ...] = ()  # extra viewers (the head-tracked one is the frame's own)
    app: bytes = b""  # the application payload, UTF-8 JSON (cave.app); b"" = none
    #: the payload parsed (the decoder fills it; not compared: ``app`` is the content)
    app_data: object = field(default=None, compare=False, repr=False)

    def eye(self, which: str) -> np.ndarray:
        left, right = np.array(self.eye_left), np.array(self.eye_right)
        return {"left": left, "right": right, "centre": 0.5 * (left + right)}[which]

    @property
    def extended(self) -> bool:
        """Whether the frame needs the extension block on the wire."""
        return bool(self.app) or bool(self.viewers) or self.navigation != IDENTITY

    @property
    def navigation_matrix(self) -> np.ndarray:
        return np.array(self.navigation, dtype=np.float64).reshape(4, 4)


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
    #: the timing block (``READY_TIMING``), on the wall's clock: when the FRAME arrived; when
    #: the swap of frame ``swap_frame`` returned and when the GL finished drawing it
    received_t: float | None = None
    swap_frame: int = 0
    swap_t: float | None = None
    gpu_t: float | None = None

    @property
    def timed(self) -> bool:
        return self.received_t is not None or self.swap_t is not None or self.gpu_t is not None


@dataclass(frozen=True)
class SwapStats:
    """The barrier's figures a SWAP carries for the walls' statistics overlay (ms)."""

    barrier_wait_ms: float
    ready_spread_ms: float
    swap_spread_ms: float = -1.0  # the last frame whose swaps are known; -1 unknown
    last_wall: str = ""  # the wall whose READY came last


@dataclass(frozen=True)
class Swap:
    """Present the frame; with ``stats`` (``SWAP_STATS``) the barrier's figures for the overlay."""

    stats: SwapStats | None = None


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
    if not all(map(math.isfinite, values)):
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
        body = b"" if b.stats is None else _encode_swap_stats(b.stats)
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
        if b.timed:
            body += _encode_timing(b)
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
    flags = message.flags
    if isinstance(b, Frame):
        flags = (flags | FRAME_EXTENDED) if b.extended else (flags & ~FRAME_EXTENDED)
    elif isinstance(b, Ready):
        flags = (flags | READY_TIMING) if b.timed else (flags & ~READY_TIMING)
    elif isinstance(b, Swap):
        flags = (flags | SWAP_STATS) if b.stats is not None else (flags & ~SWAP_STATS)
    return HEADER.pack(MAGIC, VERSION, message.kind, flags, message.frame, message.send_time) + body


def _encode_timing(b: Ready) -> bytes:
    values = (b.received_t, b.swap_t, b.gpu_t)
    mask = sum(1 << k for k, v in enumerate(values) if v is not None)
    r, s, g = (0.0 if v is None else float(v) for v in values)
    _finite((r, s, g), "READY timing")
    if not 0 <= b.swap_frame < 1 << 64:
        raise ProtocolError(f"READY swap_frame {b.swap_frame} out of range")
    return _TIMING.pack(mask, r, b.swap_frame, s, g)


def _encode_swap_stats(s: SwapStats) -> bytes:
    values = (s.barrier_wait_ms, s.ready_spread_ms, s.swap_spread_ms)
    _finite(values, "SWAP stats")
    raw = s.last_wall.encode("utf-8")
    if len(raw) > MAX_NAME or not s.last_wall.isprintable():
        raise ProtocolError(f"SWAP last wall {s.last_wall!r} must be 0..{MAX_NAME} printable UTF-8 bytes")
    return _SWAP_STATS.pack(*values, len(raw)) + raw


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
    if f.extended:
        parts.append(_encode_extension(f))
    return b"".join(parts)


def _encode_extension(f: Frame) -> bytes:
    if len(f.navigation) != 16:
        raise ProtocolError("FRAME navigation must hold 16 values")
    _finite(f.navigation, "FRAME navigation")
    if len(f.viewers) > MAX_VIEWERS:
        raise ProtocolError(f"FRAME: {len(f.viewers)} extra viewers, at most {MAX_VIEWERS}")
    parts = [_NAV.pack(*f.navigation), bytes([len(f.viewers)])]
    for v in f.viewers:
        _finite((*v.eye_left, *v.eye_right), f"FRAME viewer {v.name}")
        if len(v.objects) != len(f.objects):
            raise ProtocolError(f"FRAME viewer {v.name}: {len(v.objects)} object states for {len(f.objects)} objects")
        parts.append(_str(v.name) + _VIEWER.pack(int(v.head_valid), *v.eye_left, *v.eye_right))
        for o in v.objects:
            _finite([o.omega], f"FRAME viewer {v.name}")
            parts.append(_VIEWER_OBJECT.pack(SUPPRESSED.index(o.suppressed), int(o.switching), 0, o.omega))
    if len(f.app) > MAX_PAYLOAD:
        raise ProtocolError(f"FRAME application payload of {len(f.app)} bytes, at most {MAX_PAYLOAD}")
    parts.append(struct.pack("<I", len(f.app)) + bytes(f.app))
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
        body, at = _decode_swap(data, at, bool(flags & SWAP_STATS))
    elif kind == READY:
        if len(data) < at + _READY.size:
            raise ProtocolError(f"READY: body of {len(data) - at} bytes is too short")
        digest, render_ms = _READY.unpack_from(data, at)
        _check(math.isfinite(render_ms), "READY: non-finite render time")
        name, at = _read_str(data, at + _READY.size, what)
        _check(len(data) >= at + 2, "READY: missing entry count")
        (count,) = struct.unpack_from("<H", data, at)
        at += 2
        timed = bool(flags & READY_TIMING)
        _check(len(data) == at + count * _ENTRY.size + (_TIMING.size if timed else 0),
               f"READY: length does not match {count} entries" + (" and the timing block" if timed else ""))  # fmt: skip
        entries = tuple(_ENTRY.iter_unpack(data[at : at + count * _ENTRY.size])) if count else ()
        _check(not entries or max(e for _, e, _ in entries) <= 2, "READY: bad eye code")
        at += count * _ENTRY.size
        body = Ready(name, digest, render_ms, entries)
        if timed:
            mask, r, swap_frame, sw, g = _TIMING.unpack_from(data, at)
            at += _TIMING.size
            _check(mask < 8 and all(map(math.isfinite, (r, sw, g))), "READY: bad timing block")
            body = replace(body, received_t=r if mask & 1 else None, swap_frame=swap_frame,
                           swap_t=sw if mask & 2 else None, gpu_t=g if mask & 4 else None)  # fmt: skip
    elif kind == SAMPLE:
        body, at = _decode_sample(data, at)
    else:
        body, at = _decode_frame(data, at, bool(flags & FRAME_EXTENDED))
    _end(data, at, what)
    return Message(body, frame, send_time, flags, kind)


def _check(ok: bool, text: str) -> None:
    if not ok:
        raise ProtocolError(text)


def _decode_swap(data: bytes, at: int, stats: bool) -> tuple[Swap, int]:
    if not stats:
        return Swap(), at
    _check(len(data) >= at + _SWAP_STATS.size, "SWAP: stats block too short")
    wait, ready, spread, n = _SWAP_STATS.unpack_from(data, at)
    at += _SWAP_STATS.size
    _check(all(map(math.isfinite, (wait, ready, spread))), "SWAP: non-finite stats")
    raw = data[at : at + n]
    _check(n <= MAX_NAME and len(raw) == n, f"SWAP: bad wall name length {n}")
    try:
        last = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ProtocolError("SWAP: wall name is not UTF-8") from None
    _check(last.isprintable(), "SWAP: wall name is not printable")
    return Swap(SwapStats(wait, ready, spread, last)), at + n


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


def _decode_frame(data: bytes, at: int, extended: bool = False) -> tuple[Frame, int]:
    if len(data) < at + _FRAME_FIXED.size:
        raise ProtocolError(f"FRAME: body of {len(data) - at} bytes is too short")
    v = _FRAME_FIXED.unpack_from(data, at)
    at += _FRAME_FIXED.size
    _finite(v[:21], "FRAME")
    buttons, parity, head_valid, count = v[21:25]
    _check(parity in (0, 1) and head_valid in (0, 1), "FRAME: parity and head_valid must be 0 or 1")
    if count > MAX_OBJECTS:  # (the checks of every FRAME format their text only when they fail)
        raise ProtocolError(f"FRAME: {count} objects, at most {MAX_OBJECTS}")
    if extended:
        _check(len(data) >= at + count * _OBJECT.size, f"FRAME: too short for {count} objects")
    elif len(data) != at + count * _OBJECT.size:
        raise ProtocolError(f"FRAME: length does not match {count} objects")
    _unit(v[4:8], "FRAME head")
    _unit(v[17:21], "FRAME wand")
    objects = []
    for i, o in enumerate(_OBJECT.iter_unpack(data[at : at + count * _OBJECT.size])):
        model = o[:16]
        if not (all(map(math.isfinite, model)) and math.isfinite(o[19])):
            raise ProtocolError(f"FRAME object {i}: non-finite value")
        if not (o[16] < 3 and o[17] < 4 and o[18] == 0):
            raise ProtocolError(f"FRAME object {i}: bad eye or flags")
        if model[12:16] != (0.0, 0.0, 0.0, 1.0):
            raise ProtocolError(f"FRAME object {i}: model matrix is not affine")
        objects.append(ObjectState(model, SUPPRESSED[o[16]], bool(o[17] & 1), bool(o[17] & 2), o[19]))
    at += count * _OBJECT.size
    frame = Frame(
        v[0], v[1:4], v[4:8], v[8:11], v[11:14], v[14:17], v[17:21],
        buttons, parity, bool(head_valid), tuple(objects),
    )  # fmt: skip
    if extended:
        return _decode_extension(data, at, frame)
    return frame, at


def _decode_extension(data: bytes, at: int, frame: Frame) -> tuple[Frame, int]:
    _check(len(data) >= at + _NAV.size + 1, "FRAME: extension block too short")
    nav = _NAV.unpack_from(data, at)
    at += _NAV.size
    _finite(nav, "FRAME navigation")
    _check(nav[12:16] == (0.0, 0.0, 0.0, 1.0), "FRAME navigation is not affine")
    n_viewers = data[at]
    at += 1
    _check(n_viewers <= MAX_VIEWERS, f"FRAME: {n_viewers} extra viewers, at most {MAX_VIEWERS}")
    viewers = []
    for _ in range(n_viewers):
        name, at = _read_str(data, at, "FRAME viewer")
        _check(len(data) >= at + _VIEWER.size + len(frame.objects) * _VIEWER_OBJECT.size,
               f"FRAME viewer {name}: too short")  # fmt: skip
        v = _VIEWER.unpack_from(data, at)
        at += _VIEWER.size
        _finite(v[1:], f"FRAME viewer {name}")
        _check(v[0] in (0, 1), f"FRAME viewer {name}: head_valid must be 0 or 1")
        states = []
        for i in range(len(frame.objects)):
            o = _VIEWER_OBJECT.unpack_from(data, at)
            at += _VIEWER_OBJECT.size
            _check(o[0] < 3 and o[1] < 2 and o[2] == 0 and math.isfinite(o[3]),
                   f"FRAME viewer {name} object {i}: bad eye, flags or omega")  # fmt: skip
            states.append(ViewerObject(SUPPRESSED[o[0]], bool(o[1]), o[3]))
        viewers.append(ViewerState(name, v[1:4], v[4:7], bool(v[0]), tuple(states)))
    _check(len(data) >= at + 4, "FRAME: missing application payload length")
    (n,) = struct.unpack_from("<I", data, at)
    at += 4
    _check(n <= MAX_PAYLOAD and len(data) >= at + n, f"FRAME: application payload length {n} does not fit")
    raw = data[at : at + n]
    at += n
    parsed = parse_payload(raw) if raw else None
    return replace(frame, navigation=nav, viewers=tuple(viewers), app=raw, app_data=parsed), at


def parse_payload(raw: bytes) -> dict:
    """The application payload parsed: strict JSON (no NaN/Infinity), one object; else ProtocolError."""
    try:
        value = strict_json(raw, MAX_PAYLOAD)
    except BadLineError as exc:
        raise ProtocolError(f"FRAME application payload is not strict UTF-8 JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ProtocolError(f"FRAME application payload is a JSON {type(value).__name__}, not an object")
    return value
