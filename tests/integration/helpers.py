"""Helpers for integration tests: free ports, bounded waiting loops (no sleeps), subprocesses.

Tests synchronise on log lines (:meth:`Proc.expect`); these lines are therefore a contract and
change only together with the tests: "wall NAME joined", "wall NAME is back", "wall NAME missed
the N ms barrier", "starting without walls ...", "drawing from frame N", "waiting for the
master", "presented N frames", "bad message ignored", "tracking stale", "tracking back after".

``free_port`` probes a port for addresses that must be known before any process binds them (a
master restarted on the same address, a rogue publisher where the master should be); sockets
bound in the test process use ``bind_to_random_port`` or a ``*`` port instead, and ``cave run``
lets its master choose (``--endpoints``).
"""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import yaml

from cluster.sockets import free_port  # noqa: F401  (tests import it from here)
from tests.timing import SLOWNESS, scaled

ROOT = Path(__file__).resolve().parents[2]


def read_until(source, want: int, timeout: float = 5.0) -> list:
    """Read from a source (each read blocks at most 50 ms) until ``want`` items or the deadline
    (``timeout`` scaled to the machine's speed, tests/timing.py)."""
    out: list = []
    deadline = time.monotonic() + scaled(timeout)
    while len(out) < want and time.monotonic() < deadline:
        out += source.read(0.05)
    return out


def read_until_true(source, condition, timeout: float = 5.0) -> bool:
    """Read from a source (each read blocks at most 50 ms) until ``condition()`` holds or the
    deadline (``timeout`` scaled, tests/timing.py); whether it held. For states a driver reaches
    after what it had buffered is read (a lost port, a watchdog reset), which a count of records
    cannot wait for."""
    deadline = time.monotonic() + scaled(timeout)
    while not condition():
        if time.monotonic() >= deadline:
            return False
        source.read(0.05)
    return True


def cave(*args: str, timeout: float = 60.0, **kw) -> subprocess.CompletedProcess:
    """``cave ARGS`` to its end; ``timeout`` (scaled, tests/timing.py) only catches a hang."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=scaled(timeout),
        env=env,
        **kw,
    )


#: the barrier timeout of a test's cluster: the bundled 200 ms, scaled to the machine (a wall on
#: a busy machine is slow, not dead); tests that judge the barrier judge it against this
BARRIER_MS = round(200 * SLOWNESS)


def cluster_config(tmp_path, **overrides) -> Path:
    """The bundled config with random loopback ports and the barrier timeout :data:`BARRIER_MS`
    (and any top-level section overrides)."""
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["cluster"]["master"] = f"tcp://127.0.0.1:{free_port()}"
    data["cluster"]["ready"] = f"tcp://127.0.0.1:{free_port()}"
    data["cluster"]["barrier_timeout_ms"] = BARRIER_MS
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


class Proc:
    """A ``cave`` subprocess whose stderr lines can be awaited (no sleeping)."""

    def __init__(self, *args: str):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.args = args
        self.p = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", *args], cwd=ROOT, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env=env,
        )  # fmt: skip
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.p.stderr:
            self._q.put(line.rstrip("\n"))
        self._q.put(None)

    def expect(self, pattern: str, timeout: float = 30.0, new: bool = False) -> str:
        """Wait for a stderr line matching ``pattern``; fail the test after ``timeout`` s (scaled
        to the machine's speed, tests/timing.py: a deadline only catches a process that hangs).

        ``new``: only a line not seen by an earlier ``expect`` counts (the next occurrence)."""
        rx = re.compile(pattern)
        for line in [] if new else self.lines:
            if rx.search(line):
                return line
        timeout = scaled(timeout)
        deadline = time.monotonic() + timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise AssertionError(
                    f"{self.args[:2]}: no line matching {pattern!r} in {timeout} s; got:\n"
                    + "\n".join(self.lines[-20:])
                )
            try:
                line = self._q.get(timeout=remaining)
            except queue.Empty:
                continue
            if line is None:
                raise AssertionError(
                    f"{self.args[:2]} exited ({self.p.wait()}) before {pattern!r}:\n"
                    + "\n".join(self.lines[-20:])
                )
            self.lines.append(line)
            if rx.search(line):
                return line

    def wait(self, timeout: float = 60.0) -> int:
        """The exit status; ``timeout`` (scaled, tests/timing.py) only catches a hang."""
        rc = self.p.wait(scaled(timeout))
        while True:  # collect the rest of stderr
            try:
                line = self._q.get(timeout=2.0)
            except queue.Empty:
                break
            if line is None:
                break
            self.lines.append(line)
        return rc

    def kill(self, sig=signal.SIGKILL) -> None:
        if self.p.poll() is None:
            self.p.send_signal(sig)
            self.p.wait(scaled(10))

    @property
    def text(self) -> str:
        return "\n".join(self.lines)


def jsonl(path) -> list[dict]:
    p = Path(path)
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()] if p.exists() else []


def alive(pid: int) -> bool:
    """Whether a process with this pid exists (signal 0 probes without signalling)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
