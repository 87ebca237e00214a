"""The tracking log: JSON Lines, appendable, readable after a crash (DESIGN §5).

First line (the header)::

    {"format": "cave-tracklog", "version": 1, "units": "m", "frame": "cave",
     "calibrated": true, "filter": "one_euro", "predict_s": 0.0, ...}

then one sample per line::

    {"t": 12.345678, "sensor": "head", "pos": [x, y, z], "quat": [x, y, z, w],
     "buttons": 0, "axes": [0.0, 0.0]}

``frame`` is ``"cave"`` when poses are already calibrated, ``"tracker"`` when they are raw.
``calibrated``, ``filter`` (``"none"`` or ``"one_euro"``) and ``predict_s`` (s) say which
processing stages the samples already went through (``cave track --record`` writes them), so
a replay applies only the stages still missing; a log without them (older logs) counts as
calibrated when ``frame`` is ``"cave"``, unfiltered and unpredicted.

The writer flushes every line. The reader keeps every good line: a bad line anywhere (invalid
JSON, bytes that are not UTF-8, a line over :data:`MAX_LINE_BYTES`, nesting too deep for the
decoder, ``NaN``/``Infinity``, numbers beyond a float, wrong types or counts) is skipped,
counted by kind and reported with its line number; a torn last line (a crash mid-write) is
reported and skipped. :func:`parse_line` raises only :class:`BadLineError`; :func:`iter_log`
raises only :class:`TrackLogError`, and only before the first sample. Only json is used to
decode, never pickle or eval.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from cave.errors import CaveError
from cave.files.jsonlines import BadLineError, first_line, iter_lines, strict_json
from cave.files.problems import Problems
from cave.geometry.poses import UNIT_TOLERANCE
from cave.geometry.samples import SampleError, TrackerSample

FORMAT = "cave-tracklog"
VERSION = 1


class TrackLogError(CaveError, ValueError):
    """The log cannot be read at all (missing, no header, wrong format or version)."""


#: every kind of bad line the reader reports (and counts in :attr:`LogProblems.kinds`)
KINDS = ("invalid JSON", "not UTF-8 text", "line too long", "too deeply nested", "non-finite value",
         "number out of range", "invalid sample", "torn last line")  # fmt: skip
MAX_LINE_BYTES = 8192  # a sample line is about 250 bytes; longer lines are skipped unread
MAX_AXES = 32
MAX_SENSOR_CHARS = 64
MAX_ABS = 1e300  # numbers beyond this (or integers too long for a float) are out of range


class LogProblems:
    """Lines the reader skipped: the first ``keep`` as ``"FILE:LINE: reason; line skipped"``,
    ``total`` of all, ``kinds`` counted by kind; with a ``logger`` the first ``live`` are logged
    as they happen."""

    def __init__(self, keep: int = 100, logger: logging.Logger | None = None, live: int = 5, name: str = ""):
        self.lines = Problems(keep, logger, live, name)
        self.torn_tail = False
        self.kinds: dict[str, int] = {}

    @property
    def total(self) -> int:
        return self.lines.total

    def add(self, path: object, number: int, kind: str, reason: str) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        self.lines.add(f"{path}:{number}: {reason}; line skipped")

    def summary(self) -> str:
        """One line: how many lines were skipped, by kind."""
        kinds = ", ".join(f"{n} {kind}" for kind, n in sorted(self.kinds.items(), key=lambda kv: -kv[1]))
        return f"{self.total} line{'s' if self.total != 1 else ''} skipped ({kinds})" if self.total else "no line skipped"


class TrackLogWriter:
    """Append samples to a log, one flushed line each."""

    def __init__(self, path: str | Path, frame: str = "cave", **header: Any):
        self.path = Path(path)
        self._file: IO[str] = self.path.open("w", encoding="utf-8")
        head = {"format": FORMAT, "version": VERSION, "units": "m", "frame": frame, **header}
        self._write(head)
        self.count = 0

    def _write(self, obj: dict) -> None:
        self._file.write(json.dumps(obj, separators=(",", ":"), allow_nan=False) + "\n")
        self._file.flush()

    def write(self, s: TrackerSample) -> None:
        """One line; floats keep Python's shortest exact repr, so reading gives the same sample."""
        self._write(
            {"t": s.t, "sensor": s.sensor, "pos": list(s.pos), "quat": list(s.quat), "buttons": s.buttons,
             "axes": list(s.axes)}
        )  # fmt: skip
        self.count += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> TrackLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _number(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise BadLineError("invalid sample", "t, pos, quat and axes must be numbers")
    try:
        f = float(v)
    except OverflowError:
        raise BadLineError("number out of range", f"an integer of {len(str(v))} digits") from None
    if not math.isfinite(f):
        raise BadLineError("non-finite value", repr(f))
    if abs(f) > MAX_ABS:
        raise BadLineError("number out of range", repr(f))
    return f


def _numbers(v: Any, name: str, count: int | None = None, most: int | None = None) -> list[float]:
    if type(v) is not list or (count is not None and len(v) != count) or (most is not None and len(v) > most):
        want = f"{count} numbers" if count is not None else f"at most {most} numbers"
        raise BadLineError("invalid sample", f"{name} must be a list of {want}")
    out = []
    for x in v:
        if type(x) is float and -MAX_ABS <= x <= MAX_ABS:  # the common case, fast (NaN fails it)
            out.append(x)
        else:
            out.append(_number(x))
    return out


def _sample_from(obj: Any) -> TrackerSample:
    if not isinstance(obj, dict):
        raise BadLineError("invalid sample", f"expected a JSON object, got {type(obj).__name__}")
    missing = [k for k in ("t", "sensor", "pos") if k not in obj]
    if missing:
        raise BadLineError("invalid sample", f"missing {', '.join(missing)}")
    unknown = set(obj) - {"t", "sensor", "pos", "quat", "buttons", "axes"}
    if unknown:
        raise BadLineError("invalid sample", f"unknown keys {sorted(unknown)[:5]}")
    t = _number(obj["t"])
    pos = _numbers(obj["pos"], "pos", 3)
    quat = _numbers(obj.get("quat", [0, 0, 0, 1]), "quat", 4)
    if max(abs(q) for q in quat) > 2.0:
        raise BadLineError("invalid sample", "quat is not a unit quaternion")
    axes = _numbers(obj.get("axes", []), "axes", most=MAX_AXES)
    buttons = obj.get("buttons", 0)
    if not isinstance(buttons, int) or isinstance(buttons, bool) or not 0 <= buttons < 1 << 32:
        raise BadLineError("invalid sample", f"buttons must be an integer of 32 bits, got {str(buttons)[:20]}")
    sensor = obj["sensor"]
    if not isinstance(sensor, str) or not 0 < len(sensor) <= MAX_SENSOR_CHARS:
        raise BadLineError("invalid sample", f"sensor must be a string of 1 to {MAX_SENSOR_CHARS} characters")
    n = math.sqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3])
    if 1e-12 < abs(n - 1.0) <= UNIT_TOLERANCE:  # as make_sample: renormalise a nearly unit quaternion
        quat = [q / n for q in quat]
    try:
        return TrackerSample(t, sensor, (pos[0], pos[1], pos[2]), (quat[0], quat[1], quat[2], quat[3]), buttons,
                             tuple(axes)).validate()  # fmt: skip
    except SampleError as exc:
        raise BadLineError("invalid sample", str(exc)) from None


def parse_line(raw: bytes) -> TrackerSample:
    """One sample line (bytes, without or with its newline) -> a sample, or :class:`BadLineError`.

    Only json is used (never eval/pickle); ``NaN``/``Infinity`` are refused, numbers must fit a
    float, and no exception other than :class:`BadLineError` leaves this function."""
    obj = strict_json(raw, MAX_LINE_BYTES)
    return _sample_from(obj)


def read_header(path: str | Path) -> dict:
    """The first line of a log, checked; raises :class:`TrackLogError` (always naming line 1)."""
    path = Path(path)
    return _header(path, first_line(path, MAX_LINE_BYTES, lambda exc: TrackLogError(f"{path}: cannot read the tracking log: {exc.strerror}")))


def _header(path: Path, first: bytes) -> dict:
    try:
        head = strict_json(first, MAX_LINE_BYTES)
    except BadLineError as exc:
        why = {"line too long": "the first line is too long", "not UTF-8 text": None}.get(exc.kind, "the first line is not JSON")
        if why is None:
            raise TrackLogError(f"{path}:1: not UTF-8 text") from None
        raise TrackLogError(f"{path}:1: not a cave tracking log ({why})") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise TrackLogError(f"{path}:1: not a cave tracking log (format must be {FORMAT!r})")
    if head.get("version") != VERSION:
        raise TrackLogError(
            f"{path}:1: tracking log version {str(head.get('version'))[:20]!r}; this cave reads {VERSION}"
        )
    if head.get("units", "m") != "m" or head.get("frame", "cave") not in ("cave", "tracker"):
        raise TrackLogError(f"{path}:1: units must be 'm' and frame 'cave' or 'tracker'")
    return head


def iter_log(path: str | Path, problems: LogProblems | None = None) -> Iterator[TrackerSample]:
    """Yield every good sample of a log; skipped lines are recorded in ``problems``.

    Raises :class:`TrackLogError` only before the first sample (no file, bad header); after
    that no line, however bad, ends the iteration."""
    path = Path(path)

    def cannot_open(exc: OSError) -> TrackLogError:
        return TrackLogError(f"{path}: cannot read the tracking log: {exc.strerror}")

    yield from iter_lines(path, problems if problems is not None else LogProblems(), MAX_LINE_BYTES, _header,
                          lambda raw, _number: parse_line(raw), cannot_open, "invalid sample")  # fmt: skip


def read_log(path: str | Path) -> tuple[list[TrackerSample], LogProblems]:
    """All good samples of a log and the problems found (see :func:`iter_log`)."""
    problems = LogProblems()
    samples = list(iter_log(path, problems))
    return samples, problems
