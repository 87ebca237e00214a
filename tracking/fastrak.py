"""Polhemus FASTRAK and InterSense IS-900 (FASTRAK-compatible) records: a pure parser.

Record layout (FASTRAK manual p.57-59, IS-900 User Guide p.67/p.81)::

    '0' station err item...      station '1'..'9', 'A'..'C' (IS-900 hex up to C);
                                 err is a space (OK) or a letter (a warning)

Items of the output list ``O<st>,i1,...``, in order, binary (``f``) or ASCII (``F``):

    item  content                        binary             ASCII
    0     space                          1 byte ' '         1
    1     CR LF                          2 bytes            2
    2     x, y, z (inches U / cm u)      3 x float32 LE     3 x 7 chars "Sxxx.xx"
    4     az, el, roll, degrees          3 x float32 LE     3 x 7 chars
    11    quaternion w, x, y, z          4 x float32 LE     4 x 7 chars "Sx.xxxx"
    16    stylus switch                  ' ' + '0'/'1'      ' ' + '0'/'1'
    21    IS-900 time stamp (MT: ms)     float32 LE         14 chars, integer
    22    IS-900 buttons bitmask         u8                 5 chars, integer
    23    IS-900 joystick x, y (0..255)  2 x u8             2 x 4 chars, integers

ASCII fields are fixed width and may touch (``-123.45`` fills its 7 columns), so they are cut
by column, never split on blanks. Euler angles become quaternions at once (R = Rz Ry Rx).
Each record is validated completely (header, station, error byte, literal items, number syntax,
finite values, |q| ~ 1, button and joystick ranges); on any failure the parser advances one
byte and searches for the next ``'0'``.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from tracking.records import ParseResult, Record, quat_from_zyx_deg, scan, unit_quat, zyx_deg_from_quat

BINARY_SIZES = {0: 1, 1: 2, 2: 12, 4: 12, 11: 16, 16: 2, 21: 4, 22: 1, 23: 2}
ASCII_SIZES = {0: 1, 1: 2, 2: 21, 4: 21, 11: 28, 16: 2, 21: 14, 22: 5, 23: 8}
INCH, CM = 0.0254, 0.01
#: |q| may differ from 1 by this much (4 decimals in ASCII, float32 in binary).
QUAT_TOLERANCE = 2e-3
#: Positions beyond this (device units) are garbage, whatever their syntax (FASTRAK range ~ 3 m).
MAX_POSITION = 2000.0

_NUMBER = re.compile(rb" *[-+]? *(?:\d+\.?\d*|\.\d+) *")
_INTEGER = re.compile(rb" *[-+]?\d+ *")
STATION_CHARS = {ord(c): i for i, c in enumerate("123456789", start=1)}
STATION_CHARS.update({ord("A"): 10, ord("B"): 11, ord("C"): 12, ord("a"): 10, ord("b"): 11, ord("c"): 12})


@dataclass(frozen=True)
class FastrakFormat:
    """What the tracker was told to send: output list, binary or ASCII, stations, units."""

    items: tuple[int, ...] = (2, 11, 16, 0)
    binary: bool = True
    stations: frozenset[int] = frozenset({1, 2, 3, 4})
    unit_m: float = CM  # metres per device unit: CM after 'u', INCH after 'U'
    time_unit_s: float = 1e-3  # IS-900 item 21 after 'MT'

    def __post_init__(self) -> None:
        sizes = BINARY_SIZES if self.binary else ASCII_SIZES
        unknown = [i for i in self.items if i not in sizes]
        if unknown:
            raise ValueError(f"unsupported FASTRAK output items {unknown} (supported: {sorted(sizes)})")
        if 2 not in self.items or (4 not in self.items and 11 not in self.items):
            raise ValueError("the output list needs position (2) and an orientation (4 or 11)")
        if not self.stations or not all(1 <= s <= 12 for s in self.stations):
            raise ValueError(f"stations must lie in 1..12, got {sorted(self.stations)}")

    @property
    def record_size(self) -> int:
        sizes = BINARY_SIZES if self.binary else ASCII_SIZES
        return 3 + sum(sizes[i] for i in self.items)

    def output_list_command(self, station: int) -> bytes:
        """The ``O`` command that makes the device send this format for a station."""
        return f"O{station},{','.join(str(i) for i in self.items)}\r".encode("ascii")


def station_char(station: int) -> bytes:
    return b"0123456789ABC"[station : station + 1]


def _layout(fmt: FastrakFormat) -> list[tuple[int, int, int]]:
    """(item, offset, size) of each item after the 3 header bytes."""
    sizes = BINARY_SIZES if fmt.binary else ASCII_SIZES
    out, at = [], 3
    for item in fmt.items:
        out.append((item, at, sizes[item]))
        at += sizes[item]
    return out


def _ascii_numbers(field: bytes, width: int) -> list[float] | None:
    values = []
    for k in range(0, len(field), width):
        chunk = field[k : k + width]
        if not _NUMBER.fullmatch(chunk):
            return None
        values.append(float(chunk.replace(b" ", b"")))
    return values


def _ascii_int(chunk: bytes) -> int | None:
    return int(chunk) if _INTEGER.fullmatch(chunk) else None


def _decode_at(buf, i: int, fmt: FastrakFormat, layout) -> Record | None:
    """The record starting at ``buf[i]``, or None when any invariant fails."""
    if buf[i] != 0x30:
        return None
    station = STATION_CHARS.get(buf[i + 1])
    if station is None or station not in fmt.stations:
        return None
    err = buf[i + 2]
    if not (err == 0x20 or 0x41 <= err <= 0x5A or 0x61 <= err <= 0x7A):
        return None
    pos: tuple[float, float, float] | None = None
    euler: Sequence[float] | None = None
    quat: tuple[float, float, float, float] | None = None
    buttons, device_time = 0, None
    axes: tuple[float, ...] = ()
    for item, off, size in layout:
        field = bytes(buf[i + off : i + off + size])
        if item == 0:
            if field != b" ":
                return None
        elif item == 1:
            if field != b"\r\n":
                return None
        elif item == 16:
            if field[0] != 0x20 or field[1] not in (0x30, 0x31):
                return None
            buttons |= field[1] - 0x30
        elif item in (2, 4, 11):
            values: Sequence[float] | None
            if fmt.binary:
                values = struct.unpack("<3f" if size == 12 else "<4f", field)
            else:
                values = _ascii_numbers(field, 7)
                if values is None:
                    return None
            if not all(math.isfinite(v) for v in values):
                return None
            if item == 2:
                if max(abs(v) for v in values) > MAX_POSITION:
                    return None
                x, y, z = values
                pos = (x * fmt.unit_m, y * fmt.unit_m, z * fmt.unit_m)
            elif item == 4:
                if max(abs(v) for v in values) > 360.0:
                    return None
                euler = values
            else:
                q = unit_quat((values[1], values[2], values[3], values[0]), QUAT_TOLERANCE)
                if q is None:
                    return None
                quat = q
        elif item == 21:
            if fmt.binary:
                (stamp,) = struct.unpack("<f", field)
            else:
                stamp = _ascii_int(field)
                if stamp is None:
                    return None
            if not math.isfinite(stamp) or stamp < 0:
                return None
            device_time = stamp * fmt.time_unit_s
        elif item == 22:
            value = field[0] if fmt.binary else _ascii_int(field)
            if value is None or not 0 <= value <= 255:
                return None
            buttons |= value
        elif item == 23:
            a, b = (field[0], field[1]) if fmt.binary else (_ascii_int(field[:4]), _ascii_int(field[4:]))
            if a is None or b is None or not (0 <= a <= 255 and 0 <= b <= 255):
                return None
            axes = tuple(max(-1.0, min(1.0, (r - 127) / 128.0)) for r in (a, b))
    assert pos is not None  # FastrakFormat requires item 2 (position)
    if quat is None:
        assert euler is not None  # ... and item 4 where item 11 (the quaternion) is missing
        quat = quat_from_zyx_deg(*euler)
    return Record(station, pos, quat, buttons, axes, device_time, chr(err))


def _next_zero(buf, i: int) -> int:
    j = buf.find(b"0", i)
    return len(buf) if j < 0 else j


def parse_fastrak(buf, fmt: FastrakFormat) -> ParseResult:
    """Decode every complete record in ``buf`` (bytes or bytearray) for output format ``fmt``."""
    layout = _layout(fmt)
    return scan(buf, fmt.record_size, _next_zero, lambda b, i: _decode_at(b, i, fmt, layout))


def encode_fastrak(record: Record, fmt: FastrakFormat) -> bytes:
    """The bytes a device would send for ``record`` (for emulators and tests)."""
    out = bytearray(b"0" + station_char(record.station) + record.status.encode("ascii"))
    x, y, z, w = record.quat
    for item in fmt.items:
        if item == 0:
            out += b" "
        elif item == 1:
            out += b"\r\n"
        elif item == 16:
            out += b" 1" if record.buttons & 1 else b" 0"
        elif item in (2, 4, 11):
            if item == 2:
                values = [v / fmt.unit_m for v in record.pos]
            elif item == 4:
                values = list(zyx_deg_from_quat(record.quat))
            else:
                values = [w, x, y, z]
            if fmt.binary:
                out += struct.pack(f"<{len(values)}f", *values)
            else:
                spec = "{:7.2f}" if item != 11 else "{:7.4f}"
                out += "".join(spec.format(v)[-7:] for v in values).encode("ascii")
        elif item == 21:
            stamp = (record.device_time or 0.0) / fmt.time_unit_s
            out += struct.pack("<f", stamp) if fmt.binary else f"{int(stamp):14d}".encode("ascii")
        elif item == 22:
            out += (
                bytes([record.buttons & 0xFF])
                if fmt.binary
                else f"{record.buttons & 0xFF:5d}".encode("ascii")
            )
        elif item == 23:
            axes = record.axes or (0.0, 0.0)
            raw = [max(0, min(255, round(a * 128 + 127))) for a in axes[:2]]
            out += bytes(raw) if fmt.binary else f"{raw[0]:4d}{raw[1]:4d}".encode("ascii")
    return bytes(out)
