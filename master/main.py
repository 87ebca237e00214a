"""``cave master``: run the master on the host with the tracker (or a recorded log)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys

from cave.config import load_config_or_report
from cave.errors import CaveError
from cluster.endpoints import write_endpoints

log = logging.getLogger("cave.master")


def run(a: argparse.Namespace) -> int:
    """``cave master`` with its options parsed (:func:`tools.roles.master_args`)."""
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
