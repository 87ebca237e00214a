"""``cave run``: the whole CAVE on this machine, replaying a recorded session.

Starts one ``cave wall`` process per configured wall and the ``cave master`` (and a ``cave
track`` replaying the log when the configuration takes tracking from a server), over ZeroMQ on
127.0.0.1 with free ports, headless unless ``--window``. Everything goes to ``--out``:

* ``run_config.yaml``: the effective configuration (ports, log, resolution) of this run;
* ``frames/<wall>/frame<N>_<eye>.png`` every ``--every`` frames, ``preview/frame<N>.png`` the
  unfolded previews of those frames, ``preview.gif`` an animation of them;
* ``stats.json``: per-frame latencies (tracker sample -> FRAME publish -> READY -> SWAP), swap
  skew, late walls, omega and the eye-switch state per object, and the eye-switch events;
* ``latency.png`` and ``omega.png`` (omega against the 2 pi threshold, switching intervals shaded);
* ``logs/``: every child's log, and what each wall presented.

On a terminal it shows progress; it stops at the end of the log (or ``--frames`` /
``--duration``) or on Ctrl-C, and leaves no child behind. A child that crashes is reported
with its name and exit status, and is restarted (``--on-crash restart``) or ends the run with an
error (``--on-crash stop``, the default).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from cave.config import default_config_path, dump_config, load_config, load_config_or_report
from cave.errors import CaveError
from cave.tracklog import read_header
from cluster.sockets import free_port
from tools.launch import HEADLESS_RESOLUTION, RunOptions, endpoints_path, plan, run_config
from tools.supervise import Supervisor

log = logging.getLogger("cave.run")


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="cave run", description="The whole CAVE on this machine from a recorded tracking log."
    )
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (default: the bundled CAVE)"
    )
    p.add_argument(
        "--log", help="tracking log to replay (default: tracking.log of the config, the bundled demo)"
    )
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--frames", type=int, help="stop after this many frames")
    stop.add_argument("--duration", type=float, help="stop after this many seconds")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor")
    p.add_argument("--out", default="out", help="folder for images, stats and logs (default: ./out)")
    p.add_argument("--every", type=int, default=10, help="write the images of every K-th frame")
    p.add_argument(
        "--resolution",
        help=f"wall resolution WxH (headless default {HEADLESS_RESOLUTION}; window: as configured)",
    )
    view = p.add_mutually_exclusive_group()
    view.add_argument("--window", action="store_true", help="open a window per wall (needs a display)")
    view.add_argument(
        "--headless", action="store_true", help="render offscreen (the default without a display)"
    )
    p.add_argument("--stereo", choices=("quad_buffer", "frame_sequential", "side_by_side", "mono"),
                   help="override every wall's stereo mode for this run (desktops: --window --stereo side_by_side)")  # fmt: skip
    p.add_argument(
        "--on-crash", choices=("stop", "restart"), default="stop", help="what to do when a child crashes"
    )
    p.add_argument("--renderer", choices=("gl", "null"), default="gl", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def options(a: argparse.Namespace) -> RunOptions:
    return RunOptions(out=Path(a.out), log=a.log, frames=a.frames, duration=a.duration, speed=a.speed,
                      every=a.every, resolution=a.resolution, window=a.window, stereo=a.stereo,
                      renderer=a.renderer)  # fmt: skip


def expected_seconds(o: RunOptions, log_path: str) -> float:
    """How long the run should take (nan when unknown; --frames runs estimate from fps)."""
    if o.duration:
        return o.duration
    if o.frames:
        return math.nan
    return float(read_header(log_path).get("seconds", math.nan)) / o.speed


def wait_for_endpoints(master, where: Path, timeout: float = 60.0) -> tuple[str, str] | str:
    """The (FRAME, READY) addresses the master bound, or an error text."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if where.is_file():
            try:
                d = json.loads(where.read_text())
                return str(d["master"]), str(d["ready"])
            except (json.JSONDecodeError, KeyError, TypeError):
                pass  # written as we read: look again
        try:
            rc = master.proc.wait(0.05)
        except subprocess.TimeoutExpired:
            continue
        return f"master exited with status {rc} before binding its sockets (log: {master.plan.log_path})"
    return f"master did not bind its sockets within {timeout:.0f} s (log: {master.plan.log_path})"


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    if a.every < 1 or (a.frames is not None and a.frames < 1) or a.speed <= 0:
        print("error: --every and --frames must be positive and --speed above 0", file=sys.stderr)
        return 2
    if a.window and not os.environ.get("DISPLAY"):
        print("error: --window needs a display (DISPLAY is not set); use --headless", file=sys.stderr)
        return 2
    o = options(a)
    (o.out / "logs").mkdir(parents=True, exist_ok=True)
    run = run_config(config, o)
    path = o.out / "run_config.yaml"
    endpoints_path(o).unlink(missing_ok=True)
    try:
        expected = expected_seconds(o, run.tracking.log)
        path.write_text(dump_config(run))
        load_config(path)  # what the children will read must load
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    server = f"tcp://127.0.0.1:{free_port()}" if run.tracking.source == "server" else None
    supervisor = Supervisor(
        plan(run, path, o, server), a.on_crash, expected, o.frames, o.out / "logs" / "frames.jsonl"
    )
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def interrupt(*_):
        supervisor.stop_requested = True

    for s in previous:
        signal.signal(s, interrupt)
    log.info("cave run: %d walls from %s into %s", len(config.walls), run.tracking.log, o.out)
    def master_up(master) -> str | None:
        """Wait for the master's bound addresses, then write them where the walls read them."""
        found = wait_for_endpoints(master, endpoints_path(o))
        if isinstance(found, str):
            return found
        bound = replace(run, cluster=replace(run.cluster, master=found[0], ready=found[1]))
        path.write_text(dump_config(bound))
        return None

    try:
        status = supervisor.run(master_up)
    finally:
        supervisor.stop_all()
        for s, h in previous.items():
            signal.signal(s, h)
    interrupted = supervisor.stop_requested and not supervisor.failed
    from tools.report import write_report

    try:
        summary = write_report(o.out, config, run.tracking.log)
    except Exception as exc:  # a report that cannot be made must not hide the run's outcome
        log.error("could not write the report: %s", exc)
        summary = None
    if summary:
        print(summary)
    for line in supervisor.failed:
        print(f"error: {line}", file=sys.stderr)
    if interrupted:
        print("cave run: interrupted; every child stopped", file=sys.stderr)
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
