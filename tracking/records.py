"""What every tracker parser returns, and the fast scalar rotation helpers they share.

A parser is a pure function ``parse(buffer, format) -> ParseResult``: the records it decoded,
how many bytes it consumed (the caller drops them from its buffer and keeps the rest for the
next read), and how often it had to resynchronise. Parsers never raise on bad bytes: they
advance one byte and count; only a bad *format* (a programming error) raises.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from cave.errors import CaveError


class TrackerError(CaveError):
    """Base of the tracking errors."""


class DeviceError(TrackerError):
    """The device reported a problem (an error code, a status record saying so)."""


class LinkError(TrackerError):
    """The host detected a problem: timeout, lost port, lost sync, a peer that broke protocol."""


class Record(NamedTuple):
    """One decoded station report, in the device's frame, converted to metres.

    A named tuple, not a dataclass: parsers build one per record and it is 5x cheaper to make.
    """

    station: int
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]  # x, y, z, w
    buttons: int = 0
    axes: tuple[float, ...] = ()
    device_time: float | None = None  # s, on the device's own clock
    status: str = " "  # FASTRAK / IS-900 error byte (space = OK)
    pose_valid: bool = True  # False: pos/quat are held (e.g. an occluded DTrack Flystick), controls are fresh


@dataclass
class ParseResult:
    records: list[Record] = field(default_factory=list)
    consumed: int = 0
    resyncs: int = 0  # times the parser lost sync and had to search again
    skipped: int = 0  # bytes it skipped while searching


def scan(buf, size: int, find_start, decode) -> ParseResult:
    """The resynchronising loop every fixed-size record parser shares.

    ``find_start(buf, i)`` is the index of the next byte at or after ``i`` that can start a
    record (``len(buf)`` if none); ``decode(buf, i)`` is the record starting at ``i`` or None
    when an invariant fails, and then the scan moves on by one byte. An incomplete record at the
    end is left unconsumed for the next call.
    """
    result = ParseResult()
    n = len(buf)
    i = 0
    lost = False
    while i < n:
        j = find_start(buf, i)
        if j > i:
            result.skipped += j - i
            result.resyncs += not lost
            lost = True
            i = j
            if i >= n:
                break
        if n - i < size:
            break
        record = decode(buf, i)
        if record is None:
            result.resyncs += not lost
            lost = True
            result.skipped += 1
            i += 1
            continue
        lost = False
        result.records.append(record)
        i += size
    result.consumed = i
    return result


def quat_from_zyx_deg(az: float, el: float, roll: float) -> tuple[float, float, float, float]:
    """``Rz(az) @ Ry(el) @ Rx(roll)`` as (x, y, z, w), angles in degrees (scalar, fast)."""
    hz, hy, hx = math.radians(az) * 0.5, math.radians(el) * 0.5, math.radians(roll) * 0.5
    cz, sz, cy, sy, cx, sx = (
        math.cos(hz),
        math.sin(hz),
        math.cos(hy),
        math.sin(hy),
        math.cos(hx),
        math.sin(hx),
    )
    return (
        cz * cy * sx - sz * sy * cx,
        cz * sy * cx + sz * cy * sx,
        sz * cy * cx - cz * sy * sx,
        cz * cy * cx + sz * sy * sx,
    )


def zyx_deg_from_quat(q) -> tuple[float, float, float]:
    """(az, el, roll) in degrees with ``Rz(az) Ry(el) Rx(roll)`` equal to quaternion (x, y, z, w)."""
    x, y, z, w = q
    az = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    el = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    return math.degrees(az), math.degrees(el), math.degrees(roll)


def unit_quat(q, tolerance: float) -> tuple[float, float, float, float] | None:
    """``q`` normalised, or None when it is not finite or its norm is off by more than ``tolerance``."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (abs(n - 1.0) <= tolerance):  # also rejects NaN
        return None
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
