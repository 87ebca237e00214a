"""``cave track``: the tracking server. It owns the device, publishes, records.

Every sample (calibrated into the CAVE frame) is published as one SAMPLE message
(:mod:`cave.protocol`) on a ZeroMQ PUB socket, so the master can run on another host with
``tracking.source: server``; ``--record`` writes the same samples to a tracking log.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import time

from cave.config import default_config_path, load_config_or_report
from cave.protocol import Message
from cave.tracklog import TrackLogError, TrackLogWriter
from cluster.sockets import new_context, sample_publisher
from tracking.records import LinkError
from tracking.sources import open_source

log = logging.getLogger("cave.track")
SOURCES = ("fastrak", "isense", "flock", "dtrack", "vrpn", "replay")


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="cave track", description="Tracking server: read a tracker, publish and record its samples."
    )
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (sensors, calibration, filter)"
    )
    p.add_argument("--source", choices=SOURCES, help="tracker kind (default: tracking.source of the config)")
    p.add_argument(
        "--port",
        help="pyserial URL (/dev/ttyUSB0, loop://, socket://h:p), UDP port for dtrack, Tracker0@host for vrpn",
    )
    p.add_argument("--baudrate", type=int, help="serial speed (default: tracking.baudrate)")
    p.add_argument("--format", choices=("ascii", "binary"), help="FASTRAK / IS-900 output format")
    p.add_argument("--log", help="tracking log to replay (source replay)")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor (0 = as fast as possible)")
    p.add_argument("--record", help="write the samples to this tracking log")
    p.add_argument(
        "--publish", help="ZeroMQ address to publish SAMPLE messages on, e.g. tcp://127.0.0.1:5560"
    )
    p.add_argument("--count", type=int, help="stop after this many samples")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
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
    except (TrackLogError, LinkError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    inner = getattr(source, "inner", source)
    if getattr(inner, "status", "running") == "disconnected":
        print(f"error: cannot open tracker port {getattr(inner, 'url', args.port)!r}", file=sys.stderr)
        source.close()
        return 2
    publisher = writer = None
    ctx = new_context() if args.publish else None
    try:
        publisher = sample_publisher(ctx, args.publish) if ctx is not None and args.publish else None
        writer = TrackLogWriter(args.record, frame="cave", source=kind) if args.record else None
    except OSError as exc:  # address in use, cannot write
        print(f"error: {exc}", file=sys.stderr)
        source.close()
        if publisher:
            publisher.close()
        if ctx is not None:
            ctx.term()
        return 2
    sequence = 0
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    start = time.monotonic()
    count = 0
    log.info("tracking from %s%s%s", kind, f", publishing on {args.publish}" if publisher else "",
             f", recording to {args.record}" if writer else "")  # fmt: skip
    try:
        while not stop["now"]:
            if args.duration is not None and time.monotonic() - start >= args.duration:
                break
            for s in source.read(0.05):
                now = time.monotonic()
                if publisher:
                    publisher.send(Message(s, frame=sequence, send_time=now))
                    sequence += 1
                if writer:
                    writer.write(s)
                count += 1
                if args.count is not None and count >= args.count:
                    stop["now"] = True
                    break
            if source.finished:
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
    problems = getattr(getattr(source, "inner", None), "problems", None)
    for line in getattr(problems, "lines", []):
        log.warning("%s", line)
    log.info("%d samples in %.1f s", count, time.monotonic() - start)
    if args.count is not None and count < args.count:
        print(f"error: stopped after {count} of {args.count} samples", file=sys.stderr)
        return 1
    return 0
