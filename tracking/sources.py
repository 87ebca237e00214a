"""Every tracking source behind one protocol, and the one registry of them.

:class:`TrackerSource`: ``read(timeout) -> list[TrackerSample]`` returns what arrived within
``timeout`` seconds (possibly nothing) and never raises because a device, a link or a log line
is bad: those become

* ``status``: ``"waiting"`` (never delivered yet: device not there yet, no datagram yet),
  ``"running"`` (delivering) or ``"lost"`` (link lost, reconnecting);
* ``problems``: one line each (skipped log lines, link errors), bounded; when it has a
  ``total`` attribute, that many were counted in all.

``finished`` is true when a finite source (a replay) has nothing more to give;
``restart_clock()`` starts a replay's pacing now (a no-op for live sources); ``close()``
releases the device. Only the openers' arguments (a bad address, a missing or unreadable log)
raise, from :func:`open_source`.

Samples come out in the tracker frame for device sources and in the CAVE frame for replay (of
a ``frame: cave`` log) and server sources; :class:`CalibratedSource` applies calibration,
filter and prediction where they are still missing, as :class:`Stages` records, so a recorded
session is never filtered or predicted a second time on replay.

The registry :data:`SOURCES` maps each name of :data:`cave.config.SOURCES` to its opener; a
new tracker type is one opener here (and its name in the core's list).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any, Protocol, runtime_checkable

from cave.config import Config, Tracking
from cave.errors import CaveError
from cave.files.problems import Problems
from cave.geometry.samples import SampleError, TrackerSample
from cave.model.switching import CLOCK_RESTART_S
from cave.wire.tracklog import LogProblems, TrackLogError, iter_log, read_header
from tracking.calibration import Calibration
from tracking.filters import PoseFilters
from tracking.links import Backoff, SilenceWatch
from tracking.records import TrackerError

log = logging.getLogger("cave.tracking")


class SourceError(CaveError, ValueError):
    """A tracking source that cannot be opened as asked (unknown kind, bad port)."""

STATUSES = ("waiting", "running", "lost")


@runtime_checkable
class TrackerSource(Protocol):
    # read-only members: a plain attribute or a property (CalibratedSource's) both satisfy them
    @property
    def finished(self) -> bool: ...

    @property
    def status(self) -> str: ...  # one of STATUSES

    @property
    def problems(self) -> Sequence[str]: ...

    def read(self, timeout: float) -> list[TrackerSample]: ...

    def restart_clock(self) -> None: ...

    def close(self) -> None: ...


def report_problems(source: TrackerSource, logger: logging.Logger, first: int = 5) -> int:
    """Log a source's problems at the end of a run: the first ``first`` in full, then a count.

    The one report that ``cave track`` and ``cave master`` both give; returns the total."""
    problems = source.problems
    total = int(getattr(problems, "total", len(problems)))
    shown = list(problems)[:first]
    for line in shown:
        logger.warning("%s", line)
    if total > len(shown):
        logger.warning("... and %d more tracking problems (%d in all)", total - len(shown), total)
    return total


# ---------------------------------------------------------------------------------- stages
@dataclass(frozen=True)
class Stages:
    """Which processing stages samples have been through (written in a log's header)."""

    calibrated: bool = False
    filter: str = "none"  # "none" or "one_euro"
    predict_s: float = 0.0  # s

    @classmethod
    def from_header(cls, header: dict, path: str = "") -> Stages:
        """The stages a log says it applied; older logs: ``frame: cave`` means calibrated only."""
        calibrated = header.get("calibrated", header.get("frame", "cave") == "cave")
        kind = header.get("filter", "none")
        predict = header.get("predict_s", 0.0)
        if not isinstance(calibrated, bool) or calibrated != (header.get("frame", "cave") == "cave"):
            raise TrackLogError(f"{path}:1: 'calibrated' must be true exactly when frame is 'cave'")
        if kind not in ("none", "one_euro"):
            raise TrackLogError(f"{path}:1: 'filter' must be 'none' or 'one_euro', got {str(kind)[:20]!r}")
        if isinstance(predict, bool) or not isinstance(predict, int | float) or not 0 <= predict < 10:
            raise TrackLogError(f"{path}:1: 'predict_s' must be a number of seconds in [0, 10)")
        return cls(calibrated, kind, float(predict))

    def header(self) -> dict[str, Any]:
        return {"calibrated": self.calibrated, "filter": self.filter, "predict_s": self.predict_s}


class CalibratedSource:
    """Tracker frame -> CAVE frame, the filter and the prediction, each only if still missing.

    ``upstream`` says what the inner source's samples already went through; ``stages`` what
    this source's output has been through (what ``cave track --record`` writes in the header).
    Everything else of the protocol is the inner source's."""

    def __init__(self, inner: TrackerSource, calibration: Calibration | None = None,
                 filters: PoseFilters | None = None, upstream: Stages = Stages()):  # fmt: skip
        self.inner, self.upstream = inner, upstream
        self.dropped = 0  # samples that stopped being valid in the stages (an overflow, say)
        self.calibration = None if upstream.calibrated else calibration or Calibration()
        f = filters or PoseFilters()
        kind = f.kind if upstream.filter == "none" else "none"
        predict = f.predict_s if upstream.predict_s <= 0 else 0.0
        self.filters = PoseFilters(kind, *f.params, predict_s=predict)
        self.stages = Stages(True, upstream.filter if upstream.filter != "none" else kind,
                             upstream.predict_s if upstream.predict_s > 0 else predict)  # fmt: skip

    @property
    def finished(self) -> bool:
        return self.inner.finished

    @property
    def status(self) -> str:
        return self.inner.status

    @property
    def problems(self) -> Sequence[str]:
        return self.inner.problems

    @property
    def clock_jumps(self) -> int:
        """Times the inner source's clock jumped back and it went on from there (a replayed log's)."""
        return int(getattr(self.inner, "clock_jumps", 0))

    def restart_clock(self) -> None:
        self.inner.restart_clock()

    def read(self, timeout: float) -> list[TrackerSample]:
        out = self.inner.read(timeout)
        if self.calibration is not None:
            out = [self.calibration.to_cave(s) for s in out]
        kept = []
        for s in (self.filters(s) for s in out):
            try:
                kept.append(s.validate())  # what the stages made of it must still be a sample
            except SampleError as exc:
                self.dropped += 1
                if self.dropped <= 5 or self.dropped % 1000 == 0:
                    log.warning("tracking: sample dropped after calibration and filtering (%s); %d so far",
                                exc, self.dropped)  # fmt: skip
        return kept

    def close(self) -> None:
        self.inner.close()


# ---------------------------------------------------------------------------------- sources
class RecordSource:
    """Adapts a network receiver (DTrack, VRPN, NatNet) that yields ``(arrival, Record)`` pairs.

    ``status`` and ``problems`` are the receiver's when it has them ("running" and [] when
    not). A receiver that raises a tracking or socket error is reported, not passed on: this
    source then says "lost" until data flows again, and waits out the timeout."""

    finished = False

    def __init__(self, receiver: Any, roles: dict[int, str], name: str = "tracker",
                 sleep: Callable[[float], None] = time.sleep):  # fmt: skip
        self.receiver, self.roles, self.name, self.sleep = receiver, roles, name, sleep
        self.invalid = 0
        self.own_problems = Problems(logger=log, name=name)
        self._failed = False

    @property
    def status(self) -> str:
        return "lost" if self._failed else getattr(self.receiver, "status", "running")

    @property
    def problems(self) -> Sequence[str]:
        theirs = getattr(self.receiver, "problems", None)
        if theirs is None:
            return self.own_problems
        if not self.own_problems.total:
            return theirs
        merged = Problems(keep=len(self.own_problems) + len(theirs))
        for line in [*self.own_problems, *theirs]:
            merged.add(line)
        merged.total = self.own_problems.total + int(getattr(theirs, "total", len(theirs)))
        return merged

    def restart_clock(self) -> None:
        """A live receiver has no clock of its own to restart."""

    def read(self, timeout: float) -> list[TrackerSample]:
        try:
            pairs = self.receiver.read(timeout)
        except (TrackerError, OSError) as exc:  # a receiver that let its link error out
            self.own_problems.add(f"{self.name}: {exc}")
            self._failed = True
            self.sleep(max(0.0, timeout))
            return []
        out = []
        for arrival, r in pairs:
            try:
                out.append(
                    TrackerSample(arrival, self.roles.get(r.station, f"station{r.station}"), r.pos, r.quat,
                                  r.buttons, r.axes).validate()
                )  # fmt: skip
            except (ValueError, TypeError, OverflowError) as exc:
                self.invalid += 1
                self.own_problems.add(f"{self.name}: invalid sample dropped ({str(exc)[:80]})")
        if out:
            self._failed = False
        return out

    def close(self) -> None:
        self.receiver.close()


class ReplaySource:
    """Samples from a tracking log, at real-time pace, at ``speed`` x, or as fast as possible.

    ``speed > 0``: each sample is held back until its time (log time / speed after the start)
    has come, and is re-stamped with that host time (``retime``), so downstream ages and
    latencies are real. ``speed = 0``: as fast as possible, log time shifted to the start.
    ``loop`` restarts the log at its end (times keep increasing; bad lines are reported on the
    first pass only). A log whose time stamps jump back by more than
    :data:`cave.model.switching.CLOCK_RESTART_S` (its clock restarted, e.g. two recordings joined) goes
    on from there at the same pace, with one warning a jump (``clock_jumps``), as a loop does,
    instead of releasing the rest at once as if it were overdue. Bad lines are skipped, counted and logged as they are met (the first
    few), see :mod:`cave.wire.tracklog`.
    """

    status = "running"  # a log is always there

    def __init__(
        self,
        path: str,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        loop: bool = False,
        retime: bool = True,
        logger: logging.Logger | None = log,
    ):
        self.header = read_header(path)
        self.stages = Stages.from_header(self.header, path)
        self.path, self.speed, self.clock, self.sleep, self.loop = path, speed, clock, sleep, loop
        self.retime = retime
        self.log_problems = LogProblems(logger=logger, name=str(path))
        self.finished = False
        self._iter: Iterator[TrackerSample] = iter_log(path, self.log_problems)
        self._pending: TrackerSample | None = None
        self._first: float | None = None
        self._end = 0.0  # the newest sample's time on the replay's own (shifted) time line
        self._shift = 0.0
        self._t0_host = clock()
        self.count = 0
        self.clock_jumps = 0

    @property
    def problems(self) -> Problems:
        return self.log_problems.lines

    def _next(self) -> TrackerSample | None:
        if self._pending is not None:
            pending, self._pending = self._pending, None
            return pending
        s = next(self._iter, None)
        restart = False
        if s is None and self.loop and self.count and self._first is not None:
            self._iter = iter_log(self.path, LogProblems())
            s, restart = next(self._iter, None), True
        if s is None:
            return None
        if self._first is None:
            self._first, self._end = s.t, s.t
        elif s.t + self._shift < self._end - CLOCK_RESTART_S and not restart:
            self.clock_jumps += 1
            log.warning("%s: the log's time jumps back from %.3f s to %.3f s (its clock restarted); "
                        "replaying on from there at the same pace", self.path, self._end - self._shift, s.t)
            restart = True
        if restart:  # the next sample follows the newest by one 120 Hz step on the replay's time line
            self._shift = self._end + 1.0 / 120.0 - s.t
        t = s.t + self._shift
        self._end = max(self._end, t)
        return replace(s, t=t)

    def read(self, timeout: float) -> list[TrackerSample]:
        out: list[TrackerSample] = []
        deadline = self.clock() + timeout
        while True:
            try:
                s = self._next()
            except TrackLogError as exc:  # the file went away or changed under a loop
                self.log_problems.lines.add(str(exc))
                s = None
            if s is None:
                self.finished = True
                return out
            first = self._first if self._first is not None else s.t
            elapsed = s.t - first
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
    """Samples published by a ``cave track`` server (ZeroMQ SUB of SAMPLE messages).

    ZeroMQ reconnects the subscription by itself for as long as the socket lives, so a server
    that starts later or restarts is picked up without a word from here. What this source adds
    is the status: "waiting" until the first sample, "running", and "lost" after
    ``silent_warn_s`` without one (one warning line, one when data comes back, "still
    trying" once a minute while lost)."""

    finished = False

    def __init__(self, address: str, context: Any, silent_warn_s: float = 3.0,
                 clock: Callable[[], float] = time.monotonic, reconnect_max_s: float = 10.0):  # fmt: skip
        from cluster.sockets import sample_subscriber

        self.address, self.clock = address, clock
        self.inbox = sample_subscriber(context, address, reconnect_max_s=reconnect_max_s)
        self.name = f"tracking server {address}"
        self.problems = Problems()
        self.silence = SilenceWatch(silent_warn_s, self.name, log, clock)
        self.reminder = Backoff(clock=clock)
        self.delivered = 0

    @property
    def bad(self) -> int:
        return self.inbox.bad

    @property
    def status(self) -> str:
        if self.delivered == 0:
            return "waiting"
        return "lost" if self.silence.silent else "running"

    def restart_clock(self) -> None:
        """The server's samples carry its own clock: nothing to restart."""

    def read(self, timeout: float) -> list[TrackerSample]:
        out = [r.message.body for r in self.inbox.drain(timeout) if isinstance(r.message.body, TrackerSample)]
        now = self.clock()
        was_silent = self.silence.silent
        if out:
            self.delivered += len(out)
            self.silence.heard(now)
            self.reminder.succeeded()
        if self.silence.check(now) and not was_silent:
            self.problems.add(f"{self.name}: no data for {now - self.silence.last:.1f} s")
            self.reminder.failed()
        down = self.reminder.still_trying(now)
        if down is not None:
            log.warning("%s: still waiting for data (%.0f s)", self.name, down)
        return out

    def close(self) -> None:
        self.inbox.close()


# ---------------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class SourceOptions:
    """What the command line may override; ``context`` is the process's ZeroMQ context."""

    port: str | None = None
    log_path: str | None = None
    speed: float = 1.0
    binary: bool | None = None
    baudrate: int | None = None
    loop: bool = False
    context: Any = None
    config: Config | None = None  # the whole configuration (the simulator draws its walls)


Opened = tuple[TrackerSource, Stages]  # the raw source and the stages its samples already had


@dataclass(frozen=True)
class SourceKind:
    """One registry entry: how to open it; ``remote``: it reads another tracking server."""

    open: Callable[[Tracking, SourceOptions], Opened]
    remote: bool = False


def _roles(t: Tracking) -> dict[int, str]:
    return {station: role for role, station in t.sensors.items()}


def _open_replay(t: Tracking, o: SourceOptions) -> Opened:
    replay = ReplaySource(o.log_path or t.log, speed=o.speed, loop=o.loop)
    return replay, replay.stages


def _open_server(t: Tracking, o: SourceOptions) -> Opened:
    if o.context is None:
        raise SourceError("tracking source 'server' needs a ZeroMQ context")
    # the server applied this same walls.yaml's calibration, filter and prediction
    source = ServerSource(o.port or t.server, o.context, t.silent_warn_s, reconnect_max_s=t.reconnect_max_s)
    return source, Stages(True, t.filter.kind, t.predict_s)


def _serial(kind: str) -> Callable[[Tracking, SourceOptions], Opened]:
    def open_serial(t: Tracking, o: SourceOptions) -> Opened:
        from tracking.records import LinkError
        from tracking.serial_driver import SerialTracker

        binary = (t.format == "binary") if o.binary is None else o.binary
        tracker = SerialTracker(o.port or t.port, kind, o.baudrate or t.baudrate, _roles(t), binary=binary,
                                watchdog_s=t.watchdog_s, reconnect_max_s=t.reconnect_max_s,
                                silent_warn_s=t.silent_warn_s)  # fmt: skip
        try:
            tracker.open()  # a bad address raises PortError (a ValueError) here
        except LinkError as exc:
            tracker.problems.add(str(exc))
            tracker.reconnect.failed()
            log.warning("%s; waiting for it", exc)
        return tracker, Stages()

    return open_serial


def _open_dtrack(t: Tracking, o: SourceOptions) -> Opened:
    from tracking.dtrack import DTrackReceiver

    if o.port and not (o.port.isdigit() and 0 < int(o.port) < 65536):
        raise SourceError(f"DTrack --port must be a UDP port number (1-65535), got {o.port!r}")
    udp = int(o.port) if o.port else t.udp_port
    receiver = DTrackReceiver(udp, silent_warn_s=t.silent_warn_s, reconnect_max_s=t.reconnect_max_s)
    return RecordSource(receiver, _roles(t), f"DTrack UDP {udp}"), Stages()


def _open_vrpn(t: Tracking, o: SourceOptions) -> Opened:
    from tracking.vrpn import VrpnReceiver

    receiver = VrpnReceiver(t.vrpn, t.sensors, address=o.port, reconnect_max_s=t.reconnect_max_s,
                            silent_warn_s=t.silent_warn_s)  # fmt: skip
    return RecordSource(receiver, receiver.roles, receiver.name), Stages()


def _open_natnet(t: Tracking, o: SourceOptions) -> Opened:
    """``--port HOST[:COMMAND_PORT]`` overrides ``tracking.natnet``'s server (and command port)."""
    from tracking.natnet import NatNetReceiver, parse_version

    n = t.natnet
    server, command_port = n.server, n.command_port
    if o.port:
        host, colon, port = o.port.rpartition(":") if ":" in o.port else (o.port, "", "")
        if colon and not (port.isdigit() and 0 < int(port) < 65536):
            raise SourceError(f"NatNet --port must be HOST or HOST:COMMAND_PORT (1-65535), got {o.port!r}")
        server, command_port = host, int(port) if colon else command_port
    receiver = NatNetReceiver(server, n.mode, n.multicast_group, command_port, n.data_port, n.interface,
                              parse_version(n.version), n.stamp, silent_warn_s=t.silent_warn_s,
                              reconnect_max_s=t.reconnect_max_s)  # fmt: skip
    return RecordSource(receiver, _roles(t), receiver.name), Stages()


def _open_simulator(t: Tracking, o: SourceOptions) -> Opened:
    from tracking.simulator import SimulatorSource

    return SimulatorSource(o.config), Stages(True)  # poses already in the CAVE frame, unfiltered


#: name -> opener, one entry per name of :data:`cave.config.SOURCES` (a test keeps them equal)
SOURCES: dict[str, SourceKind] = {
    "replay": SourceKind(_open_replay),
    "fastrak": SourceKind(_serial("fastrak")),
    "isense": SourceKind(_serial("isense")),
    "flock": SourceKind(_serial("flock")),
    "dtrack": SourceKind(_open_dtrack),
    "vrpn": SourceKind(_open_vrpn),
    "natnet": SourceKind(_open_natnet),
    "server": SourceKind(_open_server, remote=True),
    "simulator": SourceKind(_open_simulator),
}


def servable() -> tuple[str, ...]:
    """The sources a tracking server can read (not another tracking server)."""
    return tuple(name for name, kind in SOURCES.items() if not kind.remote)


def open_source(
    config: Config,
    source: str | None = None,
    port: str | None = None,
    log_path: str | None = None,
    speed: float = 1.0,
    binary: bool | None = None,
    baudrate: int | None = None,
    loop: bool = False,
    context: Any = None,
) -> CalibratedSource:
    """The configured source (or the one named), calibrated into the CAVE frame.

    Raises ValueError / :class:`TrackLogError` / OSError for arguments that cannot work (an
    unknown name, a bad address, an unreadable log, a UDP port in use); a device that is not
    there yet is not an error: the source waits for it (status "waiting").
    """
    t = config.tracking
    kind = source or t.source
    if kind not in SOURCES:
        raise SourceError(f"unknown tracking source {kind!r}; one of {', '.join(SOURCES)}")
    options = SourceOptions(port, log_path, speed, binary, baudrate, loop, context, config)
    inner, upstream = SOURCES[kind].open(t, options)
    calibrated = CalibratedSource(inner, Calibration.from_config(t), PoseFilters.from_config(t), upstream)
    if kind == "replay":
        _say_skipped(t, upstream)
    return calibrated


def _say_skipped(t: Tracking, upstream: Stages) -> None:
    if upstream.filter != "none" and t.filter.kind != "none":
        log.info("the log is already filtered (%s); not filtering it again", upstream.filter)
    if upstream.predict_s > 0 and t.predict_s > 0 and math.isfinite(upstream.predict_s):
        log.info("the log is already predicted %.3f s ahead; not predicting again", upstream.predict_s)
