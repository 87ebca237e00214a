"""JSON Lines files read one way everywhere (tracking logs, session files): strict JSON per line.

* :func:`strict_json` parses one line: UTF-8, at most ``max_bytes``, ``NaN``/``Infinity``
  refused, integers too long for Python refused, nesting bounded by the interpreter; only json
  is used (never eval or pickle) and nothing but :class:`BadLineError` leaves it.
* :func:`read_line` reads the next line of at most ``max_bytes`` (a longer one is skipped to its
  end without being held in memory) and says whether it ended with a newline.
* :func:`iter_lines` is the reading loop both files share: the header line checked by the
  caller's function, then every line parsed by the caller's function; a bad line is skipped,
  counted by kind and named with its line number in a :class:`cave.wire.tracklog.LogProblems`-like
  ``problems``; an unterminated last line (a writer that stopped mid-line) is a "torn last line";
  a file that goes away mid-read ends the iteration with one problem. Nothing after the header
  ends it early.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, TypeVar

from cave.errors import CaveError

T = TypeVar("T")


class BadLineError(CaveError, ValueError):
    """One line that is not a good record; ``kind`` names the problem (each file lists its kinds)."""

    def __init__(self, kind: str, detail: str = ""):
        super().__init__(f"{kind} ({detail})" if detail else kind)
        self.kind = kind


def _no_constant(name: str) -> Any:
    raise BadLineError("non-finite value", name)


def strict_json(raw: bytes, max_bytes: int) -> Any:
    """One line's JSON value; :class:`BadLineError` with kind "line too long", "not UTF-8 text",
    "invalid JSON", "non-finite value", "too deeply nested" or "number out of range"."""
    if len(raw) > max_bytes:
        raise BadLineError("line too long", f"{len(raw)} bytes, at most {max_bytes}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BadLineError("not UTF-8 text", f"byte {exc.start + 1}") from None
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise BadLineError("invalid JSON", f"{exc.msg} at column {exc.colno}") from None
    except RecursionError:
        raise BadLineError("too deeply nested") from None
    except BadLineError:  # NaN / Infinity, from parse_constant
        raise
    except ValueError as exc:  # an integer of more digits than Python converts
        raise BadLineError("number out of range", str(exc)[:60]) from None


def read_line(f: IO[bytes], max_bytes: int) -> tuple[bytes, bool]:
    """The next line of at most ``max_bytes`` (+1: too long, the rest is skipped unread);
    returns (line, whether it ended with a newline)."""
    raw = f.readline(max_bytes + 1)
    if len(raw) > max_bytes and not raw.endswith(b"\n"):
        while True:
            more = f.readline(1 << 16)
            if not more or more.endswith(b"\n"):
                return raw, bool(more)
    return raw, raw.endswith(b"\n")


def first_line(path: Path, max_bytes: int, cannot_open: Callable[[OSError], Exception]) -> bytes:
    """The first line of a file (for its header check); ``cannot_open(exc)`` when it cannot be read."""
    try:
        with path.open("rb") as f:
            return read_line(f, max_bytes)[0]
    except OSError as exc:
        raise cannot_open(exc) from None


def iter_lines(path: Path, problems: Any, max_bytes: int, header: Callable[[Path, bytes], Any],
               parse: Callable[[bytes, int], T], cannot_open: Callable[[OSError], Exception],
               read_kind: str) -> Iterator[T]:  # fmt: skip
    """Every good item of a JSON Lines file (module docstring). ``header(path, first_line)``
    raises the file's own error for a bad first line; ``parse(line, number)`` returns an item or
    raises :class:`BadLineError`; ``cannot_open(exc)`` is the error for a file that cannot be
    opened; ``read_kind`` the problem kind of a read that fails midway."""
    try:
        f = path.open("rb")
    except OSError as exc:
        raise cannot_open(exc) from None
    with f:
        first, _ = read_line(f, max_bytes)
        header(path, first)
        number = 1
        while True:
            try:
                raw, complete = read_line(f, max_bytes)
            except OSError as exc:  # the file went away under us: report, stop like at the end
                problems.add(path, number + 1, read_kind, f"cannot read on: {exc.strerror}")
                return
            if not raw:
                return
            number += 1
            if not raw.strip():
                continue
            try:
                item = parse(raw.strip(), number)
            except BadLineError as exc:
                if not complete and exc.kind != "line too long":
                    problems.torn_tail = True
                    problems.add(path, number, "torn last line", "torn last line (the writer stopped mid-line)")
                else:
                    problems.add(path, number, exc.kind, str(exc))
                continue
            yield item
