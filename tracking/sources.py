"""Every tracking source behind one protocol, so the master never knows which it has.

``TrackerSource.read(timeout) -> list[TrackerSample]`` returns what arrived within ``timeout``
seconds (possibly nothing); ``close()`` releases the device. ``finished`` is true when a
finite source (a replay) has nothing more to give. Samples come out in the tracker frame for
device sources and in the CAVE frame for replay (of a ``frame: cave`` log) and server sources;
:class:`CalibratedSource` applies the calibration and filter where needed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Protocol, runtime_checkable

from cave.config import Config
from cave.samples import TrackerSample
from cave.tracklog import LogProblems, iter_log, read_header
from tracking.calibration import Calibration
from tracking.filters import PoseFilters
from tracking.records import LinkError

log = logging.getLogger("cave.tracking")


@runtime_checkable
class TrackerSource(Protocol):
    finished: bool

    def read(self, timeout: float) -> list[TrackerSample]: ...

    def close(self) -> None: ...


class RecordSource:
    """Adapts a network receiver (DTrack, VRPN) that yields ``(arrival, Record)`` pairs."""

    finished = False

    def __init__(self, receiver, roles: dict[int, str]):
        self.receiver, self.roles = receiver, roles
        self.invalid = 0

    def read(self, timeout: float) -> list[TrackerSample]:
        out = []
        for arrival, r in self.receiver.read(timeout):
            try:
                out.append(
                    TrackerSample(
                        arrival,
                        self.roles.get(r.station, f"station{r.station}"),
                        r.pos,
                        r.quat,
                        r.buttons,
                        r.axes,
                    ).validate()
                )
            except ValueError:
                self.invalid += 1
        return out

    def close(self) -> None:
        self.receiver.close()


class ReplaySource:
    """Samples from a tracking log, at real-time pace, at ``speed`` x, or as fast as possible.

    ``speed > 0``: each sample is held back until its time (log time / speed after the start)
    has come, and is re-stamped with that host time (``retime``), so downstream ages and
    latencies are real. ``speed = 0``: as fast as possible, log time shifted to the start.
    ``loop`` restarts the log at its end (times keep increasing).
    """

    def __init__(
        self,
        path: str,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        loop: bool = False,
        retime: bool = True,
    ):
        self.header = read_header(path)
        self.path, self.speed, self.clock, self.sleep, self.loop = path, speed, clock, sleep, loop
        self.retime = retime
        self.problems = LogProblems()
        self.finished = False
        self._iter: Iterator[TrackerSample] = iter_log(path, self.problems)
        self._pending: TrackerSample | None = None
        self._first: float | None = None
        self._last = 0.0
        self._shift = 0.0
        self._t0_host = clock()
        self.count = 0

    def _next(self) -> TrackerSample | None:
        if self._pending is not None:
            s, self._pending = self._pending, None
            return s
        s = next(self._iter, None)
        if s is None and self.loop and self.count:
            self._shift += self._last - self._first + 1.0 / 120.0
            self._iter = iter_log(self.path, LogProblems())
            s = next(self._iter, None)
        if s is None:
            return None
        if self._first is None:
            self._first = s.t
        self._last = s.t
        return replace(s, t=s.t + self._shift)

    def read(self, timeout: float) -> list[TrackerSample]:
        out: list[TrackerSample] = []
        deadline = self.clock() + timeout
        while True:
            s = self._next()
            if s is None:
                self.finished = True
                return out
            elapsed = s.t - self._first
            if self.speed > 0:
                due = self._t0_host + elapsed / self.speed
                now = self.clock()
                if due > now:
                    if due > deadline or out:
                        self._pending = s
                        if not out:
                            self.sleep(max(0.0, deadline - now))
                        return out
                    self.sleep(due - now)
                t = due
            else:
                t = self._t0_host + elapsed
            self.count += 1
            out.append(replace(s, t=t) if self.retime else s)
            if self.speed <= 0 and len(out) >= 256:
                return out

    def restart_clock(self) -> None:
        """Count the pacing from now (before the first read), e.g. once every wall is ready."""
        if self.count == 0:
            self._t0_host = self.clock()

    def close(self) -> None:
        self.finished = True


class ServerSource:
    """Samples published by a ``cave track`` server (ZeroMQ SUB of SAMPLE messages)."""

    finished = False

    def __init__(self, address: str, context):
        from cluster.sockets import sample_subscriber

        self.inbox = sample_subscriber(context, address)

    @property
    def bad(self) -> int:
        return self.inbox.bad

    def read(self, timeout: float) -> list[TrackerSample]:
        return [r.message.body for r in self.inbox.drain(timeout) if isinstance(r.message.body, TrackerSample)]

    def close(self) -> None:
        self.inbox.close()


class CalibratedSource:
    """Tracker frame -> CAVE frame (and the optional filter) around any source."""

    def __init__(self, inner: TrackerSource, calibration: Calibration, filters: PoseFilters | None = None):
        self.inner, self.calibration = inner, calibration
        self.filters = filters or PoseFilters()

    @property
    def finished(self) -> bool:
        return self.inner.finished

    def read(self, timeout: float) -> list[TrackerSample]:
        return [self.filters(self.calibration.to_cave(s)) for s in self.inner.read(timeout)]

    def close(self) -> None:
        self.inner.close()


def open_source(
    config: Config,
    source: str | None = None,
    port: str | None = None,
    log_path: str | None = None,
    speed: float = 1.0,
    binary: bool | None = None,
    baudrate: int | None = None,
    loop: bool = False,
    context=None,
) -> TrackerSource:
    """The configured source (or the one named), calibrated into the CAVE frame.

    ``context`` is the process's ZeroMQ context (:func:`cluster.sockets.new_context`), needed
    only by the ``server`` source.
    """
    t = config.tracking
    kind = source or t.source
    roles = {station: role for role, station in t.sensors.items()}
    calibration = Calibration.from_config(t)
    filters = PoseFilters.from_config(t)
    if kind == "replay":
        path = log_path or t.log
        replay = ReplaySource(path, speed=speed, loop=loop)
        if replay.header.get("frame", "cave") == "cave":
            return CalibratedSource(replay, Calibration(), filters)
        return CalibratedSource(replay, calibration, filters)
    if kind == "server":
        if context is None:
            raise ValueError("tracking source 'server' needs a ZeroMQ context")
        return ServerSource(port or t.server, context)
    if kind in ("fastrak", "isense", "flock"):
        from tracking.serial_driver import SerialTracker

        fmt_binary = (t.format == "binary") if binary is None else binary
        tracker = SerialTracker(
            port or t.port, kind, baudrate or t.baudrate, roles, binary=fmt_binary, watchdog_s=t.watchdog_s
        )
        try:
            tracker.open()
        except LinkError as exc:
            log.warning("%s; will keep trying", exc)
        return CalibratedSource(tracker, calibration, filters)
    if kind == "dtrack":
        from tracking.dtrack import DTrackReceiver

        if port and not (port.isdigit() and 0 < int(port) < 65536):
            raise ValueError(f"DTrack --port must be a UDP port number (1-65535), got {port!r}")
        udp = int(port) if port else t.udp_port
        return CalibratedSource(RecordSource(DTrackReceiver(udp), roles), calibration, filters)
    if kind == "vrpn":
        from tracking.vrpn import VrpnConnection

        return CalibratedSource(RecordSource(VrpnConnection(port or t.vrpn.address), roles), calibration, filters)
    raise ValueError(f"unknown tracking source {kind!r}")
