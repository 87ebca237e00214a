"""What a wall logs while it waits: the normal start-up wait is INFO, a master lost is WARNING;
and the wall's start line names what it really shows (size, stereo output, GL renderer)."""

from __future__ import annotations

import logging
from types import SimpleNamespace

from cave.config import default_config_path, load_config
from cave.wire.protocol import Message, Swap
from cluster.inbox import Received
from wall_node.node import WallNode
from wall_node.renderer import NullRenderer


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FakeInbox:
    def __init__(self) -> None:
        self.waiting: list[Message] = []
        self.bad = 0

    def drain(self, timeout: float = 0.0) -> list[Received]:
        out, self.waiting = [Received(m) for m in self.waiting], []
        return out

    def close(self) -> None:
        pass


class FakeLink:
    def __init__(self) -> None:
        self.inbox = FakeInbox()
        self.out = SimpleNamespace(send=lambda message: None, close=lambda: None)

    def close(self) -> None:
        pass


def _waits(caplog) -> list[int]:
    return [r.levelno for r in caplog.records if "waiting for the master" in r.getMessage()]


def test_the_start_up_wait_is_info_and_a_lost_master_a_warning(caplog):
    config = load_config(default_config_path())
    clock, link = Clock(), FakeLink()
    node = WallNode(config, "front", lambda: link, NullRenderer(), clock=clock, scene=[])
    caplog.set_level(logging.INFO, logger="cave.wall")
    clock.t += 1.5  # no master yet: the normal wait at start-up
    node.poll(0.0)
    assert _waits(caplog) == [logging.INFO]
    link.inbox.waiting.append(Message(Swap(), frame=1))  # the master is there
    node.poll(0.0)
    node.state = "running"  # as after a FRAME
    node.last_frame_at = clock.t
    clock.t += 1.5  # then it goes silent: that is worth a warning
    node.poll(0.0)
    assert _waits(caplog) == [logging.INFO, logging.WARNING]


def test_the_start_line_names_the_real_size_stereo_output_and_gl_renderer():
    from wall_node.local import describe_output

    config = load_config(default_config_path())
    wall = config.wall("front")
    target = SimpleNamespace(size=(480, 384))
    output = type("PngOutput", (), {})()
    renderer = SimpleNamespace(targets={"left": target, "right": target}, output=output,
                               ctx=SimpleNamespace(info={"GL_RENDERER": "llvmpipe (LLVM 15)"}))  # fmt: skip
    text = describe_output(renderer, wall)
    assert "480x384 per eye (left, right)" in text and f"stereo {wall.stereo}" in text
    assert "offscreen, PNG files" in text and "GL renderer llvmpipe (LLVM 15)" in text
    assert f"{wall.resolution[0]}x{wall.resolution[1]}" not in text  # not the configured size
    assert "null renderer" in describe_output(NullRenderer(), wall)
