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
import logging
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from cave.config import ConfigError, default_config_path, load_config, load_config_or_report
from cave.tracklog import TrackLogError, read_header
from cluster.sockets import free_port

log = logging.getLogger("cave.run")
HEADLESS_RESOLUTION = "480x384"
#: Offscreen runs share this machine's cores among all walls (and often render in software):
#: the barrier waits this long before it leaves a wall out, instead of a real CAVE's 200 ms.
RUN_BARRIER_MS = 2000.0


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


@dataclass
class Child:
    name: str
    args: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None
    restarts: int = 0

    def start(self, env) -> None:
        f = self.log_path.open("a", encoding="utf-8")
        self.proc = subprocess.Popen([sys.executable, "-m", "tools.cli", *self.args], stdout=f, stderr=subprocess.STDOUT,
                                     env=env, start_new_session=True)  # fmt: skip
        f.close()

    def stop(self, grace: float = 5.0) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(grace)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


class Run:
    def __init__(self, a, config):
        self.a, self.config = a, config
        self.out = Path(a.out)
        self.logs = self.out / "logs"
        self.logs.mkdir(parents=True, exist_ok=True)
        self.children: list[Child] = []
        self.failed: list[str] = []
        self.stop_requested = False

    # ------------------------------------------------------------------ set-up
    def write_config(self) -> Path:
        raw = yaml.safe_load(Path(self.config.path).read_text())
        raw.setdefault("cluster", {})
        if not self.a.window and float(raw["cluster"].get("barrier_timeout_ms", 200)) < RUN_BARRIER_MS:
            raw["cluster"]["barrier_timeout_ms"] = RUN_BARRIER_MS  # software GL, many walls on few cores
        raw["cluster"]["master"] = f"tcp://127.0.0.1:{free_port()}"
        raw["cluster"]["ready"] = f"tcp://127.0.0.1:{free_port()}"
        if self.a.stereo:
            for wall in raw.get("walls", []) or []:
                wall["stereo"] = self.a.stereo
        raw.setdefault("tracking", {})
        self.log_path = str(Path(self.a.log).resolve()) if self.a.log else self.config.tracking.log
        raw["tracking"]["log"] = self.log_path
        base = Path(self.config.path).resolve().parent
        for o in raw.get("scene", {}).get("objects", []) or []:  # file meshes relative to the original
            mesh = o.get("mesh", "")
            if (
                isinstance(mesh, str)
                and mesh
                and not mesh.startswith("builtin:")
                and not Path(mesh).is_absolute()
            ):
                o["mesh"] = str((base / mesh).resolve())
        sec = raw["cluster"].get("security") or {}
        for key in ("master_key", "wall_keys"):
            if sec.get(key) and not Path(sec[key]).is_absolute():
                sec[key] = str((base / sec[key]).resolve())
        path = self.out / "run_config.yaml"
        path.write_text(yaml.safe_dump(raw, sort_keys=False))
        load_config(path)  # the rewritten file must still be valid
        return path

    def plan(self, run_config: Path) -> None:
        a, c = self.a, self.config
        window = a.window
        resolution = a.resolution or HEADLESS_RESOLUTION
        frames_dir = self.out / "frames"
        try:
            width = int(resolution.lower().split("x")[0])
        except ValueError:
            width = 480  # the wall reports the bad --resolution itself
        for k, wall in enumerate(c.walls):
            args = ["wall", wall.name, "--config", str(run_config), "--exit-on-bye", "--renderer", a.renderer,
                    "--presented", str(self.logs / f"presented_{wall.name}.jsonl")]  # fmt: skip
            if a.renderer == "gl":
                if window:  # desktop windows side by side, in the walls' order
                    args += ["--window", "--window-at", f"{20 + k * (width + 16)},40"]
                else:
                    args += ["--headless", "--out", str(frames_dir), "--every", str(a.every)]
                args += ["--resolution", resolution]
            self.children.append(Child(f"wall {wall.name}", args, self.logs / f"wall_{wall.name}.log"))
        margs = ["master", "--config", str(run_config), "--speed", str(a.speed), "--wait-walls", "120",
                 "--stats", str(self.logs / "frames.jsonl"), "--summary", str(self.logs / "summary.json")]  # fmt: skip
        if c.tracking.source == "server":
            server = f"tcp://127.0.0.1:{free_port()}"
            self.children.append(Child("tracking server", ["track", "--config", str(run_config), "--source", "replay",
                                       "--log", self.log_path, "--speed", str(a.speed), "--publish", server],
                                       self.logs / "track.log"))  # fmt: skip
            margs += ["--source", "server", "--port", server]
        else:
            margs += ["--source", "replay", "--log", self.log_path]
        if a.frames:
            margs += ["--frames", str(a.frames)]
        if a.duration:
            margs += ["--duration", str(a.duration)]
        self.master = Child("master", margs, self.logs / "master.log")

    # ------------------------------------------------------------------ running
    def run(self) -> int:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        for child in self.children:
            child.start(env)
        self.master.start(env)
        start = time.monotonic()
        total_s = self.expected_seconds()
        tty = sys.stdout.isatty()
        last_report = 0.0
        while True:
            if self.stop_requested:
                break
            code = self.master.proc.poll()
            for child in self.children:
                rc = child.proc.poll()
                if rc is not None and code is None:
                    if rc != 0 and self.a.on_crash == "restart" and child.restarts < 5:
                        log.warning("%s exited with status %d; restarting it", child.name, rc)
                        child.restarts += 1
                        child.start(env)
                    elif rc != 0:
                        self.failed.append(f"{child.name} exited with status {rc} (log: {child.log_path})")
                        self.stop_requested = True
            if code is not None:
                break
            now = time.monotonic()
            if now - last_report >= (0.5 if tty else 5.0):
                last_report = now
                self.progress(now - start, total_s, tty)
            try:
                self.master.proc.wait(0.2)
            except subprocess.TimeoutExpired:
                pass
        if tty:
            print()
        if self.stop_requested:
            self.master.stop()
        elif self.master.proc.returncode != 0:
            self.failed.append(
                f"master exited with status {self.master.proc.returncode} (log: {self.master.log_path})"
            )
        for child in self.children:  # walls leave on the master's BYE; give them time, then insist
            if child.name == "tracking server":
                child.stop()  # it would replay to the end of the log; nobody listens any more
                continue
            try:
                child.proc.wait(20)
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop by itself; terminating it", child.name)
            child.stop()
            rc = child.proc.returncode
            if (
                rc not in (0, None)
                and not any(child.name in f for f in self.failed)
                and not self.stop_requested
            ):
                self.failed.append(f"{child.name} exited with status {rc} (log: {child.log_path})")
        return 0 if not self.failed else 1

    def expected_seconds(self) -> float:
        """How long the run should take (nan when unknown; --frames runs estimate from fps)."""
        if self.a.duration:
            return self.a.duration
        if self.a.frames:
            return math.nan
        header = read_header(self.log_path)
        return float(header.get("seconds", math.nan)) / self.a.speed

    def progress(self, elapsed: float, total_s: float, tty: bool) -> None:
        frames = _count_lines(self.logs / "frames.jsonl")
        fps = frames / elapsed if elapsed > 0 else 0.0
        left = ""
        if self.a.frames and fps > 0:
            left = f", {max(0.0, (self.a.frames - frames) / fps):.0f} s left"
        elif math.isfinite(total_s):
            left = f", {max(0.0, total_s - elapsed):.0f} s left"
        text = f"cave run: {frames} frames, {fps:.1f} fps, {elapsed:.0f} s{left}"
        if tty:
            print("\r" + text.ljust(70), end="", flush=True)
        else:
            log.info("%s", text)

    def stop_all(self) -> None:
        for child in [self.master, *self.children]:
            child.stop()


def _count_lines(path: Path) -> int:
    try:
        with path.open("rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return 0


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
    run = Run(a, config)
    try:
        run_config = run.write_config()
        read_header(run.log_path)
    except (TrackLogError, ConfigError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run.plan(run_config)
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def interrupt(*_):
        run.stop_requested = True

    for s in previous:
        signal.signal(s, interrupt)
    log.info("cave run: %d walls from %s into %s", len(config.walls), run.log_path, run.out)
    try:
        status = run.run()
    finally:
        run.stop_all()
        for s, h in previous.items():
            signal.signal(s, h)
    interrupted = run.stop_requested and not run.failed
    from tools.report import write_report

    try:
        summary = write_report(run.out, config, a)
    except Exception as exc:  # a report that cannot be made must not hide the run's outcome
        log.error("could not write the report: %s", exc)
        summary = None
    if summary:
        print(summary)
    for line in run.failed:
        print(f"error: {line}", file=sys.stderr)
    if interrupted:
        print("cave run: interrupted; every child stopped", file=sys.stderr)
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
