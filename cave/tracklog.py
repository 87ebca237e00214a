"""The tracking log: JSON Lines, appendable, readable after a crash (DESIGN §5).

First line (the header)::

    {"format": "cave-tracklog", "version": 1, "units": "m", "frame": "cave", ...}

then one sample per line::

    {"t": 12.345678, "sensor": "head", "pos": [x, y, z], "quat": [x, y, z, w],
     "buttons": 0, "axes": [0.0, 0.0]}

``frame`` is ``"cave"`` when poses are already calibrated, ``"tracker"`` when they are raw.
The writer flushes every line. The reader keeps every good line: a malformed line in the middle
is reported with its line number and skipped; a torn last line (a crash mid-write) is reported
and skipped. Only json is used to decode, never pickle or eval.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from cave.errors import CaveError
from cave.samples import SampleError, TrackerSample, make_sample

FORMAT = "cave-tracklog"
VERSION = 1


class TrackLogError(CaveError, ValueError):
    """The log cannot be read at all (missing, no header, wrong format or version)."""


@dataclass
class LogProblems:
    """Lines the reader skipped, each as ``"FILE:LINE: reason"``."""

    lines: list[str] = field(default_factory=list)
    torn_tail: bool = False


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


def _sample_from(obj: Any) -> TrackerSample:
    if not isinstance(obj, dict):
        raise SampleError(f"expected a JSON object, got {type(obj).__name__}")
    missing = [k for k in ("t", "sensor", "pos") if k not in obj]
    if missing:
        raise SampleError(f"missing {', '.join(missing)}")
    unknown = set(obj) - {"t", "sensor", "pos", "quat", "buttons", "axes"}
    if unknown:
        raise SampleError(f"unknown keys {sorted(unknown)}")
    pos, quat = obj["pos"], obj.get("quat", [0, 0, 0, 1])
    if not (isinstance(pos, list) and len(pos) == 3 and isinstance(quat, list) and len(quat) == 4):
        raise SampleError("pos must hold 3 numbers and quat 4")
    numbers = [obj["t"], *pos, *quat, *obj.get("axes", [])]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers):
        raise SampleError("t, pos, quat and axes must be numbers")
    buttons = obj.get("buttons", 0)
    if not isinstance(buttons, int) or isinstance(buttons, bool):
        raise SampleError(f"buttons must be an integer, got {buttons!r}")
    if not isinstance(obj["sensor"], str) or not obj["sensor"]:
        raise SampleError("sensor must be a non-empty string")
    return make_sample(obj["t"], obj["sensor"], pos, quat, buttons, obj.get("axes", []))


def read_header(path: str | Path) -> dict:
    path = Path(path)
    try:
        with path.open("r", encoding="utf-8") as f:
            first = f.readline()
    except OSError as exc:
        raise TrackLogError(f"{path}: cannot read the tracking log: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise TrackLogError(f"{path}:1: not UTF-8 text") from None
    try:
        head = json.loads(first)
    except json.JSONDecodeError:
        raise TrackLogError(f"{path}:1: not a cave tracking log (the first line is not JSON)") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise TrackLogError(f"{path}:1: not a cave tracking log (format must be {FORMAT!r})")
    if head.get("version") != VERSION:
        raise TrackLogError(
            f"{path}:1: tracking log version {head.get('version')!r}; this cave reads {VERSION}"
        )
    if head.get("units", "m") != "m" or head.get("frame", "cave") not in ("cave", "tracker"):
        raise TrackLogError(f"{path}:1: units must be 'm' and frame 'cave' or 'tracker'")
    return head


def iter_log(path: str | Path, problems: LogProblems | None = None) -> Iterator[TrackerSample]:
    """Yield every good sample of a log; skipped lines are recorded in ``problems``."""
    path = Path(path)
    read_header(path)
    problems = problems if problems is not None else LogProblems()
    with path.open("rb") as f:
        f.readline()
        number = 1
        for raw in f:
            number += 1
            torn = not raw.endswith(b"\n")
            text = raw.strip()
            if not text:
                continue
            try:
                yield _sample_from(json.loads(text.decode("utf-8")))
            except (json.JSONDecodeError, UnicodeDecodeError, SampleError) as exc:
                reason = "torn last line (the writer stopped mid-line)" if torn else _reason(exc)
                problems.lines.append(f"{path}:{number}: {reason}; line skipped")
                problems.torn_tail = torn


def _reason(exc: Exception) -> str:
    if isinstance(exc, json.JSONDecodeError):
        return f"invalid JSON ({exc.msg} at column {exc.colno})"
    if isinstance(exc, UnicodeDecodeError):
        return "not UTF-8 text"
    return f"invalid sample ({exc})"


def read_log(path: str | Path) -> tuple[list[TrackerSample], LogProblems]:
    """All good samples of a log and the problems found (see :func:`iter_log`)."""
    problems = LogProblems()
    samples = list(iter_log(path, problems))
    return samples, problems
