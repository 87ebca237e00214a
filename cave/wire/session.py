"""The session file: everything the master published, as JSON Lines (appendable, readable after a crash).

First line (the header)::

    {"format": "cave-session", "version": 1, "config": "/abs/walls.yaml",
     "config_sha256": "<hex of the file's bytes>", "started": "2025-01-31T12:00:00.123456+00:00",
     "config_yaml": "<the configuration the master ran with, as cave.config.dump_config writes it>"}

then one line per message::

    {"t": 0.016694, "m": "<base64 of the message's bytes, exactly as sent>"}
    {"t": 0.031202, "m": "...", "in": true}

``t`` is seconds (``time.monotonic()`` differences) since the first message of the file; lines
come in the order they were written, so ``t`` never decreases. A line without ``in`` is a
message the master published (FRAME with its extension block, SWAP, BYE, the HELLO heartbeat);
``"in": true`` marks one it received from a wall (HELLO, READY, BYE), so a replay can compare the
walls' READY digests with the recorded ones. ``m`` is the wire encoding of
:mod:`cave.wire.protocol` (its header holds the frame number and the master's send time); every
message is decoded on reading, so a file can never inject what the protocol refuses.

The writer flushes every line and ``fsync``s on close. The reader keeps every good line: a bad
line anywhere (invalid JSON, bytes that are not UTF-8, a line over :data:`MAX_LINE_BYTES`, a
record with missing or wrong fields, ``t`` not a finite number or going back, base64 that does
not decode, a message that :func:`cave.wire.protocol.decode` refuses) is skipped, counted by kind and
reported with its line number; a torn last line (a crash mid-write) is reported and skipped.
:func:`iter_session` raises only :class:`SessionError`, and only before the first record (no
file, no header, wrong format or version). Only json, base64 and the protocol's decoder read the
file; never pickle or eval.
"""

from __future__ import annotations

import base64
import binascii
import datetime
import hashlib
import json
import os
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from cave.errors import CaveError
from cave.files.jsonlines import BadLineError, first_line, iter_lines, strict_json
from cave.files.numbers import brief, finite
from cave.wire.protocol import HEADER, Message, ProtocolError, decode
from cave.wire.tracklog import LogProblems

FORMAT = "cave-session"
VERSION = 1
#: the longest line read (a FRAME of 1024 objects, 8 viewers and a 512 KiB payload is about 1.1 MB
#: in base64; the header holds the configuration); longer lines are skipped unread
MAX_LINE_BYTES = 1 << 22
#: every kind of bad line the reader reports (and counts in ``LogProblems.kinds``)
KINDS = ("invalid JSON", "not UTF-8 text", "line too long", "non-finite value", "too deeply nested",
         "number out of range", "invalid record", "time goes back", "bad base64", "bad message", "torn last line")  # fmt: skip
_SEND_TIME_AT = 16  # byte offset of the f64 send time in the protocol header (cave.wire.protocol)


class SessionError(CaveError, ValueError):
    """The session file cannot be read at all (missing, no header, wrong format or version)."""


class BadRecordError(BadLineError):
    """One line that is not a good record; ``kind`` names the problem (see :data:`KINDS`)."""


@dataclass(frozen=True)
class Record:
    """One message of a session: when (s since the first), its bytes and their decoding."""

    line: int  # line number in the file (the header is line 1)
    t: float
    data: bytes
    message: Message
    incoming: bool = False  # received from a wall (READY, HELLO, BYE), not published


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def restamp(data: bytes, send_time: float) -> bytes:
    """The same message with its header's send time (s, the sender's monotonic clock) replaced;
    every other byte stays (a replay re-sends the recorded content on its own clock)."""
    if len(data) < HEADER.size:
        raise ProtocolError(f"message of {len(data)} bytes is shorter than the {HEADER.size}-byte header")
    out = bytearray(data)
    struct.pack_into("<d", out, _SEND_TIME_AT, send_time)
    return bytes(out)


def free_path(path: Path) -> Path:
    """``path`` if it holds nothing yet, else the first free ``<stem>-2<suffix>``, ``-3``, ...: a
    second recording (a master restarted by ``cave run --on-crash restart``, the same command run
    again) never truncates the first."""
    if not path.exists() or (path.is_file() and path.stat().st_size == 0):
        return path
    k = 2
    while True:
        candidate = path.with_name(f"{path.stem}-{k}{path.suffix}")
        if not candidate.exists():
            return candidate
        k += 1


class SessionWriter:
    """Append messages to a session file, one flushed line each; ``fsync`` on close.

    ``clock`` gives seconds (``time.monotonic``); ``t`` of a line is its time since the first
    message. ``header`` adds keys to the first line (``config_yaml``, ...).
    """

    def __init__(self, path: str | Path, config: str | Path | None = None, clock: Callable[[], float] = time.monotonic,
                 **header: Any):  # fmt: skip
        self.asked = Path(path)
        self.path = free_path(self.asked)  # never over a recording that is already there
        self.clock = clock
        head: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if config is not None:
            head["config"] = str(Path(config).resolve())
            head["config_sha256"] = file_sha256(config)
        head["started"] = datetime.datetime.now(datetime.UTC).isoformat()
        head.update(header)
        line = json.dumps(head, separators=(",", ":"), allow_nan=False) + "\n"
        if len(line.encode("utf-8")) > MAX_LINE_BYTES:
            raise SessionError(f"{self.path}: the session header would be {len(line)} bytes, at most {MAX_LINE_BYTES}")
        self._file: IO[str] | None = self.path.open("w", encoding="utf-8")
        self._file.write(line)
        self._file.flush()
        self._t0: float | None = None
        self.count = 0

    def write(self, data: bytes, incoming: bool = False, now: float | None = None) -> None:
        """One message's bytes as one line (``now``: its time on ``clock``, default the clock's now)."""
        if self._file is None:
            raise SessionError(f"{self.path}: the session file is closed")
        now = self.clock() if now is None else now
        if self._t0 is None:
            self._t0 = now
        t = max(0.0, now - self._t0)
        b64 = base64.b64encode(data).decode("ascii")
        self._file.write(f'{{"t":{t!r},"m":"{b64}","in":true}}\n' if incoming else f'{{"t":{t!r},"m":"{b64}"}}\n')
        self._file.flush()
        self.count += 1

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> None:
        """Flush, ``fsync`` and close (a second call does nothing)."""
        f, self._file = self._file, None
        if f is None:
            return
        try:
            f.flush()
            os.fsync(f.fileno())
        finally:
            f.close()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -------------------------------------------------------------------------------------------
# Reading


def _json(raw: bytes) -> Any:
    return strict_json(raw, MAX_LINE_BYTES)


def parse_record(raw: bytes, line: int = 0, after: float = 0.0) -> Record:
    """One record line (bytes, with or without its newline) -> a :class:`Record`, or
    :class:`BadRecordError`; ``after`` is the previous record's ``t`` (``t`` may not go back)."""
    obj = _json(raw)
    if not isinstance(obj, dict):
        raise BadRecordError("invalid record", f"expected a JSON object, got {type(obj).__name__}")
    unknown = set(obj) - {"t", "m", "in"}
    if unknown or "t" not in obj or "m" not in obj:
        raise BadRecordError("invalid record", f"unknown keys {sorted(unknown)[:5]}" if unknown else "needs t and m")
    raw_t, m, incoming = obj["t"], obj["m"], obj.get("in", False)
    t = finite(raw_t)  # None for a non-number, NaN, inf or an integer of 400 digits
    if t is None or t < 0:
        raise BadRecordError("invalid record", f"t must be a number of seconds >= 0, got {brief(raw_t, 20)}")
    if t < after:
        raise BadRecordError("time goes back", f"t {t!r} after {after!r}")
    if not isinstance(m, str) or not m:
        raise BadRecordError("invalid record", "m must be a base64 string")
    if not isinstance(incoming, bool):
        raise BadRecordError("invalid record", "in must be true or false")
    try:
        data = base64.b64decode(m, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise BadRecordError("bad base64", str(exc)[:60]) from None
    try:
        message = decode(data)
    except ProtocolError as exc:
        raise BadRecordError("bad message", str(exc)[:120]) from None
    return Record(line, t, data, message, incoming)


def _header(path: Path, first: bytes) -> dict:
    what = f"{path}:1: not a cave session file"
    if not first.strip():
        raise SessionError(f"{what} (it is empty)")
    try:
        head = _json(first.strip())
    except BadLineError as exc:
        raise SessionError(f"{what} (the first line: {exc})") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise SessionError(f"{what} (format must be {FORMAT!r})")
    if head.get("version") != VERSION:
        raise SessionError(f"{path}:1: session file version {str(head.get('version'))[:20]!r}; this cave reads {VERSION}")
    for key in ("config", "config_sha256", "started", "config_yaml"):
        if key in head and not isinstance(head[key], str):
            raise SessionError(f"{path}:1: {key} must be a string")
    return head


def read_header(path: str | Path) -> dict:
    """The first line of a session file, checked; raises :class:`SessionError` (naming line 1)."""
    path = Path(path)
    return _header(path, first_line(path, MAX_LINE_BYTES, lambda exc: SessionError(f"{path}: cannot read the session file: {exc.strerror}")))


def iter_session(path: str | Path, problems: LogProblems | None = None) -> Iterator[Record]:
    """Yield every good record of a session file in order; skipped lines go into ``problems``.

    Raises :class:`SessionError` only before the first record (no file, bad header); after
    that no line, however bad, ends the iteration."""
    path = Path(path)
    last_t = 0.0

    def parse(raw: bytes, number: int) -> Record:
        nonlocal last_t
        record = parse_record(raw, number, last_t)
        last_t = record.t
        return record

    def cannot_open(exc: OSError) -> SessionError:
        return SessionError(f"{path}: cannot read the session file: {exc.strerror}")

    yield from iter_lines(path, problems if problems is not None else LogProblems(), MAX_LINE_BYTES, _header,
                          parse, cannot_open, "invalid record")  # fmt: skip


def read_session(path: str | Path) -> tuple[dict, list[Record], LogProblems]:
    """The header, every good record and the problems found (see :func:`iter_session`)."""
    problems = LogProblems()
    records = list(iter_session(path, problems))
    return read_header(path), records, problems
