"""``cave view``: an extra viewer's view, drawn from a real master's FRAMEs, outside the barrier.

A tracking log with a still head and a still second viewer (sensor ``viewer2``, standing to
the right, turned toward the front-left) drives ``cave master``; ``cave view --viewer second
--wall front`` subscribes and writes PNGs. Its pictures must be the second viewer's (an
in-process render of the same FRAME with the second viewer's eyes, computed here from its
pose, gives the same pixels) and not the main viewer's (a render from the head's eyes differs).
The master runs with no walls at all: the view never enters its barrier.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from cave.config import load_config
from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import TrackLogWriter
from tests.integration.helpers import ROOT, cave, cluster_config, jsonl
from tests.timing import scaled

pytestmark = pytest.mark.gl
HEAD = (0.0, 1.65, 0.5)
SECOND = (0.9, 1.5, 0.9)
YAW = 25.0  # degrees about +y: the second viewer looks toward the front-left
SIZE = (160, 128)


def yaw_quat(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (0.0, math.sin(h), 0.0, math.cos(h))


def still_log(path, seconds=20.0, rate=60.0):
    with TrackLogWriter(path) as w:
        for k in range(int(seconds * rate)):
            t = k / rate
            w.write(TrackerSample(t, "head", HEAD, (0.0, 0.0, 0.0, 1.0)))
            w.write(TrackerSample(t, "viewer2", SECOND, yaw_quat(YAW)))
            w.write(TrackerSample(t, "wand", (0.3, 1.0, 0.2), (0.0, 0.0, 0.0, 1.0)))
    return path


def render_front(ctx, config, frame) -> dict[str, np.ndarray]:
    from dataclasses import replace

    from wall_node.compute import WallComputer, load_scene
    from wall_node.gl import GLRenderer
    from wall_node.gl.outputs import OffscreenOutput

    wall = replace(config.wall("front"), outputs=(), display="headless", resolution=SIZE)
    items = load_scene(config)
    wf = WallComputer(config, wall, items).compute(0, frame, defer=True)
    r = GLRenderer(config, wall, items, ctx=ctx, msaa=0, output=OffscreenOutput(SIZE))
    r.render(wf)
    images = {ev.eye: r.image(ev.eye) for ev in wf.eyes}
    r.close()
    return images


def test_view_draws_the_second_viewers_eyes_from_a_real_master(procs, tmp_path, ctx):
    log = still_log(tmp_path / "two.jsonl")
    path = cluster_config(tmp_path, tracking={"log": str(log), "sensors": {"head": 1, "wand": 2, "viewer2": 3}},
                          viewers=[{"name": "second", "sensor": "viewer2"},
                                   {"name": "audience", "position": [0.0, 1.7, 1.4]}])  # fmt: skip
    out = tmp_path / "view"
    view = procs("view", "--viewer", "second", "--wall", "front", "--out", str(out), "--frames", "10",
                 "--resolution", f"{SIZE[0]}x{SIZE[1]}", "--msaa", "0", "--config", str(path), "--wait", "60")  # fmt: skip
    master = procs("master", "--config", str(path), "--frames", "1100")
    assert view.wait(scaled(120)) == 0, view.text + "\n--- master:\n" + master.text
    assert "10 frames drawn" in view.text
    assert master.p.poll() is None and not any("joined" in line for line in master.lines)  # no wall joined
    rows = jsonl(out / "view.jsonl")
    assert len(rows) == 10 and all(r["viewer"] == "second" and r["head_valid"] for r in rows)
    numbers = [r["frame"] for r in rows]
    assert numbers == sorted(set(numbers))
    # the second viewer's eyes, from its pose here: midpoint at head_to_eyes in the turned frame
    config = load_config(path)
    c, s = math.cos(math.radians(YAW)), math.sin(math.radians(YAW))
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    centre = np.array(SECOND) + rot @ np.array(config.viewers[0].head_to_eyes)
    half = rot @ np.array([config.viewers[0].eye_separation / 2, 0.0, 0.0])
    for r in rows:
        np.testing.assert_allclose(r["eye_left"], centre - half, atol=1e-9)
        np.testing.assert_allclose(r["eye_right"], centre + half, atol=1e-9)
    # the same frame in this process: the master's state from the same samples
    from cave.frame.compose import FrameComposer
    from tools.view import viewer_frame

    composer = FrameComposer(config)
    composer.update(TrackerSample(0.0, "head", HEAD, (0.0, 0.0, 0.0, 1.0)))
    composer.update(TrackerSample(0.0, "viewer2", SECOND, yaw_quat(YAW)))
    composer.update(TrackerSample(0.0, "wand", (0.3, 1.0, 0.2), (0.0, 0.0, 0.0, 1.0)))
    frame = composer.compose(numbers[-1])
    second = render_front(ctx, config, viewer_frame(frame, "second"))
    main = render_front(ctx, config, viewer_frame(frame, "main"))
    for eye in ("left", "right"):
        png = out / "frames" / "front" / f"frame{numbers[-1]:06d}_{eye}.png"
        got = np.asarray(Image.open(png).convert("RGB")).astype(int)
        assert got.shape == (SIZE[1], SIZE[0], 3)
        assert np.abs(got - second[eye].astype(int)).max() <= 2, eye  # the second viewer's view
        differs = np.abs(got - main[eye].astype(int)).max(axis=2) > 16
        assert differs.mean() > 0.01, eye  # not the main viewer's
    assert (out / "preview" / f"frame{numbers[-1]:06d}.png").is_file()
    assert len(list((out / "frames" / "front").glob("frame*_left.png"))) == 10


def test_view_refuses_a_viewer_the_config_does_not_list(tmp_path):
    from tests.integration.helpers import cave

    path = cluster_config(tmp_path)
    p = cave("view", "--viewer", "nobody", "--out", str(tmp_path / "o"), "--config", str(path))
    assert p.returncode == 2 and "--viewer 'nobody': no such viewer" in p.stderr
    assert json.dumps("nobody") not in p.stdout


def test_view_window_shows_a_fixed_audience_view_on_a_desktop(procs, tmp_path, ctx, display):
    """``--window`` under Xvfb: the last picture shown is the fixed audience head's left eye."""
    import os
    import subprocess
    import sys

    from tests.integration.helpers import ROOT

    log = still_log(tmp_path / "two.jsonl", seconds=20.0)
    audience = {"name": "audience", "position": [0.2, 1.7, 1.3], "rotate_deg": [-5.0, 10.0, 0.0]}
    path = cluster_config(tmp_path, tracking={"log": str(log)}, viewers=[audience])
    shot = tmp_path / "shot.png"
    env = dict(os.environ, DISPLAY=display, PYTHONUNBUFFERED="1")
    view = subprocess.Popen([sys.executable, "-m", "tools.cli", "view", "--viewer", "audience", "--wall", "front",
                             "--window", "--size", f"{SIZE[0]}x{SIZE[1]}", "--resolution", f"{SIZE[0]}x{SIZE[1]}",
                             "--msaa", "0", "--frames", "5", "--screenshot", str(shot), "--config", str(path),
                             "--wait", "60"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip
    master = procs("master", "--config", str(path), "--frames", "1100")
    try:
        out, _ = view.communicate(timeout=scaled(120))
    finally:
        if view.poll() is None:
            view.kill()
            view.communicate()
    assert view.returncode == 0, out + "\n--- master:\n" + master.text
    assert "5 frames drawn" in out
    from cave.frame.compose import FrameComposer
    from tools.view import viewer_frame

    config = load_config(path)
    composer = FrameComposer(config)
    composer.update(TrackerSample(0.0, "head", HEAD, (0.0, 0.0, 0.0, 1.0)))
    frame = viewer_frame(composer.compose(0), "audience")
    expected = render_front(ctx, config, frame)["left"].astype(int)
    got = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert got.shape == expected.shape and np.abs(got - expected).max() <= 2
    main = render_front(ctx, config, viewer_frame(composer.compose(0), "main"))["left"].astype(int)
    assert (np.abs(got - main).max(axis=2) > 16).mean() > 0.01


def test_view_under_curve_watches_with_the_monitor_key_and_cannot_speak_for_a_wall(procs, tmp_path):
    """cave keys writes a monitor pair; the master lets cave view subscribe with it and the wall's
    barrier is untouched."""
    from cluster.curve import MONITOR, monitor_key_path, wall_public_keys

    keys = tmp_path / "keys"
    assert cave("keys", str(keys)).returncode == 0
    assert (keys / "monitor.key").is_file() and (keys / "monitor.key_secret").is_file()
    security = {"curve": True, "master_key": str(keys / "master"), "wall_keys": str(keys / "walls")}
    import yaml

    walls = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())["walls"]
    path = cluster_config(tmp_path, cluster={"security": security}, walls=[w for w in walls if w["name"] == "front"])
    config = load_config(path)
    assert monitor_key_path(config.cluster) == keys / "monitor.key"
    assert MONITOR in wall_public_keys(config.cluster, ["front"]).values()
    out = tmp_path / "view"
    wall = procs("wall", "front", "--config", str(path), "--renderer", "null", "--exit-on-bye")
    view = procs("view", "--viewer", "main", "--wall", "front", "--out", str(out), "--frames", "5",
                 "--resolution", "64x48", "--msaa", "0", "--config", str(path), "--wait", "60")  # fmt: skip
    master = procs("master", "--config", str(path), "--frames", "400", "--wait-walls", f"{scaled(20):.1f}")
    assert view.wait(scaled(120)) == 0, view.text + "\n--- master:\n" + master.text
    assert "5 frames drawn" in view.text and "subscribing with wall" not in view.text
    assert master.wait(scaled(60)) == 0, master.text
    assert wall.wait(scaled(30)) == 0
    assert len(list((out / "frames" / "front").glob("frame*_left.png"))) == 5


def test_the_monitor_key_cannot_speak_for_a_wall(tmp_path):
    from types import SimpleNamespace

    from cluster.curve import MONITOR
    from master.conductor import Conductor

    link = SimpleNamespace(curve=True, wall_keys={"K-monitor": MONITOR, "K-front": "front"})
    conductor = Conductor(link, None, lambda: 0.0)  # type: ignore[arg-type]  # only the speaker check: no sockets
    assert conductor.speaker_ok("front", "K-front")
    assert not conductor.speaker_ok("front", "K-monitor") and conductor.impostors == 1
