"""The example applications, unchanged, in ``cave run`` from a log, on the cluster (separate
``cave master`` and ``cave wall`` processes) and in ``cave sim``: the flythrough example flies
through its first gates from a recorded joystick, and every wall gets the gate messages in the
same frame.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.geometry.samples import TrackerSample
from cave.wire.protocol import FRAME
from cave.wire.session import read_session
from cave.wire.tracklog import TrackLogWriter
from tests.integration.helpers import ROOT, Proc, cave, free_port
from tests.timing import scaled

EXAMPLE = ROOT / "examples" / "flythrough.yaml"


def fly_log(path: Path, seconds: float = 3.5, rate: float = 60.0) -> Path:
    """A head at gate height and a wand pointing ahead (-z) with the joystick pushed forward."""
    with TrackLogWriter(path) as w:
        for k in range(int(seconds * rate)):
            t = k / rate
            w.write(TrackerSample(t, "head", (0.0, 1.45, 0.0), (0.0, 0.0, 0.0, 1.0)))
            w.write(TrackerSample(t, "wand", (0.1, 1.2, -0.2), (0.0, 0.0, 0.0, 1.0), 0, (0.0, 1.0)))
    return path


def states(session: Path) -> list[tuple[int, dict, list]]:
    _, records, problems = read_session(session)
    assert problems.total == 0
    out = []
    for r in records:
        m = r.message
        if m.kind == FRAME and not r.incoming and m.body.app:
            out.append((m.frame, m.body.app_data["state"], m.body.app_data["events"]))
    return out


def check_flight(session: Path) -> None:
    got = states(session)
    assert got and all(s["gates"] == 12 for _, s, _ in got)
    passed = got[-1][1]["passed"]
    assert passed[:2] == [0, 1], passed  # flying straight ahead at 2 m/s passes the first two gates
    sent = [(f, e["data"]["gate"]) for f, _, events in got for e in events if e["kind"] == "message"]
    assert [g for _, g in sent] == passed
    firsts = {g: next(f for f, s, _ in got if g in s["passed"]) for g in passed}
    assert all(firsts[g] == f for f, g in sent)  # the message rides in the frame whose state first has the gate


def test_flythrough_in_cave_run_from_a_log(tmp_path):
    log = fly_log(tmp_path / "fly.jsonl")
    session = tmp_path / "session.jsonl"
    # 150 frames (2.5 s flying at 2 m/s: gates 0 and 1 at 2 m and 4.5 m), not 200: each frame
    # draws 12 emphasised gates per eye on all three GL walls
    r = cave("run", "--config", str(EXAMPLE), "--log", str(log), "--frames", "150", "--every", "100",
             "--resolution", "160x128", "--out", str(tmp_path / "out"), "--record-session", str(session),
             timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr
    check_flight(session)
    for wall in ("left", "front", "right"):
        assert (tmp_path / "out" / "frames" / wall / "frame000100_left.png").is_file()


def test_flythrough_on_the_cluster(tmp_path):
    data = yaml.safe_load(EXAMPLE.read_text())
    data["cluster"]["master"] = f"tcp://127.0.0.1:{free_port()}"
    data["cluster"]["ready"] = f"tcp://127.0.0.1:{free_port()}"
    data["app"]["name"] = str(ROOT / "examples" / "flythrough.py") + ":Flythrough"
    data["tracking"]["log"] = str(fly_log(tmp_path / "fly.jsonl"))
    config = tmp_path / "walls.yaml"
    config.write_text(yaml.safe_dump(data))
    session = tmp_path / "session.jsonl"
    walls = [Proc("wall", "front", "--config", str(config), "--headless", "--out", str(tmp_path / "front"),
                  "--every", "50", "--resolution", "160x128", "--exit-on-bye")]  # fmt: skip
    walls += [Proc("wall", n, "--config", str(config), "--renderer", "null", "--exit-on-bye") for n in ("left", "right")]
    master = Proc("master", "--config", str(config), "--frames", "200", "--wait-walls", f"{scaled(60):.1f}",
                  "--record-session", str(session))  # fmt: skip
    try:
        assert master.wait(scaled(120)) == 0, master.text
        for w in walls:
            assert w.wait(scaled(60)) == 0, w.text
    finally:
        for p in (master, *walls):
            p.kill()
    check_flight(session)
    assert "failed" not in walls[0].text  # no application callback raised on the GL wall
    images = sorted((tmp_path / "front").rglob("frame*_left.png"))
    assert images
    from PIL import Image

    assert len(np.unique(np.asarray(Image.open(images[0])).reshape(-1, 3), axis=0)) > 20


@pytest.mark.gl
def test_flythrough_in_cave_sim(display, tmp_path):
    shot = tmp_path / "sim.png"
    env = dict(os.environ, DISPLAY=display)
    r = subprocess.run([sys.executable, "-m", "tools.cli", "sim", "--config", str(EXAMPLE), "--frames", "30",
                        "--wall-resolution", "160x128", "--screenshot", str(shot)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=scaled(180))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "application Flythrough" in r.stderr and "failed" not in r.stderr
    from PIL import Image

    image = np.asarray(Image.open(shot))
    bar = image[14:24, image.shape[1] // 3 + 30 : 2 * image.shape[1] // 3 - 30]  # the front wall's HUD bar
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20 and (bar > 20).any()


COW = ROOT.parent / "shared" / "data" / "cow.obj"


@pytest.mark.gl
def test_cow_menu_steps_the_darkening_on_the_walls(ctx, tmp_path):
    """Wand button 1 presses step the level on the master; the wall darkens and lights the next box."""
    if not COW.is_file():
        pytest.skip(f"the test cow {COW} is not here")
    from dataclasses import replace

    from cave.config import load_config
    from cave.frame.compose import FrameComposer
    from cave.wire.protocol import Message, decode, encode
    from master.app_host import MasterAppHost
    from wall_node.app_host import WallAppHost
    from wall_node.compute import WallComputer, load_scene
    from wall_node.gl import GLRenderer

    text = (ROOT / "examples" / "cow_menu.yaml").read_text().replace("mesh: cow.obj", f"mesh: {COW}")
    (tmp_path / "cow_menu.yaml").write_text(text)
    (tmp_path / "cow_menu.py").write_text((ROOT / "examples" / "cow_menu.py").read_text())
    config = load_config(tmp_path / "cow_menu.yaml")
    front = replace(config.wall("front"), resolution=(320, 256))
    config = replace(config, walls=(front,), render=replace(config.render, msaa=0))
    from cave.app import load_application

    composer = FrameComposer(config)
    master = MasterAppHost(config, load_application(config.app.name, config.app.options), composer)
    items = load_scene(config)
    host = WallAppHost(config, "front")
    r = GLRenderer(config, front, items, ctx=ctx)
    r.attach_app(host)
    computer = WallComputer(config, front, items)
    master.start()
    head = TrackerSample(0.0, "head", (0.0, 1.3, 0.4), (0.0, 0.0, 0.0, 1.0))
    images, levels = [], []
    for n, buttons in enumerate([0, 2, 0, 2, 0]):  # press button 1 twice
        for s in (replace(head, t=n * 0.1), TrackerSample(n * 0.1, "wand", (0.3, 1.0, 0.0), (0, 0, 0, 1), buttons)):
            composer.update(s)
            master.sample(s)
        master.update(n, composer.latest)
        frame = composer.compose(n)
        frame = decode(encode(Message(replace(frame, app=master.payload(n, frame.sample_time)), frame=n))).body
        host.receive(n, frame)
        r.render(computer.compute(n, frame))
        images.append(r.image("left"))
        levels.append(host.context.state["level"])
    r.close()
    assert levels == [0, 1, 1, 2, 2]
    assert [i.darkening for i in items] == [0.1] * 3  # level 2 of [auto, 0.0, 0.1, ...]
    lit = [tuple(img[30, 16 + k * 34 + 14]) for img in (images[0], images[1], images[3]) for k in (0, 1, 2)]
    amber = (lit[0], lit[4], lit[8])  # box 0 lit at level 0, box 1 at level 1, box 2 at level 2
    assert all(c[0] > 200 and c[2] < 120 for c in amber), lit
    scene = slice(60, 256)  # below the menu: the cows; level 1 (no darkening) differs from auto
    assert not np.array_equal(images[0][scene], images[1][scene])


def test_the_tutorial_app_runs_from_the_command_line(tmp_path):
    """docs/app-tutorial.md's WandBall, named with --app: the ball follows the tip while button 1 is held."""
    log = tmp_path / "hold.jsonl"
    with TrackLogWriter(log) as w:
        for k in range(120):
            t = k / 60.0
            w.write(TrackerSample(t, "head", (0.0, 1.6, 0.3), (0.0, 0.0, 0.0, 1.0)))
            held = 2 if 20 <= k < 60 else 0
            colour = 4 if 80 <= k < 85 else 0
            w.write(TrackerSample(t, "wand", (0.2 + 0.002 * min(k, 59), 1.1, -0.3), (0.0, 0.0, 0.0, 1.0), held | colour))
    session = tmp_path / "s.jsonl"
    r = cave("run", "--app", "examples/wand_ball.py:WandBall", "--log", str(log), "--frames", "110", "--every", "200",
             "--resolution", "160x128", "--out", str(tmp_path / "out"), "--record-session", str(session), timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr
    got = states(session)
    last = got[-1][1]
    from cave.config import load_config

    offset = load_config(ROOT / "config" / "walls.yaml").tracking.wand_to_tip
    # the update sees the newest sample of each frame: while button 1 is held the ball is where
    # the tip was in that frame's newest sample, and after the release it stays where it was last
    # moved. How many samples a frame holds depends on the machine's load, so which held sample
    # was a frame's newest is judged from the frames themselves, not from the frame rate.
    xs = [s["ball"][0] for _, s, _ in got if s.get("ball") is not None]
    ks = [(x - 0.2 - offset[0]) / 0.002 for x in xs]
    moved = [k for k in ks if abs(k - round(k)) < 1e-3 and 20 <= round(k) <= 59]  # state: 6 decimals
    assert len(set(map(round, moved))) >= 2, xs  # it followed the tip through the hold
    assert last["ball"][0] == max(xs) and round(ks[-1]) in map(round, moved), (last["ball"], xs)
    assert round(ks[-1]) > 20  # moved with the tip, not left at the press
    assert last["ball"][1:] == pytest.approx([1.1 + offset[1], -0.3 + offset[2]], abs=1e-9)
    assert last["colour"] == 1  # one press of button 2
    assert sum(e["kind"] == "message" for _, _, events in got for e in events) == 1
