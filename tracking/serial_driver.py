"""The generic serial driver around one protocol object: port, watchdog, reconnection, clocks.

The port is opened with ``serial.serial_for_url``, so a device path, a pseudo-terminal,
``loop://``, ``socket://host:port`` or ``rfc2217://`` all work; tests inject ``opener``. What
is sent and how bytes are decoded belongs to the device's protocol object
(:mod:`tracking.serial_protocols`: FASTRAK, IS-900, Flock of Birds); this module has no
device-specific branch.

* **Initialisation** (sent at open and after every watchdog reset): ``protocol.init_commands``.
* **Watchdog**: no record for ``watchdog_s`` -> close, reopen, initialise again, escalating:
  level 1 adds a CR first, level 2 resets the device (``protocol.reset``, then ``reset_wait_s``).
  While the device stays silent the resets are spaced by the same back-off as reconnection.
* **Reconnection**: when the port is not there (not plugged in yet, or unplugged) the driver
  keeps trying to open it, for as long as it runs, with back-off from ``retry_s`` doubling up
  to ``reconnect_max_s`` (:class:`tracking.links.Backoff`), and says once a minute that it is
  still trying. Nothing about the link ever raises out of :meth:`SerialTracker.read`.
* **Status**: ``"waiting"`` until the first record (device not there yet, or silent),
  ``"running"`` while records arrive, ``"lost"`` after the port vanished or the device fell
  silent, until records arrive again. ``problems`` holds the link problems, one line each.
* **Silence**: nothing for ``silent_warn_s`` -> one warning line, one more when data resumes.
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
from typing import Any

from cave.files.problems import Problems
from cave.geometry.samples import TrackerSample
from tracking.fastrak import FastrakFormat
from tracking.flock import FlockFormat
from tracking.links import Backoff, SilenceWatch
from tracking.records import LinkError, Record, TrackerError
from tracking.serial_protocols import PROTOCOLS, SerialProtocol, make_protocol

log = logging.getLogger("cave.tracking.serial")

__all__ = ["PROTOCOLS", "ClockMap", "DriverStats", "PortError", "SerialTracker"]


class PortError(TrackerError, ValueError):
    """The port address itself is wrong (an unknown URL scheme): trying again cannot help."""


#: a stamp that puts arrival - device this far (s) below the current offset is an outlier ...
OUTLIER_S = 1.0
#: ... unless this many come in a row (the device clock really was reset)
OUTLIERS_BEFORE_RESET = 20


class ClockMap:
    """Device clock -> host clock by a running minimum of ``arrival - device`` (seconds).

    Mapped times never go back while the device clock goes forward: the offset only falls to a
    record's own ``arrival - device``, so a record maps to at least the previous one's time plus
    the device's step, or to its arrival, whichever is less, and the previous one was mapped to
    no later than its own arrival. They can be equal: records read in one chunk (one arrival
    time) while the minimum is still falling map to that arrival (a sample pair with dt = 0,
    which the eye switch skips). A window's old minimum expiring moves the times forward.

    The window minimum is kept with a monotonic deque (O(1) per record, at most one entry per
    record of the window, and never more than ``max_pairs``)."""

    def __init__(self, window_s: float = 10.0, max_pairs: int = 65536):
        self.window_s = window_s
        self._pairs: collections.deque[tuple[float, float]] = collections.deque(maxlen=max_pairs)
        self.offset: float | None = None
        self._outliers = 0

    def map(self, device_t: float, arrival: float) -> float:
        d = arrival - device_t
        if self.offset is not None and d < self.offset - OUTLIER_S:
            # a device stamp far ahead of the clock (a corrupt word): it must not become the
            # minimum for a whole window; a real clock reset brings many, and restarts the map
            self._outliers += 1
            if self._outliers < OUTLIERS_BEFORE_RESET:
                return device_t + self.offset
            self.reset()
        self._outliers = 0
        while self._pairs and self._pairs[-1][1] >= d:
            self._pairs.pop()
        self._pairs.append((arrival, d))
        while self._pairs[0][0] < arrival - self.window_s:
            self._pairs.popleft()
        self.offset = self._pairs[0][1]
        return device_t + self.offset

    def reset(self) -> None:
        self._pairs.clear()
        self.offset = None
        self._outliers = 0


@dataclass
class DriverStats:
    records: int = 0
    resyncs: int = 0
    skipped_bytes: int = 0
    resets: int = 0
    reconnects: int = 0
    invalid: int = 0


class SerialTracker:
    """A serial tracker (FASTRAK, IS-900, Flock of Birds, ...) read as :class:`TrackerSample`.

    ``protocol`` is a name of :data:`tracking.serial_protocols.PROTOCOLS` or a protocol object.
    """

    finished = False  # a live device never runs out
    BUFFER_MAX = 4096  # bytes kept between reads; a sane parser never leaves this much

    def __init__(
        self,
        url: str,
        protocol: str | SerialProtocol = "fastrak",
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
        reconnect_max_s: float = 10.0,
        silent_warn_s: float = 3.0,
    ):
        self.roles = dict(roles or {1: "head", 2: "wand"})
        if isinstance(protocol, str):
            protocol = make_protocol(protocol, self.roles, binary, continuous, fastrak_format, flock_format)
        self.proto: SerialProtocol = protocol
        self.protocol = protocol.name
        self.url, self.baudrate = url, baudrate
        self.continuous = continuous
        self.watchdog_s, self.reset_wait_s = watchdog_s, reset_wait_s
        self.clock, self.sleep = clock, sleep
        if opener is None:
            import serial

            opener = serial.serial_for_url
        self.opener = opener
        self.port: Any = None
        self.buffer = bytearray()
        self.stats = DriverStats()
        self.clock_map = ClockMap()
        self.escalation = 0
        self.status = "waiting"
        self.problems = Problems()
        self.name = f"tracker on {url}"
        self.reconnect = Backoff(retry_s, reconnect_max_s, clock)
        self.resets = Backoff(watchdog_s, max(watchdog_s, reconnect_max_s), clock)
        self.silence = SilenceWatch(silent_warn_s, self.name, log, clock)
        self._last_record = self.clock()

    def restart_clock(self) -> None:
        """A live device has no clock of its own to restart."""

    # ------------------------------------------------------------------ port handling
    def open(self) -> None:
        """Open the port and initialise the device.

        Raises :class:`PortError` for an address that can never work, :class:`LinkError` when
        the port is not there (yet); :meth:`read` keeps trying after either."""
        try:
            port = self.opener(
                self.url, baudrate=self.baudrate, bytesize=8, parity="N", stopbits=1,
                timeout=0, rtscts=False, xonxoff=False, do_not_open=True,
            )  # fmt: skip
        except ValueError as exc:  # pyserial: unknown URL scheme, bad parameters
            raise PortError(f"bad tracker port {self.url!r}: {exc}") from None
        except Exception as exc:  # serial.SerialException, OSError
            raise LinkError(f"cannot open tracker port {self.url!r}: {exc}") from None
        try:
            self.proto.prepare(port)
            port.open()
        except Exception as exc:  # serial.SerialException, OSError: not plugged in, no such pty
            with contextlib.suppress(Exception):
                port.close()
            raise LinkError(f"cannot open tracker port {self.url!r}: {exc}") from None
        self.port = port
        self.buffer.clear()
        self.clock_map.reset()
        try:
            self._initialise()
        except Exception as exc:  # the port vanished while we wrote to it
            self._drop_port()
            raise LinkError(f"tracker on {self.url!r}: initialisation failed: {exc}") from None
        self._last_record = self.clock()

    def _drop_port(self) -> None:
        if self.port is not None:
            with contextlib.suppress(Exception):
                self.port.write(self.proto.stop_command)
            with contextlib.suppress(Exception):
                self.port.close()
        self.port = None

    def close(self) -> None:
        self._drop_port()

    def init_commands(self, level: int = 0) -> bytes:
        """The initialisation bytes for escalation ``level`` (the protocol's)."""
        return self.proto.init_commands(level)

    def poll_command(self) -> bytes:
        return self.proto.poll_command

    def _initialise(self) -> None:
        if self.escalation >= 2:
            self.proto.reset(self.port, self.sleep, self.reset_wait_s)
            if self.reset_wait_s:
                self.sleep(self.reset_wait_s)
        self.port.write(self.proto.init_commands(self.escalation))
        self.port.flush()

    def _down_status(self) -> str:
        return "waiting" if self.stats.records == 0 else "lost"

    def _problem(self, line: str) -> None:
        self.problems.add(line)

    def _reset(self, reason: str) -> None:
        self.stats.resets += 1
        self.resets.failed()
        self.escalation = min(self.escalation + 1, 2)
        self.status = self._down_status()
        line = f"{self.name}: {reason}; resetting (level {self.escalation})"
        self._problem(line)
        (log.warning if self.resets.failures <= 3 else log.debug)("%s", line)
        self._drop_port()
        try:
            self.open()
        except TrackerError as exc:
            self._problem(str(exc))
            log.warning("%s; will keep trying", exc)
            self.reconnect.failed()
        self._last_record = self.clock()

    def _remind(self) -> None:
        for backoff in (self.reconnect, self.resets):
            down = backoff.still_trying()
            if down is not None:
                log.warning("%s: still trying (no data for %.0f s)", self.name, down)
                return

    # ------------------------------------------------------------------ reading
    def read(self, timeout: float = 0.05) -> list[TrackerSample]:
        """Samples decoded from whatever arrives within ``timeout`` s.

        Never raises on bad bytes or a lost link: those become :attr:`status` and
        :attr:`problems`, and the driver keeps trying."""
        if self.port is None and not self._try_open(timeout):
            return []
        try:
            if not self.continuous:
                self.port.write(self.proto.poll_command)
            self.port.timeout = timeout
            first = self.port.read(1)
            chunk = first + (self.port.read(self.port.in_waiting) if first else b"")
        except Exception as exc:  # the port vanished (USB unplugged, pty closed)
            line = f"{self.name}: port lost ({exc}); reconnecting"
            self._problem(line)
            log.warning("%s", line)
            self._drop_port()
            self.status = self._down_status()
            self.reconnect.failed()
            return []
        arrival = self.clock()
        self.buffer += chunk
        result = self.proto.parse(self.buffer)
        del self.buffer[: result.consumed]
        if len(self.buffer) > self.BUFFER_MAX:  # cannot happen with a sane parser; never grow without bound
            del self.buffer[:-256]
        self.stats.resyncs += result.resyncs
        self.stats.skipped_bytes += result.skipped
        samples = [s for s in (self._sample(r, arrival) for r in result.records) if s is not None]
        if samples:
            if self.status != "running" and self.stats.records:
                log.info("%s: records again", self.name)
            self.stats.records += len(samples)
            self._last_record = arrival
            self.escalation = 0
            self.status = "running"
            self.resets.succeeded()
            self.silence.heard(arrival)
        elif arrival - self._last_record > self.watchdog_s and self.resets.due():
            self._reset(f"no record for {arrival - self._last_record:.2f} s")
        self.silence.check(arrival)
        self._remind()
        return samples

    def _try_open(self, timeout: float) -> bool:
        """One reconnection attempt when the back-off allows it; else wait out ``timeout``."""
        now = self.clock()
        if not self.reconnect.due():
            self.silence.check(now)
            self._remind()
            self.sleep(min(max(0.0, timeout), self.reconnect.remaining()))
            return False
        try:
            self.open()
        except TrackerError as exc:
            if self.reconnect.failures == 0:
                self._problem(str(exc))
            self.reconnect.failed()
            self.silence.check(now)
            self._remind()
            return False
        if self.reconnect.failures:
            self.stats.reconnects += 1
            log.info("%s: reconnected", self.name)
        self.reconnect.succeeded()
        return True

    def _sample(self, r: Record, arrival: float) -> TrackerSample | None:
        t = self.clock_map.map(r.device_time, arrival) if r.device_time is not None else arrival
        sensor = self.roles.get(r.station, f"station{r.station}")
        try:
            return TrackerSample(t, sensor, r.pos, r.quat, r.buttons, r.axes).validate()
        except ValueError:
            self.stats.invalid += 1
            return None
