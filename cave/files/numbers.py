"""Numbers taken from input someone else wrote (JSON payloads and lines, YAML files).

JSON and YAML give Python ``int`` of any length (up to the interpreter's 4300 digits), and a
number of 400 digits is still valid JSON. ``float()`` of an integer beyond ~1.8e308 and
``math.isfinite()`` of one raise :class:`OverflowError`, which is neither a ``ValueError`` nor
an error any reader documents. Every reader asks these two functions instead of calling
``float``/``math.isfinite`` on a raw value: they never raise, and answer None for anything that
is not a usable number, so the reader raises its own documented error naming the field and the
place (file and line, frame, key path).

* :func:`finite` -- a finite float (booleans are not numbers here), or None;
* :func:`integer` -- an ``int`` (or a float with an integral value) within ``lo .. hi``, or None.
"""

from __future__ import annotations

import math
from typing import Any


def finite(value: Any) -> float | None:
    """``value`` as a finite float; None for a non-number, a bool, NaN, ±inf or an int too large."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        f = float(value)
    except OverflowError:  # an int of more than ~309 digits
        return None
    return f if math.isfinite(f) else None


def integer(value: Any, lo: int, hi: int) -> int | None:
    """``value`` as an int within ``lo .. hi`` (an integral float counts); None otherwise."""
    if isinstance(value, bool):
        return None
    if isinstance(value, float):
        if not (math.isfinite(value) and value.is_integer()):
            return None
        value = int(value)
    if not isinstance(value, int):
        return None
    return value if lo <= value <= hi else None


def brief(value: Any, width: int = 40) -> str:
    """``repr(value)`` cut to ``width`` characters, for error messages (an int of 400 digits
    is shown by its first digits and its length)."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**18:
        try:
            digits = str(abs(value))
        except ValueError:  # beyond the interpreter's digit limit
            return "an integer of over 4300 digits"
        sign = "-" if value < 0 else ""
        return f"{sign}{digits[:8]}... (an integer of {len(digits)} digits)"
    text = repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."
