"""``cave master``: run the master on the host with the tracker (or a recorded log)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys

from cave import options
from cave.config import default_config_path, load_config_or_report
from cave.errors import CaveError
from cluster.endpoints import write_endpoints

log = logging.getLogger("cave.master")


def parse_args(argv):
    p = options.parser("cave master", "The CAVE master: tracking in, FRAME and SWAP out.")
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (same file on every host)"
    )
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=options.app_option, help=options.APP_OPTION_HELP)  # fmt: skip
    p.add_argument("--source", help="override tracking.source (replay, server, fastrak, ...)")
    p.add_argument("--port", help="override the tracker port / address")
    p.add_argument("--log", type=options.input_file, help="tracking log to replay (source replay)")
    p.add_argument("--speed", type=options.nonnegative_float, default=1.0,
                   help="replay speed factor (0 = as fast as possible)")  # fmt: skip
    p.add_argument("--loop", action="store_true", help="replay the log in a loop")
    p.add_argument("--frames", type=options.positive_int, help="stop after this many frames")
    p.add_argument("--duration", type=options.positive_float, help="stop after this many seconds")
    p.add_argument("--stats", type=options.output_file, help="write per-frame statistics (JSON Lines) here")
    p.add_argument("--summary", type=options.output_file,
                   help="write a JSON summary (eye-switch events, late walls, ...) here at the end")  # fmt: skip
    p.add_argument("--endpoints", metavar="FILE", type=options.output_file,
                   help="write the bound FRAME and READY addresses here as JSON (for ports given as *)")  # fmt: skip
    p.add_argument("--wait-walls", type=options.nonnegative_float, default=0.0, metavar="S",
                   help="wait up to S s for every wall's HELLO")  # fmt: skip
    p.add_argument("--wait-tracking", type=options.nonnegative_float, default=0.0, metavar="S",
                   help="wait up to S s for the first head sample before the first frame (a tracking "
                        "server that starts beside the master: --duration then counts tracked time)")  # fmt: skip
    p.add_argument("--record-session", metavar="FILE", type=options.output_file,
                   help="record every message published (and every wall's READY) here (docs/sessions.md)")  # fmt: skip
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    from cave.app import AppError, configured

    try:
        config, app = configured(config, a.app, a.app_option)
    except AppError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from cluster.sockets import master_link, new_context
    from master.master import Master
    from tracking.sources import open_source

    ctx = new_context()
    try:
        source = open_source(config, a.source, a.port, a.log, a.speed, loop=a.loop, context=ctx)
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        ctx.term()
        return 2
    try:
        link = master_link(ctx, config.cluster, [w.name for w in config.walls])
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        source.close()
        ctx.term()
        return 2
    try:
        writer = _session_writer(a, config)
    except (CaveError, OSError) as exc:
        print(f"error: --record-session {a.record_session}: {getattr(exc, 'strerror', None) or exc}",
              file=sys.stderr)  # fmt: skip
        source.close()
        link.close()
        ctx.term()
        return 2
    if writer is not None:
        from cluster.recording import record_link

        record_link(link, writer)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    try:
        master = Master(config, source, link, stats_path=a.stats, app=app)
    except OSError as exc:  # the stats file cannot be written after all
        print(f"error: --stats {a.stats}: {exc.strerror or exc}", file=sys.stderr)
        source.close()
        link.close()
        ctx.term()
        if writer is not None:
            writer.close()
        return 2
    log.info("master publishing on %s, collecting READY on %s%s", *link.endpoints,
             " (CURVE)" if config.cluster.security.curve else "")  # fmt: skip
    try:
        _start_and_run(a, master, source, link.endpoints, lambda: stop["now"])
    except KeyboardInterrupt:
        pass
    except OSError as exc:  # --endpoints or --stats could not be written
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        master.close()
        source.close()
        link.close()
        ctx.term()
        if writer is not None:
            writer.close()
            log.info("session recorded: %d messages in %s", writer.count, writer.path)
    return _report(a, master, source)


def _session_writer(a: argparse.Namespace, config):
    """The ``--record-session`` file's writer (None without the option); CaveError/OSError when
    it cannot be written."""
    if not a.record_session:
        return None
    from cave.config import dump_config
    from cave.wire.session import SessionWriter

    writer = SessionWriter(a.record_session, a.config, config_yaml=dump_config(config))
    if writer.path != writer.asked:
        log.warning("%s already holds a session; recording into %s", writer.asked, writer.path)
    return writer


def _start_and_run(a: argparse.Namespace, master, source, endpoints: tuple[str, str], should_stop) -> None:
    """``--endpoints``, the waits for walls and tracking, then the frames."""
    if a.endpoints:
        write_endpoints(a.endpoints, endpoints)
    if a.wait_walls > 0:
        missing = master.wait_for_walls(a.wait_walls)
        if missing:
            log.warning("starting without walls %s (no HELLO within %.1f s)", ", ".join(missing), a.wait_walls)
    if a.wait_tracking > 0 and not master.wait_for_tracking(a.wait_tracking):
        log.warning("starting without tracking (no head sample within %.1f s)", a.wait_tracking)
    source.restart_clock()  # a replay's session starts now, not when the log was opened
    master.run(a.frames, a.duration, should_stop=should_stop)


def _report(a: argparse.Namespace, master, source) -> int:
    """The tracker's problems, ``--summary`` and the closing line; 1 where the summary failed."""
    from tracking.sources import report_problems

    report_problems(source, log)  # what cave track reports too: the first few in full, then a count
    s = master.stats
    if a.summary:
        try:
            master.write_summary(a.summary)
        except OSError as exc:
            print(f"error: --summary {a.summary}: {exc.strerror or exc}", file=sys.stderr)
            return 1
    log.info("%d frames; late walls %s; %d divergences; %d bad messages", s.frames, s.late or "none", s.divergences,
             s.bad_messages)  # fmt: skip
    return 0
