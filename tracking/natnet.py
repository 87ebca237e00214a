"""OptiTrack NatNet (Motive's stream), 3.x and 4.x: a pure decoder of its messages, and the receiver.

Written from NaturalPoint's NatNet SDK samples (``PacketClient.cpp`` of SDK 3.1 and 4.1, the
Python depacketizer ``NatNetClient.py`` of SDK 4.1, ``NatNetTypes.h``); docs/tracking.md says
which facts came from where. Everything is little-endian. Every message is

    u16 message id, u16 payload bytes, payload

=====  ================  ======================================================================
id     message           payload
=====  ================  ======================================================================
0      NAT_CONNECT       client -> server command port (1510): sSender (char[256] name, u8[4]
                         app version, u8[4] NatNet version) + sConnectionOptions (bool
                         subscribed-data-only, u8[4] requested bitstream version, 0 = "yours")
1      NAT_SERVERINFO    sSender, then (NatNet 3.0+) u64 high-resolution clock frequency
                         (ticks/s), u16 data port, bool multicast, u8[4] multicast group
5      NAT_MODELDEF      i32 dataset count; per dataset i32 type (0 marker set, 1 rigid body,
                         2 skeleton, 3 force plate, 4 device, 5 camera, 6 asset), on 4.1+ an
                         i32 byte size, then the description (this decoder reads rigid bodies:
                         name, i32 id, i32 parent, 3 f32 offset, ...; skips the rest by size)
7      NAT_FRAMEOFDATA   see below
10     NAT_KEEPALIVE     client -> server, empty (unicast clients send it about once a second)
=====  ================  ======================================================================

NAT_FRAMEOFDATA, NatNet 3.0 .. 4.0 (and 4.1+, where every section count is followed by an i32
byte size of the section, the assets section exists, and two precision-timestamp words come
before the frame parameters)::

    i32 frame number
    i32 marker sets [i32 size]    each: name\\0, i32 n, n x 3 f32
    i32 legacy markers [i32 size] each: 3 f32
    i32 rigid bodies [i32 size]   each (38 bytes): i32 id, 3 f32 position (m), 4 f32 quaternion
                                  (qx qy qz qw), f32 mean marker error (m), i16 params
                                  (bit 0: tracking valid)
    i32 skeletons [i32 size]      each: i32 id, i32 n, n rigid bodies as above
    (4.1+) i32 assets, i32 size   each: i32 id, i32 n, n x 38-byte bodies, i32 m, m x (i32 id,
                                  3 f32, f32 size, i16 params, f32 residual)
    i32 labeled markers [i32 size] each (26 bytes): i32 id, 3 f32, f32 size, i16 params, f32 residual
    i32 force plates [i32 size]   each: i32 id, i32 channels, per channel i32 n, n f32
    i32 devices [i32 size]        each: as force plates
    u32 timecode, u32 timecode subframe, f64 timestamp (s since Motive started its clock)
    u64 mid-exposure, u64 camera data received, u64 transmit (high-resolution clock ticks)
    (4.1+) u32 precision timestamp seconds, u32 precision fraction
    i16 frame params (bit 0 recording, bit 1 tracked models changed), i32 end-of-data tag (0)

Units: metres, y up, quaternions (x, y, z, w): Motive's world frame is this project's tracker
frame; ``tracking.tracker_to_cave`` maps it into the CAVE frame as for every source.

Never raises on what the network brings. :func:`decode` returns a :class:`Decoded` with the
problems as one-line strings: a truncated message, a count that the bytes left cannot hold, a
NaN, a quaternion that is not a unit one, a layout that does not fit the NatNet version it is
read as. What is safe is kept: a rigid body with a bad value is dropped alone (bodies have a
fixed size, so their neighbours are still where they were); on 4.1+ a section that does not fit
its byte size is skipped by that size; a frame cut off after its rigid bodies keeps them (and
loses its timestamps). A frame whose layout does not fit its version exactly (every byte of the
payload accounted for, the end-of-data tag allowed to be missing) gives no bodies: read under
the wrong version, its values would be other fields' bytes.

Versions: ``None`` ("auto") decodes a frame under each known :data:`LAYOUTS` and takes the one
that fits exactly (the receiver then keeps it until SERVERINFO says otherwise). NatNet 2.x and
earlier is refused with a problem (its rigid bodies carry marker lists, its suffix a latency).
"""

from __future__ import annotations

import errno
import logging
import math
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from cave.files.problems import Problems
from tracking.links import Backoff, ProblemLog, SilenceWatch
from tracking.records import LinkError, Record

log = logging.getLogger("cave.tracking")

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100
#: messages a client may receive and that carry nothing this project uses
QUIET_MESSAGES = frozenset({NAT_CONNECT, NAT_REQUEST, NAT_RESPONSE, NAT_REQUEST_MODELDEF, NAT_REQUEST_FRAMEOFDATA,
                            NAT_MESSAGESTRING, NAT_DISCONNECT, NAT_KEEPALIVE, NAT_UNRECOGNIZED_REQUEST})  # fmt: skip

DEFAULT_MULTICAST_GROUP = "239.255.42.99"
DEFAULT_COMMAND_PORT = 1510
DEFAULT_DATA_PORT = 1511
MAX_NAME = 256  # MAX_NAMELENGTH of the SDK: a name (with its NUL) is never longer
MAX_POSITION_M = 1.0e4  # 10 km from Motive's origin: nothing a CAVE tracks is further
QUAT_TOLERANCE = 1e-3  # |q| - 1, as cave.geometry.poses.UNIT_TOLERANCE
MAX_STATION = 2**31 - 1
SERVER_INFO_SIZE = 256 + 4 + 4 + 8 + 2 + 1 + 4  # 279: sSender_Server, packed
SENDER_SIZE = 264

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_unpack_i32 = _I32.unpack_from
_BODY = struct.Struct("<i3f4ffh")  # 38 bytes
_ASSET_MARKER = struct.Struct("<i3ffhf")  # 26 bytes
_LABELED = _ASSET_MARKER
_SUFFIX = struct.Struct("<IIdQQQ")  # timecode, sub, timestamp, mid-exposure, received, transmit
_PRECISION = struct.Struct("<II")
_PARAMS = struct.Struct("<h")
_POINT = struct.Struct("<3f")


class Layout(NamedTuple):
    """How a NAT_FRAMEOFDATA is laid out (what changed between the versions in the field)."""

    name: str
    sizes: bool  # every section count is followed by an i32 byte size (4.1+)
    assets: bool  # the assets section between skeletons and labeled markers (4.1+)
    precision: bool  # two u32 precision-timestamp words before the frame params (4.1+)


LAYOUT_3 = Layout("3.0-4.0", False, False, False)
LAYOUT_41 = Layout("4.1+", True, True, True)
#: NaturalPoint's NatNetClient.py reads the precision timestamp from 4.0 on (its PacketClient.cpp
#: from 4.1): a 4.0 server that sends it fits this layout, and auto-detection finds it
LAYOUT_40P = Layout("4.0 with precision timestamp", False, False, True)
LAYOUTS = (LAYOUT_41, LAYOUT_3, LAYOUT_40P)
LAYOUT_BY_NAME = {lay.name: lay for lay in LAYOUTS}

Version = tuple[int, int]


def layout_for(version: Version) -> Layout | None:
    """The frame layout of NatNet ``version`` (major, minor); None for versions before 3.0."""
    if version[0] < 3:
        return None
    return LAYOUT_41 if version >= (4, 1) else LAYOUT_3


def parse_version(text: str) -> Version | None:
    """``"4.1"`` -> (4, 1); ``"auto"`` or ``""`` -> None (ValueError on anything else)."""
    if text in ("", "auto"):
        return None
    major, _, minor = text.partition(".")
    if not (major.isdigit() and minor.isdigit()):
        raise ValueError(f"NatNet version {text!r}: expected auto or MAJOR.MINOR, e.g. 3.1 or 4.1")
    return int(major), int(minor)


# --------------------------------------------------------------------------------- values
class RigidBody(NamedTuple):
    id: int
    pos: tuple[float, float, float]  # m, Motive's frame
    quat: tuple[float, float, float, float]  # x, y, z, w
    error: float  # mean marker error, m
    valid: bool  # params bit 0: tracked in this frame

    @property
    def params(self) -> int:
        return int(self.valid)


class Marker(NamedTuple):
    id: int  # labeled markers: asset id << 16 | member id (or a point cloud id)
    pos: tuple[float, float, float]
    size: float
    params: int  # bit 0 occluded, 1 point cloud solved, 2 model solved, 3 has model, 4 unlabeled, 5 active
    residual: float


@dataclass
class NatNetFrame:
    frame: int
    rigid_bodies: list[RigidBody] = field(default_factory=list)
    marker_sets: list[tuple[str, list[tuple[float, float, float]]]] = field(default_factory=list)
    legacy_markers: list[tuple[float, float, float]] = field(default_factory=list)
    skeletons: list[tuple[int, list[RigidBody]]] = field(default_factory=list)
    assets: list[tuple[int, list[RigidBody], list[Marker]]] = field(default_factory=list)
    labeled_markers: list[Marker] = field(default_factory=list)
    force_plates: list[tuple[int, list[list[float]]]] = field(default_factory=list)
    devices: list[tuple[int, list[list[float]]]] = field(default_factory=list)
    timecode: int | None = None
    timecode_sub: int | None = None
    timestamp: float | None = None  # s on Motive's clock
    mid_exposure: int | None = None  # ticks of Motive's high-resolution clock
    data_received: int | None = None
    transmit: int | None = None
    precision_s: int | None = None  # 4.1+: precision timestamp, whole seconds
    precision_frac: int | None = None
    params: int | None = None  # bit 0 recording, bit 1 tracked models changed
    layout: str = ""

    def latency_s(self, clock_hz: int | None) -> float | None:
        """Motive's own latency, mid-exposure to transmit, in s (None when unknown or absurd)."""
        if not clock_hz or self.mid_exposure is None or self.transmit is None:
            return None
        ticks = self.transmit - self.mid_exposure
        if not 0 <= ticks < clock_hz:  # a second or more, or backwards: not a latency
            return None
        return ticks / clock_hz


@dataclass(frozen=True)
class ServerInfo:
    name: str
    app_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_hz: int | None = None  # None: a NatNet 2.x server (no sSender_Server tail)
    data_port: int | None = None
    multicast: bool | None = None
    group: str | None = None

    @property
    def version(self) -> Version:
        return self.natnet_version[0], self.natnet_version[1]


@dataclass(frozen=True)
class RigidBodyDescription:
    name: str
    id: int
    parent: int
    offset: tuple[float, float, float]


@dataclass
class Decoded:
    """One message: its id, what it held (at most one of frame / server / models), problems."""

    message_id: int | None = None
    frame: NatNetFrame | None = None
    server: ServerInfo | None = None
    models: list[RigidBodyDescription] | None = None
    problems: list[str] = field(default_factory=list)
    dropped: int = 0  # rigid bodies dropped (bad values, or their section did not fit)
    broken: bool = False  # the frame's bytes did not fit its layout somewhere (a problem says where)


# --------------------------------------------------------------------------------- reading
class _LayoutError(Exception):
    """Internal: the bytes do not hold what the layout says (never leaves this module)."""


class _Reader:
    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: bytes, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, s: struct.Struct, what: str) -> tuple:
        p = self.pos
        if p + s.size > self.end:
            raise _LayoutError(f"cut off in {what} (needs {s.size} bytes at byte {p}, {self.end - p} left)")
        self.pos = p + s.size
        return s.unpack_from(self.buf, p)

    def i32(self, what: str) -> int:
        p = self.pos
        if p + 4 > self.end:
            raise _LayoutError(f"cut off in {what} (needs 4 bytes at byte {p}, {self.end - p} left)")
        self.pos = p + 4
        return _unpack_i32(self.buf, p)[0]

    def count(self, what: str, each: int) -> int:
        """A count of items of at least ``each`` bytes that must fit in the bytes left."""
        n = self.i32(f"the {what} count")
        left = self.end - self.pos
        if n < 0 or n * each > left:
            raise _LayoutError(f"{what} count {n} does not fit the {left} bytes left")
        return n

    def name(self, what: str) -> str:
        p = self.pos
        nul = self.buf.find(b"\0", p, min(self.end, p + MAX_NAME))
        if nul < 0:
            raise _LayoutError(f"{what}: no NUL-terminated name of at most {MAX_NAME} bytes at byte {p}")
        self.pos = nul + 1
        return self.buf[p:nul].decode("utf-8", errors="replace")

    def section(self, layout: Layout, what: str, each: int) -> tuple[int, int | None]:
        """(count, end of the section by its byte size on 4.1+, else None)."""
        n = self.count(what, each)
        if not layout.sizes:
            return n, None
        size = self.i32(f"the {what} byte size")
        left = self.end - self.pos
        if size < 0 or size > left:
            raise _LayoutError(f"{what} byte size {size} does not fit the {left} bytes left")
        if n * each > size:
            raise _LayoutError(f"{what} count {n} does not fit its byte size {size}")
        return n, self.pos + size


def _pose(values: tuple, where: str, problems: list[str]) -> RigidBody | None:
    """A rigid body from ``_BODY`` values, or None (and a problem) when a value is unusable.

    Values are kept exactly as sent (float32 widened to float64, never renormalised)."""
    ident, x, y, z, qx, qy, qz, qw, err, params = values
    valid = bool(params & 1)
    if not valid:  # an untracked body's pose is not used: its values need not make sense
        return RigidBody(ident, (x, y, z), (qx, qy, qz, qw), err, False)
    if not (abs(x) <= MAX_POSITION_M and abs(y) <= MAX_POSITION_M and abs(z) <= MAX_POSITION_M):
        problems.append(f"{where}: rigid body {ident}: position ({x:g}, {y:g}, {z:g}) is not finite or "
                        f"beyond {MAX_POSITION_M:g} m; body dropped")  # fmt: skip
        return None
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not abs(n - 1.0) <= QUAT_TOLERANCE:
        problems.append(f"{where}: rigid body {ident}: |q| = {n:g}, not a unit quaternion; body dropped")
        return None
    if not 0 <= ident <= MAX_STATION:
        problems.append(f"{where}: rigid body id {ident} is negative; body dropped")
        return None
    return RigidBody(ident, (x, y, z), (qx, qy, qz, qw), err, True)


def _bodies(r: _Reader, n: int, where: str, out: Decoded) -> list[RigidBody]:
    raw = r.buf[r.pos : r.pos + n * _BODY.size]
    r.pos += n * _BODY.size
    bodies = []
    for values in _BODY.iter_unpack(raw):
        b = _pose(values, where, out.problems)
        if b is None:
            out.dropped += 1
        else:
            bodies.append(b)
    return bodies


def _channels(r: _Reader, what: str) -> list[list[float]]:
    channels = []
    for _ in range(r.count(f"{what} channel", 4)):
        k = r.count(f"{what} channel frame", 4)
        channels.append(list(struct.unpack_from(f"<{k}f", r.buf, r.pos)))
        r.pos += 4 * k
    return channels


def _frame(buf: bytes, start: int, end: int, layout: Layout, out: Decoded) -> NatNetFrame | None:
    """Decode the frame payload ``buf[start:end]`` under ``layout``; problems into ``out``."""
    r = _Reader(buf, start, end)
    where = f"NatNet frame ({layout.name})"
    try:
        frame = NatNetFrame(r.i32("the frame number"), layout=layout.name)
    except _LayoutError as exc:
        out.problems.append(f"{where}: {exc}; frame dropped")
        out.broken = True
        return None
    where = f"NatNet frame {frame.frame} ({layout.name})"
    stage = "marker sets"
    try:
        # ---- before the rigid bodies: nothing can be kept if these do not fit (3.x)
        n, sec_end = r.section(layout, "marker set", 5)
        for _ in range(n):
            name = r.name("marker set name")
            k = r.count("marker", 12)
            frame.marker_sets.append((name, [p for p in _POINT.iter_unpack(r.buf[r.pos : r.pos + 12 * k])]))
            r.pos += 12 * k
        _check_size(r, sec_end, "marker set")
        stage = "legacy markers"
        n, sec_end = r.section(layout, "legacy marker", 12)
        frame.legacy_markers = list(_POINT.iter_unpack(r.buf[r.pos : r.pos + 12 * n]))
        r.pos += 12 * n
        _check_size(r, sec_end, "legacy marker")
        stage = "rigid bodies"
        n, sec_end = r.section(layout, "rigid body", _BODY.size)
        if sec_end is not None and sec_end != r.pos + n * _BODY.size:
            raise _LayoutError(f"{n} rigid bodies do not fill their byte size {sec_end - r.pos}")
        frame.rigid_bodies = _bodies(r, n, where, out)
        n_bodies = n
    except _LayoutError as exc:
        out.problems.append(f"{where}: {stage}: {exc}; frame dropped")
        out.broken = True
        return None
    # ---- after the rigid bodies: a problem here keeps the bodies (their bytes were whole)
    stage = "skeletons"
    try:
        n, sec_end = r.section(layout, "skeleton", 8)
        for _ in range(n):
            ident = r.i32("a skeleton id")
            k = r.count("skeleton bone", _BODY.size)
            frame.skeletons.append((ident, _bodies(r, k, f"{where} skeleton {ident}", Decoded())))
        _check_size(r, sec_end, "skeleton")
        if layout.assets:
            stage = "assets"
            n, sec_end = r.section(layout, "asset", 12)
            for _ in range(n):
                ident = r.i32("an asset id")
                k = r.count("asset rigid body", _BODY.size)
                bones = _bodies(r, k, f"{where} asset {ident}", Decoded())
                m = r.count("asset marker", _ASSET_MARKER.size)
                markers = [Marker(a, (x, y, z), s, p, e) for a, x, y, z, s, p, e in
                           _ASSET_MARKER.iter_unpack(r.buf[r.pos : r.pos + m * _ASSET_MARKER.size])]  # fmt: skip
                r.pos += m * _ASSET_MARKER.size
                frame.assets.append((ident, bones, markers))
            _check_size(r, sec_end, "asset")
        stage = "labeled markers"
        n, sec_end = r.section(layout, "labeled marker", _LABELED.size)
        frame.labeled_markers = [Marker(a, (x, y, z), s, p, e) for a, x, y, z, s, p, e in
                                 _LABELED.iter_unpack(r.buf[r.pos : r.pos + n * _LABELED.size])]  # fmt: skip
        r.pos += n * _LABELED.size
        _check_size(r, sec_end, "labeled marker")
        for what, into in (("force plate", frame.force_plates), ("device", frame.devices)):
            stage = what + "s"
            n, sec_end = r.section(layout, what, 8)
            for _ in range(n):
                into.append((r.i32(f"a {what} id"), _channels(r, what)))
            _check_size(r, sec_end, what)
        stage = "the frame suffix"
        (frame.timecode, frame.timecode_sub, timestamp, frame.mid_exposure, frame.data_received,
         frame.transmit) = r.take(_SUFFIX, "the timestamps")  # fmt: skip
        if layout.precision:
            frame.precision_s, frame.precision_frac = r.take(_PRECISION, "the precision timestamp")
        frame.params = r.take(_PARAMS, "the frame params")[0]
        left = r.end - r.pos
        if left not in (0, 4):  # the end-of-data tag (4 bytes) may be there or not
            raise _LayoutError(
                f"{left} bytes after the frame params (expected the 4-byte end tag or nothing)"
            )
        if math.isfinite(timestamp):
            frame.timestamp = timestamp
        else:
            out.problems.append(f"{where}: timestamp {timestamp} is not finite; ignored")
    except _LayoutError as exc:
        _lose_suffix(frame)
        out.broken = True
        kept = len(frame.rigid_bodies)
        out.problems.append(f"{where}: {stage}: {exc}; " +
                            (f"its {kept} rigid bodies kept, timestamps lost" if n_bodies else "timestamps lost"))  # fmt: skip
    return frame


def _check_size(r: _Reader, sec_end: int | None, what: str) -> None:
    if sec_end is not None and r.pos != sec_end:
        raise _LayoutError(f"the {what} section's items end at byte {r.pos}, its byte size says {sec_end}")


def _lose_suffix(frame: NatNetFrame) -> None:
    frame.timecode = frame.timecode_sub = frame.mid_exposure = frame.data_received = frame.transmit = None
    frame.timestamp = frame.precision_s = frame.precision_frac = frame.params = None


def _fit(buf: bytes, start: int, end: int) -> tuple[NatNetFrame | None, Decoded]:
    """The frame under the first of :data:`LAYOUTS` it fits exactly (every byte where it belongs)."""
    for layout in LAYOUTS:
        probe = Decoded(NAT_FRAMEOFDATA)
        frame = _frame(buf, start, end, layout, probe)
        if frame is not None and not probe.broken:
            return frame, probe
    return None, Decoded(NAT_FRAMEOFDATA)


def decode_server_info(payload: bytes) -> ServerInfo:
    """NAT_SERVERINFO's payload: 264 bytes (sSender, NatNet 2.x) or 279 (sSender_Server).

    :class:`_LayoutError` when it cannot be one: another size, a name that is not a NUL-terminated
    UTF-8 string, a NatNet major version outside 1..9, a clock outside 1 kHz .. 100 GHz."""
    if len(payload) not in (SENDER_SIZE, SERVER_INFO_SIZE):
        raise _LayoutError(f"{len(payload)} bytes, expected {SENDER_SIZE} or {SERVER_INFO_SIZE}")
    raw, nul, _ = payload[:MAX_NAME].partition(b"\0")
    try:
        name = raw.decode("utf-8")
    except UnicodeDecodeError:
        name = ""
    if not nul or not name.isprintable():
        raise _LayoutError("the application name is not a NUL-terminated printable string")
    app = (payload[256], payload[257], payload[258], payload[259])
    nn = (payload[260], payload[261], payload[262], payload[263])
    if not 1 <= nn[0] <= 9:
        raise _LayoutError(f"NatNet version {nn[0]}.{nn[1]} is not one Motive streams")
    if len(payload) == SENDER_SIZE:
        return ServerInfo(name, app, nn)
    hz, port, multicast = struct.unpack_from("<QH?", payload, SENDER_SIZE)
    if not 1_000 <= hz <= 100_000_000_000:
        raise _LayoutError(f"a high-resolution clock of {hz} Hz")
    group = ".".join(str(b) for b in payload[275:279])
    return ServerInfo(name, app, nn, hz, port, multicast, group)


_DESC_TYPES = {
    0: "marker set",
    1: "rigid body",
    2: "skeleton",
    3: "force plate",
    4: "device",
    5: "camera",
    6: "asset",
}


def decode_model_def(payload: bytes, version: Version | None) -> Decoded:
    """The rigid body descriptions of a NAT_MODELDEF payload (never raises)."""
    out = Decoded(NAT_MODELDEF)
    _models(payload, 0, len(payload), version, out)
    return out


def _rigid_body_description(r: _Reader, version: Version) -> RigidBodyDescription:
    name = r.name("rigid body name")
    ident, parent, ox, oy, oz = r.take(_RB_DESC, "a rigid body description")
    if version >= (3, 0):  # the markers: offsets, active labels, (4.0+) names
        n = r.count("rigid body marker", 16)
        r.pos += 16 * n
        if version >= (4, 0):
            for _ in range(n):
                r.name("marker name")
    return RigidBodyDescription(name, ident, parent, (ox, oy, oz))


def _models(buf: bytes, start: int, end: int, version: Version | None, out: Decoded) -> None:
    """Rigid body descriptions (top level and skeleton bones); before 4.1 the datasets carry no
    size, so the reading stops quietly at the first kind it does not read (force plate, device,
    camera, asset)."""
    r = _Reader(buf, start, end)
    v = version if version is not None else (4, 0)
    sized = v >= (4, 1)
    out.models = []
    try:
        n = r.count("dataset", 8 if sized else 4)
        for k in range(n):
            kind = r.i32("a dataset type")
            next_at = None
            if sized:
                size = r.i32("a dataset byte size")
                if not 0 <= size <= r.end - r.pos:
                    raise _LayoutError(
                        f"dataset {k} byte size {size} does not fit the {r.end - r.pos} bytes left"
                    )
                next_at = r.pos + size
            if kind == 0:  # marker set: name, marker names
                r.name("marker set name")
                for _ in range(r.count("marker set marker", 1)):
                    r.name("marker name")
            elif kind == 1:
                out.models.append(_rigid_body_description(r, v))
            elif kind == 2:  # skeleton: name, id, its bones
                r.name("skeleton name")
                r.i32("a skeleton id")
                for _ in range(r.count("skeleton bone", 21)):
                    out.models.append(_rigid_body_description(r, v))
            elif next_at is None:
                return
            if next_at is not None:
                if r.pos > next_at:
                    raise _LayoutError(f"dataset {k} ({_DESC_TYPES.get(kind, kind)}) overruns its byte size")
                r.pos = next_at
    except _LayoutError as exc:
        out.problems.append(f"NatNet model definitions: {exc}; the rest ignored")


_RB_DESC = struct.Struct("<ii3f")


def decode(datagram: bytes, version: Version | None = None, layout: Layout | None = None) -> Decoded:
    """Decode one NatNet message (see the module docstring); never raises.

    ``version``: the stream's NatNet (major, minor), or None to find a frame's layout by fit;
    ``layout``: a frame layout to use whatever the version says (the receiver's, once found)."""
    buf = bytes(datagram)
    out = Decoded()
    if len(buf) < 4:
        out.problems.append(f"NatNet message of {len(buf)} bytes: shorter than its 4-byte header")
        return out
    out.message_id, size = _HEADER.unpack_from(buf, 0)
    if out.message_id not in QUIET_MESSAGES and out.message_id not in (
        NAT_FRAMEOFDATA,
        NAT_SERVERINFO,
        NAT_MODELDEF,
    ):
        out.problems.append(
            f"NatNet message id {out.message_id} ({len(buf)} bytes) is not one NatNet defines; ignored"
        )
        return out
    end = 4 + size
    if end > len(buf):
        out.problems.append(f"NatNet message {out.message_id}: header says {size} bytes, {len(buf) - 4} came "
                            "(cut off)")  # fmt: skip
        end = len(buf)
    elif end < len(buf):
        out.problems.append(
            f"NatNet message {out.message_id}: {len(buf) - end} bytes after its {size}; ignored"
        )
    mid = out.message_id
    if mid == NAT_FRAMEOFDATA:
        if layout is None and version is not None:
            layout = layout_for(version)
            if layout is None:
                out.problems.append(f"NatNet {version[0]}.{version[1]}: versions before 3.0 are not supported; "
                                    "frame dropped")  # fmt: skip
                return out
        if layout is not None:
            out.frame = _frame(buf, 4, end, layout, out)
            return out
        out.frame, probe = _fit(buf, 4, end)
        out.problems += probe.problems
        if out.frame is None:
            out.broken = True
            out.problems.append(f"NatNet frame of {size} bytes fits none of the NatNet 3.x / 4.x layouts "
                                f"({', '.join(lay.name for lay in LAYOUTS)}); frame dropped")  # fmt: skip
        out.dropped += probe.dropped
    elif mid == NAT_SERVERINFO:
        try:
            out.server = decode_server_info(buf[4:end])
        except _LayoutError as exc:
            out.problems.append(f"NatNet server info: {exc}; ignored")
    elif mid == NAT_MODELDEF:
        _models(buf, 4, end, version, out)
    return out


def connect_request(version: Version = (0, 0)) -> bytes:
    """NAT_CONNECT as SDK 4.1's clients send it: "Ping" in the name, the requested bitstream
    version (0.0 = whatever the server streams now: this client never asks it to change)."""
    payload = bytearray(SENDER_SIZE + 5 + 4)
    payload[0:4] = b"Ping"
    payload[SENDER_SIZE + 1 : SENDER_SIZE + 3] = bytes(version)
    return _HEADER.pack(NAT_CONNECT, len(payload)) + bytes(payload)


KEEPALIVE = _HEADER.pack(NAT_KEEPALIVE, 0)


# --------------------------------------------------------------------------------- the receiver
MAX_PROBLEMS = 64
MAX_DATAGRAMS_PER_READ = 1024
REORDER_WINDOW = 64  # frames: a frame number this far back is a late datagram, further back a restart
RESTART_BEHIND = 3  # this many older frame numbers in a row are a restart, not reordering
RESTART_SILENCE_S = 0.5  # after this long without frames any frame number is taken as it comes
_FATAL_ERRNOS = {errno.EBADF, errno.ENOTSOCK, errno.EINVAL}


class NatNetReceiver:
    """Receives Motive's stream, multicast (the data port joined on ``group``) or unicast (one
    socket that sends NAT_CONNECT and keep-alives to ``server``'s command port and receives
    everything). Never raises from :meth:`read`.

    ``read(timeout) -> [(t, Record)]``: one Record per tracked rigid body of each new frame,
    station = the body's streaming id; ``t`` is the mid-exposure time on the host clock (arrival
    minus Motive's own mid-exposure-to-transmit latency, when the server said its clock rate and
    ``stamp`` is "exposure") or the arrival. A body whose tracking-valid flag is off comes with its
    last good pose and ``pose_valid=False`` (not at all before it had one). Frames are taken in
    frame-number order: duplicates and late (reordered) datagrams are dropped and counted; frame
    numbers that go back further, or for several frames, or after a silence, are Motive restarting
    (``restarts``), and the receiver follows them. Unicast: while no frames come (Motive not there
    yet, restarted, or forgot this client) NAT_CONNECT is sent again with back-off.

    ``status``: "waiting" before the first frame, "running", "lost" after ``silent_warn_s``
    without frames or a socket error. ``problems`` keeps the first one-line problems and counts
    all; ``server`` is the newest SERVERINFO, ``frame`` the newest frame, ``latency_s`` its latency.
    """

    def __init__(
        self,
        server: str = "127.0.0.1",
        mode: str = "multicast",
        group: str = DEFAULT_MULTICAST_GROUP,
        command_port: int = DEFAULT_COMMAND_PORT,
        data_port: int = DEFAULT_DATA_PORT,
        interface: str = "0.0.0.0",
        version: Version | None = None,
        stamp: str = "exposure",
        clock: Callable[[], float] = time.monotonic,
        silent_warn_s: float = 3.0,
        reconnect_max_s: float = 10.0,
        keepalive_s: float = 1.0,
        logger: logging.Logger | None = None,
    ):
        if mode not in ("multicast", "unicast"):
            raise ValueError(f"NatNet mode must be multicast or unicast, got {mode!r}")
        self.server_address, self.mode, self.group = server, mode, group
        self.command_port, self.data_port, self.interface = command_port, data_port, interface
        self.configured_version, self.stamp, self.clock = version, stamp, clock
        self.keepalive_s = keepalive_s
        self.log = logger if logger is not None else log
        where = f"{server}:{command_port}" if mode == "unicast" else f"{group}:{data_port}"
        self.name = f"NatNet {mode} {where}"
        self.command = self._open_command()
        self.data = self._open_data() if mode == "multicast" else None
        self.watch = SilenceWatch(silent_warn_s, self.name, self.log, clock)
        self.backoff = Backoff(0.25, reconnect_max_s, clock)
        self.problems = Problems(keep=MAX_PROBLEMS)
        self.server: ServerInfo | None = None
        self.bodies: dict[int, str] = {}  # rigid body id -> name, from the model definitions
        self.frame: NatNetFrame | None = None
        self.latency_s: float | None = None
        self.version: Version | None = version
        self._layout: Layout | None = None if version is None else layout_for(version)
        self.datagrams = self.frames = self.bad_datagrams = 0
        self.duplicates = self.late = self.missed = self.restarts = 0
        self.dropped = 0  # rigid bodies dropped for bad values
        self.unheld = 0  # untracked bodies without a good pose yet (not delivered)
        self.socket_errors = 0
        self.connects = 0
        self.last_error = ""
        self._held: dict[int, tuple[tuple[float, float, float], tuple[float, float, float, float]]] = {}
        self._last_frame: int | None = None
        self._last_arrival = -math.inf
        self._behind = 0
        self._heard = False
        self._link_ok = True
        self._closed = False
        self._next_keepalive = 0.0
        self._problem_log = ProblemLog(self.log, self.name, lambda: self.clock())  # the clock a test may swap
        self._connect()

    # ------------------------------------------------------------------ sockets
    def _open_command(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.interface, 0))
            sock.setblocking(False)
        except (OSError, OverflowError) as exc:
            sock.close()
            raise LinkError(f"NatNet: cannot open a command socket on {self.interface}: "
                            f"{getattr(exc, 'strerror', None) or exc}") from None  # fmt: skip
        return sock

    def _open_data(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(("", self.data_port))
            iface = "0.0.0.0" if self.interface in ("", "0.0.0.0") else self.interface
            mreq = socket.inet_aton(self.group) + socket.inet_aton(iface)
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, mreq)
            sock.setblocking(False)
        except (OSError, OverflowError) as exc:
            sock.close()
            raise LinkError(f"NatNet: cannot join multicast {self.group} on port {self.data_port} "
                            f"(interface {self.interface}): {getattr(exc, 'strerror', None) or exc}") from None  # fmt: skip
        return sock

    def _send(self, data: bytes) -> None:
        if not self.server_address:
            return
        try:
            self.command.sendto(data, (self.server_address, self.command_port))
        except (OSError, OverflowError) as exc:  # nobody there yet, no route: tried again later
            self.last_error = (
                f"{self.name}: cannot send to the server: {getattr(exc, 'strerror', None) or exc}"
            )

    def _connect(self) -> None:
        """NAT_CONNECT: the server answers SERVERINFO (its version, its clock); unicast: and streams."""
        if self.server_address:
            self.connects += 1
            self._send(connect_request())

    # ------------------------------------------------------------------ state
    @property
    def status(self) -> str:
        if not self._link_ok:
            return "lost"
        if not self._heard:
            return "waiting"
        return "lost" if self.watch.silent else "running"

    def _note(self, problem: str) -> None:
        """Keep a problem (bounded) and log it, the first few in full, then a summary a minute."""
        self.problems.add(problem)
        self.last_error = problem
        self._problem_log.note(problem)

    # ------------------------------------------------------------------ decoding
    def feed(self, datagram: bytes, arrival: float) -> list[tuple[float, Record]]:
        """Handle one datagram that arrived at ``arrival`` (host clock); never raises."""
        self.datagrams += 1
        out = decode(datagram, self.configured_version or self.version, self._layout)
        if out.message_id == NAT_FRAMEOFDATA and self.configured_version is None:
            if out.broken and self._layout is not None:  # another layout now (a restarted Motive)?
                again = decode(datagram)
                if again.frame is not None and not again.broken:
                    self.log.warning("%s: frames no longer fit layout %s; they fit %s", self.name,
                                     self._layout.name, again.frame.layout)  # fmt: skip
                    self._layout, out = None, again
            if self._layout is None and out.frame is not None and not out.broken:
                self._layout = LAYOUT_BY_NAME.get(out.frame.layout)
        if out.problems:
            self.bad_datagrams += 1
            self.dropped += out.dropped
            for p in out.problems[:3]:
                self._note(f"{self.name}: {p}")
            if len(out.problems) > 3:
                self._note(f"{self.name}: {len(out.problems) - 3} more problems in the same message")
        if out.server is not None:
            self._server_info(out.server)
        if out.models and {d.id: d.name for d in out.models} != self.bodies:
            self.bodies = {d.id: d.name for d in out.models}
            self.log.info("%s: rigid bodies defined: %s", self.name,
                          ", ".join(f"{i} {n!r}" for i, n in sorted(self.bodies.items())))  # fmt: skip
        if out.frame is None:
            return []
        return self._take(out.frame, arrival)

    @property
    def layout(self) -> str:
        """The frame layout in use ("" before it is known)."""
        return self._layout.name if self._layout is not None else ""

    def _server_info(self, info: ServerInfo) -> None:
        new = info != self.server
        self.server = info
        if self.configured_version is None and info.version[0] >= 3 and info.version != self.version:
            self.version = info.version
            self._layout = layout_for(info.version)
        if new:
            self._send(_HEADER.pack(NAT_REQUEST_MODELDEF, 0))  # the rigid bodies' names, for the log
            a, v = info.app_version, info.natnet_version
            self.log.info("%s: server %r %d.%d.%d.%d, NatNet %d.%d.%d.%d, clock %s Hz", self.name, info.name,
                          *a, *v, info.clock_hz)  # fmt: skip
            if info.version[0] and info.version[0] < 3:
                self._note(
                    f"{self.name}: the server streams NatNet {v[0]}.{v[1]}; only 3.x and 4.x are decoded"
                )
            elif self.configured_version is not None and info.version != self.configured_version:
                self._note(f"{self.name}: the server streams NatNet {v[0]}.{v[1]}, tracking.natnet.version says "
                           f"{self.configured_version[0]}.{self.configured_version[1]}")  # fmt: skip

    def _in_order(self, f: int, arrival: float) -> bool:
        last = self._last_frame
        if last is None or f > last:
            if last is not None and f - last - 1 < 100_000:
                self.missed += f - last - 1
            self._behind = 0
            return True
        if f == last:  # a duplicate (or a paused Motive in Edit mode sending one frame over and over)
            self.duplicates += 1
            return False
        self._behind += 1
        if last - f <= REORDER_WINDOW and self._behind < RESTART_BEHIND and \
                arrival - self._last_arrival < RESTART_SILENCE_S:  # fmt: skip
            self.late += 1
            return False
        self.restarts += 1
        self._behind = 0
        self.log.warning("%s: frame numbers went back from %d to %d: Motive restarted; following the new numbers",
                         self.name, last, f)  # fmt: skip
        if self.configured_version is None:
            self._connect()  # a restarted Motive may stream another version: ask again
        return True

    def _take(self, frame: NatNetFrame, arrival: float) -> list[tuple[float, Record]]:
        if not self._in_order(frame.frame, arrival):
            return []
        self._last_frame, self._last_arrival = frame.frame, arrival
        self.frames += 1
        self.frame = frame
        if not self._heard:
            self._heard = True
            self.log.info("%s: first frame (%d, layout %s), rigid body ids %s", self.name, frame.frame,
                          frame.layout, [b.id for b in frame.rigid_bodies])  # fmt: skip
        self.watch.heard(arrival)
        self.backoff.succeeded()
        hz = self.server.clock_hz if self.server is not None else None
        self.latency_s = frame.latency_s(hz)
        t = arrival - self.latency_s if self.latency_s is not None and self.stamp == "exposure" else arrival
        device_t = frame.mid_exposure / hz if hz and frame.mid_exposure is not None else frame.timestamp
        out = []
        for b in frame.rigid_bodies:
            if b.valid:
                self._held[b.id] = (b.pos, b.quat)
                out.append((t, Record(b.id, b.pos, b.quat, device_time=device_t)))
                continue
            held = self._held.get(b.id)
            if held is None:
                self.unheld += 1
                continue
            out.append((t, Record(b.id, held[0], held[1], device_time=device_t, pose_valid=False)))
        return out

    # ------------------------------------------------------------------ I/O
    def _socket_failed(self, exc: OSError) -> None:
        self.socket_errors += 1
        if getattr(exc, "errno", None) in _FATAL_ERRNOS:
            self._link_ok = False
        self._note(f"{self.name}: receive failed: {getattr(exc, 'strerror', None) or exc}")

    def _housekeeping(self, now: float) -> None:
        if self.mode == "unicast" and now >= self._next_keepalive and self._heard:
            self._send(KEEPALIVE)
            self._next_keepalive = now + self.keepalive_s
        silent = not self._heard or now - self.watch.last >= min(0.5, self.watch.limit_s)
        if silent and self.backoff.due() and (self.mode == "unicast" or self.server is None):
            self._connect()  # unicast: Motive streams only to clients that connected since it started
            self.backoff.failed()

    def read(self, timeout: float) -> list[tuple[float, Record]]:
        """Records of the frames that arrive within ``timeout`` s (0: only those queued)."""
        out: list[tuple[float, Record]] = []
        timeout = timeout if timeout > 0 else 0.0
        if self._closed:
            return out
        self._housekeeping(self.clock())
        socks = [s for s in (self.command, self.data) if s is not None]
        try:
            import select

            p = select.poll()
            for s in socks:
                p.register(s, select.POLLIN)
            ready = [fd for fd, _ in p.poll(int(timeout * 1000))]
        except (OSError, ValueError) as exc:
            self._socket_failed(exc if isinstance(exc, OSError) else OSError(str(exc)))
            ready = []
        for s in socks:
            if s.fileno() not in ready:
                continue
            for _ in range(MAX_DATAGRAMS_PER_READ):
                try:
                    data = s.recv(65536)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:
                    if exc.errno == errno.ECONNREFUSED:  # unicast: an ICMP "port unreachable" for a connect
                        continue
                    self._socket_failed(exc)
                    break
                self._link_ok = True
                out += self.feed(data, self.clock())
        self.watch.check(self.clock())
        return out

    def close(self) -> None:
        self._closed = True
        for s in (self.command, self.data):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
