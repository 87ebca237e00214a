"""A VRPN server emulator, written from the protocol (see tracking/vrpn.py), rude on request.

It listens on TCP (``SO_REUSEADDR``, so it can restart on the same port at once), exchanges
cookies, describes its senders and types (ids shuffled on every start, as a real server's may
differ between runs), then sends at ``rate_hz``: ``vrpn_Tracker Pos_Quat`` for every sensor of
every tracker device, a ``vrpn_Tracker Velocity`` (ignored by clients), and on change (and on
connection) ``vrpn_Button Change``/``States`` and ``vrpn_Analog Channel``. Poses move slowly
on a circle (metres, quaternions x, y, z, w) unless set with :meth:`VrpnEmulator.set_pose`.

Rudeness: :meth:`close_clients` (orderly FIN), :meth:`reset_clients` (RST: ``SO_LINGER`` 0),
:meth:`freeze` / :meth:`thaw` (stop sending, keep the sockets), :meth:`stop` / :meth:`start`
(the port refuses in between) and :meth:`restart`; :meth:`send_raw` injects bytes, :meth:`send_malformed` bad payloads. The emulator
can be started after its client. Tests wait on :meth:`wait_for`, which fails by timeout.

Command line: ``python -m tracking.vrpn_emulator --port 3883 [--rude 5]`` serves until Ctrl-C;
``--rude S`` closes, resets, freezes and restarts in turn every S seconds.

:func:`fuzz_vrpn` feeds random and mutated emulator streams through the client's parser.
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
from collections.abc import Callable
from dataclasses import dataclass, field

from tracking.vrpn import (
    ANALOG_TYPE,
    BUTTON_CHANGE_TYPE,
    BUTTON_STATES_TYPE,
    COOKIE_SIZE,
    POS_QUAT_TYPE,
    SENDER_DESCRIPTION,
    TYPE_DESCRIPTION,
    DevicePlan,
    VrpnError,
    VrpnStream,
    check_cookie,
    cookie,
    encode_analog,
    encode_button_change,
    encode_button_states,
    encode_description,
    encode_message,
    encode_pos_quat,
)

VELOCITY_TYPE = "vrpn_Tracker Velocity"
CONTROL_SENDER = "VRPN Control"
GOT_CONNECTION_TYPE = "VRPN_Connection_Got_Connection"
TYPES = ("vrpn_Base ping", "vrpn_Base pong", GOT_CONNECTION_TYPE, POS_QUAT_TYPE, VELOCITY_TYPE,
         BUTTON_CHANGE_TYPE, BUTTON_STATES_TYPE, ANALOG_TYPE)  # fmt: skip
MAX_BACKLOG = 4 << 20  # bytes queued for one client before it is dropped as stuck


def moving_pose(device_index: int, sensor: int, t: float) -> tuple[tuple[float, float, float], tuple[float, ...]]:
    """A slow circle per sensor (m) and a turn about y, as a unit quaternion (x, y, z, w)."""
    a = 0.5 * t + 0.7 * sensor + 1.3 * device_index
    pos = (0.3 * math.cos(a) + 0.1 * sensor, 1.6 - 0.4 * sensor, 0.3 * math.sin(a))
    h = 0.5 * a
    return pos, (0.0, math.sin(h), 0.0, math.cos(h))


@dataclass
class Session:
    """What one connection is sent, as bytes: pure, so the fuzzer can use the same streams."""

    trackers: dict[str, int]  # device -> number of sensors
    buttons: str = ""
    analog: str = ""
    shuffle: int = 0  # id permutation seed (a new one per server start)
    seq: int = 0
    sender_ids: dict[str, int] = field(default_factory=dict)
    type_ids: dict[str, int] = field(default_factory=dict)
    clock: Callable[[], float] = time.time  # the message time stamps (s)

    def _now(self) -> tuple[int, int]:
        t = self.clock()
        return int(t), int((t % 1.0) * 1e6)

    def __post_init__(self) -> None:
        names = [CONTROL_SENDER, *self.trackers, *(d for d in (self.buttons, self.analog) if d)]
        senders = list(dict.fromkeys(names))
        rng = random.Random(self.shuffle)
        ids = rng.sample(range(len(senders) + 8), len(senders))
        self.sender_ids = dict(zip(senders, ids, strict=True))
        tids = rng.sample(range(len(TYPES) + 8), len(TYPES))
        self.type_ids = dict(zip(TYPES, tids, strict=True))

    def _msg(self, sender: str, kind: str, payload: bytes) -> bytes:
        self.seq += 1
        s, us = self._now()
        return encode_message(self.sender_ids[sender], self.type_ids[kind], payload, s, us, self.seq)

    def greeting(self, mask_states: list[int], axes: list[float]) -> bytes:
        """Descriptions, "got connection", the buttons' states and the analog channels."""
        out = [encode_description(i, SENDER_DESCRIPTION, n) for n, i in self.sender_ids.items()]
        out += [encode_description(i, TYPE_DESCRIPTION, n) for n, i in self.type_ids.items()]
        out.append(self._msg(CONTROL_SENDER, GOT_CONNECTION_TYPE, b""))
        if self.buttons:
            out.append(self.button_states(mask_states))
        if self.analog:
            out.append(self.analog_channels(axes))
        return b"".join(out)

    def poses(self, t: float, fixed: dict[tuple[str, int], tuple]) -> bytes:
        s, us = self._now()
        out = []
        for d, (device, n) in enumerate(self.trackers.items()):
            for k in range(n):
                pos, quat = fixed.get((device, k)) or moving_pose(d, k, t)
                self.seq += 1
                out.append(encode_pos_quat(self.sender_ids[device], self.type_ids[POS_QUAT_TYPE], k, pos, quat,
                                           s, us, self.seq))  # fmt: skip
            if n:
                out.append(self._msg(device, VELOCITY_TYPE, struct.pack(">ii8d", 0, 0, *(0.0,) * 7, 0.01)))
        return b"".join(out)

    def button_change(self, button: int, state: int) -> bytes:
        s, us = self._now()
        self.seq += 1
        return encode_button_change(self.sender_ids[self.buttons], self.type_ids[BUTTON_CHANGE_TYPE], button, state,
                                    s, us, self.seq)  # fmt: skip

    def malformed(self) -> bytes:
        return self._msg(self.buttons, BUTTON_CHANGE_TYPE, b"\0\0\0\1\0")

    def button_states(self, states: list[int]) -> bytes:
        s, us = self._now()
        self.seq += 1
        return encode_button_states(self.sender_ids[self.buttons], self.type_ids[BUTTON_STATES_TYPE], states,
                                    s, us, self.seq)  # fmt: skip

    def analog_channels(self, values: list[float]) -> bytes:
        s, us = self._now()
        self.seq += 1
        return encode_analog(self.sender_ids[self.analog], self.type_ids[ANALOG_TYPE], values, s, us, self.seq)


class _Client:
    def __init__(self, sock: socket.socket, session: Session):
        self.sock, self.session = sock, session
        self.inbox = b""
        self.outbox = bytearray(cookie())
        self.ready = False  # cookies exchanged


class VrpnEmulator:
    """A VRPN server on ``host:port`` (port 0: any free one, kept across restarts)."""

    def __init__(
        self,
        port: int = 0,
        host: str = "127.0.0.1",
        trackers: dict[str, int] | None = None,
        buttons: str = "Wand0",
        analog: str = "Wand0",
        n_buttons: int = 4,
        n_channels: int = 2,
        rate_hz: float = 200.0,
        start: bool = True,
    ):
        self.host, self.port = host, port
        self.trackers = dict(trackers) if trackers is not None else {"Tracker0": 2}
        self.buttons, self.analog = buttons, analog
        self.rate_hz = rate_hz
        self.states = [0] * n_buttons
        self.axes = [0.0] * n_channels
        self.fixed: dict[tuple[str, int], tuple] = {}
        self.frozen = False
        self.starts = 0
        self.accepted = 0  # TCP connections accepted, ever
        self.handshakes = 0  # cookies exchanged, ever
        self.reports = 0  # Pos_Quat messages sent
        self._clients: list[_Client] = []
        self._listener: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._t0 = time.monotonic()
        if start:
            self.start()

    # -- life cycle

    def start(self) -> None:
        """Listen (again) on the same port; a no-op while running."""
        with self._lock:
            if self._running:
                return
            ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            ls.bind((self.host, self.port))
            ls.listen(8)
            ls.setblocking(False)
            self.port = ls.getsockname()[1]
            self._listener = ls
            self.starts += 1
            self._running = True
            self.frozen = False
            self._thread = threading.Thread(target=self._loop, name=f"vrpn-emulator:{self.port}", daemon=True)
            self._thread.start()
            self._changed.notify_all()

    def stop(self) -> None:
        """Close every connection (orderly) and the listener: connections are then refused."""
        with self._lock:
            self._running = False
            thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(5.0)
        with self._lock:
            self._drop_all(reset=False)
            if self._listener is not None:
                self._listener.close()
                self._listener = None
            self._thread = None
            self._changed.notify_all()

    def restart(self) -> None:
        self.stop()
        self.start()

    close = stop

    def __enter__(self) -> VrpnEmulator:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- rudeness

    def close_clients(self) -> int:
        """Orderly close (FIN) of every connection; keeps listening. Returns how many."""
        with self._lock:
            return self._drop_all(reset=False)

    def reset_clients(self) -> int:
        """Reset (RST) every connection; keeps listening. Returns how many."""
        with self._lock:
            return self._drop_all(reset=True)

    def freeze(self) -> None:
        """Stop sending (and reading, and accepting) but keep every socket open."""
        with self._lock:
            self.frozen = True

    def thaw(self) -> None:
        with self._lock:
            self.frozen = False
            self._changed.notify_all()

    def send_raw(self, data: bytes) -> None:
        """Queue raw bytes to every connected client (to break the protocol on purpose)."""
        with self._lock:
            for c in self._clients:
                if c.ready:
                    c.outbox += data

    def send_malformed(self, n: int = 1) -> None:
        """Queue ``n`` well framed ``vrpn_Button Change`` messages with a 5-byte payload (8 is right)."""
        with self._lock:
            for c in self._clients:
                if c.ready and self.buttons:
                    c.outbox += b"".join(c.session.malformed() for _ in range(n))

    # -- what it serves

    def set_pose(self, device: str, sensor: int, pos, quat) -> None:
        with self._lock:
            self.fixed[(device, sensor)] = (tuple(pos), tuple(quat))

    def set_button(self, button: int, pressed: bool) -> None:
        with self._lock:
            if button >= len(self.states):
                self.states += [0] * (button + 1 - len(self.states))
            self.states[button] = int(bool(pressed))
            for c in self._clients:
                if c.ready and self.buttons:
                    c.outbox += c.session.button_change(button, self.states[button])

    def set_axes(self, values) -> None:
        with self._lock:
            self.axes = [float(v) for v in values]
            for c in self._clients:
                if c.ready and self.analog:
                    c.outbox += c.session.analog_channels(self.axes)

    @property
    def clients(self) -> int:
        """Connections that finished the cookie exchange and are still open."""
        with self._lock:
            return sum(c.ready for c in self._clients)

    def wait_for(self, predicate: Callable[[VrpnEmulator], bool], timeout: float = 5.0) -> bool:
        """Wait until ``predicate(self)`` holds (re-checked on every change and every tick)."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while not predicate(self):
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._changed.wait(min(left, 0.05))
        return True

    # -- the server loop

    def _drop_all(self, reset: bool) -> int:
        n = len(self._clients)
        for c in self._clients:
            self._close(c, reset)
        self._clients = []
        self._changed.notify_all()
        return n

    @staticmethod
    def _close(c: _Client, reset: bool) -> None:
        try:
            if reset:
                c.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            else:
                c.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        c.sock.close()

    def _session(self) -> Session:
        return Session(self.trackers, self.buttons, self.analog, shuffle=self.starts)

    def _loop(self) -> None:
        period = 1.0 / self.rate_hz
        next_tick = time.monotonic()
        while True:
            with self._lock:
                if not self._running:
                    return
                listener = self._listener
                frozen = self.frozen
                reading = [] if frozen or listener is None else [listener] + [c.sock for c in self._clients]
                writing = [] if frozen else [c.sock for c in self._clients if c.outbox]
            timeout = max(0.0, min(next_tick - time.monotonic(), 0.05))
            try:
                r, w, _ = select.select(reading, writing, [], timeout) if reading or writing else ([], [], [])
            except (OSError, ValueError):  # a socket closed under us by a rude call: look again
                continue
            if not (reading or writing):
                time.sleep(timeout)
            with self._lock:
                if not self._running:
                    return
                if self.frozen:
                    next_tick = time.monotonic() + period
                    continue
                if listener in r:
                    self._accept()
                for c in list(self._clients):
                    if c.sock in r:
                        self._receive(c)
                    if c in self._clients and c.sock in w:
                        self._send(c)
                if time.monotonic() >= next_tick:
                    next_tick += period
                    if next_tick < time.monotonic():
                        next_tick = time.monotonic() + period
                    self._tick()
                    self._changed.notify_all()

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            sock, _ = self._listener.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._clients.append(_Client(sock, self._session()))
        self.accepted += 1
        self._changed.notify_all()

    def _remove(self, c: _Client, reset: bool = False) -> None:
        if c in self._clients:
            self._clients.remove(c)
            self._close(c, reset)
            self._changed.notify_all()

    def _receive(self, c: _Client) -> None:
        try:
            data = c.sock.recv(4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._remove(c)
            return
        if not data:
            self._remove(c)
            return
        if c.ready:
            return  # a client's own messages are not needed
        c.inbox += data
        if len(c.inbox) >= COOKIE_SIZE:
            try:
                check_cookie(c.inbox[:COOKIE_SIZE])
            except VrpnError:
                self._remove(c)
                return
            c.ready = True
            c.outbox += c.session.greeting(self.states, self.axes)
            self.handshakes += 1
            self._changed.notify_all()

    def _send(self, c: _Client) -> None:
        try:
            n = c.sock.send(c.outbox)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._remove(c)
            return
        del c.outbox[:n]

    def _tick(self) -> None:
        t = time.monotonic() - self._t0
        for c in list(self._clients):
            if not c.ready:
                continue
            c.outbox += c.session.poses(t, self.fixed)
            self.reports += sum(self.trackers.values())
            if len(c.outbox) > MAX_BACKLOG:
                self._remove(c)
            elif c.outbox:
                self._send(c)


# --------------------------------------------------------------------------- fuzzing


@dataclass
class FuzzReport:
    bytes: int = 0
    parsed: int = 0  # bytes the parser took in before the stream ended or broke
    streams: int = 0
    messages: int = 0
    records: int = 0
    vrpn_errors: int = 0  # the documented error: the stream is broken, a client reconnects
    dropped: int = 0  # malformed payloads dropped and counted by the decoder
    unexpected: list[str] = field(default_factory=list)  # anything else: must stay empty
    invalid_records: int = 0  # records that would fail TrackerSample.validate: must stay 0


def emulator_stream(rng: random.Random, ticks: int = 40) -> bytes:
    """A real session's bytes as a client receives them: cookie, greeting, poses, buttons, axes."""
    stamps = iter(range(1_000_000_000, 2_000_000_000))
    session = Session({"Tracker0": 2, "Wand0": 1}, "Wand0", "Wand0", shuffle=rng.randrange(1 << 30),
                      clock=lambda: next(stamps) * 0.001)  # fmt: skip
    parts = [cookie(), session.greeting([0, 1, 0, 0], [0.0, 0.5])]
    for k in range(ticks):
        parts.append(session.poses(0.01 * k, {}))
        roll = rng.random()
        if roll < 0.2:
            parts.append(session.button_change(rng.randrange(40), rng.randrange(2)))
        elif roll < 0.3:
            parts.append(session.button_states([rng.randrange(2) for _ in range(rng.randrange(40))]))
        elif roll < 0.45:
            parts.append(session.analog_channels([rng.uniform(-1, 1) for _ in range(rng.randrange(20))]))
    return b"".join(parts)


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 1, 2, 3, 8))):
        op = rng.randrange(7)
        i = rng.randrange(len(b)) if b else 0
        if op == 0 and b:  # flip a byte
            b[i] = rng.randrange(256)
        elif op == 1:  # insert junk
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 16)))
        elif op == 2 and b:  # delete a run
            del b[i : i + rng.randrange(1, 32)]
        elif op == 3 and len(b) > 8:  # an extreme 32-bit value where a field may be
            j = i - i % 4
            b[j : j + 4] = struct.pack(">I", rng.choice((0, 1, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF, 24, 25)))
        elif op == 4 and len(b) > 16:  # an extreme double where a field may be
            j = i - i % 8
            v = rng.choice((math.nan, math.inf, -math.inf, 1e308, -0.0, 5e-324, 2.0**31, 129.0, 3.5))
            b[j : j + 8] = struct.pack(">d", v)
        elif op == 5:  # truncate
            del b[i:]
        elif op == 6 and b:  # duplicate a slice
            k = rng.randrange(len(b))
            b[i:i] = b[k : k + rng.randrange(1, 200)]
    return bytes(b)


def _payload_fuzz(rng: random.Random) -> bytes:
    session = Session({"Tracker0": 2, "Wand0": 1}, "Wand0", "Wand0", shuffle=rng.randrange(1 << 30),
                      clock=lambda: 1.5)  # fmt: skip
    parts = [cookie(), session.greeting([1, 0], [0.25])]
    senders, types = list(session.sender_ids.values()), list(session.type_ids.values())
    for _ in range(rng.randrange(1, 30)):
        sender = rng.choice(senders) if rng.random() < 0.9 else rng.randrange(-8, 2100)
        kind = rng.choice(types) if rng.random() < 0.9 else rng.randrange(-8, 2100)
        shape = rng.random()
        if shape < 0.3:  # a count then that many (or one off) 4- or 8-byte values
            n = rng.choice((0, 1, 2, 31, 32, 33, 128, 129, 256, 257, -1, 1 << 31))
            if rng.random() < 0.5:
                head = struct.pack(">d", float(n) + rng.choice((0.0, 0.0, 0.5)))
                body = b"".join(struct.pack(">d", rng.choice((0.1, -1.0, math.nan, math.inf, 1e300)))
                                for _ in range(max(0, min(n, 300) + rng.choice((0, 0, -1, 1)))))  # fmt: skip
            else:
                head = struct.pack(">i", n if -(1 << 31) <= n < (1 << 31) else -1)
                body = b"".join(struct.pack(">i", rng.choice((0, 1, -1, 7)))
                                for _ in range(max(0, min(n, 300) + rng.choice((0, 0, -1, 1)))))  # fmt: skip
            payload = head + body
        elif shape < 0.5:  # a Pos_Quat-sized payload with extreme values
            vals = [rng.choice((0.0, 1.0, -1.0, math.nan, math.inf, 1e308, 1e-320, 0.5)) for _ in range(7)]
            payload = struct.pack(">ii7d", rng.choice((0, 1, 2, -1, 1 << 30)), 0, *vals)
        else:
            payload = bytes(rng.randrange(256) for _ in range(rng.choice((0, 1, 4, 7, 8, 9, 12, 64, 65, 100))))
        parts.append(encode_message(sender, kind, payload, rng.randrange(-5, 5), rng.randrange(-5, 2_000_000)))
    return b"".join(parts)


def fuzz_vrpn(n_bytes: int, seed: int = 0, plan: DevicePlan | None = None) -> FuzzReport:
    """Feed ``n_bytes`` of random and mutated emulator streams, in random-size chunks, through
    :class:`tracking.vrpn.VrpnStream` (cookie check, framing, descriptions, every decoder).

    A :class:`VrpnError` ends that stream (a client would reconnect); any other exception, and any
    record a TrackerSample would refuse, is counted in the report, which should show none."""
    from cave.geometry.samples import SampleError, TrackerSample

    rng = random.Random(seed)
    plan = plan or DevicePlan({("Tracker0", 0): 1, ("Wand0", 0): 2}, "Tracker0", 2, "Wand0", "Wand0",
                              {1: "head", 2: "wand"})  # fmt: skip
    report = FuzzReport()
    real = [emulator_stream(rng, ticks=rng.randrange(2, 12)) for _ in range(16)]
    while report.bytes < n_bytes:
        kind = rng.random()
        if kind < 0.35:  # well framed messages of the known types with random payloads: the decoders
            data = _payload_fuzz(rng)
            expect_cookie = True
        elif kind < 0.45:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 1024)))
            expect_cookie = rng.random() < 0.5
        elif kind < 0.55:  # a good prefix, then random bytes: the framing and decoders see junk
            base = real[rng.randrange(len(real))]
            cut = rng.randrange(len(base))
            data = base[:cut] + bytes(rng.randrange(256) for _ in range(rng.randrange(1, 2048)))
            expect_cookie = True
        else:
            data = _mutate(rng, real[rng.randrange(len(real))])
            expect_cookie = True
        if rng.random() < 0.05:
            real[rng.randrange(len(real))] = emulator_stream(rng, ticks=rng.randrange(2, 12))
        report.bytes += len(data)
        report.streams += 1
        stream = VrpnStream(plan, expect_cookie=expect_cookie)
        i = 0
        try:
            while i < len(data):
                n = rng.choice((1, 7, 24, 64, 500, 4096, 65536))
                report.parsed += len(data[i : i + n])
                for r in stream.feed(data[i : i + n]):
                    report.records += 1
                    try:
                        TrackerSample(0.0, "x", r.pos, r.quat, r.buttons, r.axes).validate()
                    except SampleError:
                        report.invalid_records += 1
                i += n
        except VrpnError:
            report.vrpn_errors += 1
        except Exception as exc:  # noqa: BLE001 - the point is to count what should never happen
            report.unexpected.append(f"{type(exc).__name__}: {exc}")
        report.messages += stream.messages
        report.dropped += stream.decoder.dropped
    return report


# --------------------------------------------------------------------------- command line


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tracking.vrpn_emulator", description=__doc__.splitlines()[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=3883)
    p.add_argument("--rate", type=float, default=100.0, help="reports per second per sensor")
    p.add_argument("--tracker", action="append", default=None, metavar="NAME:SENSORS",
                   help="tracker device and its sensor count (default Tracker0:2); repeat for more")  # fmt: skip
    p.add_argument("--buttons", default="Wand0", help="vrpn_Button device ('' for none)")
    p.add_argument("--analog", default="Wand0", help="vrpn_Analog device ('' for none)")
    p.add_argument("--press-every", type=float, default=2.0, help="toggle button 0 every S seconds (0: never)")
    p.add_argument("--rude", type=float, default=0.0, help="close, reset, freeze, restart in turn every S s")
    a = p.parse_args(argv)
    trackers: dict[str, int] = {}
    for spec in a.tracker or ["Tracker0:2"]:
        name, _, count = spec.partition(":")
        if not name or not (count or "1").isdigit():
            p.error(f"--tracker {spec!r}: expected NAME:SENSORS, e.g. Tracker0:2")
        trackers[name] = int(count or "1")
    try:
        emu = VrpnEmulator(a.port, a.host, trackers, a.buttons, a.analog, rate_hz=a.rate)
    except OSError as exc:
        print(f"vrpn_emulator: cannot listen on {a.host}:{a.port}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(f"VRPN emulator on {a.host}:{emu.port}: {', '.join(trackers)}"
          f"{', buttons ' + a.buttons if a.buttons else ''}{', analog ' + a.analog if a.analog else ''}")  # fmt: skip
    acts = [("close", emu.close_clients), ("reset", emu.reset_clients), ("freeze", emu.freeze),
            ("thaw", emu.thaw), ("restart", emu.restart)]  # fmt: skip
    t0 = time.monotonic()
    next_press = t0 + a.press_every if a.press_every > 0 else math.inf
    next_rude = t0 + a.rude if a.rude > 0 else math.inf
    k = 0
    try:
        while True:
            now = time.monotonic()
            time.sleep(max(0.0, min(next_press, next_rude, now + 1.0) - now))
            now = time.monotonic()
            if now >= next_press:
                emu.set_button(0, not emu.states[0])
                emu.set_axes([math.sin(now - t0), math.cos(now - t0)] + emu.axes[2:])
                next_press += a.press_every
            if now >= next_rude:
                name, act = acts[k % len(acts)]
                act()
                print(f"{now - t0:8.1f} s  {name}", flush=True)
                k += 1
                next_rude += a.rude
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
