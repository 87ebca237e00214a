"""A DTrack2 UDP sender written from the output format, for tests, dry runs and fuzzing.

    python -m tracking.dtrack_emulator [--host 127.0.0.1] [--port 5000] [--rate 60]
        [--start-after S] [--pause-every S --pause-for S] [--garbage-every N] [--old-flystick]
        [--occlude-every S --occlude-for S] [--duration S]

sends one datagram per frame (``fr``, ``ts``, ``6dcal``, ``6d`` with the head as body 0,
``6df2`` (or the old ``6df``) with the wand as Flystick 0, ``3d`` with one marker) of the demo
motion (:mod:`tracking.demo`). Units as DTrack sends them: mm, column-major rotation matrices,
``ts`` in seconds since 00:00 UTC. While the Flystick is occluded it is sent as DTrack does:
quality -1, position and matrix zero, buttons still valid.

In-process: :class:`DTrackEmulator` sends from a thread, can start late (``start_after_s``),
:meth:`~DTrackEmulator.pause` / :meth:`~DTrackEmulator.resume`, send garbage
(:meth:`~DTrackEmulator.send_garbage`, or every N-th datagram), and sets :attr:`sent_event`
after each datagram so tests wait on it instead of sleeping. :func:`encode_datagram` is the
pure encoder; :func:`fuzz_dtrack` feeds random and mutated datagrams through
:func:`tracking.dtrack.parse_dtrack` (the benchmark calls it with 10^6 bytes).
"""

from __future__ import annotations

import argparse
import datetime
import math
import random
import socket
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from tracking.dtrack import (
    FLYSTICK_BASE,
    MARKER_BASE,
    MAX_BODY_ID,
    MAX_FLYSTICK_AXES,
    MAX_FLYSTICK_ID,
    MAX_MARKER_ID,
    MAX_POSITION_MM,
    DTrackError,
    parse_dtrack,
)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Body:
    """One 6d body, Flystick or marker as DTrack would report it (position in m)."""

    id: int
    pos: Vec3  # m (sent as mm)
    quat: Quat = (0.0, 0.0, 0.0, 1.0)  # x, y, z, w
    quality: float = 1.0  # < 0: not tracked
    buttons: int = 0  # Flysticks: bit i = button i
    axes: tuple[float, ...] = (0.0, 0.0)  # Flysticks: joystick, -1 .. 1


def column_major(q: Quat) -> list[float]:
    """b0..b8 of the rotation of unit quaternion ``q`` (x, y, z, w): R = [[b0 b3 b6], ...]."""
    x, y, z, w = q
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )
    return [rows[i][j] for j in range(3) for i in range(3)]


def _mm(pos: Vec3) -> str:
    return " ".join(f"{v * 1000.0:.3f}" for v in pos)


def _pose(b: Body) -> tuple[str, str]:
    if b.quality < 0:  # DTrack's dummy pose for an untracked Flystick
        return "0.000 0.000 0.000", " ".join(["0.000000"] * 9)
    return _mm(b.pos), " ".join(f"{v:.6f}" for v in column_major(b.quat))


def line_6d(bodies: Sequence[Body]) -> str:
    tracked = [b for b in bodies if b.quality >= 0]  # DTrack omits untracked bodies from 6d
    blocks = [f"[{b.id} {b.quality:.3f}][{_pose(b)[0]} 0.0000 0.0000 0.0000][{_pose(b)[1]}]" for b in tracked]
    return f"6d {len(tracked)} " + " ".join(blocks)


def line_6df2(sticks: Sequence[Body], n_buttons: int = 8) -> str:
    blocks = []
    for b in sticks:
        pos, rot = _pose(b)
        controls = " ".join([str(b.buttons & ((1 << n_buttons) - 1))] + [f"{v:.3f}" for v in b.axes])
        blocks.append(f"[{b.id} {b.quality:.3f} {n_buttons} {len(b.axes)}][{pos}][{rot}][{controls}]")
    return f"6df2 {len(sticks)} {len(sticks)} " + " ".join(blocks)


def line_6df(sticks: Sequence[Body]) -> str:
    blocks = []
    for b in sticks:
        pos, rot = _pose(b)
        bt = b.buttons & 0x0F  # switches; the joystick travels as bits 4..7
        x, y = (tuple(b.axes) + (0.0, 0.0))[:2]
        bt |= (0x20 if x < -0.5 else 0x80 if x > 0.5 else 0) | (0x10 if y < -0.5 else 0x40 if y > 0.5 else 0)
        blocks.append(f"[{b.id} {b.quality:.3f} {bt}][{pos} 0.0000 0.0000 0.0000][{rot}]")
    return f"6df {len(sticks)} " + " ".join(blocks)


def line_3d(markers: Sequence[Body]) -> str:
    tracked = [m for m in markers if m.quality >= 0]
    return f"3d {len(tracked)} " + " ".join(f"[{m.id} {m.quality:.3f}][{_mm(m.pos)}]" for m in tracked)


def encode_datagram(
    frame: int,
    timestamp: float,
    bodies: Sequence[Body] = (),
    flysticks: Sequence[Body] = (),
    markers: Sequence[Body] = (),
    old_flystick: bool = False,
) -> bytes:
    """One DTrack datagram (CR LF line ends, as DTrack2 sends them)."""
    lines = [f"fr {frame}", f"ts {timestamp:.6f}", f"6dcal {len(bodies) + len(flysticks)}"]
    if bodies:
        lines.append(line_6d(bodies))
    if flysticks:
        lines.append(line_6df(flysticks) if old_flystick else line_6df2(flysticks))
    if markers:
        lines.append(line_3d(markers))
    return ("\r\n".join(lines) + "\r\n").encode("ascii")


def demo_frame(t: float, occluded: bool = False) -> tuple[list[Body], list[Body], list[Body]]:
    """Head (body 0), wand (Flystick 0) and one marker of the demo motion at ``t`` s."""
    from tracking.demo import truth

    poses = truth(t % 30.0)
    head, wand = poses["head"], poses["wand"]
    stick = Body(0, wand.pos, wand.quat, -1.0 if occluded else 1.0, wand.buttons, (0.0, 0.0))
    return [Body(0, head.pos, head.quat)], [stick], [Body(1, (0.0, 0.0, 0.05))]


def seconds_of_day() -> float:
    now = datetime.datetime.now(datetime.UTC)
    return now.hour * 3600 + now.minute * 60 + now.second + now.microsecond / 1e6


class DTrackEmulator:
    """Sends DTrack datagrams to ``host:port`` at ``rate_hz`` from a thread.

    ``frame_source(t) -> (bodies, flysticks, markers)`` gives what to send at ``t`` s after the
    first datagram (default: the demo motion). ``garbage_every`` > 0 replaces every N-th
    datagram by garbage: the ``garbage_pool`` datagrams in turn, or random bytes. ``occluded`` (attribute) sends the Flystick as untracked.
    """

    def __init__(
        self,
        port: int,
        host: str = "127.0.0.1",
        rate_hz: float = 60.0,
        start_after_s: float = 0.0,
        old_flystick: bool = False,
        garbage_every: int = 0,
        garbage_pool: Sequence[bytes] = (),
        frame_source: Callable[[float], tuple[list[Body], list[Body], list[Body]]] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not rate_hz > 0:
            raise ValueError(f"DTrack emulator: rate must be > 0 Hz, got {rate_hz}")
        self.address = (host, port)
        self.rate_hz, self.start_after_s, self.old_flystick = rate_hz, start_after_s, old_flystick
        self.garbage_every, self.garbage_pool = garbage_every, tuple(garbage_pool)
        self.clock = clock
        self.occluded = False
        self.buttons_override: int | None = None
        self.frame_source = frame_source or demo_frame
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.frame = 0
        self.sent = 0
        self.garbage_sent = 0
        self.sent_event = threading.Event()  # set after every datagram; tests clear and wait
        self._running = threading.Event()
        self._running.set()
        self._stop = threading.Event()
        self._t0: float | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    def datagram(self, t: float) -> bytes:
        bodies, sticks, markers = self.frame_source(t)
        if self.buttons_override is not None:
            sticks = [Body(s.id, s.pos, s.quat, s.quality, self.buttons_override, s.axes) for s in sticks]
        if self.occluded:
            sticks = [Body(s.id, s.pos, s.quat, -1.0, s.buttons, s.axes) for s in sticks]
        return encode_datagram(self.frame, seconds_of_day(), bodies, sticks, markers, self.old_flystick)

    def send_once(self) -> None:
        """Send the next datagram now (garbage when ``garbage_every`` says so)."""
        with self._lock:
            now = self.clock()
            if self._t0 is None:
                self._t0 = now
            self.frame += 1
            if self.garbage_every and self.frame % self.garbage_every == 0:
                pool = self.garbage_pool
                self._send(
                    pool[self.garbage_sent % len(pool)] if pool else garbage(random.Random(self.frame))
                )
                self.garbage_sent += 1
            else:
                self._send(self.datagram(now - self._t0))
            self.sent += 1
        self.sent_event.set()

    def send_garbage(self, data: bytes | None = None) -> None:
        with self._lock:
            self._send(garbage(random.Random(self.sent)) if data is None else data)
            self.garbage_sent += 1
        self.sent_event.set()

    def _send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.address)
        except OSError:
            pass  # like DTrack: nobody listening is not the sender's problem

    def start(self) -> DTrackEmulator:
        self._thread = threading.Thread(target=self._run, name="dtrack-emulator", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        if self._stop.wait(self.start_after_s):
            return
        period = 1.0 / self.rate_hz
        next_t = self.clock()
        while not self._stop.is_set():
            if not self._running.is_set():
                self._running.wait(0.1)
                next_t = self.clock()
                continue
            self.send_once()
            next_t += period
            self._stop.wait(max(0.0, next_t - self.clock()))

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        self._stop.set()
        self._running.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.sock.close()

    def __enter__(self) -> DTrackEmulator:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# --------------------------------------------------------------------------- fuzzing
NASTY_TOKENS = (
    "nan", "inf", "-inf", "1e60", "-1e60", "1e309", "-1", "-0", "0", "1.5", "99", "899", "2147483647",
    "4294967296", "99999999999", "9" * 400, "1e-320", "", "[", "]", "[]", "x", "0x10", "1_0", "+1", "\x00", "\xff",
)  # fmt: skip


def garbage(rng: random.Random, size: int | None = None) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200) if size is None else size))


def _real_datagram(rng: random.Random) -> bytes:
    t = rng.uniform(0.0, 30.0)
    bodies, sticks, markers = demo_frame(t, occluded=rng.random() < 0.3)
    extra = [
        Body(k, (rng.uniform(-3, 3), rng.uniform(0, 3), rng.uniform(-3, 3)))
        for k in range(1, rng.randrange(1, 4))
    ]
    sticks = [Body(s.id, s.pos, s.quat, s.quality, rng.randrange(256), (rng.uniform(-1, 1), rng.uniform(-1, 1)))
              for s in sticks]  # fmt: skip
    return encode_datagram(rng.randrange(2**32), rng.uniform(0, 86400), bodies + extra, sticks, markers,
                           old_flystick=rng.random() < 0.3)  # fmt: skip


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One of: byte flips, a nasty token in place of a number, truncation, insertion,
    deletion, a duplicated or removed block, two datagrams spliced."""
    b = bytearray(data)
    how = rng.randrange(7)
    if how == 0 and b:
        for _ in range(rng.randrange(1, 6)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    elif how == 1:
        text = b.decode("latin-1")
        spots = [i for i in range(1, len(text)) if text[i - 1] in " [" and text[i] not in " []"]
        for _ in range(rng.randrange(1, 4)):
            if not spots:
                break
            i = rng.choice(spots)
            j = i
            while j < len(text) and text[j] not in " []\r\n":
                j += 1
            text = text[:i] + rng.choice(NASTY_TOKENS) + text[j:]
            spots = [k for k in range(1, len(text)) if text[k - 1] in " [" and text[k] not in " []"]
        b = bytearray(text.encode("latin-1", errors="replace"))
    elif how == 2:
        b = b[: rng.randrange(len(b) + 1)]
    elif how == 3:
        i = rng.randrange(len(b) + 1)
        b[i:i] = garbage(rng, rng.randrange(1, 12))
    elif how == 4 and b:
        i = rng.randrange(len(b))
        del b[i : i + rng.randrange(1, 12)]
    elif how == 5:
        text = b.decode("latin-1")
        starts = [i for i, c in enumerate(text) if c == "["]
        if starts:
            i = rng.choice(starts)
            j = text.find("]", i)
            j = len(text) if j < 0 else j + 1
            text = text[:i] + text[i:j] * rng.randrange(0, 3) + text[j:]
        b = bytearray(text.encode("latin-1"))
    else:
        other = _real_datagram(rng)
        b = b[: rng.randrange(len(b) + 1)] + other[rng.randrange(len(other) + 1) :]
    return bytes(b)


def record_problem(r) -> str | None:
    """Why a decoded record could not have come from DTrack (None if it could)."""
    s = r.station
    if not (1 <= s <= MAX_BODY_ID + 1 or FLYSTICK_BASE + 1 <= s <= FLYSTICK_BASE + MAX_FLYSTICK_ID + 1
            or MARKER_BASE + 1 <= s <= MARKER_BASE + MAX_MARKER_ID + 1):  # fmt: skip
        return f"station {s} out of range"
    values = (*r.pos, *r.quat, *r.axes)
    if not all(isinstance(v, float) and math.isfinite(v) for v in values):
        return f"station {s}: non-finite value"
    if any(abs(v) > MAX_POSITION_MM / 1000.0 for v in r.pos):
        return f"station {s}: position beyond range"
    if abs(math.sqrt(sum(q * q for q in r.quat)) - 1.0) > 1e-9:
        return f"station {s}: quaternion not unit"
    if not (isinstance(r.buttons, int) and 0 <= r.buttons < 2**32):
        return f"station {s}: buttons {r.buttons!r}"
    if len(r.axes) > MAX_FLYSTICK_AXES or any(abs(v) > 1.0 for v in r.axes):
        return f"station {s}: axes {r.axes!r}"
    return None


@dataclass
class FuzzResult:
    bytes_fed: int = 0
    datagrams: int = 0
    records: int = 0
    dropped: int = 0
    dtrack_errors: int = 0
    unexpected: list[str] = field(default_factory=list)  # exceptions other than DTrackError
    bad_records: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.unexpected and not self.bad_records


def fuzz_dtrack(n_bytes: int, seed: int = 0) -> FuzzResult:
    """Feed about ``n_bytes`` of random and mutated datagrams through ``parse_dtrack``."""
    rng = random.Random(seed)
    out = FuzzResult()
    start = time.perf_counter()
    while out.bytes_fed < n_bytes:
        data = garbage(rng) if rng.random() < 0.1 else mutate(_real_datagram(rng), rng)
        if rng.random() < 0.05:
            data = _real_datagram(rng)  # some intact ones too
        out.bytes_fed += len(data)
        out.datagrams += 1
        try:
            frame = parse_dtrack(data)
        except DTrackError:
            out.dtrack_errors += 1
            continue
        except Exception as exc:  # noqa: BLE001 (the point of fuzzing: count what escapes)
            if len(out.unexpected) < 10:
                out.unexpected.append(f"{type(exc).__name__}: {exc} on {data[:80]!r}")
            continue
        out.records += len(frame.records)
        out.dropped += frame.dropped
        for r in frame.records:
            why = record_problem(r)
            if why and len(out.bad_records) < 10:
                out.bad_records.append(f"{why} from {data[:80]!r}")
    out.seconds = time.perf_counter() - start
    return out


# --------------------------------------------------------------------------- command line
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m tracking.dtrack_emulator", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--host", default="127.0.0.1", help="where to send (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=5000, help="UDP port (default 5000)")
    p.add_argument("--rate", type=float, default=60.0, help="datagrams per second (default 60)")
    p.add_argument(
        "--start-after", type=float, default=0.0, help="wait this long before the first datagram (s)"
    )
    p.add_argument("--pause-every", type=float, default=0.0, help="pause the output every S seconds")
    p.add_argument("--pause-for", type=float, default=2.0, help="length of each pause (s)")
    p.add_argument("--occlude-every", type=float, default=0.0, help="occlude the Flystick every S seconds")
    p.add_argument("--occlude-for", type=float, default=1.0, help="length of each occlusion (s)")
    p.add_argument("--garbage-every", type=int, default=0, help="send garbage instead of every N-th datagram")
    p.add_argument("--old-flystick", action="store_true", help="send the Flystick as a 6df line")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    args = p.parse_args(argv)
    if not 0 < args.port < 65536:
        p.error(f"--port must be 1-65535, got {args.port}")
    if not args.rate > 0:
        p.error(f"--rate must be > 0, got {args.rate}")
    emu = DTrackEmulator(
        args.port, args.host, args.rate, args.start_after, args.old_flystick, args.garbage_every
    )
    print(f"DTrack emulator: sending to udp://{args.host}:{args.port} at {args.rate:g} Hz", flush=True)
    emu.start()
    start = time.monotonic()
    try:
        while args.duration is None or time.monotonic() - start < args.duration:
            t = time.monotonic() - start - args.start_after
            if args.pause_every > 0:
                (
                    emu.pause
                    if t > 0 and t % args.pause_every > args.pause_every - args.pause_for
                    else emu.resume
                )()
            if args.occlude_every > 0:
                emu.occluded = t > 0 and t % args.occlude_every > args.occlude_every - args.occlude_for
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        emu.stop()
    print(f"DTrack emulator: sent {emu.sent} datagrams ({emu.garbage_sent} garbage)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
