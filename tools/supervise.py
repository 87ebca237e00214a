"""Child processes of ``cave run``: start, watch, restart or stop, and show progress.

The master binds free ports itself (no probe-then-bind race). Children planned
``with_master`` start together with it: a tracking server, or (when the master reads the tracker
itself) the walls, which load their scenes and make their GL contexts while it starts, then read
its addresses from the file it writes. The others (the walls beside a tracking server) start once
it has said where it is.

:class:`Supervisor` runs the planned children (:mod:`tools.launch`) until the master ends, a
child crashes (``on_crash="stop"``: the run ends with an error naming it; ``"restart"``: it is
started again, at most ``MAX_RESTARTS`` times) or a stop is requested (Ctrl-C). It never leaves a
child behind: every child runs in its own session and is terminated, then killed.

A child that exits with an error is reported with its reason, the ``error:`` line of its log
(:func:`failure_reason`). When one child fails, the others get ``FAIL_GRACE_S`` seconds to end
by themselves (the master's BYE), so that every child failing for the same cause (three
quad-buffer walls without a stereo visual) is reported, not only the first.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from master.stats import count_frames
from tools.launch import ChildPlan, Plan

log = logging.getLogger("cave.run")
MAX_RESTARTS = 5
#: after a failure, how long the other children may take to end by themselves (seconds)
FAIL_GRACE_S = 5.0
#: at the end of a clean run, how long the walls may take to leave on the master's BYE (seconds)
CLEAN_EXIT_S = 20.0
#: how much of a log's end :func:`failure_reason` reads (bytes), and the longest reason (chars)
LOG_TAIL_BYTES = 65536
REASON_CHARS = 300
LEVELS = (" ERROR: ", " CRITICAL: ")


def failure_reason(log_path: Path) -> str | None:
    """Why a child ended, from its log: its last ``error:`` line, else its last ERROR/CRITICAL
    logging line, else its last non-empty line (a traceback's exception); None for an empty or
    missing log."""
    try:
        with log_path.open("rb") as f:
            f.seek(max(0, f.seek(0, os.SEEK_END) - LOG_TAIL_BYTES))
            text = f.read().decode("utf-8", errors="replace")
    except OSError:
        return None
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    if not lines:
        return None
    found = next((line for line in reversed(lines) if line.startswith("error:")), None)
    if found is None:
        logged = next((line for line in reversed(lines) if any(lv in line for lv in LEVELS)), None)
        if logged is not None:
            level = next(lv for lv in LEVELS if lv in logged)
            found = logged.split(level, 1)[1]
    reason = found if found is not None else lines[-1]
    reason = reason.removeprefix("error:").strip()
    return reason if len(reason) <= REASON_CHARS else reason[: REASON_CHARS - 3] + "..."


def exit_line(name: str, rc: int, log_path: Path, when: str = "") -> str:
    """``NAME exited with status RC[WHEN]: REASON (log: PATH)``; the reason only for an error exit."""
    reason = failure_reason(log_path) if rc > 0 else None
    return f"{name} exited with status {rc}{when}{': ' + reason if reason else ''} (log: {log_path})"


@dataclass
class Child:
    plan: ChildPlan
    proc: subprocess.Popen | None = None
    restarts: int = 0

    @property
    def name(self) -> str:
        return self.plan.name

    def start(self, env: dict[str, str]) -> None:
        with self.plan.log_path.open("a", encoding="utf-8") as f:
            self.proc = subprocess.Popen([sys.executable, "-m", "tools.cli", *self.plan.argv], stdout=f,
                                         stderr=subprocess.STDOUT, env=env, start_new_session=True)  # fmt: skip

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def stop(self, grace: float = 5.0) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.terminate()
        try:
            self.proc.wait(grace)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)


class Supervisor:
    def __init__(self, plan: Plan, on_crash: str, expected_s: float, frames_goal: int | None, stats_path):
        self.children = [Child(c) for c in plan.children]
        self.master = Child(plan.master)
        self.on_crash, self.expected_s, self.frames_goal = on_crash, expected_s, frames_goal
        self.stats_path = stats_path
        self.failed: list[str] = []
        self.stop_requested = False
        self.interrupted = False  # Ctrl-C / SIGTERM: stop at once, report nothing as failed

    def interrupt(self) -> None:
        self.interrupted = self.stop_requested = True

    def run(self, master_up: Callable[[Child], str | None] = lambda _: None) -> int:
        """0 when the master ended cleanly and no child failed, else 1.

        The master starts first, then the children planned ``with_master``; ``master_up(master)``
        then waits until it is bound (and may write what the walls need to find it), returning an
        error text if it never is; then the other children start. A master that never comes up is
        the failure reported: the children started with it are stopped unreported.
        """
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.master.start(env)
        assert self.master.proc is not None
        early = [child for child in self.children if child.plan.with_master]
        for child in early:
            child.start(env)
        problem = master_up(self.master)
        if problem:
            self.failed.append(problem)
            self.stop_requested = True
            for child in early:
                child.stop()
                child.proc = None  # it was there for a master that never came: not a failure of its own
        else:
            for child in self.children:
                if not child.plan.with_master:
                    child.start(env)
        start, last_report = time.monotonic(), 0.0
        tty = sys.stdout.isatty()
        while not self.stop_requested:
            code = self.master.poll()
            if code is None:
                self._watch_children(env)
            else:
                break
            now = time.monotonic()
            if now - last_report >= (0.5 if tty else 5.0):
                last_report = now
                self.progress(now - start, tty)
            try:
                self.master.proc.wait(0.2)
            except subprocess.TimeoutExpired:
                pass
        if tty:
            print()
        if self.stop_requested:
            self.master.stop()
        elif self.master.proc.returncode != 0:
            self.failed.append(exit_line("master", self.master.proc.returncode, self.master.plan.log_path))
        self._finish_children()
        return 0 if not self.failed else 1

    def _watch_children(self, env: dict[str, str]) -> None:
        for child in self.children:
            rc = child.poll()
            if rc is None or rc == 0:
                continue
            if self.on_crash == "restart" and child.restarts < MAX_RESTARTS:
                reason = failure_reason(child.plan.log_path) if rc > 0 else None
                log.warning("%s exited with status %d%s; restarting it", child.name, rc,
                            f" ({reason})" if reason else "")  # fmt: skip
                child.restarts += 1
                child.start(env)
            else:
                self._report(child, rc)
                self.stop_requested = True

    def _report(self, child: Child, rc: int) -> None:
        if not any(f.startswith(child.name + " ") for f in self.failed):
            self.failed.append(exit_line(child.name, rc, child.plan.log_path))

    def _finish_children(self) -> None:
        """Let the walls leave on the master's BYE (after a failure: briefly), then insist.

        Every child that ended by itself with an error is reported; one this run terminated
        is not.
        """
        failing = bool(self.failed) and not self.interrupted
        deadline = time.monotonic() + (FAIL_GRACE_S if failing else CLEAN_EXIT_S)
        for child in self.children:
            if child.name == "tracking server":
                child.stop()  # it would replay to the end of the log; nobody listens any more
                continue
            if child.proc is not None and not self.interrupted:
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    if not failing:
                        log.warning("%s did not stop by itself; terminating it", child.name)
            rc = child.poll()  # before this run stops it: its own exit status
            child.stop()
            if rc not in (0, None) and not self.interrupted:
                self._report(child, rc)

    def progress(self, elapsed: float, tty: bool) -> None:
        frames = count_frames(self.stats_path)
        fps = frames / elapsed if elapsed > 0 else 0.0
        left = ""
        if self.frames_goal and fps > 0:
            left = f", {max(0.0, (self.frames_goal - frames) / fps):.0f} s left"
        elif math.isfinite(self.expected_s):
            left = f", {max(0.0, self.expected_s - elapsed):.0f} s left"
        text = f"cave run: {frames} frames, {fps:.1f} fps, {elapsed:.0f} s{left}"
        if tty:
            print("\r" + text.ljust(70), end="", flush=True)
        else:
            log.info("%s", text)

    def stop_all(self) -> None:
        for child in [self.master, *self.children]:
            child.stop()

    def run_interruptible(self, master_up: Callable[[Child], str | None] = lambda _: None,
                          on_interrupt: Callable[[], None] = lambda: None) -> int:  # fmt: skip
        """:meth:`run` with Ctrl-C and SIGTERM turned into :meth:`interrupt` (``on_interrupt`` is
        called too); every child is stopped and the previous signal handlers are back after it."""
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

        def interrupt(*_) -> None:
            on_interrupt()
            self.interrupt()

        for s in previous:
            signal.signal(s, interrupt)
        try:
            return self.run(master_up)
        finally:
            self.stop_all()
            for s, h in previous.items():
                signal.signal(s, h)
