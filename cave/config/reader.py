"""A typed, error-collecting reader of nested YAML values (used by :mod:`cave.config.sections`).

Each method reads one key of a mapping and returns a usable placeholder (``nan``, ``0``,
``""``) after recording ``"<path>.<key>: <problem>"``, so one pass reports every problem.

One mistake gives one error line. An unknown key close to an allowed one is reported with
"did you mean …" (:func:`difflib.get_close_matches`), and the key it stands for is then taken
as *given under the wrong name*: its own "missing value", and the missing values of every key
below it (a misspelt section), are not reported again. Likewise a missing section is reported
once, not once per key inside it (see :meth:`Reader.muted`).

Numbers (issue 21): a number must be finite as a float (an integer of 400 digits, valid YAML,
is "expected a finite number", not an ``OverflowError``); an integer outside the key's own
bounds, or outside 64 bits where the key names none (:data:`INT_LO` .. :data:`INT_HI`), is an
error naming the key; values are shown cut short (:func:`cave.files.numbers.brief`).
"""

from __future__ import annotations

import difflib
import math
from typing import Any

from cave.files.numbers import brief, finite

#: "No default": a missing key is an error.
MISSING: Any = object()
#: The integers a key takes where its field names no bounds of its own (64-bit signed): a YAML
#: integer of any length is valid YAML, but nothing this project hands an integer to (numpy,
#: GL, a serial port, a socket) takes a larger one; a key's own check may say more (swap groups).
INT_LO, INT_HI = -(2**63), 2**63 - 1


class Reader:
    """Typed access to nested YAML values that records errors instead of stopping at the first."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self.warnings: list[str] = []
        #: paths whose "missing value" errors (theirs and below) follow from an error already made
        self._muted: set[str] = set()

    def error(self, path: str, message: str) -> None:
        if message.startswith("missing value") and self.muted(path):
            return
        self.errors.append(f"{path}: {message}")

    def mute(self, path: str) -> None:
        """Report no more "missing value" at ``path`` or below it (the cause is reported)."""
        self._muted.add(path)

    def muted(self, path: str) -> bool:
        return any(path == m or path.startswith((m + ".", m + "[")) for m in self._muted)

    def section(self, parent: Any, key: str, path: str, allowed: tuple[str, ...]) -> dict:
        value = parent.get(key, {}) if isinstance(parent, dict) else {}
        return self.mapping(value, path, allowed)

    def mapping(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.error(path, f"expected a mapping, got {show(value)}")
            self.mute(path)  # its keys' "missing value" follow from this
            return {}
        for key in value:
            if key not in allowed:
                self.unknown(value, str(key), path, allowed)
        return value

    def unknown(self, m: dict, key: str, path: str, allowed: tuple[str, ...]) -> None:
        """``key`` is not allowed here: one error, with the allowed key it most resembles."""
        absent = [k for k in allowed if k not in m]
        close = difflib.get_close_matches(key, absent, n=1, cutoff=0.6) or difflib.get_close_matches(
            key, allowed, n=1, cutoff=0.6
        )
        where = f"{path}.{key}"
        if close:
            self.error(where, f"unknown key; did you mean {close[0]!r}? (allowed: {', '.join(allowed)})")
            self.mute(f"{path}.{close[0]}")
            if path == "config":  # the top's sections are named by their key alone (walls[0])
                self.mute(close[0])
        else:
            self.error(where, f"unknown key (allowed: {', '.join(allowed)})")

    def _fetch(self, m: dict, key: str, path: str, default: Any) -> Any:
        if key in m and m[key] is not None:
            return m[key]
        if default is MISSING:
            self.error(f"{path}.{key}", "missing value")
        return default

    def number(
        self, m: dict, key: str, path: str, default: Any = MISSING,
        lo: float | None = None, hi: float | None = None, positive: bool = False,
    ) -> float:
        value = self._fetch(m, key, path, default)
        if value is MISSING:
            return math.nan
        where = f"{path}.{key}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.error(where, f"expected a number, got {show(value)}")
            return math.nan
        f = finite(value)
        if f is None:
            self.error(where, f"expected a finite number, got {brief(value)}")
            return math.nan
        value = f
        if positive and value <= 0:
            self.error(where, f"must be positive, got {value:g}")
        elif lo is not None and value < lo or hi is not None and value > hi:
            self.error(where, f"must be within [{lo}, {hi}], got {value:g}")
        return value

    def integer(self, m: dict, key: str, path: str, default: Any = MISSING, lo: int | None = None,
                hi: int | None = None) -> int:  # fmt: skip
        value = self._fetch(m, key, path, default)
        if value is MISSING:
            return 0
        where = f"{path}.{key}"
        if isinstance(value, bool) or not isinstance(value, int):
            self.error(where, f"expected an integer, got {show(value)}")
            return default if isinstance(default, int) and not isinstance(default, bool) else 0
        low, high = INT_LO if lo is None else lo, INT_HI if hi is None else hi
        if value < low:
            self.error(where, f"must be at least {low}, got {brief(value)}")
        elif value > high:
            self.error(where, f"must be at most {high}, got {brief(value)}")
        else:
            return value
        return default if isinstance(default, int) and not isinstance(default, bool) else 0

    def boolean(self, m: dict, key: str, path: str, default: Any = MISSING) -> bool:
        value = self._fetch(m, key, path, default)
        if value is MISSING:
            return False
        if not isinstance(value, bool):
            self.error(f"{path}.{key}", f"expected true or false, got {show(value)}")
            return False
        return value

    def string(self, m: dict, key: str, path: str, default: Any = MISSING, choices: tuple[str, ...] = ()) -> str:
        value = self._fetch(m, key, path, default)
        if value is MISSING:
            return ""
        where = f"{path}.{key}"
        if not isinstance(value, str):
            self.error(where, f"expected a string, got {show(value)}")
            return ""
        if choices and value not in choices:
            close = difflib.get_close_matches(value, choices, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            self.error(where, f"expected one of {', '.join(choices)}, got {value!r}{hint}")
        return value

    def vector(
        self, m: dict, key: str, path: str, default: Any = MISSING, size: int = 3,
        lo: float | None = None, hi: float | None = None,
    ) -> tuple:
        value = self._fetch(m, key, path, default)
        if value is MISSING:
            return (math.nan,) * size
        where = f"{path}.{key}"
        ok = isinstance(value, list | tuple) and len(value) == size
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok:
            self.error(where, f"expected a list of {size} numbers, got {show(value)}")
            return (math.nan,) * size
        numbers = [finite(v) for v in value]
        if any(v is None for v in numbers):
            self.error(where, f"expected finite numbers, got [{', '.join(brief(v, 24) for v in value)}]")
            return (math.nan,) * size
        out = tuple(v for v in numbers if v is not None)
        if lo is not None and min(out) < lo or hi is not None and max(out) > hi:
            self.error(where, f"values must be within [{lo}, {hi}], got {list(value)}")
        return out

    def items(self, m: Any, key: str, path: str) -> list:
        value = m.get(key, []) if isinstance(m, dict) else []
        if value is None:
            return []
        if not isinstance(value, list):
            self.error(f"{path}.{key}", f"expected a list, got {show(value)}")
            return []
        return value


def show(value: Any) -> str:
    return f"{type(value).__name__} {brief(value, 60)}"
