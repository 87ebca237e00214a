"""A VRPN tracker client over TCP: the pure message codec and a thin connection.

Handshake: both sides send a 24-byte cookie ``b"vrpn: ver. 07.38  0"`` (magic, two spaces, log
mode digit) padded with NULs; a peer is accepted if its cookie matches up to the last ``.``
(same major version). Connecting straight to the server's TCP port makes the connection
TCP-only, so every message, tracker reports included, arrives on it.

Message framing (all big-endian)::

    u32 length = 24 + payload length (padding not counted)
    i32 seconds, i32 microseconds (sender's clock)
    i32 sender id, i32 type id (-1 sender description, -2 type description, ...)
    u32 sequence number
    payload, zero-padded to a multiple of 8

A description's payload is a u32 name length (NUL included) and the name; the id it describes
travels in the sender field. Ids are per connection, so senders and types are mapped by name.
``vrpn_Tracker Pos_Quat``: i32 sensor, i32 pad, f64 pos[3] (m), f64 quat[4] (x, y, z, w);
64 bytes. Everything else is ignored.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass

from tracking.records import LinkError, Record, unit_quat

COOKIE_MAGIC = b"vrpn: ver. 07.38"
COOKIE_SIZE = 24
HEADER = struct.Struct(">IiiiiI")
POS_QUAT = struct.Struct(">ii3d4d")
SENDER_DESCRIPTION, TYPE_DESCRIPTION, UDP_DESCRIPTION, LOG_DESCRIPTION = -1, -2, -3, -4
POS_QUAT_TYPE = "vrpn_Tracker Pos_Quat"
MAX_MESSAGE = 1 << 20


class VrpnError(LinkError):
    """The peer broke the VRPN protocol (a TCP stream cannot resynchronise: reconnect)."""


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
    sender: int, kind: int, sensor: int, pos, quat, seconds: int = 0, micros: int = 0
) -> bytes:
    return encode_message(sender, kind, POS_QUAT.pack(sensor, sensor, *pos, *quat), seconds, micros)


def parse_messages(buf) -> tuple[list[VrpnMessage], int]:
    """Complete messages at the start of ``buf`` and the bytes they take."""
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


class VrpnTracker:
    """Names and ids of one connection; turns messages into :class:`Record` (station = sensor + 1)."""

    def __init__(self, device: str):
        self.device = device
        self.senders: dict[int, str] = {}
        self.types: dict[int, str] = {}
        self.dropped = 0

    def handle(self, m: VrpnMessage) -> Record | None:
        if m.kind == SENDER_DESCRIPTION:
            self.senders[m.sender] = decode_description(m.payload)
        elif m.kind == TYPE_DESCRIPTION:
            self.types[m.sender] = decode_description(m.payload)
        elif (
            m.kind >= 0
            and self.types.get(m.kind) == POS_QUAT_TYPE
            and self.senders.get(m.sender) == self.device
        ):
            if len(m.payload) != POS_QUAT.size:
                self.dropped += 1
                return None
            v = POS_QUAT.unpack(m.payload)
            q = unit_quat(v[5:9], 1e-3)
            if q is None or not all(math.isfinite(x) for x in v[2:5]) or v[0] < 0:
                self.dropped += 1
                return None
            return Record(v[0] + 1, v[2:5], q, device_time=m.seconds + m.microseconds * 1e-6)
        return None


def parse_address(address: str) -> tuple[str, str, int]:
    """``"Tracker0@host[:port]"`` -> (device, host, port)."""
    device, at, rest = address.partition("@")
    if not at or not device or not rest:
        raise ValueError(f"VRPN address must look like Tracker0@host[:port], got {address!r}")
    host, _, port = rest.partition(":")
    try:
        return device, host, int(port) if port else 3883
    except ValueError:
        raise ValueError(f"VRPN address {address!r}: bad port {port!r}") from None


class VrpnConnection:
    """A TCP-only connection to a VRPN server, read with :meth:`read`."""

    def __init__(self, address: str, timeout: float = 5.0, clock=time.monotonic):
        self.device, host, port = parse_address(address)
        self.clock = clock
        try:
            self.sock = socket.create_connection((host, port), timeout=timeout)
        except OSError as exc:
            raise LinkError(f"VRPN: cannot connect to {host}:{port}: {exc.strerror or exc}") from None
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.sendall(cookie())
        theirs = b""
        while len(theirs) < COOKIE_SIZE:
            chunk = self.sock.recv(COOKIE_SIZE - len(theirs))
            if not chunk:
                raise VrpnError(f"VRPN server {host}:{port} closed the connection during the handshake")
            theirs += chunk
        check_cookie(theirs)
        self.tracker = VrpnTracker(self.device)
        self.buffer = bytearray()

    def read(self, timeout: float) -> list[tuple[float, Record]]:
        self.sock.settimeout(timeout)
        try:
            chunk = self.sock.recv(65536)
        except TimeoutError:
            return []
        except OSError as exc:
            raise LinkError(f"VRPN connection lost: {exc}") from None
        if not chunk:
            raise LinkError("VRPN server closed the connection")
        stamp = self.clock()
        self.buffer += chunk
        messages, used = parse_messages(self.buffer)
        del self.buffer[:used]
        out = []
        for m in messages:
            record = self.tracker.handle(m)
            if record is not None:
                out.append((stamp, record))
        return out

    def close(self) -> None:
        self.sock.close()
