"""The hardware swap lock (wall_node.gl.swapgroup): a fake GLX binding for the available path,
every fallback with its one log line, and the unavailable path on a real X server (Xvfb)."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import threading

import pytest

from tests.timing import scaled
from wall_node.gl import swapgroup
from wall_node.gl.swapgroup import EXTENSION, SwapLockError, join

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class FakeGLX:
    """Records every call with the thread it came from; answers as configured."""

    def __init__(self, extensions=f"GLX_ARB_create_context {EXTENSION} GLX_EXT_swap_control", limits=(4, 2),
                 join_ok=True, bind_ok=True, counter: int | None = 41):  # fmt: skip
        self.ext, self.limits, self.join_ok, self.bind_ok, self.counter = extensions, limits, join_ok, bind_ok, counter
        self.calls: list[tuple[str, tuple, int]] = []

    def _note(self, name, *args):
        self.calls.append((name, args, threading.get_ident()))

    def extensions(self):
        self._note("extensions")
        return self.ext

    def max_swap_groups(self):
        self._note("max_swap_groups")
        return self.limits

    def join_swap_group(self, group):
        self._note("join", group)
        return self.join_ok

    def bind_swap_barrier(self, group, barrier):
        self._note("bind", group, barrier)
        return self.bind_ok

    def frame_count(self):
        self._note("frame_count")
        return self.counter

    def names(self):
        return [c[0] for c in self.calls if c[0] in ("join", "bind")]


def on_thread(fn):
    """Run ``fn`` on a new thread (the 'swapping thread'); returns (its result, its ident)."""
    box: dict = {}

    def run():
        box["ident"] = threading.get_ident()
        box["result"] = fn()

    t = threading.Thread(target=run)
    t.start()
    t.join(30)
    assert not t.is_alive()
    return box["result"], box["ident"]


def test_join_then_bind_once_each_on_the_swapping_thread(caplog):
    glx = FakeGLX()
    caplog.set_level(logging.INFO, "cave.wall")
    lock, swapper = on_thread(lambda: join(glx, "front", 1, 1))
    assert swapper != threading.get_ident()
    assert lock.hardware and lock.state == "hardware"
    assert glx.names() == ["join", "bind"]  # once each, in that order
    assert [c for c in glx.calls if c[0] == "join"][0][1] == (1,)
    assert [c for c in glx.calls if c[0] == "bind"][0][1] == (1, 1)
    assert {c[2] for c in glx.calls} == {swapper}  # every GLX call on the swapping thread
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "hardware swap lock active" in lines[0] and "group 1, barrier 1" in lines[0]
    assert "frame counter 41" in lines[0]


def test_the_frame_counter_gives_the_parity_and_only_on_the_swapping_thread():
    glx = FakeGLX(counter=41)
    lock, _ = on_thread(lambda: join(glx, "front", 1, 0))
    with pytest.raises(SwapLockError, match="thread"):
        lock.parity(1)  # this test's thread is not the one that joined
    lock.thread = threading.get_ident()  # hand the lock to this thread, as if it were the swapper
    assert lock.parity(1) == 0  # (41 + 1) % 2, whatever the master's parity
    glx.counter = 42
    assert lock.parity(0) == 1
    assert lock.stats() == {"swap_lock": "hardware", "frame_counter": 42}


def test_without_a_frame_counter_the_masters_parity_is_kept():
    lock, _ = on_thread(lambda: join(FakeGLX(counter=None), "front", 1, 1))
    lock.thread = threading.get_ident()
    assert lock.hardware and lock.parity(0) == 0 and lock.parity(1) == 1
    assert lock.stats() == {"swap_lock": "hardware", "frame_counter": None}
    assert "no frame counter" in lock.describe()


@pytest.mark.parametrize(
    "glx,group,barrier,calls,words",
    [
        (FakeGLX(extensions="GLX_ARB_create_context"), 1, 1, [], ["does not offer", EXTENSION]),
        (FakeGLX(), 0, 0, [], ["swap_group is 0", "set cluster.swap_group"]),
        (FakeGLX(extensions=""), 0, 0, [], ["swap_group is 0"]),
        (FakeGLX(), 0, 2, [], ["swap_barrier 2 needs", "swap_group"]),
        (FakeGLX(limits=(1, 1)), 2, 1, [], ["exceed", "groups 1..1"]),
        (FakeGLX(limits=None), 1, 1, [], ["glXQueryMaxSwapGroupsNV refused"]),
        (FakeGLX(join_ok=False), 1, 1, ["join"], ["glXJoinSwapGroupNV refused group 1"]),
        (FakeGLX(bind_ok=False), 1, 1, ["join", "bind", "join"], ["glXBindSwapBarrierNV refused", "left the group"]),
        (None, 1, 1, [], ["no GLX here"]),
    ],
)
def test_every_fallback_is_the_software_barrier_said_once(caplog, glx, group, barrier, calls, words):
    caplog.set_level(logging.INFO, "cave.wall")
    lock = join(glx, "front", group, barrier)
    assert not lock.hardware and lock.stats() == {"swap_lock": "software", "frame_counter": None}
    assert lock.parity(1) == 1  # the master's parity
    if glx is not None:
        assert glx.names() == calls
        if calls[-1:] == ["join"] and len(calls) == 3:
            assert glx.calls[-1][1] == (0,)  # left the group after the barrier was refused
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "\n" not in lines[0] and "software swap lock" in lines[0]
    for w in words:
        assert w in lines[0]


def test_an_offscreen_output_swaps_nothing_and_logs_nothing(caplog):
    caplog.set_level(logging.INFO, "cave.wall")
    lock = swapgroup.attach(object(), "front", 1, 1)
    assert not lock.hardware and "offscreen" in lock.reason and not caplog.records


def test_the_renderer_joins_on_its_own_thread_and_takes_the_hardware_parity(ctx, monkeypatch):
    """GLRenderer made on a 'swapping thread' with a window-like output: the lock joins there, and a
    frame-sequential wall shows the eye of the hardware counter's parity, not the FRAME's."""
    from cave.geometry.meshes import sphere
    from tests.integration import glscene as gs
    from wall_node.gl import GLRenderer, OffscreenOutput

    glx = FakeGLX(counter=10)  # next swap: frame 11, odd: the right eye
    monkeypatch.setattr(swapgroup, "CtypesGLX", lambda: glx)

    class WindowLike(OffscreenOutput):
        def __init__(self, size):
            super().__init__(size)
            self.glfw = type("G", (), {"make_context_current": staticmethod(lambda w: None)})()
            self.window = object()
            self.seen: list[tuple[str, ...]] = []

        def eyes_shown(self, eyes, parity):
            picked = (("left", "right")[parity],)
            self.seen.append(picked)
            return picked

    from dataclasses import replace

    cfg = gs.config(stereo="frame_sequential")
    cfg = replace(cfg, cluster=replace(cfg.cluster, swap_group=1, swap_barrier=1))
    items = gs.items_for(cfg, [sphere(2)])
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3),
                                                  [gs.translate(0, 1.3, -0.7, 0.3)], parity=0))  # fmt: skip
    output = WindowLike((32, 24))

    def swapper():
        r = GLRenderer(cfg, cfg.wall("front"), items, output=output)  # its own EGL context, on this thread
        r.render(wf)  # FRAME parity 0, hardware parity 1
        glx.counter = 11
        r.render(wf)
        r.close()
        r.ctx.release()
        return r.swap_lock.state

    state, ident = on_thread(swapper)
    assert glx.names() == ["join", "bind", "join"]  # joined, bound, and left the group at close
    assert {c[2] for c in glx.calls} == {ident}
    assert output.seen == [("right",), ("left",)]
    assert state == "software"  # after leaving


@pytest.mark.gl
def test_on_a_display_without_the_extension_the_wall_says_so_and_runs_on_the_software_barrier(display):
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tests", "integration", "swapgroup_checks.py"), "window",
                        "1", "1"], capture_output=True, text=True, timeout=scaled(120), env=dict(os.environ, DISPLAY=display))  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["stats"] == {"swap_lock": "software", "frame_counter": None}
    assert len(out["lines"]) == 1 and EXTENSION in out["lines"][0] and "software" in out["lines"][0]
    assert out["shown"] == ["left", "right", "left", "right"]  # the FRAME's parity drives the eyes
