"""The thin serial driver around the pure parsers: port, initialisation, watchdog, reconnection.

The port is opened with ``serial.serial_for_url``, so a device path, a pseudo-terminal,
``loop://``, ``socket://host:port`` or ``rfc2217://`` all work; tests inject ``opener``.

* **Initialisation** (sent at open and after every watchdog reset):
  FASTRAK / IS-900: ``c`` (continuous off), ``O<st>,<items>`` per station, ``u`` (cm) or
  ``U`` (inches), ``f`` (binary) or ``F`` (ASCII), for the IS-900 ``MT`` (ms time stamps) and
  ``MZ`` (zero the clock), then ``C`` (continuous) -- or ``P`` before every read when polled.
  Flock of Birds: RTS held low (RTS high resets the bird), ``P 03`` (full-scale range),
  ``P 23 01`` in group mode, the record command (``]`` or ``Y``, prefixed ``0xF0+addr`` per
  bird in group mode), then ``@`` (stream) -- or ``B`` before every read when polled.
* **Watchdog**: no record for ``watchdog_s`` -> close, reopen, initialise again, escalating:
  level 1 adds a CR before ``c``, level 2 sends ``^Y`` (FASTRAK re-initialise) or pulses RTS
  (Flock hardware reset) and waits ``reset_wait_s``.
* **Reconnection**: when the port disappears (unplugged USB adapter) the driver keeps trying to
  reopen it every ``retry_s`` and reports the state in :attr:`status`.
* **Clocks**: where the device stamps its records (IS-900 item 21), sample time is the device
  time plus the offset ``min(arrival - device)`` over the last ``clock_window_s`` (a running
  min-filter: immune to records that were buffered together); elsewhere the arrival time.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from cave.samples import TrackerSample
from tracking.fastrak import CM, FastrakFormat, parse_fastrak
from tracking.flock import COMMANDS, SCALE_PARAMETER, FlockFormat, parse_flock
from tracking.records import LinkError, ParseResult, Record

log = logging.getLogger("cave.tracking.serial")

PROTOCOLS = ("fastrak", "isense", "flock")


class ClockMap:
    """Device clock -> host clock by a running minimum of ``arrival - device`` (seconds)."""

    def __init__(self, window_s: float = 10.0):
        self.window_s = window_s
        self._pairs: collections.deque[tuple[float, float]] = collections.deque()
        self.offset: float | None = None

    def map(self, device_t: float, arrival: float) -> float:
        self._pairs.append((arrival, arrival - device_t))
        while self._pairs and self._pairs[0][0] < arrival - self.window_s:
            self._pairs.popleft()
        self.offset = min(d for _, d in self._pairs)
        return device_t + self.offset

    def reset(self) -> None:
        self._pairs.clear()
        self.offset = None


@dataclass
class DriverStats:
    records: int = 0
    resyncs: int = 0
    skipped_bytes: int = 0
    resets: int = 0
    reconnects: int = 0
    invalid: int = 0


def default_fastrak_format(protocol: str, binary: bool, stations) -> FastrakFormat:
    items = (2, 11, 21, 22, 23, 0) if protocol == "isense" else (2, 11, 16, 0)
    return FastrakFormat(items=items, binary=binary, stations=frozenset(stations), unit_m=CM)


class SerialTracker:
    """A FASTRAK, IS-900 or Flock of Birds on a serial port, read as :class:`TrackerSample`."""

    finished = False  # a live device never runs out

    def __init__(
        self,
        url: str,
        protocol: str = "fastrak",
        baudrate: int = 115200,
        roles: dict[int, str] | None = None,
        binary: bool = True,
        continuous: bool = True,
        fastrak_format: FastrakFormat | None = None,
        flock_format: FlockFormat | None = None,
        watchdog_s: float = 1.0,
        retry_s: float = 0.5,
        reset_wait_s: float = 0.0,
        clock: Callable[[], float] = time.monotonic,
        opener: Callable | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        if protocol not in PROTOCOLS:
            raise ValueError(
                f"serial tracker protocol must be one of {', '.join(PROTOCOLS)}, got {protocol!r}"
            )
        self.url, self.protocol, self.baudrate = url, protocol, baudrate
        self.roles = dict(roles or {1: "head", 2: "wand"})
        stations = sorted(self.roles)
        self.fastrak = fastrak_format or default_fastrak_format(protocol, binary, stations)
        self.flock = flock_format or FlockFormat(group=len(stations) > 1)
        self.continuous = continuous
        self.watchdog_s, self.retry_s, self.reset_wait_s = watchdog_s, retry_s, reset_wait_s
        self.clock, self.sleep = clock, sleep
        if opener is None:
            import serial

            opener = serial.serial_for_url
        self.opener = opener
        self.port = None
        self.buffer = bytearray()
        self.stats = DriverStats()
        self.clock_map = ClockMap()
        self.escalation = 0
        self.status = "closed"
        self._last_record = self.clock()
        self._next_retry = 0.0

    # ------------------------------------------------------------------ port handling
    def open(self) -> None:
        """Open the port and initialise the device; raises :class:`LinkError` if it cannot."""
        try:
            self.port = self.opener(
                self.url, baudrate=self.baudrate, bytesize=8, parity="N", stopbits=1,
                timeout=0, rtscts=False, xonxoff=False, do_not_open=True,
            )  # fmt: skip
            if self.protocol == "flock":
                self.port.rts = False  # RTS high holds the bird in reset
            self.port.open()
        except Exception as exc:  # serial.SerialException, OSError, ValueError for bad URLs
            self.port = None
            self.status = "disconnected"
            raise LinkError(f"cannot open tracker port {self.url!r}: {exc}") from None
        self.buffer.clear()
        self.clock_map.reset()
        self._initialise()
        self.status = "running"
        self._last_record = self.clock()

    def close(self) -> None:
        if self.port is not None:
            try:
                if self.protocol == "flock":
                    self.port.write(b"B")  # stop streaming
                else:
                    self.port.write(b"c")
            except Exception:  # the port may already be gone
                pass
            with contextlib.suppress(Exception):
                self.port.close()
        self.port = None
        self.status = "closed"

    def init_commands(self, level: int = 0) -> bytes:
        """The initialisation bytes for escalation ``level`` (without the reset pulse)."""
        if self.protocol == "flock":
            f = self.flock
            out = bytearray()
            if f.full_scale_in in SCALE_PARAMETER:
                out += b"P\x03" + bytes([SCALE_PARAMETER[f.full_scale_in], 0])
            if f.group:
                out += b"P\x23\x01"
                for station in sorted(self.roles):
                    address = station + (1 if f.ert else 0)
                    out += bytes([0xF0 + address]) + COMMANDS[f.mode]
            else:
                out += COMMANDS[f.mode]
            if self.continuous:
                out += b"@"
            return bytes(out)
        out = bytearray(b"\r" if level >= 1 else b"")
        if level >= 2:
            out += b"\x19"
        out += b"c"
        for station in sorted(self.roles):
            out += self.fastrak.output_list_command(station)
        out += b"u" if self.fastrak.unit_m == CM else b"U"
        out += b"f" if self.fastrak.binary else b"F"
        if self.protocol == "isense" and 21 in self.fastrak.items:
            out += b"MT\rMZ\r"
        if self.continuous:
            out += b"C"
        return bytes(out)

    def _initialise(self) -> None:
        if self.escalation >= 2:
            if self.protocol == "flock":
                self.port.rts = True
                self.sleep(min(self.reset_wait_s, 1.0))
                self.port.rts = False
            if self.reset_wait_s:
                self.sleep(self.reset_wait_s)
        self.port.write(self.init_commands(self.escalation))
        self.port.flush()

    def _reset(self, reason: str) -> None:
        self.stats.resets += 1
        self.escalation = min(self.escalation + 1, 2)
        log.warning("tracker on %s: %s; resetting (level %d)", self.url, reason, self.escalation)
        self.close()
        try:
            self.open()
        except LinkError as exc:
            log.warning("%s", exc)
        self._last_record = self.clock()

    # ------------------------------------------------------------------ reading
    def _parse(self) -> ParseResult:
        if self.protocol == "flock":
            return parse_flock(self.buffer, self.flock)
        return parse_fastrak(self.buffer, self.fastrak)

    def poll_command(self) -> bytes:
        if self.protocol == "flock":
            return b"B"
        return b"P"

    def read(self, timeout: float = 0.05) -> list[TrackerSample]:
        """Samples decoded from whatever arrives within ``timeout`` s (never raises on bad bytes)."""
        now = self.clock()
        if self.port is None:
            if now >= self._next_retry:
                self._next_retry = now + self.retry_s
                try:
                    self.open()
                    self.stats.reconnects += 1
                    log.info("tracker on %s: reconnected", self.url)
                except LinkError:
                    return []
            else:
                return []
        try:
            if not self.continuous:
                self.port.write(self.poll_command())
            self.port.timeout = timeout
            first = self.port.read(1)
            chunk = first + (self.port.read(self.port.in_waiting) if first else b"")
        except Exception as exc:  # the port vanished (USB unplugged, pty closed)
            log.warning("tracker on %s: port lost (%s); reconnecting", self.url, exc)
            self.close()
            self.status = "disconnected"
            self._next_retry = self.clock() + self.retry_s
            return []
        arrival = self.clock()
        self.buffer += chunk
        result = self._parse()
        del self.buffer[: result.consumed]
        if len(self.buffer) > 4096:  # cannot happen with a sane parser; never grow without bound
            del self.buffer[:-256]
        self.stats.resyncs += result.resyncs
        self.stats.skipped_bytes += result.skipped
        samples = [self._sample(r, arrival) for r in result.records]
        samples = [s for s in samples if s is not None]
        if samples:
            self.stats.records += len(samples)
            self._last_record = arrival
            self.escalation = 0
        elif arrival - self._last_record > self.watchdog_s:
            self._reset(f"no record for {arrival - self._last_record:.2f} s")
        return samples

    def _sample(self, r: Record, arrival: float) -> TrackerSample | None:
        t = self.clock_map.map(r.device_time, arrival) if r.device_time is not None else arrival
        sensor = self.roles.get(r.station, f"station{r.station}")
        try:
            return TrackerSample(t, sensor, r.pos, r.quat, r.buttons, r.axes).validate()
        except ValueError:
            self.stats.invalid += 1
            return None
