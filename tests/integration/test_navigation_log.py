"""Navigation end to end from a tracking log: the wand flies forward with its joystick.

The log (written with :class:`cave.wire.tracklog.TrackLogWriter`) holds a still head and a wand
pointing at the front wall (-z) with the joystick pushed fully forward, sampled every 10 ms;
the wand's x position counts its samples (``x = STEP_X * k``), so every FRAME says which wand
sample was the newest when it was composed, and with it how far the world must have come:
``speed * 10 ms * k`` toward the user (+z), exactly (no sample interval exceeds ``MAX_DT``).

Two paths: the composer run over the log's samples, and the real ``cave master`` replaying the
log (no walls) with ``--record-session``, whose recorded FRAMEs are decoded and checked.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import load_config
from cave.frame.compose import FrameComposer
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import FRAME, Frame, Message, decode, encode
from cave.wire.session import read_session
from cave.wire.tracklog import TrackLogWriter, read_log
from tests.integration.helpers import ROOT, Proc
from tests.timing import scaled

SPEED = 1.5  # m/s
DT = 0.01  # s between wand samples
STEP_X = 1e-4  # m the wand moves sideways per sample: its sample count
SAMPLES = 200


def write_log(path: Path) -> Path:
    with TrackLogWriter(path) as w:
        for k in range(SAMPLES):
            t = 10.0 + k * DT
            w.write(TrackerSample(t, "wand", (STEP_X * k, 1.1, 0.2), (0.0, 0.0, 0.0, 1.0), 0, (0.0, 1.0)))
            w.write(TrackerSample(t, "head", (0.0, 1.65, 0.5), (0.0, 0.0, 0.0, 1.0)))
    return path


def write_config(tmp_path: Path, log: Path) -> Path:
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["tracking"].update(source="replay", log=str(log))
    data["cluster"].update(master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*")
    data["navigation"] = {"mode": "fly", "speed": SPEED, "dead_zone": 0.1}
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def check_frame(frame: Frame, world_models: list[np.ndarray]) -> int:
    """Check one decoded FRAME; returns the number of wand samples it had seen."""
    k = int(round(frame.wand_pos[0] / STEP_X))
    n = frame.navigation_matrix
    expected = np.eye(4)
    expected[2, 3] = SPEED * DT * k  # the world comes toward the user
    assert np.allclose(n, expected, atol=1e-9), (k, n)
    for state, world in zip(frame.objects, world_models, strict=True):
        assert np.allclose(state.matrix, n @ world, atol=1e-9)
    return k


def test_the_composer_flies_the_world_from_a_log(tmp_path):
    config = load_config(write_config(tmp_path, write_log(tmp_path / "fly.jsonl")))
    samples, problems = read_log(config.tracking.log)
    assert problems.total == 0 and len(samples) == 2 * SAMPLES
    fc = FrameComposer(config)
    world = [o.model.copy() for o in fc.scene.objects]
    seen = []
    for i, s in enumerate(samples):
        fc.update(s)
        if i % 7 == 6:  # a frame now and then, as the master would draw them
            body = decode(encode(Message(fc.compose(i), frame=i))).body
            assert isinstance(body, Frame)
            seen.append(check_frame(body, world))
    assert seen[-1] == SAMPLES - 1 and seen == sorted(seen)
    assert [o.model.tolist() for o in fc.scene.objects] == [w.tolist() for w in world]  # the world did not move


@pytest.mark.slow
def test_the_master_publishes_the_navigation_it_flew_from_a_log(tmp_path):
    config = write_config(tmp_path, write_log(tmp_path / "fly.jsonl"))
    session = tmp_path / "session.jsonl"
    m = Proc("master", "--config", str(config), "--frames", "90", "--record-session", str(session))
    assert m.wait(scaled(60)) == 0, m.text
    _, records, problems = read_session(session)
    assert problems.lines.total == 0
    frames = [r.message.body for r in records if r.message.kind == FRAME and not r.incoming]
    assert len(frames) == 90
    world = [o.model.copy() for o in FrameComposer(load_config(config)).scene.objects]  # as walls.yaml says
    seen = [check_frame(f, world) for f in frames if isinstance(f, Frame)]
    assert len(seen) == 90 and seen == sorted(seen) and seen[-1] > 50  # it flew, frame after frame
