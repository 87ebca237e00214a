"""A.R.T. DTrack2 / DTRACK3 UDP output: a pure parser for one datagram, and the UDP source.

One datagram per tracking frame, ASCII, one line per data type, lines separated by any run of
CR / LF. Lines understood (DTrack2 manual, appendix B.2):

    fr <n>                                        frame counter
    ts <sec.usec>                                 seconds since 00:00 UTC
    6d <n> [id qu][sx sy sz (eta theta phi)][b0..b8] ...
    6df2 <ndef> <n> [id qu nbt nct][sx sy sz][b0..b8][bt.. ct..] ...   (Flystick 2/3)
    3d <n> [id qu][sx sy sz] ...

Positions are mm (converted to m). The nine ``b`` values form the rotation matrix
column-major: ``R = [[b0 b3 b6], [b1 b4 b7], [b2 b5 b8]]``; the angles are informational and
ignored (the manual's own 6d example has them swapped). Bodies with quality < 0 are not
tracked and are dropped. Unknown line types are ignored; a known line that is malformed raises
:class:`DTrackError` naming the line.

Stations: 6d body ``id`` -> station ``id + 1``; Flystick ``id`` -> ``FLYSTICK_BASE + id + 1``;
3d marker ``id`` -> ``MARKER_BASE + id + 1`` (position only).
"""

from __future__ import annotations

import math
import re
import socket
import time
from dataclasses import dataclass, field

from tracking.records import LinkError, Record, TrackerError

FLYSTICK_BASE = 100
MARKER_BASE = 1000
_BLOCK = re.compile(r"\[([^\[\]]*)\]")


class DTrackError(TrackerError):
    """A DTrack line that breaks the format."""


@dataclass
class DTrackFrame:
    frame: int | None = None
    timestamp: float | None = None  # s since 00:00 UTC
    records: list[Record] = field(default_factory=list)


def _floats(text: str, line: str) -> list[float]:
    try:
        values = list(map(float, text.split()))
    except ValueError:
        raise DTrackError(f"DTrack line {line[:40]!r}: non-numeric value") from None
    # one sum is finite exactly when every value is (or, rarely, when a finite sum overflows)
    if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
        raise DTrackError(f"DTrack line {line[:40]!r}: non-finite value")
    return values


def _rotation(b: list[float], line: str) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of the column-major matrix ``b``; scalar code (hot path)."""
    if len(b) < 9:
        raise DTrackError(f"DTrack line {line[:40]!r}: rotation block needs 9 values, got {len(b)}")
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
    if max(dots) > 1e-2 or min(dots) < -1e-2 or det <= 0:
        raise DTrackError(f"DTrack line {line[:40]!r}: the rotation matrix is not a rotation")
    return _quat_from_rows((c0[0], c1[0], c2[0]), (c0[1], c1[1], c2[1]), (c0[2], c1[2], c2[2]))


def _quat_from_rows(r0, r1, r2) -> tuple[float, float, float, float]:
    """Shepperd's method on a rotation matrix given by rows (same as cave.poses.quat_from_matrix)."""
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
    q = tuple(v / n for v in q)
    return q if q[3] >= 0 else tuple(-v for v in q)


def _bodies(line: str, per_body: int, skip_counts: int) -> list[list[list[float]]]:
    head, _, rest = line.partition("[")
    fields = head.split()
    if len(fields) != 1 + skip_counts:
        raise DTrackError(f"DTrack line {line[:40]!r}: expected {skip_counts} count(s) before the bodies")
    try:
        count = int(fields[-1])
    except ValueError:
        raise DTrackError(f"DTrack line {line[:40]!r}: bad body count {fields[-1]!r}") from None
    blocks = _BLOCK.findall("[" + rest if rest else "")
    if count < 0 or len(blocks) != count * per_body:
        raise DTrackError(
            f"DTrack line {line[:40]!r}: {count} bodies need {count * per_body} blocks, got {len(blocks)}"
        )
    values = [_floats(b, line) for b in blocks]
    return [values[k * per_body : (k + 1) * per_body] for k in range(count)]


def parse_dtrack(datagram: bytes) -> DTrackFrame:
    """Decode one DTrack datagram (see the module docstring)."""
    try:
        text = datagram.decode("ascii")
    except UnicodeDecodeError:
        raise DTrackError("DTrack datagram is not ASCII") from None
    out = DTrackFrame()
    for line in text.splitlines():  # any run of CR / LF separates lines
        line = line.strip()
        if not line:
            continue
        kind = line[: line.find(" ")] if " " in line else line
        if kind == "fr":
            parts = line.split()
            if len(parts) != 2 or not parts[1].isdigit():
                raise DTrackError(f"DTrack line {line[:40]!r}: expected 'fr <n>'")
            out.frame = int(parts[1])
        elif kind == "ts":
            parts = line.split()
            value = _floats(parts[1], line) if len(parts) == 2 else []
            if len(value) != 1 or value[0] < 0:
                raise DTrackError(f"DTrack line {line[:40]!r}: expected 'ts <seconds>'")
            out.timestamp = value[0]
        elif kind == "6d":
            for ident, pos, rot in _bodies(line, 3, 1):
                if len(ident) < 2 or len(pos) < 3:
                    raise DTrackError(f"DTrack line {line[:40]!r}: short body block")
                if ident[1] < 0:
                    continue
                out.records.append(
                    Record(int(ident[0]) + 1, tuple(v / 1000.0 for v in pos[:3]), _rotation(rot, line))
                )
        elif kind == "6df2":
            for ident, pos, rot, controls in _bodies(line, 4, 2):
                if len(ident) < 4 or len(pos) < 3:
                    raise DTrackError(f"DTrack line {line[:40]!r}: short Flystick block")
                if ident[1] < 0:
                    continue
                n_button_words, n_axes = int(ident[2] + 31) // 32, int(ident[3])
                if len(controls) != n_button_words + n_axes:
                    raise DTrackError(f"DTrack line {line[:40]!r}: Flystick controls do not match nbt/nct")
                buttons = int(controls[0]) & 0xFFFFFFFF if n_button_words else 0
                axes = tuple(max(-1.0, min(1.0, v)) for v in controls[n_button_words:])
                out.records.append(
                    Record(
                        FLYSTICK_BASE + int(ident[0]) + 1,
                        tuple(v / 1000.0 for v in pos[:3]),
                        _rotation(rot, line),
                        buttons,
                        axes,
                    )
                )
        elif kind == "3d":
            for ident, pos in _bodies(line, 2, 1):
                if len(ident) < 2 or len(pos) < 3:
                    raise DTrackError(f"DTrack line {line[:40]!r}: short marker block")
                if ident[1] < 0:
                    continue
                out.records.append(
                    Record(
                        MARKER_BASE + int(ident[0]) + 1,
                        tuple(v / 1000.0 for v in pos[:3]),
                        (0.0, 0.0, 0.0, 1.0),
                    )
                )
        # every other identifier (6dcal, 6di, 6dmt, gl, ts2, ...) is ignored
    return out


class DTrackReceiver:
    """Receives DTrack datagrams on a UDP port; thin: all decoding is :func:`parse_dtrack`."""

    def __init__(self, port: int, host: str = "0.0.0.0", clock=time.monotonic):
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise LinkError(f"DTrack: cannot listen on UDP {host}:{port}: {exc.strerror}") from None
        self.port = self.sock.getsockname()[1]
        self.errors = 0
        self.last_error = ""

    def read(self, timeout: float) -> list[tuple[float, Record]]:
        """Records of the datagrams that arrive within ``timeout`` s, stamped with arrival time."""
        self.sock.settimeout(timeout)
        out: list[tuple[float, Record]] = []
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return out
        stamp = self.clock()
        try:
            out += [(stamp, r) for r in parse_dtrack(data).records]
        except DTrackError as exc:
            self.errors += 1
            self.last_error = str(exc)
        return out

    def close(self) -> None:
        self.sock.close()
