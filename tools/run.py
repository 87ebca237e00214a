"""``cave run``: the whole CAVE on this machine, replaying a recorded session.

Starts one ``cave wall`` process per configured wall and the ``cave master`` (and a ``cave
track`` replaying the log when the configuration takes tracking from a server), over ZeroMQ on
127.0.0.1 with free ports, headless unless ``--window``. Everything goes to ``--out``:

* ``run_config.yaml``: the effective configuration (ports, log, resolution) of this run;
* ``frames/<wall>/frame<N>_<eye>.png`` every ``--every`` frames, ``preview/frame<N>.png`` the
  unfolded previews of those frames (left eye above, right eye below), ``preview.gif`` an
  animation of them in real time;
* ``stats.json``: per-frame latencies (tracker sample -> FRAME publish -> READY -> SWAP), the
  READY spread, late walls, omega and the eye-switch state per object, blinks and the eye-switch
  events; times in seconds since the run's start (every field: docs/outputs.md);
* ``latency.png`` and ``omega.png`` (omega against the 2 pi threshold, switching intervals shaded);
* ``logs/``: every child's log, and what each wall presented.

On a terminal it shows progress; it stops at the end of the log (or ``--frames`` /
``--duration``) or on Ctrl-C, and leaves no child behind. A child that crashes is reported
with its name, exit status and the reason from its log (its ``error:`` line), and is restarted
(``--on-crash restart``) or ends the run with an error (``--on-crash stop``, the default).

Outputs come only from this run: ``--out`` must be empty (or not exist) unless ``--overwrite``
is given, which first removes every output a previous run left there (:data:`RUN_OUTPUTS`;
other files stay). The run holds ``OUT/.lock`` (``flock``) while it runs, so a second ``cave
run`` into the same folder exits with status 2 instead of mixing its outputs in. A report that
cannot be written ends the run with status 1 and its reason (docs/outputs.md).

Inputs are checked before anything is written: the tracking log must be a cave tracking log
with a sample (an error names ``--log``, or the config's ``tracking.log`` and file), exit status
2. A run that draws no frame leaves nothing in ``--out`` (the children's logs move to a
temporary folder its error lines name) and prints no summary. The report (previews, GIF, plots,
``stats.json``) is written into ``OUT/.report.part`` and moved into ``OUT`` with Ctrl-C held
back, so it is there whole or not at all; Ctrl-C while it is written abandons it (status 130).
"""

from __future__ import annotations

import argparse
import fcntl
import json
import logging
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import IO, Any

from cave.config import Config, default_config_path, dump_config, load_config, load_config_or_report
from cave.errors import CaveError
from cave.wire.tracklog import read_header
from tools.launch import HEADLESS_RESOLUTION, RunOptions, endpoints_path, plan, run_config, walls_used
from tools.options import (
    APP_OPTION_HELP,
    app_option,
    input_file,
    output_file,
    positive_float,
    positive_int,
    size,
)
from tools.options import parser as options_parser
from tools.supervise import Supervisor, exit_line

log = logging.getLogger("cave.run")
#: what a run writes into --out (and --overwrite removes first)
#: the folder under --out a report is written into before it is moved into place
REPORT_PART = ".report.part"
#: the folder under --out that holds the outputs --overwrite replaces until the run draws a frame
OVERWRITTEN = ".overwritten"
RUN_OUTPUTS = ("frames", "preview", "logs", "stats.json", "preview.gif", "latency.png", "omega.png",
               "run_config.yaml", REPORT_PART, OVERWRITTEN)  # fmt: skip
LOCK_NAME = ".lock"
#: written into every run folder: --overwrite clears only folders that hold one
MARKER = ".cave-run"


def claim_out(out: Path, overwrite: bool) -> IO[str] | str:
    """The locked ``OUT/.lock`` of this run, with ``out`` ready for it; or an error text.

    ``out`` is created if needed. A folder another run holds is refused; so is a non-empty one
    unless ``overwrite``, which moves a previous run's outputs (:data:`RUN_OUTPUTS`) aside into
    ``OUT/.overwritten``: removed once this run draws a frame, put back if it draws none.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        return f"--out {out} is a file, not a folder"
    except OSError as exc:
        return f"cannot create --out {out}: {exc.strerror or exc}"
    try:
        lock = (out / LOCK_NAME).open("a", encoding="utf-8")  # noqa: SIM115 (held for the run)
    except OSError as exc:
        return f"cannot write into --out {out}: {exc.strerror or exc}"
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        return f"another cave run is writing into {out}; wait for it to end or choose another --out"
    try:
        left = sorted(p.name for p in out.iterdir() if p.name not in (LOCK_NAME, MARKER))
        if left and overwrite and not any((out / name).exists() for name in (MARKER, "run_config.yaml", "stats.json")):
            lock.close()
            return (f"--out {out} holds files but no earlier cave run: --overwrite only replaces "
                    "a previous run's outputs; choose another --out")  # fmt: skip
        if left and not overwrite:
            shown = ", ".join(left[:3]) + (", ..." if len(left) > 3 else "")
            lock.close()
            return (f"--out {out} is not empty ({shown}); give --overwrite to replace a previous run's "
                    "outputs, or choose another --out")  # fmt: skip
        previous = out / OVERWRITTEN
        for name in (OVERWRITTEN, REPORT_PART):  # what a killed run left half-done
            _remove(out / name)
        for name in RUN_OUTPUTS:  # moved aside: back if this run draws nothing, else removed
            p = out / name
            if name == OVERWRITTEN:
                continue
            if p.exists() or p.is_symlink():
                previous.mkdir(exist_ok=True)
                os.replace(p, previous / name)
        (out / MARKER).write_text("a cave run writes here; cave run --overwrite may replace its outputs\n")
    except OSError as exc:
        lock.close()
        return f"cannot clear --out {out}: {exc}"
    return lock


def resolution_text(text: str) -> str:
    """``WxH`` checked here (one line naming ``--resolution``), passed on to the walls as given."""
    size(text)
    return text


def parse_args(argv):
    p = options_parser("cave run", "The whole CAVE on this machine from a recorded tracking log.")
    p.add_argument("--config", type=input_file, default=str(default_config_path()),
                   help="walls.yaml (default: the bundled CAVE)")  # fmt: skip
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=app_option, help=APP_OPTION_HELP)  # fmt: skip
    p.add_argument("--log", type=input_file,
                   help="tracking log to replay (default: tracking.log of the config, the bundled demo)")  # fmt: skip
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--frames", type=positive_int, help="stop after this many frames")
    stop.add_argument("--duration", type=positive_float, help="stop after this many seconds")
    p.add_argument("--speed", type=positive_float, default=1.0, help="replay speed factor")
    p.add_argument("--out", default="out",
                   help="folder for images, stats and logs; must be empty (default: ./out)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="replace the outputs of a previous run in --out (they are removed first)")  # fmt: skip
    p.add_argument("--every", type=positive_int, default=10, help="write the images of every K-th frame")
    p.add_argument("--resolution", type=resolution_text,
                   help=f"wall resolution WxH (headless default {HEADLESS_RESOLUTION}; window: as configured)")  # fmt: skip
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
    p.add_argument("--msaa", type=int, choices=(0, 1, 2, 4, 8, 16),
                   help="MSAA samples of every wall (default: render.msaa if walls.yaml sets it, else "
                        "4 on a GPU and 0 on a software GL renderer such as llvmpipe)")  # fmt: skip
    p.add_argument("--overlay", action="store_true",
                   help="show the statistics overlay on every wall (render.overlay; O in a wall's window flips it)")  # fmt: skip
    p.add_argument("--record-session", metavar="FILE", type=output_file,
                   help="record the whole session (every FRAME, SWAP, READY) for cave replay (docs/sessions.md)")  # fmt: skip
    p.add_argument("--renderer", choices=("gl", "null"), default="gl", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def msaa_is_set(config_path: str) -> bool:
    """Whether the walls.yaml at ``config_path`` gives ``render.msaa`` itself (not the default)."""
    from cave.files.yamlfile import YamlFileError, read_yaml

    try:
        data = read_yaml(config_path, "the configuration")
    except YamlFileError:
        return False  # load_config has read it already; an unreadable file never gets here
    render = data.get("render") if isinstance(data, dict) else None
    return isinstance(render, dict) and "msaa" in render


def walls_msaa(a: argparse.Namespace) -> str | None:
    """Each wall's ``--msaa``: the option, else None (walls.yaml sets it), else ``auto``."""
    from wall_node.host import wall_msaa_option

    return wall_msaa_option(getattr(a, "msaa", None), msaa_is_set(a.config))


def options(a: argparse.Namespace) -> RunOptions:
    return RunOptions(out=Path(a.out), log=a.log, frames=a.frames, duration=a.duration, speed=a.speed,
                      every=a.every, resolution=a.resolution, window=a.window, stereo=a.stereo,
                      renderer=a.renderer, msaa=walls_msaa(a), overlay=a.overlay)  # fmt: skip


def expected_seconds(o: RunOptions, log_path: str) -> float:
    """How long the run should take (nan when unknown; --frames runs estimate from fps)."""
    if o.duration:
        return o.duration
    if o.frames:
        return math.nan
    seconds = read_header(log_path).get("seconds", math.nan)
    if isinstance(seconds, bool) or not isinstance(seconds, int | float):
        return math.nan  # a header whose "seconds" is no number: no estimate
    return float(seconds) / o.speed


def endpoints_into(run: Config, o: RunOptions, path: Path) -> Callable[[Any], str | None]:
    """A supervisor's ``master_up``: wait for the master's bound addresses, then write ``run``
    with them to ``path`` (None, or why the master is not up). Written whole (``os.replace``):
    walls started with the master may be reading ``path`` then (they take the addresses from the
    master's endpoints file, ``--master-endpoints``)."""

    def master_up(master) -> str | None:
        found = wait_for_endpoints(master, endpoints_path(o))
        if isinstance(found, str):
            return found
        part = path.with_name(path.name + ".part")
        part.write_text(dump_config(replace(run, cluster=replace(run.cluster, master=found[0], ready=found[1]))))
        os.replace(part, path)
        return None

    return master_up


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
            rc = master.proc.wait(0.02)
        except subprocess.TimeoutExpired:
            continue
        return exit_line("master", rc, master.plan.log_path, when=" before binding its sockets")
    return f"master did not bind its sockets within {timeout:.0f} s (log: {master.plan.log_path})"


def check_log(path: str, where: str) -> str | None:
    """None when the log at ``path`` can be replayed (a cave tracking log with at least one good
    sample), else the error text, after ``where`` (``--log``, or the config's ``tracking.log``)."""
    from cave.wire.tracklog import LogProblems, TrackLogError, iter_log

    problems = LogProblems(keep=1)
    try:
        for _ in iter_log(path, problems):
            return None
    except TrackLogError as exc:
        return f"{where}: {exc}"
    return f"{where}: {path} holds no sample to replay ({problems.summary()})"


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    if a.log:
        bad_log = check_log(a.log, "--log")
    else:  # the config's log: its key and file are the culprits, not an option never given
        bad_log = check_log(config.tracking.log, f"{config.path}: tracking.log")
        bad_log = bad_log and f"{bad_log} (fix tracking.log, or give --log FILE)"
    if bad_log:
        print(f"error: {bad_log}", file=sys.stderr)
        return 2
    from cave.app import AppError, configured

    try:
        config, _ = configured(config, a.app, a.app_option)  # a bad application: one line, before any process
    except AppError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if a.window and not os.environ.get("DISPLAY"):
        print("error: --window needs a display (DISPLAY is not set); use --headless", file=sys.stderr)
        return 2
    o = options(a)
    existed = o.out.exists()
    lock = claim_out(o.out, a.overwrite)
    if isinstance(lock, str):
        print(f"error: {lock}", file=sys.stderr)
        return 2
    with lock:  # held until the report is written
        status = _run(a, o, config)
    if not existed and o.out.is_dir() and not any(o.out.iterdir()):
        o.out.rmdir()  # a run that produced nothing leaves nothing
    return status


def _run(a: argparse.Namespace, o: RunOptions, config: Config) -> int:
    (o.out / "logs").mkdir(parents=True, exist_ok=True)
    run = run_config(config, o)
    path = o.out / "run_config.yaml"
    endpoints_path(o).unlink(missing_ok=True)
    try:
        expected = expected_seconds(o, run.tracking.log)
        path.write_text(dump_config(run))
        load_config(path)  # what the children will read must load
    except (CaveError, OSError) as exc:
        _clear_this_run(o)
        print(f"error: {exc}", file=sys.stderr)
        return 2
    server = None
    if run.tracking.source == "server":
        from cluster.sockets import free_port  # ZeroMQ: only for a tracking server's port

        server = f"tcp://127.0.0.1:{free_port()}"
    children = plan(run, path, o, server)
    if a.record_session:  # the master records: it is the one that publishes
        argv = (*children.master.argv, "--record-session", str(Path(a.record_session).resolve()))
        children = replace(children, master=replace(children.master, argv=argv))
    supervisor = Supervisor(
        children, a.on_crash, expected, o.frames, o.out / "logs" / "frames.jsonl"
    )
    log.info("cave run: %d walls from %s into %s", len(config.walls), run.tracking.log, o.out)

    def say_stopping() -> None:  # in the signal handler: one unbuffered write
        os.write(2, b"\ncave run: stopping every child (Ctrl-C); the report follows\n")

    status = supervisor.run_interruptible(endpoints_into(run, o, path), say_stopping)
    interrupted = supervisor.interrupted and not supervisor.failed
    from master.stats import count_frames

    if count_frames(o.out / "logs" / "frames.jsonl") == 0 and (status or supervisor.interrupted):
        return _nothing_drawn(o, supervisor.failed, status)
    _remove(o.out / OVERWRITTEN)  # this run drew: what --overwrite replaces goes now
    if interrupted:
        print("cave run: interrupted; every child stopped", file=sys.stderr, flush=True)
    summary, report_error, abandoned = _report(o, config, run, interrupted)
    if summary:
        print(summary)
    for line in supervisor.failed:
        print(f"error: {line}", file=sys.stderr)
    if report_error:
        print(f"error: {report_error}", file=sys.stderr)
    if interrupted or abandoned:
        return 130
    return status or (1 if report_error else 0)


def _nothing_drawn(o: RunOptions, failed: list[str], status: int) -> int:
    """A run that drew no frame: no summary of nothing, and nothing left in ``--out`` (the
    children's logs move to a temporary folder the error lines name)."""
    import tempfile

    logs = o.out / "logs"
    kept = Path(tempfile.mkdtemp(prefix="cave-run-logs-")) / "logs"
    try:
        shutil.move(logs, kept)
    except OSError:
        kept = logs
    restored = _clear_this_run(o)
    for line in failed:
        print(f"error: {line.replace(str(logs), str(kept))}", file=sys.stderr)
    if restored:
        print(f"cave run: the previous run's outputs are back in {o.out} (--overwrite replaces them only with "
              "a run that draws)", file=sys.stderr)  # fmt: skip
    if status:
        print(f"error: no frame was drawn: nothing is kept in {o.out} (the children's logs: {kept})",
              file=sys.stderr)  # fmt: skip
        return status
    print(f"cave run: interrupted before the first frame; nothing is kept in {o.out} (the children's logs: "
          f"{kept})", file=sys.stderr)  # fmt: skip
    return 130


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    elif p.exists() or p.is_symlink():
        p.unlink(missing_ok=True)


def _clear_this_run(o: RunOptions) -> bool:
    """Remove what this run wrote into ``--out`` and put back what ``--overwrite`` moved aside
    (then the folder keeps its marker); whether there was something to put back."""
    previous = o.out / OVERWRITTEN
    for name in RUN_OUTPUTS:
        if name != OVERWRITTEN:
            _remove(o.out / name)
    if not previous.is_dir():
        for name in (MARKER, LOCK_NAME):
            _remove(o.out / name)
        return False
    for p in previous.iterdir():
        os.replace(p, o.out / p.name)
    previous.rmdir()
    return True


def _report(o: RunOptions, config: Config, run: Config, interrupted: bool) -> tuple[str | None, str | None, bool]:
    """(the summary, or None; why the report failed, or None; whether Ctrl-C abandoned it).

    The report is written into ``OUT/.report.part`` and then moved into ``OUT`` with Ctrl-C
    held back, so ``OUT`` holds all of it or none of it; Ctrl-C (or SIGTERM) while it is
    written abandons it and removes the part written."""
    from PIL import UnidentifiedImageError

    from tools.report import write_report

    part = o.out / REPORT_PART
    shutil.rmtree(part, ignore_errors=True)
    front = o.out / "frames"
    pictures = len({p.name.split("_")[0] for p in front.rglob("frame*.png")}) if front.is_dir() else 0
    again = "again " if interrupted else ""
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)  # SIGTERM too: whole or absent
    started = False  # the part folder made: from then on, no part folder means the report was moved in
    try:
        print(f"cave run: writing the report into {o.out}: {pictures} previews, the GIF, plots, stats.json "
              f"(Ctrl-C {again}abandons it)", file=sys.stderr, flush=True)  # fmt: skip
        part.mkdir()
        started = True
        summary = write_report(o.out, config, run.tracking.log, walls_used(run, o), dest=part,
                               progress=_report_progress())  # fmt: skip
        _publish(part, o.out)
        return summary, None, False
    except KeyboardInterrupt:
        if started and not part.exists():  # the signal came as the report was moved in: it is whole
            return None, None, True
        shutil.rmtree(part, ignore_errors=True)
        print(f"cave run: report abandoned (Ctrl-C): no stats.json, plots or previews written; the frames "
              f"and logs are in {o.out}", file=sys.stderr)  # fmt: skip
        return None, None, True
    except (CaveError, OSError, ValueError, UnidentifiedImageError) as exc:
        shutil.rmtree(part, ignore_errors=True)
        return None, f"could not write the report into {o.out}: {exc}", False
    finally:
        signal.signal(signal.SIGTERM, previous)


def _report_progress(every_s: float = 5.0) -> Callable[[int, int], None]:
    """``progress(done, total)`` for the report's pictures: a line every ``every_s`` seconds."""
    started = last = time.monotonic()

    def progress(done: int, total: int) -> None:
        nonlocal last
        now = time.monotonic()
        if now - last >= every_s and done:
            last = now
            left = (now - started) * (total - done) / done
            print(f"cave run: report: {done} of {total} pictures (the previews, then the GIF), {now - started:.0f} s, "
                  f"about {left:.0f} s left", file=sys.stderr, flush=True)  # fmt: skip

    return progress


def _publish(part: Path, out: Path) -> None:
    """Move the report from ``part`` into ``out`` (``stats.json`` last), Ctrl-C and SIGTERM held
    back until every file is in place, then remove ``part``."""
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        names = sorted((p.name for p in part.iterdir()), key=lambda n: n == "stats.json")
        for name in names:
            os.replace(part / name, out / name)
        part.rmdir()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


if __name__ == "__main__":
    sys.exit(main())
