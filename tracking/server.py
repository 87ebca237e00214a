"""``cave track``: the tracking server. It owns the device, publishes, records.

Every sample (calibrated into the CAVE frame) is published as one SAMPLE message
(:mod:`cave.protocol`) on a ZeroMQ PUB socket, so the master can run on another host with
``tracking.source: server``; ``--record`` writes the same samples to a tracking log, whose
header says which stages (calibration, filter, prediction) they went through.

A device that is not there yet, or goes away, never ends the server: the source waits and
reconnects (its status), and the server keeps serving. Nothing in :class:`Relay` grows per
sample: it keeps counts, never samples.
"""

from __future__ import annotations

import logging
import signal
import sys
import time
from typing import Any

from cave import options
from cave.config import default_config_path, load_config_or_report
from cave.errors import CaveError
from cave.protocol import Message
from cave.tracklog import TrackLogWriter
from cluster.sockets import new_context, sample_publisher
from tracking.sources import CalibratedSource, open_source, report_problems, servable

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
                self.publisher.send(Message(s, frame=self.sequence, send_time=self.clock()))
                self.sequence += 1
            if self.writer is not None:
                self.writer.write(s)
            self.count += 1
            n += 1
            if limit is not None and self.count >= limit:
                break
        return n


def parse_args(argv):
    p = options.parser("cave track", "Tracking server: read a tracker, publish and record its samples.")
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (sensors, calibration, filter)"
    )
    p.add_argument("--source", choices=servable(), help="tracker kind (default: tracking.source of the config)")
    p.add_argument(
        "--port",
        help="pyserial URL (/dev/ttyUSB0, loop://, socket://h:p), UDP port for dtrack, Tracker0@host for vrpn",
    )
    p.add_argument("--baudrate", type=options.positive_int, help="serial speed (default: tracking.baudrate)")
    p.add_argument("--format", choices=("ascii", "binary"), help="FASTRAK / IS-900 output format")
    p.add_argument("--log", type=options.input_file, help="tracking log to replay (source replay)")
    p.add_argument("--speed", type=options.nonnegative_float, default=1.0, help="replay speed factor (0 = as fast as possible)")
    p.add_argument("--record", type=options.output_file, help="write the samples to this tracking log")
    p.add_argument(
        "--publish", help="ZeroMQ address to publish SAMPLE messages on, e.g. tcp://127.0.0.1:5560"
    )
    p.add_argument("--count", type=options.positive_int, help="stop after this many samples")
    p.add_argument("--duration", type=options.positive_float, help="stop after this many seconds")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    config = load_config_or_report(args.config)
    if config is None:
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
    relay = Relay(source, publisher, writer)
    log.info("tracking from %s%s%s", kind, f", publishing on {args.publish}" if publisher else "",
             f", recording to {args.record}" if writer else "")  # fmt: skip
    try:
        while not stop["now"]:
            if args.duration is not None and time.monotonic() - start >= args.duration:
                break
            relay.step(0.05, args.count)
            if (args.count is not None and relay.count >= args.count) or source.finished:
                break
    except KeyboardInterrupt:
        pass
    finally:
        source.close()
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
