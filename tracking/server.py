"""``cave track``: the tracking server. It owns the device, publishes, records.

Every sample (calibrated into the CAVE frame) is published as one SAMPLE message
(:mod:`cave.wire.protocol`) on a ZeroMQ PUB socket, so the master can run on another host with
``tracking.source: server``; ``--record`` writes the same samples to a tracking log, whose
header says which stages (calibration, filter, prediction) they went through. The samples are
not encrypted: ``--publish`` beyond loopback is refused unless walls.yaml says
``cluster.security: {plaintext: true}`` (:func:`cluster.sockets.check_exposure`).

A device that is not there yet, or goes away, never ends the server: the source waits and
reconnects (its status), and the server keeps serving. Nothing in :class:`Relay` grows per
sample: it keeps counts, never samples.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import signal
import sys
import time
from typing import Any

from cave.config import Config, load_config_or_report
from cave.errors import CaveError
from cave.geometry.fit import rotate_deg_from_matrix
from cave.geometry.outside import constraints, is_outside, locate
from cave.geometry.poses import head_frame, quat_to_matrix, tool_position
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import Message, ProtocolError
from cave.wire.tracklog import TrackLogWriter
from cluster.sockets import SecurityError, check_exposure, new_context, sample_publisher
from tracking.sources import CalibratedSource, open_source, report_problems

log = logging.getLogger("cave.track")


class Relay:
    """The server's loop body: read the source once, publish and record what came.

    ``publisher`` has ``send(Message)``, ``writer`` has ``write(sample)``; either may be None."""

    def __init__(self, source: CalibratedSource, publisher: Any = None, writer: Any = None,
                 clock=time.monotonic):  # fmt: skip
        self.source, self.publisher, self.writer, self.clock = source, publisher, writer, clock
        self.sequence = 0
        self.count = 0

    def step(self, timeout: float = 0.05, limit: int | None = None) -> int:
        """One read of at most ``timeout`` s; returns how many samples were relayed.

        Stops early once ``limit`` samples were relayed in all."""
        n = 0
        for s in self.source.read(timeout):
            if self.publisher is not None:
                try:
                    self.publisher.send(Message(s, frame=self.sequence, send_time=self.clock()))
                except ProtocolError as exc:  # not encodable (it should have been refused upstream)
                    log.warning("tracking server: sample not published (%s)", exc)
                    continue
                self.sequence += 1
            if self.writer is not None:
                self.writer.write(s)
            self.count += 1
            n += 1
            if limit is not None and self.count >= limit:
                break
        return n


class Monitor:
    """``--show``: a live view of what the server relays, for calibrating and checking a CAVE.

    It sits where the log writer sits (``write(sample)``, passed on to ``inner``) and keeps
    only the last sample and a count per sensor. :meth:`tick` prints one line: the head's pose
    (position in m, ``rotate_deg`` [x, y, z] in degrees, the config's convention) and its eye
    midpoint's nearest wall plane and distance, the wand tip's (``tracking.wand_to_tip``) and
    its buttons, and each sensor's rate in Hz of sample time since the last line. On a terminal
    the line is rewritten twice a second; otherwise a new line comes once a second."""

    def __init__(self, config: Config, stream: Any = None, inner: Any = None, clock=time.monotonic,
                 tty: bool | None = None, width: int | None = None):  # fmt: skip
        self.stream = stream or sys.stdout
        self.width = width  # terminal columns; None: asked at every line
        self.inner, self.clock = inner, clock
        self.tty = self.stream.isatty() if tty is None else tty
        self.interval = 0.5 if self.tty else 1.0
        self.bounds = constraints([(w.name, w.basis) for w in config.walls])
        self.margin = config.viewer.outside_margin
        self.eye_separation, self.head_to_eyes = config.viewer.eye_separation, config.viewer.head_to_eyes
        self.wand_to_tip = config.tracking.wand_to_tip
        self.last: dict[str, TrackerSample] = {}
        self.window: dict[str, list[float]] = {}  # sensor -> [count, first t, last t] since the last line
        self.rates: dict[str, float] = {}
        self.next_due = clock() + self.interval
        self.lines = 0
        self.fresh = False

    def write(self, s: TrackerSample) -> None:
        if self.inner is not None:
            self.inner.write(s)
        self.last[s.sensor] = s
        w = self.window.get(s.sensor)
        if w is None:
            self.window[s.sensor] = [1, s.t, s.t]
        else:
            w[0] += 1
            w[2] = s.t
        self.fresh = True

    def _where(self, point) -> str:
        where = locate(point, self.bounds)
        wall, d = where.nearest_plane()
        out = " OUTSIDE" if is_outside(where, self.margin) else ""
        return f"{d:.2f} m from {wall}{out}"

    def _pose(self, s: TrackerSample) -> str:
        x, y, z = (round(a) for a in rotate_deg_from_matrix(quat_to_matrix(s.quat)))
        p = [v + 0.0 for v in s.pos]
        return f"({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m rot [{x:+4d} {y:+4d} {z:+4d}] deg"

    def line(self) -> str:
        """The current view in one line (rates as of the last :meth:`tick`)."""
        parts = []
        head, wand = self.last.get("head"), self.last.get("wand")
        if head is not None:
            eyes = head_frame(head.pos, head.quat, self.eye_separation, self.head_to_eyes)[2]
            parts.append(f"head {self._pose(head)}, eyes {self._where(eyes)}")
        if wand is not None:
            tip = tool_position(wand.pos, wand.quat, self.wand_to_tip)
            parts.append(f"wand {self._pose(wand)}, tip {self._where(tip)}, buttons {wand.buttons:#x}")
        rates = ", ".join(f"{name} {hz:.0f} Hz" for name, hz in sorted(self.rates.items()))
        parts.append(f"rates: {rates or 'no samples'}")
        return " | ".join(parts)

    def tick(self, force: bool = False) -> bool:
        """Print the line if it is due (or ``force``); True when it printed."""
        now = self.clock()
        if not force and now < self.next_due:
            return False
        self.next_due = now + self.interval
        for name, (count, first, last) in self.window.items():
            self.rates[name] = (count - 1) / (last - first) if count > 1 and last > first else 0.0
        self.window = {}
        text = self.line()
        if self.tty:  # one row, rewritten: never wider than the terminal
            width = self.width or shutil.get_terminal_size().columns
            text = "\r" + text[: width - 1] + "\x1b[K"
        self.stream.write(text if self.tty else text + "\n")
        self.stream.flush()
        self.lines += 1
        self.fresh = False
        return True

    def close(self) -> None:
        """The last view (if anything came since the last line), and the end of the line."""
        if self.fresh or self.lines == 0:
            self.tick(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def run(args: argparse.Namespace) -> int:
    """``cave track`` with its options parsed (:func:`tools.roles.track_args`)."""
    config = load_config_or_report(args.config)
    if config is None:
        return 2
    try:  # the samples are plaintext: beyond loopback only when walls.yaml says so
        check_exposure([args.publish] if args.publish else [], config.cluster.security,
                       "cave track --publish", False, "anyone on that network can read every head and wand pose",
                       can_curve=False)  # fmt: skip
    except SecurityError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    kind = args.source or config.tracking.source
    if kind == "replay" and not (args.log or config.tracking.log):
        print("error: --source replay needs --log FILE", file=sys.stderr)
        return 2
    try:
        source = open_source(
            config, kind, args.port, args.log, args.speed,
            None if args.format is None else args.format == "binary", args.baudrate,
        )  # fmt: skip
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    publisher = writer = None
    ctx = new_context() if args.publish else None
    try:
        publisher = sample_publisher(ctx, args.publish) if ctx is not None and args.publish else None
        writer = TrackLogWriter(args.record, frame="cave", source=kind, **source.stages.header()) if args.record else None
    except OSError as exc:  # address in use, cannot write
        print(f"error: {exc}", file=sys.stderr)
        source.close()
        if publisher:
            publisher.close()
        if ctx is not None:
            ctx.term()
        return 2
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    start = time.monotonic()
    monitor = Monitor(config, inner=writer) if args.show else None
    relay = Relay(source, publisher, monitor or writer)
    log.info("tracking from %s%s%s", kind, f", publishing on {args.publish}" if publisher else "",
             f", recording to {args.record}" if writer else "")  # fmt: skip
    try:
        while not stop["now"]:
            if args.duration is not None and time.monotonic() - start >= args.duration:
                break
            relay.step(0.05, args.count)
            if monitor is not None:
                monitor.tick()
            if (args.count is not None and relay.count >= args.count) or source.finished:
                break
    except KeyboardInterrupt:
        pass
    finally:
        source.close()
        if monitor is not None:
            monitor.close()
        if writer:
            writer.close()
        if publisher:
            publisher.close()
        if ctx is not None:
            ctx.term()
    report_problems(source, log)
    count = relay.count
    log.info("%d samples in %.1f s", count, time.monotonic() - start)
    if args.count is not None and count < args.count:
        print(f"error: stopped after {count} of {args.count} samples", file=sys.stderr)
        return 1
    return 0
