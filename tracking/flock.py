"""Ascension Flock of Birds records (RS-232 protocol): a pure parser.

Each 16-bit two's-complement word W travels as two 7-bit bytes, LS byte first::

    lsb = (W >> 2) & 0x7F,  msb = (W >> 9) & 0x7F,  W = int16((lsb << 2) | (msb << 9))

Bit 7 (the *phasing bit*) is set on the first byte of a record and clear on every other
byte. Words: POSITION/ANGLES (command ``Y``) X, Y, Z, Zang (az), Yang (el), Xang (roll);
POSITION/QUATERNION (``]``) X, Y, Z, q0 (w), q1, q2, q3. In group mode (``P 23 01``) a record
is followed by one byte, bit 7 clear, holding the bird's FBB address (1..30).

Scaling: position W * FS / 32768 inches (FS = 36, 72 with ``P 03 01 00``, or 144 with an
Extended Range Transmitter); angles W * 180 / 32768 degrees, R = Rz(az) Ry(el) Rx(roll);
quaternion W / 32768. A record is accepted only if the phasing rule holds for every byte,
the address is in range and |q| ~ 1; otherwise the parser moves to the next byte with bit 7.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from tracking.records import ParseResult, Record, quat_from_zyx_deg, scan, unit_quat, zyx_deg_from_quat

INCH = 0.0254
POSITION_ANGLES, POSITION_QUATERNION = "position/angles", "position/quaternion"
COMMANDS = {POSITION_ANGLES: b"Y", POSITION_QUATERNION: b"]"}
WORDS = {POSITION_ANGLES: 6, POSITION_QUATERNION: 7}
#: 14-bit words: each component is within 2^-13 of the truth, so |q| is within ~3e-4 of 1.
QUAT_TOLERANCE = 5e-3
#: Parameter 3 (position scaling) values for ``P 03 <v> 00``.
SCALE_PARAMETER = {36.0: 0, 72.0: 1}


@dataclass(frozen=True)
class FlockFormat:
    mode: str = POSITION_QUATERNION
    group: bool = False
    full_scale_in: float = 36.0  # 36, 72, or 144 with an ERT
    ert: bool = False  # an Extended Range Transmitter at address 1 (receivers from 2)

    def __post_init__(self) -> None:
        if self.mode not in WORDS:
            raise ValueError(f"Flock mode must be {POSITION_ANGLES!r} or {POSITION_QUATERNION!r}")
        if self.full_scale_in not in (36.0, 72.0, 144.0):
            raise ValueError(f"Flock full-scale range must be 36, 72 or 144 inches, got {self.full_scale_in}")

    @property
    def record_size(self) -> int:
        return 2 * WORDS[self.mode] + (1 if self.group else 0)


def _word(lsb: int, msb: int) -> int:
    w = ((lsb & 0x7F) << 2) | ((msb & 0x7F) << 9)
    return w - 0x10000 if w & 0x8000 else w


def _decode_at(buf, i: int, fmt: FlockFormat) -> Record | None:
    size = fmt.record_size
    if not buf[i] & 0x80:
        return None
    for k in range(i + 1, i + size):
        if buf[k] & 0x80:
            return None
    words = [_word(buf[i + 2 * k], buf[i + 2 * k + 1]) for k in range(WORDS[fmt.mode])]
    scale = fmt.full_scale_in / 32768.0 * INCH
    pos = (words[0] * scale, words[1] * scale, words[2] * scale)
    if fmt.mode == POSITION_ANGLES:
        deg = 180.0 / 32768.0
        quat = quat_from_zyx_deg(words[3] * deg, words[4] * deg, words[5] * deg)
    else:
        q = unit_quat(
            (words[4] / 32768.0, words[5] / 32768.0, words[6] / 32768.0, words[3] / 32768.0), QUAT_TOLERANCE
        )
        if q is None:
            return None
        quat = q
    station = 1
    if fmt.group:
        address = buf[i + size - 1]
        if not 1 <= address <= 30:
            return None
        station = address - (1 if fmt.ert else 0)
        if station < 1:
            return None
    return Record(station, pos, quat)


_PHASING = re.compile(rb"[\x80-\xff]")


def _next_phasing(buf, i: int) -> int:
    m = _PHASING.search(buf, i)
    return len(buf) if m is None else m.start()


def parse_flock(buf, fmt: FlockFormat) -> ParseResult:
    """Decode every complete record in ``buf``; see the module docstring for the rules."""
    return scan(buf, fmt.record_size, _next_phasing, lambda b, i: _decode_at(b, i, fmt))


def _split(word: int) -> tuple[int, int]:
    w = word & 0xFFFF
    return (w >> 2) & 0x7F, (w >> 9) & 0x7F


def encode_flock(record: Record, fmt: FlockFormat, address: int | None = None) -> bytes:
    """The bytes a bird would send for ``record`` (for emulators and tests)."""
    scale = fmt.full_scale_in / 32768.0 * INCH

    def clamp(v: float) -> int:
        return max(-32768, min(32767, round(v)))

    words = [clamp(p / scale) for p in record.pos]
    x, y, z, w = record.quat
    if fmt.mode == POSITION_ANGLES:
        words += [clamp(a * 32768.0 / 180.0) for a in zyx_deg_from_quat(record.quat)]
    else:
        words += [clamp(c * 32768.0) for c in (w, x, y, z)]
    out = bytearray()
    for word in words:
        out += bytes(_split(word))
    out[0] |= 0x80
    if fmt.group:
        out.append(address if address is not None else record.station + (1 if fmt.ert else 0))
    return bytes(out)
