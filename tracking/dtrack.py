"""A.R.T. DTrack2 / DTRACK3 UDP output: a pure parser for one datagram, and the UDP receiver.

One datagram per tracking frame, ASCII, one line per data type, lines separated by any run of
CR / LF. Lines understood (DTrack2 manual, appendix B.2; ART's DTrackSDK parser):

    fr <n>                                        frame counter (unsigned 32 bit)
    ts <sec.usec>                                 seconds since 00:00 UTC (0 .. 86400)
    6d <n> [id qu][sx sy sz (eta theta phi)][b0..b8] ...               standard bodies
    6df <n> [id qu bt][sx sy sz (eta theta phi)][b0..b8] ...           Flystick 1 (old format)
    6df2 <ndef> <n> [id qu nbt nct][sx sy sz][b0..b8][bt.. ct..] ...   Flystick 2/3
    3d <n> [id qu][sx sy sz] ...                                       single markers

Units and conventions: positions are mm in the room (converted to m, and refused beyond
:data:`MAX_POSITION_MM`). The nine ``b`` values form the rotation matrix column-major:
``R = [[b0 b3 b6], [b1 b4 b7], [b2 b5 b8]]``; quaternions are (x, y, z, w). The angles are
informational and ignored (the manual's own 6d example has them swapped). Quality < 0 means
"not tracked": such a 6d body or marker is not reported.

Flysticks: ``6df2`` carries ``nbt`` buttons (one integer per 32 buttons, bit i = button i) and
``nct`` joystick values (-1 .. 1, clamped). ``6df`` carries one bit mask ``bt``: the Record
gets its low 8 bits as buttons and the two joystick axes the SDK derives from bits 4-7
(0x20 / 0x80: first axis -1 / +1; 0x10 / 0x40: second axis -1 / +1). DTrack reports every
defined Flystick even while it is occluded (quality -1, position and matrix zero), and its
buttons stay valid: such a Flystick gives a Record with ``pose_valid=False`` and a placeholder
pose (origin, identity); :class:`DTrackReceiver` replaces it by the last good pose.

Per body, never per datagram: a body that breaks the format (missing or extra values, a value
that is not a number, non-finite or absurd values, a matrix that is not a rotation, an id or
count that DTrack cannot send) is dropped alone, counted in :attr:`DTrackFrame.dropped` and
named in :attr:`DTrackFrame.problems`; the rest of the datagram is kept. A line whose blocks do
not form whole bodies is dropped as a whole (its bodies cannot be told apart). Unknown line
identifiers are ignored, as the format requires. A datagram in which nothing is DTrack output
at all raises :class:`DTrackError`, and so does one whose ``fr`` or ``ts`` line is malformed
(``fr x12``, ``ts 1e9``): ART's DTrackSDK drops such a datagram whole (its parser stops at the
line), so its bodies, whose frame is unknown, are not used either.

Stations: 6d body ``id`` (0 .. 98) -> station ``id + 1``; Flystick ``id`` (0 .. 898) ->
``FLYSTICK_BASE + id + 1``; 3d marker ``id`` -> ``MARKER_BASE + id + 1`` (position only).
The id ranges keep the three station ranges apart and every station within 32 bits.
"""

from __future__ import annotations

import errno
import logging
import math
import re
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from cave.files.problems import Problems
from tracking.links import Backoff, ProblemLog, SilenceWatch, wait_for
from tracking.records import LinkError, Record, TrackerError

log = logging.getLogger("cave.tracking")

FLYSTICK_BASE = 100
MARKER_BASE = 1000
MAX_BODY_ID = FLYSTICK_BASE - 2  # stations 1 .. 99
MAX_FLYSTICK_ID = MARKER_BASE - FLYSTICK_BASE - 2  # stations 101 .. 999
MAX_MARKER_ID = 2**31 - 2 - MARKER_BASE  # stations 1001 .. 2**31 - 1
MAX_COUNT = 10_000  # bodies in one line: far above what fits a 64 KiB datagram's worth of targets
MAX_FLYSTICK_BUTTONS = 32  # one 32-bit word (ART's SDK keeps 16)
MAX_FLYSTICK_AXES = 8  # ART's SDK limit
MAX_POSITION_MM = 1.0e6  # 1 km from the room origin: nothing DTrack tracks is further
MAX_FRAME = 2**32 - 1
MAX_TIMESTAMP_S = 86_401.0  # seconds of a UTC day, leap second included
ROTATION_TOLERANCE = 1e-2  # |R^T R - I| per element

_BLOCK = re.compile(r"\[([^\[\]]*)\]")
_UINT = re.compile(r"\+?\d{1,10}")
_INT = re.compile(r"[+-]?\d{1,10}")
_IDENTIFIER = re.compile(r"[0-9a-z]{1,12}")  # what a DTrack line identifier can look like
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_ORIGIN = (0.0, 0.0, 0.0)


class DTrackError(TrackerError):
    """A datagram in which nothing is DTrack output."""


@dataclass
class DTrackFrame:
    frame: int | None = None
    timestamp: float | None = None  # s since 00:00 UTC
    records: list[Record] = field(default_factory=list)
    dropped: int = 0  # bodies (or Flystick poses) dropped because they broke the format
    problems: list[str] = field(default_factory=list)  # one line each, naming line and body


class _BodyError(DTrackError):
    """Internal: why one body (or one line) is dropped; never leaves this module."""


def _short(line: str) -> str:
    return repr(line[:40])


def _uint(token: str, what: str, limit: int) -> int:
    if not _UINT.fullmatch(token) or int(token) > limit:
        raise _BodyError(f"{what} {token[:20]!r} is not an integer in 0..{limit}")
    return int(token)


def _numbers(tokens: list[str], what: str) -> list[float]:
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise _BodyError(f"{what}: non-numeric value") from None
    # one sum is finite exactly when every value is (or, rarely, when a finite sum overflows)
    if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
        raise _BodyError(f"{what}: non-finite value")
    return values


def _position(block: str, exact: bool) -> tuple[float, float, float]:
    tokens = block.split()
    if len(tokens) < 3 or (exact and len(tokens) != 3):
        raise _BodyError(f"position block has {len(tokens)} values, needs 3" + ("" if exact else " (or 6)"))
    x, y, z = _numbers(tokens[:3], "position")
    if not (abs(x) <= MAX_POSITION_MM and abs(y) <= MAX_POSITION_MM and abs(z) <= MAX_POSITION_MM):
        raise _BodyError(f"position beyond {MAX_POSITION_MM:g} mm")
    return (x / 1000.0, y / 1000.0, z / 1000.0)


def _rotation(block: str) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the column-major matrix in ``block``; scalar code (hot path)."""
    tokens = block.split()
    if len(tokens) != 9:
        raise _BodyError(f"rotation block has {len(tokens)} values, needs 9")
    b = _numbers(tokens, "rotation")
    if max(b) > 1.0 + ROTATION_TOLERANCE or min(b) < -1.0 - ROTATION_TOLERANCE:
        raise _BodyError("the rotation matrix is not a rotation")
    # columns c0 = b0..b2, c1 = b3..b5, c2 = b6..b8: R[i][j] = b[3 j + i]
    c0, c1, c2 = b[0:3], b[3:6], b[6:9]
    dots = (
        c0[0] * c0[0] + c0[1] * c0[1] + c0[2] * c0[2] - 1.0,
        c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2] - 1.0,
        c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2] - 1.0,
        c0[0] * c1[0] + c0[1] * c1[1] + c0[2] * c1[2],
        c0[0] * c2[0] + c0[1] * c2[1] + c0[2] * c2[2],
        c1[0] * c2[0] + c1[1] * c2[1] + c1[2] * c2[2],
    )
    det = (
        c0[0] * (c1[1] * c2[2] - c1[2] * c2[1])
        - c1[0] * (c0[1] * c2[2] - c0[2] * c2[1])
        + c2[0] * (c0[1] * c1[2] - c0[2] * c1[1])
    )
    if max(dots) > ROTATION_TOLERANCE or min(dots) < -ROTATION_TOLERANCE or not det > 0.5:
        raise _BodyError("the rotation matrix is not a rotation")
    return _quat_from_rows((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


def _quat_from_rows(r0, r1, r2) -> tuple[float, float, float, float]:
    """Shepperd's method on a rotation matrix given by rows (same as cave.geometry.poses.quat_from_matrix)."""
    trace = r0[0] + r1[1] + r2[2]
    if trace >= max(r0[0], r1[1], r2[2]):
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = ((r2[1] - r1[2]) / s, (r0[2] - r2[0]) / s, (r1[0] - r0[1]) / s, s / 4)
    elif r0[0] >= r1[1] and r0[0] >= r2[2]:
        s = 2.0 * math.sqrt(max(1.0 + r0[0] - r1[1] - r2[2], 0.0))
        q = (s / 4, (r0[1] + r1[0]) / s, (r0[2] + r2[0]) / s, (r2[1] - r1[2]) / s)
    elif r1[1] >= r2[2]:
        s = 2.0 * math.sqrt(max(1.0 - r0[0] + r1[1] - r2[2], 0.0))
        q = ((r0[1] + r1[0]) / s, s / 4, (r1[2] + r2[1]) / s, (r0[2] - r2[0]) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - r0[0] - r1[1] + r2[2], 0.0))
        q = ((r0[2] + r2[0]) / s, (r1[2] + r2[1]) / s, s / 4, (r1[0] - r0[1]) / s)
    n = math.sqrt(sum(v * v for v in q))
    x, y, z, w = (v / n for v in q)
    return (x, y, z, w) if w >= 0 else (-x, -y, -z, -w)


def _quality(token: str) -> float:
    (qu,) = _numbers([token], "quality")
    return qu


# --------------------------------------------------------------------------- one body per kind
def _ident(block: str, max_id: int) -> tuple[int, bool]:
    """(id, tracked) of an ``[id qu]`` block; quality < 0 means not tracked."""
    ident = block.split()
    if len(ident) != 2:
        raise _BodyError(f"id block has {len(ident)} values, needs 2 (id qu)")
    return _uint(ident[0], "id", max_id), _quality(ident[1]) >= 0


def _body_6d(blocks: list[str]) -> Record | None:
    body, tracked = _ident(blocks[0], MAX_BODY_ID)
    if not tracked:
        return None
    return Record(body + 1, _position(blocks[1], exact=False), _rotation(blocks[2]))


def _body_3d(blocks: list[str]) -> Record | None:
    marker, tracked = _ident(blocks[0], MAX_MARKER_ID)
    if not tracked:
        return None
    return Record(MARKER_BASE + marker + 1, _position(blocks[1], exact=True), _IDENTITY)


def _flystick_pose(blocks: list[str], qu: float, exact: bool):
    """(pos, quat, valid, why): the pose, or the placeholder and why it is unusable."""
    if qu < 0:
        return _ORIGIN, _IDENTITY, False, ""
    try:
        return _position(blocks[1], exact), _rotation(blocks[2]), True, ""
    except _BodyError as exc:
        return _ORIGIN, _IDENTITY, False, str(exc)


def _body_6df(blocks: list[str]) -> tuple[Record, str]:
    ident = blocks[0].split()
    if len(ident) != 3:
        raise _BodyError(f"id block has {len(ident)} values, needs 3 (id qu bt)")
    stick = _uint(ident[0], "id", MAX_FLYSTICK_ID)
    qu = _quality(ident[1])
    bt = _uint(ident[2], "buttons", 2**32 - 1)
    axes = (
        -1.0 if bt & 0x20 else 1.0 if bt & 0x80 else 0.0,
        -1.0 if bt & 0x10 else 1.0 if bt & 0x40 else 0.0,
    )
    pos, quat, valid, why = _flystick_pose(blocks, qu, exact=False)
    return Record(FLYSTICK_BASE + stick + 1, pos, quat, bt & 0xFF, axes, pose_valid=valid), why


def _body_6df2(blocks: list[str]) -> tuple[Record, str]:
    ident = blocks[0].split()
    if len(ident) != 4:
        raise _BodyError(f"id block has {len(ident)} values, needs 4 (id qu nbt nct)")
    stick = _uint(ident[0], "id", MAX_FLYSTICK_ID)
    qu = _quality(ident[1])
    n_buttons = _uint(ident[2], "button count", MAX_FLYSTICK_BUTTONS)
    n_axes = _uint(ident[3], "joystick count", MAX_FLYSTICK_AXES)
    controls = blocks[3].split()
    n_words = (n_buttons + 31) // 32
    if len(controls) != n_words + n_axes:
        raise _BodyError(
            f"controls block has {len(controls)} values, nbt={n_buttons} nct={n_axes} need {n_words + n_axes}"
        )
    buttons = 0
    if n_words:
        word = controls[0]
        if not _INT.fullmatch(word) or not -(2**31) <= int(word) < 2**32:
            raise _BodyError(f"button word {word[:20]!r} is not a 32-bit integer")
        buttons = int(word) & ((1 << n_buttons) - 1)
    axes = tuple(max(-1.0, min(1.0, v)) for v in _numbers(controls[n_words:], "joystick"))
    pos, quat, valid, why = _flystick_pose(blocks, qu, exact=True)
    return Record(FLYSTICK_BASE + stick + 1, pos, quat, buttons, axes, pose_valid=valid), why


# kind -> (counts before the bodies, blocks per body, decoder, decoder returns (record, why))
_KINDS: dict[str, tuple[int, int, Callable, bool]] = {
    "6d": (1, 3, _body_6d, False),
    "3d": (1, 2, _body_3d, False),
    "6df": (1, 3, _body_6df, True),
    "6df2": (2, 4, _body_6df2, True),
}


def _bodies(kind: str, line: str, out: DTrackFrame) -> None:
    n_counts, per_body, decode, flystick = _KINDS[kind]
    head, bracket, rest = line.partition("[")
    blocks = _BLOCK.findall(bracket + rest)
    fields = head.split()
    where = f"DTrack line {_short(line)}"
    count = 0
    try:
        if len(fields) != 1 + n_counts:
            raise _BodyError(f"expected {n_counts} count(s) before the bodies, got {len(fields) - 1}")
        count = _uint(fields[-1], "body count", MAX_COUNT)
        if n_counts == 2:
            _uint(fields[1], "count of defined Flysticks", MAX_COUNT)
        if len(blocks) % per_body:
            raise _BodyError(f"{len(blocks)} blocks do not form whole bodies of {per_body}")
    except _BodyError as exc:
        out.dropped += max(1, count, -(-len(blocks) // per_body))
        out.problems.append(f"{where}: {exc}; line dropped")
        return
    n = len(blocks) // per_body
    if n != count:
        out.problems.append(f"{where}: header says {count} bodies, the line holds {n}")
        out.dropped += max(0, count - n)
    seen: set[int] = set()
    for k in range(n):
        group = blocks[k * per_body : (k + 1) * per_body]
        try:
            if flystick:
                record, why = decode(group)
                if why:
                    out.dropped += 1
                    out.problems.append(f"{where}: Flystick {k + 1} of {n}: {why}; pose held, controls kept")
            else:
                record = decode(group)
            if record is None:
                continue
            if record.station in seen:
                raise _BodyError(f"station {record.station} appears twice")
            seen.add(record.station)
            out.records.append(record)
        except _BodyError as exc:
            out.dropped += 1
            out.problems.append(f"{where}: body {k + 1} of {n}: {exc}; body dropped")


def parse_dtrack(datagram: bytes) -> DTrackFrame:
    """Decode one DTrack datagram (see the module docstring); per-body problems never raise, a
    malformed ``fr`` / ``ts`` line or a datagram of no DTrack line raises :class:`DTrackError`."""
    text = bytes(datagram).decode("ascii", errors="replace")  # a bad byte spoils only its body
    out = DTrackFrame()
    recognised = False
    for line in text.splitlines():  # any run of CR / LF separates lines
        line = line.strip()
        if not line:
            continue
        parts = line.split(None, 1)
        kind = parts[0]
        if not _IDENTIFIER.fullmatch(kind):
            out.problems.append(f"DTrack line {_short(line)}: not a DTrack line; ignored")
            continue
        recognised = True
        try:
            if kind in ("fr", "ts"):
                _frame_line(kind, line, out)
            elif kind in _KINDS:
                _bodies(kind, line, out)
            # every other identifier (6dcal, 6di, 6dmt, gl, ts2, ...) is ignored
        except _BodyError as exc:
            if kind in ("fr", "ts"):  # as ART's SDK: a datagram whose frame line is bad is not used
                raise DTrackError(f"DTrack line {_short(line)}: {exc}; datagram dropped") from None
            out.problems.append(f"DTrack line {_short(line)}: {exc}; ignored")
    if not recognised:
        raise DTrackError(
            f"DTrack datagram of {len(datagram)} bytes holds no DTrack line"
            + (f" ({out.problems[0]})" if out.problems else "")
        )
    return out


def _frame_line(kind: str, line: str, out: DTrackFrame) -> None:
    """``fr <n>`` or ``ts <seconds>`` into ``out``; :class:`_BodyError` when malformed."""
    tokens = line.split()
    if kind == "fr":
        if len(tokens) != 2:
            raise _BodyError("expected 'fr <n>'")
        out.frame = _uint(tokens[1], "frame counter", MAX_FRAME)
        return
    if len(tokens) != 2:
        raise _BodyError("expected 'ts <seconds>'")
    (value,) = _numbers(tokens[1:], "timestamp")
    if not 0.0 <= value <= MAX_TIMESTAMP_S:
        raise _BodyError(f"timestamp {value:g} s outside one day")
    out.timestamp = value


# --------------------------------------------------------------------------- the UDP receiver
MAX_PROBLEMS = 64  # problems kept in full (the first ones); all are counted in ``problems.total``
MAX_DATAGRAMS_PER_READ = 1024
_FATAL_ERRNOS = {errno.EBADF, errno.ENOTSOCK, errno.EINVAL}


class DTrackReceiver:
    """Receives DTrack datagrams on a UDP port; never raises from :meth:`read`.

    Thin: all decoding is :func:`parse_dtrack`. What goes wrong becomes state, not exceptions:
    ``status`` is "waiting" before the first datagram, "running" while data arrives, "lost"
    after ``silent_warn_s`` without data or after a socket error (the socket is reopened with
    back-off when it became unusable). ``problems`` keeps the first one-line problems and
    counts all (``problems.total``; ``last_error`` is the newest), ``dropped`` counts bodies
    dropped, ``datagrams`` / ``bad_datagrams`` count what came. Problems are logged: the first
    few in full, then one summary line a minute at most.
    Silence is warned about once per episode (and the end of it), through
    :class:`tracking.links.SilenceWatch`. Times are seconds on ``clock``.
    """

    def __init__(
        self,
        port: int,
        host: str = "0.0.0.0",
        clock: Callable[[], float] = time.monotonic,
        silent_warn_s: float = 3.0,
        logger: logging.Logger | None = None,
        sleep: Callable[[float], None] = time.sleep,
        reconnect_max_s: float = 10.0,
    ):
        self.clock, self.sleep, self.host = clock, sleep, host
        self.log = logger if logger is not None else log
        self.sock = self._open(host, port)  # a port that cannot be bound is a start-up error
        self.port = self.sock.getsockname()[1]
        self.name = f"DTrack UDP {host}:{self.port}"
        self.watch = SilenceWatch(silent_warn_s, self.name, self.log, clock)
        self.backoff = Backoff(0.5, reconnect_max_s, clock)
        self.problems = Problems(keep=MAX_PROBLEMS)
        self.datagrams = 0
        self.bad_datagrams = 0  # datagrams with at least one problem, or nothing DTrack in them
        self.dropped = 0  # bodies dropped (malformed, non-finite, out of range)
        self.unheld = 0  # Flystick samples without any good pose yet (not delivered)
        self.socket_errors = 0
        self.last_error = ""
        self._heard = False
        self._link_ok = True
        self._broken = False  # the socket is unusable and must be reopened
        self._closed = False
        self._held: dict[int, tuple[tuple[float, float, float], tuple[float, float, float, float]]] = {}
        self._problem_log = ProblemLog(self.log, self.name, lambda: self.clock())  # the clock a test may swap

    @staticmethod
    def _open(host: str, port: int) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, port))
            sock.setblocking(False)
        except (OSError, OverflowError) as exc:
            sock.close()
            raise LinkError(
                f"DTrack: cannot listen on UDP {host}:{port}: {getattr(exc, 'strerror', None) or exc}"
            ) from None
        return sock

    # ------------------------------------------------------------------ state
    @property
    def errors(self) -> int:
        """Datagrams that had a problem (kept under its old name)."""
        return self.bad_datagrams

    @property
    def problem_count(self) -> int:
        return self.problems.total

    @property
    def status(self) -> str:
        if not self._link_ok or self._broken:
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
    def feed(self, datagram: bytes, stamp: float) -> list[tuple[float, Record]]:
        """Decode one datagram that arrived at ``stamp``: records, untracked Flysticks given their
        last good pose (``pose_valid`` stays False). Never raises."""
        self.datagrams += 1
        try:
            frame = parse_dtrack(datagram)
        except DTrackError as exc:  # not DTrack output: does not count as data heard
            self.bad_datagrams += 1
            self._note(f"{self.name}: {exc}")
            return []
        if not self._heard:
            self._heard = True
            self.log.info("%s: first datagram", self.name)
        self.watch.heard(stamp)
        if frame.problems:
            self.bad_datagrams += 1
            self.dropped += frame.dropped
            for p in frame.problems[:3]:
                self._note(p)
            if len(frame.problems) > 3:
                self._note(f"{self.name}: {len(frame.problems) - 3} more problems in the same datagram")
        out: list[tuple[float, Record]] = []
        for r in frame.records:
            if r.pose_valid:
                if r.station > FLYSTICK_BASE and r.station < MARKER_BASE:
                    self._held[r.station] = (r.pos, r.quat)
            else:
                held = self._held.get(r.station)
                if held is None:
                    self.unheld += 1
                    continue
                r = r._replace(pos=held[0], quat=held[1])
            out.append((stamp, r))
        return out

    # ------------------------------------------------------------------ I/O
    def _socket_failed(self, exc: OSError | ValueError) -> None:
        self.socket_errors += 1
        self._link_ok = False
        code = getattr(exc, "errno", None)
        if isinstance(exc, ValueError) or code in _FATAL_ERRNOS:
            self._broken = True
        text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        self._note(f"{self.name}: receive failed: {text}" + ("; reopening" if self._broken else ""))

    def _reopen(self) -> bool:
        if not self.backoff.due():
            return False
        old = self.sock
        try:
            old.detach()  # the descriptor is gone or unusable: forget it, never close a reused number
        except OSError:
            pass
        try:
            self.sock = self._open(self.host, self.port)
        except LinkError as exc:
            self.backoff.failed()
            self._note(f"{exc}; next try in {self.backoff.wait_s:.1f} s")
            return False
        self.backoff.succeeded()
        self._broken = False
        self.log.warning("%s: listening again", self.name)
        return True

    def read(self, timeout: float) -> list[tuple[float, Record]]:
        """Records of the datagrams that arrive within ``timeout`` s (0: only those already
        queued), stamped with arrival time. Never raises; what went wrong is in ``status``."""
        out: list[tuple[float, Record]] = []
        timeout = timeout if timeout > 0 else 0.0  # also NaN -> 0
        if self._closed:
            return out
        if self._broken and not self._reopen():
            if timeout:
                self.sleep(timeout)
            self.watch.check(self.clock())
            return out
        try:
            ready = wait_for(self.sock, timeout)
        except (OSError, ValueError) as exc:
            self._socket_failed(exc)
            ready = 0
        for _ in range(MAX_DATAGRAMS_PER_READ if ready else 0):
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self._socket_failed(exc)
                break
            self._link_ok = True
            out += self.feed(data, self.clock())
        self.watch.check(self.clock())
        return out

    def close(self) -> None:
        self._closed = True
        try:
            self.sock.close()
        except OSError:
            pass
