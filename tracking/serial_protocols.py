"""One protocol object per serial tracker: what to send, what to expect, how to reset.

A protocol object does no I/O of its own except through the port handed to it (pyserial's
framing classes are the model): the driver (:class:`tracking.serial_driver.SerialTracker`)
owns the port, the watchdog, reconnection and the clock map, and asks the protocol for

* ``init_commands(level)``: the bytes sent after every (re)open; ``level`` is the watchdog's
  escalation: 0 normal, 1 adds a CR first (ends a half-sent command), 2 also resets the device
  (FASTRAK ``^Y``; Flock: the RTS pulse of :meth:`FlockProtocol.reset`);
* ``poll_command``: sent before every read in polled (non-continuous) mode;
* ``stop_command``: sent before the port is closed (stop streaming);
* ``prepare(port)``: line settings before the port is opened (the Flock holds RTS low);
* ``reset(port, sleep, wait_s)``: the hardware reset at escalation level 2 (seconds);
* ``parse(buf) -> ParseResult``: the pure parser with resync (:mod:`tracking.records`).

Wire formats (FASTRAK / IS-900 ``c``, ``O<st>,<items>``, ``u``/``U``, ``f``/``F``, ``MT``,
``MZ``, ``C``, ``P``; Flock ``P 03``, ``P 23 01``, ``0xF0+addr``, ``]``/``Y``, ``@``, ``B``)
are those of the manuals, summarised in :mod:`tracking.fastrak` and :mod:`tracking.flock`.
A new serial tracker is one parser module plus one class here and one entry in
:data:`PROTOCOLS`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any, Protocol

from tracking.fastrak import CM, FastrakFormat, parse_fastrak
from tracking.flock import COMMANDS, SCALE_PARAMETER, FlockFormat, parse_flock
from tracking.records import ParseResult


class SerialProtocol(Protocol):
    """What the generic serial driver needs to know about one kind of device."""

    name: str
    poll_command: bytes
    stop_command: bytes

    def init_commands(self, level: int = 0) -> bytes: ...

    def prepare(self, port: Any) -> None: ...

    def reset(self, port: Any, sleep: Callable[[float], None] = time.sleep, wait_s: float = 0.0) -> None: ...

    def parse(self, buf: bytes | bytearray) -> ParseResult: ...


class FastrakProtocol:
    """Polhemus FASTRAK: position, quaternion, buttons; centimetres; binary or ASCII."""

    name = "fastrak"
    poll_command = b"P"
    stop_command = b"c"  # continuous off
    default_items: tuple[int, ...] = (2, 11, 16, 0)

    def __init__(self, stations: Iterable[int], binary: bool = True, continuous: bool = True,
                 fmt: FastrakFormat | None = None) -> None:  # fmt: skip
        self.stations = tuple(sorted(stations))
        self.continuous = continuous
        self.format = fmt or FastrakFormat(
            items=self.default_items, binary=binary, stations=frozenset(self.stations), unit_m=CM
        )

    def _clock_commands(self) -> bytes:
        return b""

    def init_commands(self, level: int = 0) -> bytes:
        out = bytearray(b"\r" if level >= 1 else b"")
        if level >= 2:
            out += b"\x19"  # ^Y: re-initialise to the factory state
        out += b"c"
        for station in self.stations:
            out += self.format.output_list_command(station)
        out += b"u" if self.format.unit_m == CM else b"U"
        out += b"f" if self.format.binary else b"F"
        out += self._clock_commands()
        if self.continuous:
            out += b"C"
        return bytes(out)

    def prepare(self, port: Any) -> None:
        """Nothing to set before opening."""

    def reset(self, port: Any, sleep: Callable[[float], None] = time.sleep, wait_s: float = 0.0) -> None:
        """The reset is the ``^Y`` inside :meth:`init_commands` at level 2: nothing to pulse."""

    def parse(self, buf: bytes | bytearray) -> ParseResult:
        return parse_fastrak(buf, self.format)


class Is900Protocol(FastrakProtocol):
    """InterSense IS-900: the FASTRAK protocol plus its own items and a millisecond clock."""

    name = "isense"
    default_items = (2, 11, 21, 22, 23, 0)

    def _clock_commands(self) -> bytes:
        return b"MT\rMZ\r" if 21 in self.format.items else b""  # ms time stamps, zero the clock


class FlockProtocol:
    """Ascension Flock of Birds: binary words with a phasing bit; RTS high holds it in reset."""

    name = "flock"
    poll_command = b"B"  # point: one record per bird
    stop_command = b"B"  # leaves stream mode

    def __init__(self, stations: Iterable[int], continuous: bool = True, fmt: FlockFormat | None = None) -> None:
        self.stations = tuple(sorted(stations))
        self.continuous = continuous
        self.format = fmt or FlockFormat(group=len(self.stations) > 1)

    def init_commands(self, level: int = 0) -> bytes:
        f = self.format
        out = bytearray()
        if f.full_scale_in in SCALE_PARAMETER:
            out += b"P\x03" + bytes([SCALE_PARAMETER[f.full_scale_in], 0])
        if f.group:
            out += b"P\x23\x01"
            for station in self.stations:
                address = station + (1 if f.ert else 0)
                out += bytes([0xF0 + address]) + COMMANDS[f.mode]
        else:
            out += COMMANDS[f.mode]
        if self.continuous:
            out += b"@"
        return bytes(out)

    def prepare(self, port: Any) -> None:
        port.rts = False  # RTS high holds the bird in reset

    def reset(self, port: Any, sleep: Callable[[float], None] = time.sleep, wait_s: float = 0.0) -> None:
        port.rts = True
        sleep(min(wait_s, 1.0))
        port.rts = False

    def parse(self, buf: bytes | bytearray) -> ParseResult:
        return parse_flock(buf, self.format)


PROTOCOLS: dict[str, type] = {"fastrak": FastrakProtocol, "isense": Is900Protocol, "flock": FlockProtocol}


def make_protocol(name: str, stations: Iterable[int], binary: bool = True, continuous: bool = True,
                  fastrak_format: FastrakFormat | None = None,
                  flock_format: FlockFormat | None = None) -> SerialProtocol:  # fmt: skip
    """The protocol object for ``name`` (a key of :data:`PROTOCOLS`)."""
    if name == "flock":
        return FlockProtocol(stations, continuous, flock_format)
    if name in PROTOCOLS:
        return PROTOCOLS[name](stations, binary, continuous, fastrak_format)
    raise ValueError(f"serial tracker protocol must be one of {', '.join(PROTOCOLS)}, got {name!r}")
