"""A Motive (NatNet 3.x / 4.x server) written from the NatNet SDK's packet layout, for tests and dry runs.

    python -m tracking.natnet_emulator [--version 4.1] [--mode unicast|multicast] [--host 127.0.0.1]
        [--command-port 1510] [--data-port 1511] [--group 239.255.42.99] [--rate 120]
        [--drop P] [--reorder P] [--duplicate P] [--garbage-every N] [--restart-every S]
        [--occlude-every S --occlude-for S] [--duration S] [--seed N]

answers NAT_CONNECT with NAT_SERVERINFO (its NatNet version, a 10 MHz clock) and
NAT_REQUEST_MODELDEF with the rigid body descriptions, and streams NAT_FRAMEOFDATA of the demo
motion (:mod:`tracking.demo`): the head as rigid body 1, the wand as rigid body 2, a marker set,
labeled markers, a skeleton of two bones, a force plate and a device (and on 4.1 an asset), with
the timecode, the timestamp and the three high-resolution stamps (mid-exposure, data received,
transmit: ``latency_s`` apart). Unicast: to every client that connected (and so, like Motive,
from its command port); multicast: to ``group:data_port`` on the loopback interface by default
(TTL 1), so nothing leaves the machine unless told to.

Rude on purpose: ``drop``, ``reorder`` (a frame held back and sent after the next) and
``duplicate`` are probabilities per frame (seeded); ``garbage_every`` replaces every N-th frame by
garbage (random bytes, or a mutated real frame); :meth:`NatNetEmulator.restart` is Motive
restarting (frame numbers and clock from 0, clients forgotten, optionally another version);
``occluded`` rigid body ids are sent with the tracking-valid flag off and a zero pose.
:meth:`~NatNetEmulator.pause` / :meth:`~NatNetEmulator.resume` stop and resume the stream;
``sent_event`` is set after each frame so tests wait on it instead of sleeping.

The encoders (:func:`encode_frame`, :func:`encode_server_info`, :func:`encode_model_def`) are pure
and are what the decoder's round-trip tests use; :func:`fuzz_natnet` feeds random and mutated
messages through :func:`tracking.natnet.decode`.
"""

from __future__ import annotations

import argparse
import math
import random
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from tracking.natnet import (
    DEFAULT_COMMAND_PORT,
    DEFAULT_DATA_PORT,
    DEFAULT_MULTICAST_GROUP,
    NAT_CONNECT,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_MODELDEF,
    NAT_REQUEST_MODELDEF,
    NAT_SERVERINFO,
    Layout,
    Marker,
    NatNetFrame,
    RigidBody,
    RigidBodyDescription,
    ServerInfo,
    Version,
    decode,
    layout_for,
)

CLOCK_HZ = 10_000_000  # Motive's high-resolution clock on Windows (QueryPerformanceFrequency)
HEAD_ID, WAND_ID = 1, 2

_I32 = struct.Struct("<i")
_BODY = struct.Struct("<i3f4ffh")


# --------------------------------------------------------------------------- encoders
def _section(out: bytearray, layout: Layout, count: int, body: bytes) -> None:
    out += _I32.pack(count)
    if layout.sizes:
        out += _I32.pack(len(body))
    out += body


def _body(b: RigidBody) -> bytes:
    return _BODY.pack(b.id, *b.pos, *b.quat, b.error, 1 if b.valid else 0)


def _channels(channels: Sequence[Sequence[float]]) -> bytes:
    out = bytearray(_I32.pack(len(channels)))
    for ch in channels:
        out += _I32.pack(len(ch)) + struct.pack(f"<{len(ch)}f", *ch)
    return bytes(out)


def frame_payload(f: NatNetFrame, layout: Layout, end_tag: bool = True) -> bytes:
    """The NAT_FRAMEOFDATA payload of ``f`` under ``layout`` (the module docstring of tracking.natnet)."""
    out = bytearray(_I32.pack(f.frame))
    sets = b"".join(name.encode() + b"\0" + _I32.pack(len(pts)) + b"".join(struct.pack("<3f", *p) for p in pts)
                    for name, pts in f.marker_sets)  # fmt: skip
    _section(out, layout, len(f.marker_sets), sets)
    _section(out, layout, len(f.legacy_markers), b"".join(struct.pack("<3f", *p) for p in f.legacy_markers))
    _section(out, layout, len(f.rigid_bodies), b"".join(_body(b) for b in f.rigid_bodies))
    skel = b"".join(
        _I32.pack(i) + _I32.pack(len(bones)) + b"".join(_body(b) for b in bones) for i, bones in f.skeletons
    )
    _section(out, layout, len(f.skeletons), skel)
    marker = struct.Struct("<i3ffhf")
    if layout.assets:
        assets = b"".join(
            _I32.pack(i) + _I32.pack(len(bones)) + b"".join(_body(b) for b in bones) + _I32.pack(len(ms))
            + b"".join(marker.pack(m.id, *m.pos, m.size, m.params, m.residual) for m in ms)
            for i, bones, ms in f.assets
        )  # fmt: skip
        _section(out, layout, len(f.assets), assets)
    labeled = b"".join(marker.pack(m.id, *m.pos, m.size, m.params, m.residual) for m in f.labeled_markers)
    _section(out, layout, len(f.labeled_markers), labeled)
    for items in (f.force_plates, f.devices):
        _section(out, layout, len(items), b"".join(_I32.pack(i) + _channels(ch) for i, ch in items))
    out += struct.pack("<IIdQQQ", f.timecode or 0, f.timecode_sub or 0, f.timestamp or 0.0, f.mid_exposure or 0,
                       f.data_received or 0, f.transmit or 0)  # fmt: skip
    if layout.precision:
        out += struct.pack("<II", f.precision_s or 0, f.precision_frac or 0)
    out += struct.pack("<h", f.params or 0)
    if end_tag:
        out += _I32.pack(0)
    return bytes(out)


def message(message_id: int, payload: bytes) -> bytes:
    if len(payload) > 0xFFFF:
        raise ValueError(f"NatNet message of {len(payload)} bytes: more than its u16 size can say")
    return struct.pack("<HH", message_id, len(payload)) + payload


def encode_frame(
    f: NatNetFrame, version: Version, end_tag: bool = True, layout: Layout | None = None
) -> bytes:
    """The whole NAT_FRAMEOFDATA message of ``f`` as NatNet ``version`` lays it out."""
    lay = layout or layout_for(version)
    if lay is None:
        raise ValueError(f"NatNet {version}: versions before 3.0 are not emulated")
    return message(NAT_FRAMEOFDATA, frame_payload(f, lay, end_tag))


def encode_server_info(info: ServerInfo) -> bytes:
    name = info.name.encode()[:255].ljust(256, b"\0")
    payload = name + bytes(info.app_version) + bytes(info.natnet_version)
    if info.clock_hz is not None:
        group = bytes(int(x) for x in (info.group or "0.0.0.0").split("."))
        payload += struct.pack("<QH?", info.clock_hz, info.data_port or 0, bool(info.multicast)) + group
    return message(NAT_SERVERINFO, payload)


def encode_model_def(bodies: Sequence[RigidBodyDescription], version: Version) -> bytes:
    """Rigid body descriptions without markers (NatNet 3.0+: i32 marker count 0)."""
    out = bytearray(_I32.pack(len(bodies)))
    for d in bodies:
        desc = d.name.encode() + b"\0" + struct.pack("<ii3f", d.id, d.parent, *d.offset) + _I32.pack(0)
        out += _I32.pack(1)
        if version >= (4, 1):
            out += _I32.pack(len(desc))
        out += desc
    return message(NAT_MODELDEF, bytes(out))


# --------------------------------------------------------------------------- what is sent
def demo_frame(number: int, t: float, layout: Layout, occluded: frozenset[int] = frozenset(),
               latency_s: float = 0.004) -> NatNetFrame:  # fmt: skip
    """Frame ``number`` at ``t`` s of the demo motion: head = body 1, wand = body 2, and a bit of
    every other section (so a decoder is exercised on all of them)."""
    from tracking.demo import truth

    poses = truth(t % 30.0)
    bodies = []
    for ident, role in ((HEAD_ID, "head"), (WAND_ID, "wand")):
        s = poses[role]
        if ident in occluded:  # what Motive sends for a body it lost: the flag off, nothing usable
            bodies.append(RigidBody(ident, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), 0.0, False))
        else:
            bodies.append(RigidBody(ident, s.pos, s.quat, 0.0004, True))
    head = bodies[0]
    mid = int(round(t * CLOCK_HZ))
    f = NatNetFrame(number, bodies)
    f.marker_sets = [
        ("head", [(head.pos[0] + 0.05, head.pos[1] + 0.1, head.pos[2])] * 3),
        ("all", [(0.1, 0.2, 0.3)]),
    ]
    f.legacy_markers = [(1.0, 0.01, -1.0)]
    f.skeletons = [(7, [RigidBody((7 << 16) | 1, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),
                        RigidBody((7 << 16) | 2, (0.0, 1.4, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True)])]  # fmt: skip
    if layout.assets:
        f.assets = [(9, [RigidBody(1, (0.5, 1.0, 0.5), (0.0, 0.0, 0.0, 1.0), 0.0, True)],
                     [Marker(1, (0.5, 1.0, 0.5), 0.014, 0, 0.0001)])]  # fmt: skip
    f.labeled_markers = [Marker((HEAD_ID << 16) | k, (head.pos[0], head.pos[1] + 0.02 * k, head.pos[2]), 0.014,
                                0x0C, 0.0002) for k in (1, 2, 3)]  # fmt: skip
    f.force_plates = [(1, [[0.0, 0.5], [1.0, 1.5]])]
    f.devices = [(2, [[0.25]])]
    whole = int(t)
    f.timecode = (
        ((whole // 3600) % 24) << 24 | ((whole // 60) % 60) << 16 | (whole % 60) << 8 | (number % 120)
    )
    f.timecode_sub = 0
    f.timestamp = t
    f.mid_exposure, f.data_received = mid, mid + int(latency_s * CLOCK_HZ * 0.6)
    f.transmit = mid + int(latency_s * CLOCK_HZ)
    if layout.precision:
        f.precision_s, f.precision_frac = whole, int((t - whole) * 2**32) & 0xFFFFFFFF
    f.params = 0
    f.layout = layout.name
    return f


def garbage(rng: random.Random, size: int | None = None) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300) if size is None else size))


def mutate(data: bytes, rng: random.Random) -> bytes:
    """A real message made wrong: cut, grown, a count or size made huge or negative, NaN, bytes flipped."""
    b = bytearray(data)
    kind = rng.randrange(8)
    if kind == 0 and len(b) > 4:
        return bytes(b[: rng.randrange(len(b))])
    if kind == 1:
        return bytes(b + garbage(rng, rng.randrange(1, 64)))
    if kind == 2 and len(b) > 12:  # a random aligned i32 made absurd
        at = 4 + 4 * rng.randrange((len(b) - 8) // 4)
        b[at : at + 4] = struct.pack("<i", rng.choice((-1, -(2**31), 2**31 - 1, 70000, 2**20)))
        return bytes(b)
    if kind == 3 and len(b) > 12:  # NaN or inf somewhere
        at = 4 + rng.randrange(len(b) - 8)
        b[at : at + 4] = struct.pack("<f", rng.choice((math.nan, math.inf, -math.inf, 1e30)))
        return bytes(b)
    if kind == 4 and len(b) > 4:  # the header's size wrong
        b[2:4] = struct.pack("<H", rng.randrange(65536))
        return bytes(b)
    if kind == 5 and len(b) > 4:  # another message id
        b[0:2] = struct.pack("<H", rng.choice((1, 5, 7, 9, 10, 42, 65535)))
        return bytes(b)
    for _ in range(rng.randrange(1, 8)):
        if b:
            b[rng.randrange(len(b))] = rng.randrange(256)
    return bytes(b)


# --------------------------------------------------------------------------- the server
@dataclass
class Rudeness:
    """Per-frame probabilities of what a network (or a busy Motive host) does to the stream."""

    drop: float = 0.0
    reorder: float = 0.0
    duplicate: float = 0.0
    garbage_every: int = 0
    seed: int = 0


class NatNetEmulator:
    """Motive's NatNet server from a thread: a command port that answers, and the frame stream.

    ``port`` (the command port, 0 = any free one) is bound on ``host``; ``unicast`` streams to the
    clients that sent NAT_CONNECT, ``multicast`` to ``group:data_port`` out of ``interface``."""

    def __init__(
        self,
        version: Version = (4, 1),
        mode: str = "unicast",
        host: str = "127.0.0.1",
        port: int = 0,
        group: str = DEFAULT_MULTICAST_GROUP,
        data_port: int = DEFAULT_DATA_PORT,
        interface: str = "127.0.0.1",
        rate_hz: float = 120.0,
        rude: Rudeness | None = None,
        answer_connect: bool = True,
        frame_source: Callable[[int, float, Layout, frozenset[int]], NatNetFrame] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        if mode not in ("unicast", "multicast"):
            raise ValueError(f"NatNet emulator: mode must be unicast or multicast, got {mode!r}")
        if not rate_hz > 0:
            raise ValueError(f"NatNet emulator: rate must be > 0 Hz, got {rate_hz}")
        self.version, self.mode, self.group, self.data_port = version, mode, group, data_port
        self.rate_hz, self.clock, self.answer_connect = rate_hz, clock, answer_connect
        self.rude = rude or Rudeness()
        self.rng = random.Random(self.rude.seed)
        self.frame_source = frame_source or demo_frame
        self.command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.command.bind((host, port))
        self.command.setblocking(False)
        self.port = self.command.getsockname()[1]
        if mode == "multicast":
            self.command.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self.command.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            self.command.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(interface))
        self.clients: dict[tuple[str, int], float] = {}
        self.occluded: set[int] = set()
        self.frame = 0
        self.sent = self.dropped = self.reordered = self.duplicated = self.garbage_sent = 0
        self.connects = self.restarts = self.keepalives = 0
        self.sent_event = threading.Event()
        self._held: bytes | None = None
        self._t0 = clock()
        self._running = threading.Event()
        self._running.set()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    @property
    def layout(self) -> Layout:
        lay = layout_for(self.version)
        assert lay is not None  # 3.0+ (checked where the version is set)
        return lay

    def server_info(self) -> ServerInfo:
        return ServerInfo("Motive", (3, 1, 0, 0) if self.version >= (4, 1) else (2, 3, 0, 0),
                          (*self.version, 0, 0), CLOCK_HZ, self.data_port, self.mode == "multicast",
                          self.group if self.mode == "multicast" else "0.0.0.0")  # fmt: skip

    def models(self) -> bytes:
        return encode_model_def([RigidBodyDescription("head", HEAD_ID, -1, (0.0, 0.0, 0.0)),
                                 RigidBodyDescription("wand", WAND_ID, -1, (0.0, 0.0, 0.0))], self.version)  # fmt: skip

    # ------------------------------------------------------------------ commands
    def _serve_commands(self) -> None:
        for _ in range(64):
            try:
                data, addr = self.command.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(data) < 4:
                continue
            mid = struct.unpack_from("<H", data)[0]
            if mid == NAT_CONNECT and self.answer_connect:
                self.connects += 1
                self.clients[addr] = self.clock()
                self._sendto(encode_server_info(self.server_info()), addr)
            elif mid == NAT_KEEPALIVE:
                self.keepalives += 1
                if addr in self.clients:
                    self.clients[addr] = self.clock()
            elif mid == NAT_REQUEST_MODELDEF:
                self._sendto(self.models(), addr)

    def _sendto(self, data: bytes, addr) -> None:
        try:
            self.command.sendto(data, addr)
        except OSError:
            pass  # like Motive: a client that went away is not the server's problem

    def _stream(self, data: bytes) -> None:
        if self.mode == "multicast":
            self._sendto(data, (self.group, self.data_port))
        else:
            for addr in list(self.clients):
                self._sendto(data, addr)

    # ------------------------------------------------------------------ frames
    def frame_bytes(self, number: int, t: float) -> bytes:
        return encode_frame(self.frame_source(number, t, self.layout, frozenset(self.occluded)), self.version)

    def send_once(self) -> None:
        """The next frame now, as rude as configured."""
        with self._lock:
            self.frame += 1
            t = self.clock() - self._t0
            data = self.frame_bytes(self.frame, t)
            r, rng = self.rude, self.rng
            if r.garbage_every and self.frame % r.garbage_every == 0:
                self._stream(garbage(rng) if rng.random() < 0.5 else mutate(data, rng))
                self.garbage_sent += 1
            elif r.drop and rng.random() < r.drop:
                self.dropped += 1
            elif r.reorder and self._held is None and rng.random() < r.reorder:
                self._held = data  # sent after the next frame
                self.reordered += 1
            else:
                self._stream(data)
                if self._held is not None:
                    self._stream(self._held)
                    self._held = None
                if r.duplicate and rng.random() < r.duplicate:
                    self._stream(data)
                    self.duplicated += 1
            self.sent += 1
        self.sent_event.set()

    def send_raw(self, data: bytes) -> None:
        """Any bytes on the stream (to the connected clients or the group)."""
        with self._lock:
            self._stream(data)
            self.garbage_sent += 1
        self.sent_event.set()

    def restart(self, version: Version | None = None) -> None:
        """Motive restarting: frame numbers and clock from the start, unicast clients forgotten."""
        with self._lock:
            if version is not None:
                if layout_for(version) is None:
                    raise ValueError(f"NatNet emulator: version {version} is before 3.0")
                self.version = version
            self.frame = 0
            self._t0 = self.clock()
            self._held = None
            self.clients.clear()
            self.restarts += 1

    # ------------------------------------------------------------------ thread
    def start(self) -> NatNetEmulator:
        self._thread = threading.Thread(target=self._run, name="natnet-emulator", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_t = self.clock()
        while not self._stop.is_set():
            wait = max(0.0, next_t - self.clock())
            try:
                readable, _, _ = select.select([self.command], [], [], min(wait, 0.05))
            except (OSError, ValueError):
                return
            if readable:
                with self._lock:
                    self._serve_commands()
            if self.clock() < next_t:
                continue
            next_t += period
            if next_t < self.clock() - 1.0:
                next_t = self.clock()  # far behind (a stopped process): do not burst
            if self._running.is_set():
                self.send_once()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.command.close()

    def __enter__(self) -> NatNetEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# --------------------------------------------------------------------------- fuzzing
@dataclass
class FuzzResult:
    messages: int = 0
    frames: int = 0
    bodies: int = 0
    problems: int = 0
    seconds: float = 0.0
    unexpected: list[str] = field(default_factory=list)  # exceptions that escaped the decoder
    bad_bodies: list[str] = field(default_factory=list)  # bodies that should never have come out

    @property
    def ok(self) -> bool:
        return not self.unexpected and not self.bad_bodies


def fuzz_natnet(n_messages: int, seed: int = 0) -> FuzzResult:
    """Random bytes and mutated real messages (3.x and 4.1, every section) through ``decode``
    under each version and auto: nothing may escape, no tracked body may be non-finite or non-unit."""
    rng = random.Random(seed)
    out = FuzzResult()
    start = time.perf_counter()
    for k in range(n_messages):
        version = rng.choice(((3, 0), (3, 1), (4, 0), (4, 1), (4, 2)))
        lay = layout_for(version)
        assert lay is not None
        real = encode_frame(demo_frame(k, rng.uniform(0, 30), lay, frozenset({WAND_ID}) if k % 5 == 0 else frozenset()),
                            version)  # fmt: skip
        pool = (real, encode_server_info(ServerInfo("Motive", (3, 1, 0, 0), (*version, 0, 0), CLOCK_HZ, 1511)),
                encode_model_def([RigidBodyDescription("head", 1, -1, (0.0, 0.0, 0.0))], version))  # fmt: skip
        data = garbage(rng) if k % 7 == 0 else mutate(rng.choice(pool), rng)
        for v in (version, None, rng.choice(((2, 9), (3, 0), (4, 1), (9, 9)))):
            out.messages += 1
            try:
                d = decode(data, v)
            except Exception as exc:  # noqa: BLE001 (the point of fuzzing: count what escapes)
                if len(out.unexpected) < 10:
                    out.unexpected.append(f"{type(exc).__name__}: {exc} on {data[:60]!r} as {v}")
                continue
            out.problems += len(d.problems)
            if d.frame is None:
                continue
            out.frames += 1
            for b in d.frame.rigid_bodies:
                out.bodies += 1
                good = all(map(math.isfinite, (*b.pos, *b.quat))) and abs(math.hypot(*b.quat) - 1) <= 1e-3
                if b.valid and not good and len(out.bad_bodies) < 10:
                    out.bad_bodies.append(f"{b} from {data[:60]!r}")
    out.seconds = time.perf_counter() - start
    return out


# --------------------------------------------------------------------------- command line
def _version(text: str) -> Version:
    major, _, minor = text.partition(".")
    if not (major.isdigit() and minor.isdigit()) or int(major) < 3:
        raise argparse.ArgumentTypeError(
            f"expected a NatNet version 3.0 or later, e.g. 3.1 or 4.1, got {text!r}"
        )
    return int(major), int(minor)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tracking.natnet_emulator", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--version", type=_version, default=(4, 1), help="NatNet version streamed (default 4.1)")
    p.add_argument("--mode", choices=("unicast", "multicast"), default="unicast", help="default unicast")
    p.add_argument("--host", default="127.0.0.1", help="address of the command port (default 127.0.0.1)")
    p.add_argument("--command-port", type=int, default=DEFAULT_COMMAND_PORT, help="default 1510 (0: any)")
    p.add_argument(
        "--data-port", type=int, default=DEFAULT_DATA_PORT, help="multicast data port (default 1511)"
    )
    p.add_argument("--group", default=DEFAULT_MULTICAST_GROUP, help="multicast group (default 239.255.42.99)")
    p.add_argument(
        "--interface", default="127.0.0.1", help="multicast out of this interface (default loopback)"
    )
    p.add_argument("--rate", type=float, default=120.0, help="frames per second (default 120)")
    p.add_argument("--drop", type=float, default=0.0, help="probability a frame is not sent")
    p.add_argument("--reorder", type=float, default=0.0, help="probability a frame is sent after the next")
    p.add_argument("--duplicate", type=float, default=0.0, help="probability a frame is sent twice")
    p.add_argument("--garbage-every", type=int, default=0, help="garbage instead of every N-th frame")
    p.add_argument(
        "--restart-every", type=float, default=0.0, help="restart (frame numbers from 0) every S s"
    )
    p.add_argument("--occlude-every", type=float, default=0.0, help="the wand loses tracking every S s")
    p.add_argument("--occlude-for", type=float, default=1.0, help="for this long (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the rudeness")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    args = p.parse_args(argv)
    for name in ("command_port", "data_port"):
        if not 0 <= getattr(args, name) < 65536:
            p.error(f"--{name.replace('_', '-')} must be 0-65535")
    if not args.rate > 0:
        p.error(f"--rate must be > 0, got {args.rate}")
    for name in ("drop", "reorder", "duplicate"):
        if not 0 <= getattr(args, name) <= 1:
            p.error(f"--{name} must be a probability in [0, 1]")
    rude = Rudeness(args.drop, args.reorder, args.duplicate, args.garbage_every, args.seed)
    try:
        emu = NatNetEmulator(args.version, args.mode, args.host, args.command_port, args.group, args.data_port,
                             args.interface, args.rate, rude)  # fmt: skip
    except OSError as exc:
        print(
            f"NatNet emulator: cannot bind {args.host}:{args.command_port}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return 2
    target = (
        f"udp://{args.group}:{args.data_port}" if args.mode == "multicast" else "the clients that connect"
    )
    print(f"NatNet emulator: NatNet {args.version[0]}.{args.version[1]}, command port "
          f"udp://{args.host}:{emu.port}, streaming to {target} at {args.rate:g} Hz", flush=True)  # fmt: skip
    emu.start()
    start = last_restart = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            now = time.monotonic()
            if args.restart_every > 0 and now - last_restart >= args.restart_every:
                emu.restart()
                last_restart = now
            if args.occlude_every > 0:
                t = now - start
                on = t % args.occlude_every > args.occlude_every - args.occlude_for
                emu.occluded = {WAND_ID} if on else set()
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    print(f"NatNet emulator: sent {emu.sent} frames ({emu.dropped} dropped, {emu.reordered} reordered, "
          f"{emu.duplicated} duplicated, {emu.garbage_sent} garbage), {emu.connects} connects, "
          f"{emu.restarts} restarts", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
