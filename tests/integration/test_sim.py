"""``cave sim`` under a real X server (Xvfb), driven by synthetic XTest keys: the head walks, a
wand button press reaches the application on every wall in the same frame, Esc ends the session,
the recorded tracking log replays, and the window showed the walls.

The application is the tests' EventLog (``tests/integration/apps.py``), run unchanged by the
simulator's master thread and its three in-process walls.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from cave.wire.tracklog import read_log
from tests.integration.helpers import ROOT, cluster_config, jsonl

pytest.importorskip("Xlib.ext.xtest", reason="python-xlib (the test extra) drives the window")
from tests.integration.simulator_checks import XInput, wait_for  # noqa: E402
from tests.timing import scaled

pytestmark = pytest.mark.gl
WALLS = ("left", "front", "right")


def heads(path):
    try:
        got, _ = read_log(path)
    except (ValueError, OSError):
        return []
    return [s for s in got if s.sensor == "head"]


def rows(tmp_path, wall):
    path = tmp_path / f"app_{wall}.jsonl"
    return [r for r in jsonl(path) if r["frame"] >= 0] if path.exists() else []


def test_cave_sim_drives_the_app_on_every_wall_from_the_keyboard(display, tmp_path):
    config = cluster_config(tmp_path, app={"name": "tests.integration.apps:EventLog",
                                           "options": {"out": str(tmp_path), "every": 1000}})  # fmt: skip
    record, shot = tmp_path / "sim.jsonl", tmp_path / "sim.png"
    env = dict(os.environ, DISPLAY=display, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "tools.cli", "sim", "--config", str(config), "--duration", "120",
                             "--record", str(record), "--screenshot", str(shot), "--wall-resolution", "160x128"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    x = XInput(display)
    try:
        window = wait_for("the cave sim window", lambda: x.find("cave sim"), timeout=scaled(60))
        x.focus(window)
        wait_for("frames on every wall", lambda: all(len(rows(tmp_path, w)) > 5 for w in WALLS), timeout=scaled(60))
        z0 = heads(record)[-1].pos[2]
        x.key("w", True)  # walk forward: toward -z
        wait_for("the head to walk forward", lambda: heads(record)[-1].pos[2] < z0 - 0.1, timeout=scaled(30))
        x.key("w", False)
        x.key("2", True)  # wand button 1
        wait_for("the press on every wall", lambda: all(
            any(e[1] == "press" and e[2] == 1 for r in rows(tmp_path, w) for e in r["events"]) for w in WALLS),
            timeout=scaled(30))  # fmt: skip
        x.key("2", False)
        x.key("Escape", True)
        x.key("Escape", False)
        out, _ = proc.communicate(timeout=scaled(60))
    finally:
        x.close()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert "application EventLog" in out
    by_wall = {w: {r["frame"]: r for r in rows(tmp_path, w)} for w in WALLS}
    common = set.intersection(*(set(v) for v in by_wall.values()))
    press_frames = {w: [f for f, r in v.items() if any(e[1] == "press" for e in r["events"])] for w, v in by_wall.items()}
    assert press_frames["left"] == press_frames["front"] == press_frames["right"] and press_frames["front"]
    assert all(by_wall["left"][f] == by_wall["front"][f] == by_wall["right"][f] for f in common)
    got, problems = read_log(record)  # the simulated session is a tracking log cave run can replay
    assert got and problems.total == 0
    from PIL import Image

    image = np.asarray(Image.open(shot))
    assert image.shape[1] > 3 * 150 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50  # three walls with shading
