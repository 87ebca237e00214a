"""A VRPN client over TCP: the pure message codec, the device decoder and a link that never dies.

Handshake: both sides send a 24-byte cookie ``b"vrpn: ver. 07.38  0"`` (magic, two spaces, log
mode digit) padded with NULs; a peer is accepted if its cookie matches up to the last ``.``
(same major version). Connecting straight to the server's TCP port makes the connection
TCP-only, so every message, tracker reports included, arrives on it (VRPN's own ``tcp:``
connections do exactly this; its default UDP-request call-back is not needed by a client).

Message framing (all big-endian)::

    u32 length = 24 + payload length (padding not counted)
    i32 seconds, i32 microseconds (sender's clock)
    i32 sender id, i32 type id (-1 sender description, -2 type description, other < 0: system)
    u32 sequence number
    payload, zero-padded to a multiple of 8

A description's payload is a u32 name length (NUL included) and the name; the id it describes
travels in the sender field. Ids are per connection (a reconnection maps them afresh), so
senders and types are matched by name. Payloads decoded here (from VRPN's vrpn_Tracker.C,
vrpn_Button.C, vrpn_Analog.C):

    ``vrpn_Tracker Pos_Quat``  i32 sensor, i32 pad, f64 pos[3] (m), f64 quat[4] (x, y, z, w); 64 B
    ``vrpn_Button Change``     i32 button, i32 state (0 released, else pressed); exactly 8 B
    ``vrpn_Button States``     i32 n (0..256), then n x i32 state; 4 + 4n B
    ``vrpn_Analog Channel``    f64 n (a whole number 0..128), then n x f64 channel; 8 + 8n B

Everything else is ignored. A malformed payload of a known type is dropped and counted (the
stream stays in step); a broken frame (impossible length, bad description, wrong cookie) raises
:class:`VrpnError`, because a TCP stream cannot resynchronise: the link reconnects.

Devices and stations: ``tracking.sensors`` maps a role to a station, station = VRPN sensor + 1.
The head's and the wand's sensors are read from their own devices (``tracking.vrpn.head`` /
``.wand``, default the address's device); other roles, and sensors no role claims, come from the
address's device. The wand's buttons (``tracking.vrpn.buttons``, a vrpn_Button device: bit i of
the mask = button i, buttons 0..31) and axes (``tracking.vrpn.axes``, a vrpn_Analog device: the
first 16 channels, as floats) join every wand sample; a change of either while the wand pose is
unchanged yields a wand sample with the held pose, so a release is never lost.

Addresses, as VRPN's ``vrpn_copy_service_name`` / ``vrpn_copy_machine_name`` /
``vrpn_get_port_number`` read them: ``[DEVICE@][PREFIX]HOST[:PORT]`` with PREFIX one of
``tcp://``, ``tcp:``, ``x-vrpn://``, ``x-vrpn:`` or none, PORT default 3883. Without ``DEVICE@``
the device must be named in the config (``head``). VRPN's other locations (``x-vrsh:`` starts a
server by rsh, ``file:`` replays a VRPN log, ``mpi:``) and anything else are rejected at
construction with a one-line :class:`VrpnAddressError` naming the address. HOST is resolved
(IPv4 only, as VRPN's gethostbyname) on every attempt; name look-ups block, so where a read must
never wait on DNS give an IP address.

The link (:class:`VrpnReceiver`): ``read(timeout)`` never blocks longer than ``timeout`` (the
connect is non-blocking) and never raises. ``status`` is ``"waiting"`` (never connected yet),
``"running"`` or ``"lost"`` (closed, reset, broken, or connected but silent for
``silent_warn_s``: a frozen server). It reconnects with back-off (0.25 s doubling to
``reconnect_max_s``, :class:`tracking.links.Backoff`) for ever, notes the loss and the return
(one line each), and says once a minute that it is still trying; silence is warned about once per
episode and once when data resumes (:class:`tracking.links.SilenceWatch`). TCP keep-alive
(idle ``silent_warn_s``) detects a vanished host. Arrival stamps come from the injected clock
(``time.monotonic``), in seconds.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import socket
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

from cave.config import Vrpn
from cave.errors import CaveError
from cave.files.problems import Problems
from cave.wire.protocol import MAX_AXES
from tracking.links import Backoff, SilenceWatch, wait_for
from tracking.records import LinkError, Record, unit_quat

log = logging.getLogger("cave.tracking")

COOKIE_MAGIC = b"vrpn: ver. 07.38"
COOKIE_SIZE = 24
DEFAULT_PORT = 3883  # vrpn_DEFAULT_LISTEN_PORT_NO
HEADER = struct.Struct(">IiiiiI")
POS_QUAT = struct.Struct(">ii3d4d")
BUTTON_CHANGE = struct.Struct(">ii")
SENDER_DESCRIPTION, TYPE_DESCRIPTION, UDP_DESCRIPTION, LOG_DESCRIPTION = -1, -2, -3, -4
POS_QUAT_TYPE = "vrpn_Tracker Pos_Quat"
BUTTON_CHANGE_TYPE = "vrpn_Button Change"
BUTTON_STATES_TYPE = "vrpn_Button States"
ANALOG_TYPE = "vrpn_Analog Channel"
MAX_MESSAGE = 1 << 20
MAX_IDS = 2000  # vrpn_CONNECTION_MAX_XLATION_TABLE_SIZE: ids a peer may describe
MAX_BUTTONS = 256  # vrpn_BUTTON_MAX_BUTTONS
MASK_BUTTONS = 32  # buttons that fit the sample's mask
MAX_CHANNELS = 128  # vrpn_CHANNEL_MAX
STATUSES = ("waiting", "running", "lost")
Quat = tuple[float, float, float, float]  # x, y, z, w


class VrpnError(LinkError):
    """The peer broke the VRPN protocol (a TCP stream cannot resynchronise: reconnect)."""


class VrpnAddressError(CaveError, ValueError):
    """A VRPN address (or device set-up) that no VRPN client would accept."""


# --------------------------------------------------------------------------- codec


def pad8(n: int) -> int:
    return (n + 7) & ~7


def cookie(log_mode: int = 0) -> bytes:
    return (COOKIE_MAGIC + b"  " + str(log_mode).encode("ascii")).ljust(COOKIE_SIZE, b"\0")


def check_cookie(data: bytes) -> None:
    major = COOKIE_MAGIC[: COOKIE_MAGIC.rindex(b".") + 1]
    if len(data) != COOKIE_SIZE or not data.startswith(major):
        raise VrpnError(f"not a VRPN server (cookie {bytes(data[:20])!r})")


@dataclass(frozen=True)
class VrpnMessage:
    sender: int
    kind: int
    seconds: int
    microseconds: int
    payload: bytes


def encode_message(
    sender: int, kind: int, payload: bytes, seconds: int = 0, micros: int = 0, seq: int = 0
) -> bytes:
    header = HEADER.pack(HEADER.size + len(payload), seconds, micros, sender, kind, seq)
    return header + payload + b"\0" * (pad8(len(payload)) - len(payload))


def encode_description(described_id: int, kind: int, name: str) -> bytes:
    raw = name.encode("ascii") + b"\0"
    return encode_message(described_id, kind, struct.pack(">I", len(raw)) + raw)


def encode_pos_quat(
    sender: int, kind: int, sensor: int, pos, quat, seconds: int = 0, micros: int = 0, seq: int = 0
) -> bytes:
    payload = POS_QUAT.pack(sensor, sensor, *pos, *quat)
    return encode_message(sender, kind, payload, seconds, micros, seq)


def encode_button_change(
    sender: int, kind: int, button: int, state: int, seconds: int = 0, micros: int = 0, seq: int = 0
) -> bytes:
    return encode_message(sender, kind, BUTTON_CHANGE.pack(button, state), seconds, micros, seq)


def encode_button_states(
    sender: int, kind: int, states, seconds: int = 0, micros: int = 0, seq: int = 0
) -> bytes:
    payload = struct.pack(f">i{len(states)}i", len(states), *states)
    return encode_message(sender, kind, payload, seconds, micros, seq)


def encode_analog(
    sender: int, kind: int, channels, seconds: int = 0, micros: int = 0, seq: int = 0
) -> bytes:
    payload = struct.pack(f">d{len(channels)}d", float(len(channels)), *channels)
    return encode_message(sender, kind, payload, seconds, micros, seq)


def parse_messages(buf) -> tuple[list[VrpnMessage], int]:
    """Complete messages at the start of ``buf`` and the bytes they take (VrpnError on a bad length)."""
    out: list[VrpnMessage] = []
    i = 0
    while len(buf) - i >= HEADER.size:
        length, sec, usec, sender, kind, _seq = HEADER.unpack_from(buf, i)
        if length < HEADER.size or length > MAX_MESSAGE:
            raise VrpnError(f"VRPN message length {length} is impossible")
        total = HEADER.size + pad8(length - HEADER.size)
        if len(buf) - i < total:
            break
        out.append(VrpnMessage(sender, kind, sec, usec, bytes(buf[i + HEADER.size : i + length])))
        i += total
    return out, i


def decode_description(payload: bytes) -> str:
    if len(payload) < 5:
        raise VrpnError("VRPN description is too short")
    (n,) = struct.unpack_from(">I", payload)
    raw = payload[4 : 4 + n]
    if n < 1 or len(raw) != n or raw[-1:] != b"\0":
        raise VrpnError("VRPN description has a bad name length")
    try:
        return raw[:-1].decode("ascii")
    except UnicodeDecodeError:
        raise VrpnError("VRPN description name is not ASCII") from None


#: a server's host name is looked up again after this long (s); in between the address is reused
RESOLVE_EVERY_S = 60.0
#: positions beyond this (m) are no tracker reading of a room (DTrack's limit is 1 km too)
MAX_POSITION_M = 1000.0


def decode_pos_quat(payload: bytes) -> tuple[int, tuple[float, float, float], Quat] | None:
    """(sensor, pos, unit quat) or None when the payload is malformed or not a usable pose."""
    if len(payload) != POS_QUAT.size:
        return None
    v = POS_QUAT.unpack(payload)
    q = unit_quat(v[5:9], 1e-3)
    if q is None or v[0] < 0 or not all(math.isfinite(x) and abs(x) <= MAX_POSITION_M for x in v[2:5]):
        return None
    return v[0], (v[2], v[3], v[4]), q


def decode_button_change(payload: bytes) -> tuple[int, int] | None:
    """(button, state) or None; buttons outside 0..255 are malformed (vrpn_BUTTON_MAX_BUTTONS)."""
    if len(payload) != BUTTON_CHANGE.size:
        return None
    button, state = BUTTON_CHANGE.unpack(payload)
    return (button, state) if 0 <= button < MAX_BUTTONS else None


def decode_button_states(payload: bytes) -> tuple[int, ...] | None:
    """Every button's state, or None when the count and the length disagree."""
    if len(payload) < 4:
        return None
    (n,) = struct.unpack_from(">i", payload)
    if not 0 <= n <= MAX_BUTTONS or len(payload) != 4 + 4 * n:
        return None
    return struct.unpack_from(f">{n}i", payload, 4)


def decode_analog(payload: bytes) -> tuple[float, ...] | None:
    """Every channel, or None when the count is not a whole number 0..128 matching the length."""
    if len(payload) < 8:
        return None
    (count,) = struct.unpack_from(">d", payload)
    if not (0 <= count <= MAX_CHANNELS) or count != int(count):
        return None
    n = int(count)
    if len(payload) != 8 + 8 * n:
        return None
    values = struct.unpack_from(f">{n}d", payload, 8)
    return values if all(math.isfinite(x) for x in values) else None


def buttons_mask(states) -> int:
    """Bit i set when button i (0..31) is pressed (state != 0)."""
    mask = 0
    for i, s in enumerate(states[:MASK_BUTTONS]):
        if s:
            mask |= 1 << i
    return mask


# --------------------------------------------------------------------------- addresses


class VrpnAddress(NamedTuple):
    device: str  # "" when the address names only a location
    host: str
    port: int


_PREFIXES = ("x-vrpn://", "x-vrpn:", "tcp://", "tcp:")
_REFUSED = {
    "x-vrsh:": "starts a server by rsh, which this client does not do; run the server and give HOST[:PORT]",
    "file:": "is a VRPN log file; convert it and use the replay source",
    "mpi:": "is an MPI connection, not a network one",
}


def parse_address(address: str) -> VrpnAddress:
    """``[DEVICE@][tcp://|tcp:|x-vrpn://|x-vrpn:]HOST[:PORT]`` -> (device, host, port).

    Raises :class:`VrpnAddressError` (one line, naming the address) for anything else."""
    if not isinstance(address, str) or not address:
        raise VrpnAddressError(f"VRPN address must be a non-empty string, got {address!r}")
    if any(c.isspace() for c in address):
        raise VrpnAddressError(f"VRPN address {address!r} contains white space")
    device, at, location = address.partition("@")
    if not at:
        device, location = "", address
    elif not device:
        raise VrpnAddressError(f"VRPN address {address!r}: no device name before '@'")
    if "@" in location:
        raise VrpnAddressError(f"VRPN address {address!r}: more than one '@'")
    for prefix, why in _REFUSED.items():
        if location.startswith(prefix):
            raise VrpnAddressError(f"VRPN address {address!r}: {prefix} {why}")
    rest = location
    for prefix in _PREFIXES:
        if location.startswith(prefix):
            rest = location[len(prefix) :]
            break
    else:
        if "://" in location:
            scheme = location.partition("://")[0]
            raise VrpnAddressError(
                f"VRPN address {address!r}: unknown scheme {scheme!r} (use tcp:// or x-vrpn://)"
            )
    host, colon, port_text = rest.partition(":")
    if not host:
        raise VrpnAddressError(f"VRPN address {address!r}: no host name")
    if "/" in host or ":" in port_text or "/" in port_text:
        raise VrpnAddressError(f"VRPN address {address!r}: expected HOST[:PORT] after the prefix, got {rest!r}")
    if not colon:
        return VrpnAddress(device, host, DEFAULT_PORT)
    if not (port_text.isascii() and port_text.isdigit() and 0 < int(port_text) < 65536):
        raise VrpnAddressError(f"VRPN address {address!r}: bad port {port_text!r} (1-65535)")
    return VrpnAddress(device, host, int(port_text))


# --------------------------------------------------------------------------- devices and decoding


@dataclass(frozen=True)
class DevicePlan:
    """Which (device, sensor) feeds which station, and where the wand's buttons and axes come from."""

    poses: dict[tuple[str, int], int] = field(default_factory=dict)  # (device, sensor) -> station
    passthrough: str = ""  # device whose sensors no role claims come out as station sensor + 1
    wand_station: int | None = None
    buttons: str = ""  # vrpn_Button device of the wand ("" = none)
    axes: str = ""  # vrpn_Analog device of the wand ("" = none)
    roles: dict[int, str] = field(default_factory=dict)  # station -> role, for RecordSource


def plan_devices(address_device: str, vrpn: Vrpn, sensors: Mapping[str, int] | None) -> DevicePlan:
    """The stations of every role (``sensors``: role -> station = VRPN sensor + 1) on its device.

    Two roles on different devices may share a sensor number (``Tracker0`` sensor 0 for the head,
    ``Wand0`` sensor 0 for the wand); the second then gets a free station number above the
    others, and ``roles`` says which role it is."""
    base = address_device or vrpn.head
    if not base:
        raise VrpnAddressError(
            f"VRPN address {vrpn.address!r} names no device: write DEVICE@HOST[:PORT] "
            "(e.g. Tracker0@host) or set tracking.vrpn.head"
        )
    if not sensors:
        return DevicePlan(passthrough=base, buttons=vrpn.buttons, axes=vrpn.axes)
    device_of = {"head": vrpn.head or base, "wand": vrpn.wand or base}
    poses: dict[tuple[str, int], int] = {}
    roles: dict[int, str] = {}
    spare = max(sensors.values()) + 1
    for role, station in sensors.items():
        key = (device_of.get(role, base), station - 1)
        if station < 1 or key in poses:
            continue  # station 0 has no VRPN sensor; a duplicate (device, sensor) keeps its first role
        if station in roles:
            station, spare = spare, spare + 1
        poses[key] = station
        roles[station] = role
    wand = next((s for s, r in roles.items() if r == "wand"), None)
    return DevicePlan(poses, base, wand, vrpn.buttons, vrpn.axes, roles)


class VrpnDecoder:
    """One connection's names and ids; turns messages into :class:`Record` values (never raises
    for a malformed payload: counts it in ``dropped`` and ``last_drop``)."""

    def __init__(self, plan: DevicePlan, on_drop: Callable[[str], None] | None = None):
        self.plan, self.on_drop = plan, on_drop
        self.senders: dict[int, str] = {}
        self.types: dict[int, str] = {}
        self.dropped = 0  # malformed payloads of known types, bad ids
        self.last_drop = ""
        self.unmapped = 0  # poses of sensors no role claims (on devices other than passthrough)
        self.mask = 0
        self.axes: tuple[float, ...] = ()
        self._wand: tuple[tuple[float, float, float], Quat] | None = None
        self._claimed = set(plan.poses.values())

    def _drop(self, why: str) -> list[Record]:
        self.dropped += 1
        self.last_drop = why
        if self.on_drop is not None:
            self.on_drop(why)
        return []

    def handle(self, m: VrpnMessage) -> list[Record]:
        """The records this message yields (VrpnError only for a broken description)."""
        if m.kind == SENDER_DESCRIPTION or m.kind == TYPE_DESCRIPTION:
            name = decode_description(m.payload)
            if not 0 <= m.sender < MAX_IDS:
                return self._drop(f"description of id {m.sender} outside 0..{MAX_IDS - 1}")
            (self.senders if m.kind == SENDER_DESCRIPTION else self.types)[m.sender] = name
            return []
        if m.kind < 0:
            return []  # other system messages (UDP and log descriptions, disconnect, ...)
        kind = self.types.get(m.kind)
        sender = self.senders.get(m.sender)
        if kind is None or sender is None:
            return []
        stamp = m.seconds + m.microseconds * 1e-6
        plan = self.plan
        if kind == POS_QUAT_TYPE:
            pose = decode_pos_quat(m.payload)
            if pose is None:
                return self._drop(f"{sender} {kind}: bad payload ({len(m.payload)} bytes)")
            sensor, pos, quat = pose
            station = plan.poses.get((sender, sensor))
            if station is None:
                if sender != plan.passthrough or sensor + 1 in self._claimed:
                    self.unmapped += 1
                    return []
                station = sensor + 1
            if station == plan.wand_station:
                self._wand = (pos, quat)
                return [Record(station, pos, quat, self.mask, self.axes, stamp)]
            return [Record(station, pos, quat, device_time=stamp)]
        if sender == plan.buttons and kind in (BUTTON_CHANGE_TYPE, BUTTON_STATES_TYPE):
            if kind == BUTTON_CHANGE_TYPE:
                change = decode_button_change(m.payload)
                if change is None:
                    return self._drop(f"{sender} {kind}: bad payload ({len(m.payload)} bytes)")
                button, state = change
                if button >= MASK_BUTTONS:
                    return []  # beyond the 32 a sample carries
                mask = self.mask | (1 << button) if state else self.mask & ~(1 << button)
            else:
                states = decode_button_states(m.payload)
                if states is None:
                    return self._drop(f"{sender} {kind}: bad payload ({len(m.payload)} bytes)")
                mask = buttons_mask(states)
            return self._wand_changed(mask, self.axes, stamp)
        if sender == plan.axes and kind == ANALOG_TYPE:
            channels = decode_analog(m.payload)
            if channels is None:
                return self._drop(f"{sender} {kind}: bad payload ({len(m.payload)} bytes)")
            return self._wand_changed(self.mask, channels[:MAX_AXES], stamp)
        return []

    def _wand_changed(self, mask: int, axes: tuple[float, ...], stamp: float) -> list[Record]:
        if mask == self.mask and axes == self.axes:
            return []
        self.mask, self.axes = mask, axes
        if self._wand is None or self.plan.wand_station is None:
            return []  # joins the first wand pose
        pos, quat = self._wand
        return [Record(self.plan.wand_station, pos, quat, mask, axes, stamp)]


class VrpnTracker(VrpnDecoder):
    """One tracker device, sensors as stations sensor + 1; ``handle`` gives one Record or None."""

    def __init__(self, device: str):
        super().__init__(DevicePlan(passthrough=device))
        self.device = device

    def handle(self, m: VrpnMessage) -> Record | None:  # type: ignore[override]
        records = super().handle(m)
        return records[0] if records else None


class VrpnStream:
    """Bytes of one connection (the server's cookie first) -> records; VrpnError when broken."""

    def __init__(self, plan: DevicePlan, expect_cookie: bool = True, on_drop: Callable[[str], None] | None = None):
        self.decoder = VrpnDecoder(plan, on_drop)
        self.handshaken = not expect_cookie
        self.buffer = bytearray()
        self.messages = 0

    def feed(self, data: bytes) -> list[Record]:
        self.buffer += data
        if not self.handshaken:
            if len(self.buffer) < COOKIE_SIZE:
                return []
            check_cookie(bytes(self.buffer[:COOKIE_SIZE]))
            del self.buffer[:COOKIE_SIZE]
            self.handshaken = True
        messages, used = parse_messages(self.buffer)
        del self.buffer[:used]
        self.messages += len(messages)
        out: list[Record] = []
        for m in messages:
            out += self.decoder.handle(m)
        return out


# --------------------------------------------------------------------------- the link


DEFAULT_VRPN = Vrpn()
MAX_PROBLEMS = 64  # problems kept in full (the first ones); all are counted in ``problems.total``
LOG_FIRST = 5  # problems logged in full before the log is rate-limited
LOG_EVERY_S = 60.0  # after that, one summary line at most this often
_IN_PROGRESS = {errno.EINPROGRESS, errno.EWOULDBLOCK, errno.EALREADY, errno.EAGAIN}


class VrpnReceiver:
    """A VRPN server's devices as ``(arrival, Record)`` pairs, through losses, resets and restarts.

    ``vrpn``: the config's :class:`cave.config.Vrpn` (or just an address string); ``sensors``:
    the config's role -> station mapping (None: every sensor of the address's device, station
    sensor + 1); ``address`` overrides ``vrpn.address`` (the command line's ``--port``);
    ``roles`` (station -> role) is what :class:`tracking.sources.RecordSource` needs. Only a
    malformed address raises (:class:`VrpnAddressError`, here); after that nothing does.

    ``status``: "waiting" until the first connection, "running" while connected and heard from,
    "lost" after a close, reset or protocol error (reconnecting) or while connected but silent
    for ``silent_warn_s`` (``silent``). ``problems`` keeps the first lines in full and counts all
    (``problems.total``); the first few are logged, then one summary a minute.
    """

    def __init__(
        self,
        vrpn: Vrpn | str = DEFAULT_VRPN,
        sensors: Mapping[str, int] | None = None,
        *,
        address: str | None = None,
        reconnect_max_s: float = 10.0,
        silent_warn_s: float = 3.0,
        connect_timeout_s: float = 3.0,
        clock: Callable[[], float] = time.monotonic,
        logger: logging.Logger | None = None,
    ):
        cfg = Vrpn(address=vrpn) if isinstance(vrpn, str) else vrpn
        text = address or cfg.address
        self.address = parse_address(text)
        self.plan = plan_devices(self.address.device, Vrpn(text, cfg.head, cfg.wand, cfg.buttons, cfg.axes), sensors)
        self.roles = dict(self.plan.roles)
        self.name = f"VRPN {text}"
        self.clock = clock
        self.log = logger if logger is not None else log
        self.silent_warn_s = float(silent_warn_s)
        self.reconnect_max_s = float(reconnect_max_s)
        self.connect_timeout_s = float(connect_timeout_s)
        self.backoff = Backoff(min(0.25, self.reconnect_max_s), self.reconnect_max_s, clock)
        self.watch = SilenceWatch(self.silent_warn_s, self.name, self.log, clock)
        self.problems = Problems(keep=MAX_PROBLEMS)
        self.connects = 0  # successful handshakes
        self.losses = 0  # connections that broke (close, reset, protocol error)
        self.dropped = 0  # malformed messages dropped
        self.records = 0
        self.last_error = ""
        self.closed = False
        self._ever = False  # connected at least once
        self._sock: socket.socket | None = None
        self._resolved: tuple[float, tuple] | None = None  # (when, getaddrinfo entry) of the last lookup
        self._phase = ""  # "", "connecting", "handshake", "streaming"
        self._phase_since = 0.0
        self._stream: VrpnStream | None = None
        self._pending = b""  # our cookie, until sent
        self._episode_noted = False  # the current failure episode was reported
        self._logged = 0  # lines logged in this minute's window
        self._suppressed = 0  # lines counted, not logged, in this window
        self._window_end = -math.inf

    # -- what the owner sees

    @property
    def status(self) -> str:
        if self._phase == "streaming":
            return "lost" if self.watch.silent else "running"
        return "lost" if self._ever else "waiting"

    @property
    def silent(self) -> bool:
        """Connected, but nothing heard for ``silent_warn_s`` (a frozen server)."""
        return self._phase == "streaming" and self.watch.silent

    def _note(self, problem: str) -> None:
        """Keep a problem (bounded, all counted) and log it (rate-limited: :meth:`_say`)."""
        self.problems.add(problem)
        self.last_error = problem
        self._say(problem)

    def _say(self, line: str) -> None:
        """Log a warning: up to LOG_FIRST a minute in full, the rest counted in one summary line."""
        now = self.clock()
        self._flush_log(now)
        if self._logged < LOG_FIRST:
            self._logged += 1
            self.log.warning("%s%s", line, " (more this minute: counted)" if self._logged == LOG_FIRST else "")
        else:
            self._suppressed += 1

    def _flush_log(self, now: float) -> None:
        if now < self._window_end:
            return
        if self._suppressed:
            self.log.warning("%s: %d more problems in the last minute (latest: %s)", self.name, self._suppressed,
                             self.last_error)  # fmt: skip
        self._window_end, self._logged, self._suppressed = now + LOG_EVERY_S, 0, 0

    def _dropped_message(self, why: str) -> None:
        self.dropped += 1
        self._note(f"{self.name}: malformed message dropped: {why}")

    # -- reading

    def read(self, timeout: float) -> list[tuple[float, Record]]:
        """What arrived within ``timeout`` seconds (possibly nothing); never raises, never blocks longer."""
        out: list[tuple[float, Record]] = []
        if self.closed:
            return out
        timeout = timeout if timeout > 0 else 0.0  # also NaN -> 0
        deadline = time.monotonic() + timeout
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            try:
                if self._sock is None:
                    if not self.backoff.due():
                        wait = min(remaining, self.backoff.remaining())
                        if wait > 0:
                            time.sleep(wait)
                        if not self.backoff.due():
                            break  # the deadline came first
                    self._start_connect()
                    if self._sock is None and time.monotonic() < deadline:
                        continue  # failed at once (resolution, refusal): the back-off is scheduled
                if self._sock is not None:
                    self._step(remaining, out)
            except (OSError, ValueError) as exc:  # whatever the socket layer throws: the link is down, not us
                self._down(f"{getattr(exc, 'strerror', None) or exc}")
            if out or time.monotonic() >= deadline:
                break
        self._housekeeping()
        self.records += len(out)
        return out

    def _resolve(self) -> tuple | None:
        """The server's address, looked up at most once a minute (a lookup can block, and this
        runs inside ``read()``); None, with the failure reported, when the name does not resolve."""
        host, port = self.address.host, self.address.port
        cached = self._resolved
        if cached is not None and self.clock() - cached[0] < RESOLVE_EVERY_S:
            return cached[1]
        try:
            infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_STREAM)  # IPv4, as VRPN
        except (OSError, UnicodeError) as exc:
            self._failed(f"cannot resolve host {host!r}: {getattr(exc, 'strerror', None) or exc}")
            return None
        self._resolved = (self.clock(), infos[0])
        return infos[0]

    def _start_connect(self) -> None:
        info = self._resolve()
        if info is None:
            return
        family, stype, proto, _, sockaddr = info
        sock = socket.socket(family, stype, proto)
        sock.setblocking(False)
        err = sock.connect_ex(sockaddr)
        if err and err not in _IN_PROGRESS:
            sock.close()
            self._failed(os.strerror(err))
            return
        self._sock = sock
        self._phase, self._phase_since = "connecting", self.clock()
        if not err:
            self._connected_tcp()

    def _connected_tcp(self) -> None:
        sock = self._sock
        assert sock is not None
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
        for name, value in (("TCP_KEEPIDLE", max(1, int(self.silent_warn_s))), ("TCP_KEEPINTVL", 1), ("TCP_KEEPCNT", 3)):
            if hasattr(socket, name):
                sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)
        self._stream = VrpnStream(self.plan, on_drop=self._dropped_message)
        self._pending = cookie()
        self._phase, self._phase_since = "handshake", self.clock()

    def _step(self, remaining: float, out: list[tuple[float, Record]]) -> None:
        """One wait on the socket (at most ``remaining`` s) and what follows from it."""
        sock = self._sock
        assert sock is not None
        if self._phase == "connecting":
            if wait_for(sock, remaining, write=True):  # connected, or failed (POLLERR / POLLHUP)
                err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
                if err:
                    self._failed(os.strerror(err))
                else:
                    self._connected_tcp()
            elif self.clock() - self._phase_since > self.connect_timeout_s:
                self._failed(f"no answer within {self.connect_timeout_s:g} s")
            return
        if self._pending:
            try:
                self._pending = self._pending[sock.send(self._pending) :]
            except (BlockingIOError, InterruptedError):
                pass
        if not wait_for(sock, remaining):
            if self._phase == "handshake" and self.clock() - self._phase_since > self.connect_timeout_s:
                self._failed(f"no VRPN cookie within {self.connect_timeout_s:g} s")
            return
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except ConnectionResetError:
            self._down("the server reset the connection")
            return
        if not data:
            self._down("the server closed the connection")
            return
        now = self.clock()
        stream = self._stream
        assert stream is not None
        try:
            records = stream.feed(data)
        except VrpnError as exc:
            self._down(str(exc))
            return
        if self._phase == "handshake" and stream.handshaken:
            self._running(now)
        self.watch.heard(now)
        out += [(now, r) for r in records]

    def _running(self, now: float) -> None:
        self._phase = "streaming"
        self.connects += 1
        down_s = now - self.backoff.down_since if self.backoff.down_since is not None else 0.0
        if self._ever:
            self._say(f"{self.name}: reconnected after {down_s:.1f} s")
        else:
            self.log.info("%s: connected%s", self.name, f" after {down_s:.1f} s" if down_s else "")
        self._ever = True
        self.backoff.succeeded()
        self.watch = SilenceWatch(self.silent_warn_s, self.name, self.log, self.clock)
        self._episode_noted = False

    def _failed(self, reason: str) -> None:
        """A connection attempt failed: close, back off, say so once per episode."""
        if self._phase == "streaming":
            self._down(reason)
            return
        self._close_socket()
        self.backoff.failed()
        if not self._episode_noted:
            self._episode_noted = True
            what = "no server yet" if not self._ever else "cannot reconnect"
            self._note(f"{self.name}: {what} ({reason}); will keep trying")

    def _down(self, reason: str) -> None:
        """The link broke (close, reset, protocol error), or, before streaming, could not be made."""
        if self._phase != "streaming":
            self._failed(reason)
            return
        self._close_socket()
        self.losses += 1
        self.backoff.failed()
        self._episode_noted = True
        self._note(f"{self.name}: connection lost ({reason}); reconnecting, every {self.reconnect_max_s:g} s at most")

    def _close_socket(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            except OSError:
                pass
        self._sock, self._phase, self._pending, self._stream = None, "", b"", None

    def _housekeeping(self) -> None:
        now = self.clock()
        if self._phase == "streaming":
            was = self.watch.silent
            if self.watch.check(now) and not was:  # the watch logged it; keep it as a problem too
                self.problems.add(f"{self.name}: connected but no data for {now - self.watch.last:.1f} s "
                                  "(server frozen?)")  # fmt: skip
        down = self.backoff.still_trying(now)
        if down is not None and self._phase != "streaming":
            what = "no server" if not self._ever else "lost"
            self.log.warning("%s: %s for %.0f s (%s); still trying", self.name, what, down, self.last_error)
        self._flush_log(now)

    def close(self) -> None:
        self.closed = True
        self._close_socket()


VrpnConnection = VrpnReceiver  # the name the first version had
