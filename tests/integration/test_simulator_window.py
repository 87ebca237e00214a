"""The desktop simulator's window under a real X server (Xvfb), driven by synthetic XTest input.

``cave track --source simulator --record F`` runs in its own process (its own window, GLX);
this process finds the window, gives it the focus and sends it keys and mouse buttons through
XTest (python-xlib), and watches the tracking log the server writes (flushed line by line).
The attached mode (a window that someone else owns, ``cave sim``'s) runs in
``simulator_checks.py``. Every wait is on a condition with a deadline that fails.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from cave.wire.tracklog import read_header, read_log
from tests.integration.helpers import ROOT

pytest.importorskip("Xlib.ext.xtest", reason="python-xlib (the test extra) drives the window")
from tests.integration.simulator_checks import WaitTimeoutError, XInput, wait_for  # noqa: E402
from tests.timing import scaled

pytestmark = pytest.mark.gl


def samples_in(path, sensor):
    if not path.exists():
        return []
    try:
        got, _ = read_log(path)  # a torn last line (mid-write) is skipped and counted
    except ValueError:  # the header is not written yet
        return []
    return [s for s in got if s.sensor == sensor]


def last(path, sensor):
    found = samples_in(path, sensor)
    return found[-1] if found else None


@pytest.fixture
def tracking_server(display, tmp_path):
    record = tmp_path / "sim.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "track", "--source", "simulator", "--record",
                             str(record), "--duration", "100"], cwd=ROOT, env=dict(os.environ, DISPLAY=display),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    x = XInput(display)
    try:
        yield proc, x, record
    finally:
        x.close()
        if proc.poll() is None:
            proc.kill()
        proc.communicate(timeout=scaled(30))


def find_window(proc, x):
    def found():
        if proc.poll() is not None:
            raise AssertionError(f"cave track ended early: {proc.communicate()[1][-2000:]}")
        return x.find("cave simulator")

    return wait_for("the simulator window", found, timeout=scaled(60))


def test_keys_and_buttons_sent_to_the_window_drive_the_recorded_head_and_wand(tracking_server):
    proc, x, record = tracking_server
    window = find_window(proc, x)
    x.focus(window)
    start = wait_for("a first head sample", lambda: last(record, "head"))
    assert start.pos == pytest.approx((0.0, 1.73, 0.05))  # the eyes at 1.65 m, the default head_to_eyes

    x.key("w", True)  # forward: toward the front wall (-z)
    moved = wait_for("the head to walk forward", lambda: (h := last(record, "head")) and h.pos[2] < start.pos[2] - 0.1 and h)
    x.key("w", False)
    assert moved.pos[0] == pytest.approx(start.pos[0]) and moved.pos[1] == pytest.approx(start.pos[1])

    x.button("left", True)  # wand button 0
    wait_for("wand button 0 pressed", lambda: (w := last(record, "wand")) and w.buttons & 1)
    x.button("left", False)
    wait_for("wand button 0 released", lambda: (w := last(record, "wand")) and w.buttons == 0)

    x.key("Right", True)  # joystick axis 0 to the right
    wait_for("joystick axis 0 at +1", lambda: (w := last(record, "wand")) and w.axes == (1.0, 0.0))
    x.key("Right", False)

    x.key("r", True)  # reset: back to the start pose
    x.key("r", False)
    wait_for("the head back at the start", lambda: (h := last(record, "head")) and h.pos == start.pos)

    x.close_window(window)  # closing the window finishes the source: the server stops by itself
    try:
        proc.wait(scaled(30))
    except subprocess.TimeoutExpired as exc:
        raise WaitTimeoutError("cave track did not stop when its simulator window was closed") from exc
    assert proc.returncode == 0, proc.communicate()[1][-2000:]

    header = read_header(record)
    assert (header["frame"], header["source"], header["calibrated"]) == ("cave", "simulator", True)
    got, problems = read_log(record)
    assert problems.total == 0
    heads = [s for s in got if s.sensor == "head"]
    wands = [s for s in got if s.sensor == "wand"]
    assert len(heads) == len(wands) > 10
    assert min(s.pos[2] for s in heads) <= moved.pos[2]
    assert any(s.buttons & 1 for s in wands) and any(s.axes == (1.0, 0.0) for s in wands)
    times = [s.t for s in heads]
    assert times == sorted(times) and len(set(times)) == len(times)  # one head sample per sample time


def test_a_window_owned_by_someone_else_keeps_its_callbacks_and_drives_the_samples(display, tmp_path):
    record = tmp_path / "attached.jsonl"
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "integration" / "simulator_checks.py"), "attached",
                        str(record)], capture_output=True, text=True, timeout=scaled(120),
                       env=dict(os.environ, DISPLAY=display))  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["error"] is None
    assert out["moved_z"] > out["z0"] + 0.05 and out["moved_x"] == pytest.approx(0.0)  # S: back, toward +z
    assert out["host_saw_s"]  # the host's own key callback still heard the key
    assert out["given_back"]  # close() gave the window its own callback back
    assert out["finished"] and out["after_close"] == 0  # window closed: the source is finished
    assert out["problems"] == []
    got, problems = read_log(record)
    assert problems.total == 0 and len(got) == out["produced"]
    assert any(s.sensor == "wand" and s.buttons == 2 for s in got)
    assert any(s.sensor == "wand" and s.axes == (0.0, 1.0) for s in got)


def test_no_display_is_one_clear_line(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "tools.cli", "track", "--source", "simulator", "--count", "1"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=scaled(60))  # fmt: skip
    assert r.returncode == 2
    lines = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "simulator" in lines[0] and "display" in lines[0], r.stderr
