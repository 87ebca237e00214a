"""The desktop simulator's input model (tracking.simulator.SimulatorInput), driven without a window."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cave.config import Viewer, load_config
from cave.geometry.poses import eye_positions, gaze_direction, quat_to_matrix
from tests.conftest import ROOT
from tests.timing import scaled
from tracking.simulator import (
    CONTROL,
    EYE_HEIGHT,
    HELP,
    MAX_DT,
    PITCH_LIMIT,
    SHIFT,
    WAND_START,
    SimulatorError,
    SimulatorInput,
    wall_outlines,
)


def sim(**kw) -> SimulatorInput:
    s = SimulatorInput(**kw)
    s.advance(0.0)  # the clock starts
    return s


def hold(s: SimulatorInput, key: str, seconds: float, t0: float = 0.0, step: float = 0.01) -> float:
    """Hold ``key`` for ``seconds`` of sample time in steps; returns the end time."""
    s.key(key, "press")
    n = round(seconds / step)
    for k in range(1, n + 1):
        s.advance(t0 + k * step)
    s.key(key, "release")
    return t0 + n * step


def drag(s: SimulatorInput, button: str, dx: float, dy: float, mods: int = 0) -> None:
    s.cursor(100.0, 100.0)
    s.mouse_button(button, "press", mods)
    s.cursor(100.0 + dx, 100.0 + dy)
    s.mouse_button(button, "release", mods)


def head(s: SimulatorInput, t: float):
    return s.samples(t)[0]


def wand(s: SimulatorInput, t: float):
    return s.samples(t)[1]


# ---------------------------------------------------------------------------------- start pose
def test_the_start_pose_puts_the_eyes_at_standing_height_looking_at_the_front_wall():
    s = sim()
    h, w = s.samples(0.0)
    assert (h.sensor, w.sensor) == ("head", "wand")
    eyes = eye_positions(h.pos, h.quat, 0.064, Viewer().head_to_eyes)
    np.testing.assert_allclose(eyes["centre"], [0.0, EYE_HEIGHT, 0.0], atol=1e-12)
    np.testing.assert_allclose(gaze_direction(h.quat), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(w.pos, np.add(h.pos, WAND_START), atol=1e-12)
    assert w.pos[2] < h.pos[2]  # in front of the head
    assert (w.buttons, w.axes, h.axes) == (0, (0.0, 0.0), ())


def test_the_start_pose_follows_the_configs_head_to_eyes(default_config_path):
    config = load_config(default_config_path)
    s = SimulatorInput.from_config(config)
    h = s.samples(0.0)[0]
    eyes = eye_positions(h.pos, h.quat, config.viewer.eye_separation, config.viewer.head_to_eyes)
    np.testing.assert_allclose(eyes["centre"], [0.0, EYE_HEIGHT, 0.0], atol=1e-12)
    s2 = SimulatorInput(head_to_eyes=(0.0, -0.2, 0.0))
    assert s2.samples(0.0)[0].pos == pytest.approx((0.0, EYE_HEIGHT + 0.2, 0.0))


# ---------------------------------------------------------------------------------- walking
@pytest.mark.parametrize("key,direction", [("w", (0, 0, -1)), ("s", (0, 0, 1)), ("a", (-1, 0, 0)),
                                           ("d", (1, 0, 0)), ("e", (0, 1, 0)), ("page_up", (0, 1, 0)),
                                           ("q", (0, -1, 0)), ("page_down", (0, -1, 0))])  # fmt: skip
def test_a_held_key_moves_the_head_at_its_speed_the_right_way(key, direction):
    s = sim(speed=1.5, vertical_speed=0.5)
    start = np.array(head(s, 0.0).pos)
    end_t = hold(s, key, 0.4)
    moved = np.array(head(s, end_t).pos) - start
    speed = 0.5 if direction[1] else 1.5
    np.testing.assert_allclose(moved, np.multiply(direction, speed * 0.4), atol=1e-9)


def test_walking_is_relative_to_the_heading_and_stays_on_the_floor_plane():
    s = sim(turn_deg_per_px=0.5)
    drag(s, "right", -180.0, -40.0)  # 90 degrees to the left, and 20 degrees up
    h0 = head(s, 0.0)
    np.testing.assert_allclose(gaze_direction(h0.quat)[[0, 2]] / np.cos(np.radians(20)), [-1, 0], atol=1e-9)
    t = hold(s, "w", 0.5)
    moved = np.array(head(s, t).pos) - np.array(h0.pos)
    np.testing.assert_allclose(moved, [-0.5, 0.0, 0.0], atol=1e-9)  # toward -x, height unchanged
    t = hold(s, "d", 0.5, t)  # right of that heading: -z
    moved = np.array(head(s, t).pos) - np.array(h0.pos)
    np.testing.assert_allclose(moved, [-0.5, 0.0, -0.5], atol=1e-9)


def test_diagonal_walking_is_not_faster_and_opposite_keys_cancel():
    s = sim()
    s.key("w", "press")
    s.key("d", "press")
    p0 = np.array(head(s, 0.0).pos)
    p1 = np.array(head(s, 0.1).pos)
    assert np.linalg.norm(p1 - p0) == pytest.approx(0.1)
    s.key("s", "press")  # w and s cancel: only d is left
    p2 = np.array(head(s, 0.2).pos)
    np.testing.assert_allclose(p2 - p1, [0.1, 0, 0], atol=1e-12)


def test_the_wand_walks_with_the_head():
    s = sim()
    w0 = np.array(wand(s, 0.0).pos)
    t = hold(s, "w", 0.3)
    np.testing.assert_allclose(np.array(wand(s, t).pos) - w0, [0, 0, -0.3], atol=1e-9)


def test_a_key_tapped_between_two_samples_still_moves_the_head_once():
    s = sim()
    s.samples(0.0)
    s.key("w", "press")
    s.key("w", "release")
    p = s.samples(0.05)[0].pos
    assert p[2] == pytest.approx(0.05 * -1.0 + SimulatorInput().start_head[2])
    q = s.samples(0.1)[0].pos
    assert q == p  # released: no more motion


def test_repeat_events_and_unknown_keys_and_actions_change_nothing():
    s = sim()
    before = s.samples(0.0)
    s.key("w", "repeat")  # a repeat without a press is not a press
    s.key("f13", "press")
    s.key("w", "bogus")
    s.key("w", "release")  # never pressed
    s.mouse_button("extra", "press")
    after = s.samples(1.0)
    assert [(x.pos, x.quat, x.buttons, x.axes) for x in after] == [(x.pos, x.quat, x.buttons, x.axes) for x in before]


# ---------------------------------------------------------------------------------- time
def test_time_steps_that_are_zero_negative_or_not_finite_do_nothing():
    s = sim()
    s.key("w", "press")
    p0 = head(s, 1.0).pos  # dt clamped to MAX_DT
    for t in (1.0, 0.5, -3.0, math.nan, math.inf):
        s.advance(t)
    assert head(s, 1.0).pos == p0
    assert head(s, 1.01).pos[2] == pytest.approx(p0[2] - 0.01)  # and time resumes from 1.0


def test_a_huge_time_step_is_clamped():
    s = sim()
    s.key("w", "press")
    z0 = head(s, 0.0).pos[2]
    assert head(s, 3600.0).pos[2] == pytest.approx(z0 - MAX_DT)


def test_the_first_advance_only_starts_the_clock():
    s = SimulatorInput()
    s.key("w", "press")
    z0 = s.start_head[2]
    assert s.samples(100.0)[0].pos[2] == z0
    assert s.samples(100.05)[0].pos[2] == pytest.approx(z0 - 0.05)


def test_the_head_stays_within_bounds_however_long_a_key_is_held():
    s = sim(speed=100.0, vertical_speed=100.0)
    s.key("w", "press")
    s.key("e", "press")
    for k in range(1, 3000):
        s.advance(k * MAX_DT)
    p = head(s, 3000 * MAX_DT).pos
    assert p[1] == 5.0 and abs(p[2]) == 100.0


# ---------------------------------------------------------------------------------- turning
def test_a_right_drag_turns_the_head_and_pitch_stops_at_89_degrees():
    s = sim(turn_deg_per_px=1.0)
    drag(s, "right", 30.0, 0.0)  # mouse right: turn right (yaw negative)
    assert s.yaw == pytest.approx(math.radians(-30.0))
    g = gaze_direction(head(s, 0.0).quat)
    np.testing.assert_allclose(g, [math.sin(math.radians(30)), 0, -math.cos(math.radians(30))], atol=1e-12)
    drag(s, "right", 0.0, -1000.0)  # mouse up: look up, clamped
    assert s.pitch == pytest.approx(PITCH_LIMIT)
    assert gaze_direction(head(s, 0.0).quat)[1] == pytest.approx(math.sin(PITCH_LIMIT))
    drag(s, "right", 0.0, 5000.0)
    assert s.pitch == pytest.approx(-PITCH_LIMIT)


def test_the_head_quaternion_is_yaw_after_pitch():
    s = sim(turn_deg_per_px=1.0)
    drag(s, "right", -40.0, -25.0)
    r = quat_to_matrix(head(s, 0.0).quat)
    y, p = math.radians(40.0), math.radians(25.0)
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rx = np.array([[1, 0, 0], [0, math.cos(p), -math.sin(p)], [0, math.sin(p), math.cos(p)]])
    np.testing.assert_allclose(r, ry @ rx, atol=1e-12)


def test_a_drag_without_a_button_or_before_the_first_cursor_does_nothing():
    s = sim()
    q0 = head(s, 0.0).quat
    s.cursor(10.0, 10.0)
    s.cursor(500.0, 300.0)  # no button held
    s.mouse_button("right", "press")
    s.mouse_button("right", "release")
    s.cursor(math.nan, 3.0)
    assert head(s, 0.0).quat == q0


def test_ctrl_drag_turns_the_wand_not_the_head_and_the_wand_turns_with_the_head():
    s = sim(turn_deg_per_px=1.0)
    hq = head(s, 0.0).quat
    drag(s, "left", -90.0, 0.0, CONTROL)  # wand yaw +90: points toward -x
    h, w = s.samples(0.0)
    assert h.quat == hq and w.buttons == 0  # a Ctrl press is no button press
    np.testing.assert_allclose(gaze_direction(w.quat), [-1, 0, 0], atol=1e-12)
    drag(s, "right", -90.0, 0.0)  # the head turns left 90 degrees; the wand comes along
    h, w = s.samples(0.0)
    np.testing.assert_allclose(gaze_direction(w.quat), [0, 0, 1], atol=1e-12)
    # and its position turned about the head: the right-hand offset now lies toward -z
    np.testing.assert_allclose(np.subtract(w.pos, h.pos), [WAND_START[2], WAND_START[1], -WAND_START[0]],
                               atol=1e-12)  # fmt: skip


def test_tab_switches_the_right_drag_between_head_and_wand():
    s = sim(turn_deg_per_px=1.0)
    s.key("tab", "press")
    s.key("tab", "release")
    assert s.mode == "wand"
    drag(s, "right", 0.0, -30.0)
    assert (s.pitch, s.wand_pitch) == (0.0, pytest.approx(math.radians(30)))
    s.key("tab", "press")
    assert s.mode == "head"


def test_shift_drag_moves_the_wand_in_the_view_plane_and_the_wheel_moves_it_nearer_or_farther():
    s = sim(wand_m_per_px=0.01, wheel_m=0.05)
    w0 = np.array(wand(s, 0.0).pos)
    drag(s, "left", 10.0, -20.0, SHIFT)  # right 0.1 m, up 0.2 m
    w1 = np.array(wand(s, 0.0).pos)
    np.testing.assert_allclose(w1 - w0, [0.1, 0.2, 0.0], atol=1e-12)
    assert wand(s, 0.0).buttons == 0  # a Shift press is no button press
    s.scroll(0.0, 2.0)  # wheel up: farther (toward -z)
    np.testing.assert_allclose(np.array(wand(s, 0.0).pos) - w1, [0, 0, -0.1], atol=1e-12)
    s.scroll(0.0, -1e9)  # clamped reach
    assert wand(s, 0.0).pos[2] - head(s, 0.0).pos[2] == pytest.approx(2.0)


# ---------------------------------------------------------------------------------- buttons, axes
@pytest.mark.parametrize("source,bit", [("1", 0), ("2", 1), ("3", 2), ("4", 3), ("left", 0), ("middle", 1)])
def test_keys_and_mouse_buttons_press_wand_buttons_while_held(source, bit):
    s = sim()

    def press(action):
        if source.isdigit():
            s.key(source, action)
        else:
            s.mouse_button(source, action)

    press("press")
    assert wand(s, 0.1).buttons == 1 << bit
    assert wand(s, 0.2).buttons == 1 << bit  # still held
    press("release")
    assert wand(s, 0.3).buttons == 0


def test_a_click_between_two_samples_shows_in_the_next_sample_only():
    s = sim()
    s.samples(0.0)
    s.mouse_button("left", "press")
    s.mouse_button("left", "release")
    s.key("3", "press")
    s.key("3", "release")
    assert wand(s, 0.01).buttons == 0b101
    assert wand(s, 0.02).buttons == 0


def test_two_sources_of_one_button_keep_it_down_until_both_are_up():
    s = sim()
    s.mouse_button("left", "press")
    s.key("1", "press")
    s.mouse_button("left", "release")
    assert wand(s, 0.1).buttons == 1
    s.key("1", "release")
    assert wand(s, 0.2).buttons == 0


@pytest.mark.parametrize("keys,axes", [(("left",), (-1.0, 0.0)), (("right",), (1.0, 0.0)), (("up",), (0.0, 1.0)),
                                       (("down",), (0.0, -1.0)), (("j", "i"), (-1.0, 1.0)), (("l", "k"), (1.0, -1.0)),
                                       (("left", "right"), (0.0, 0.0)), (("left", "j"), (-1.0, 0.0))])  # fmt: skip
def test_arrow_keys_and_ijkl_give_the_joystick_axes_while_held(keys, axes):
    s = sim()
    for k in keys:
        s.key(k, "press")
    assert wand(s, 0.1).axes == axes
    for k in keys:
        s.key(k, "release")
    assert wand(s, 0.2).axes == (0.0, 0.0)


def test_losing_the_focus_releases_everything_held():
    s = sim()
    for k in ("w", "1", "left"):
        s.key(k, "press")
    s.mouse_button("middle", "press")
    s.samples(0.1)
    s.release_all()
    w0 = s.samples(0.2)
    w1 = s.samples(0.3)
    assert (w1[1].buttons, w1[1].axes) == (0, (0.0, 0.0))
    assert w1[0].pos == w0[0].pos


# ---------------------------------------------------------------------------------- reset, help
def test_r_resets_the_head_and_the_wand_to_the_start_pose():
    s = sim(turn_deg_per_px=1.0)
    start = [(x.pos, x.quat) for x in s.samples(0.0)]
    t = hold(s, "w", 0.5)
    t = hold(s, "e", 0.3, t)
    drag(s, "right", 45.0, 10.0)
    drag(s, "left", 20.0, 20.0, CONTROL)
    drag(s, "left", 20.0, 20.0, SHIFT)
    s.scroll(0.0, 3.0)
    assert [(x.pos, x.quat) for x in s.samples(t)] != start
    s.key("r", "press")
    s.key("r", "release")
    assert [(x.pos, x.quat) for x in s.samples(t + 0.1)] == start


def test_help_names_every_control():
    for word in ("W A S D", "Q E", "right drag", "Shift+left drag", "wheel", "Ctrl+drag", "1 2 3 4", "arrows",
                 "I J K L", "R reset", "Tab"):  # fmt: skip
        assert word in HELP, word


@pytest.mark.parametrize("kw", [{"speed": 0}, {"speed": -1.0}, {"speed": math.nan}, {"speed": True},
                                {"turn_deg_per_px": math.inf}, {"wheel_m": "1"}, {"head_to_eyes": (0, 0)},
                                {"head_to_eyes": (0, math.nan, 0)}])  # fmt: skip
def test_bad_settings_raise_one_clear_line(kw):
    with pytest.raises(SimulatorError) as e:
        SimulatorInput(**kw)
    assert "simulator" in str(e.value) and "\n" not in str(e.value)
    assert isinstance(e.value, ValueError)


# ---------------------------------------------------------------------------------- invariants
EVENTS = st.one_of(
    st.tuples(st.just("key"), st.sampled_from(["w", "a", "s", "d", "q", "e", "1", "4", "left", "i", "r", "tab"]),
              st.sampled_from(["press", "release", "repeat"]), st.integers(0, 7)),
    st.tuples(st.just("mouse_button"), st.sampled_from(["left", "right", "middle"]), st.sampled_from(["press", "release"]),
              st.integers(0, 7)),
    st.tuples(st.just("cursor"), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)),
    st.tuples(st.just("scroll"), st.floats(-1e6, 1e6), st.floats(-1e6, 1e6)),
    st.tuples(st.just("samples"), st.floats(-10, 1e4)),
)  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(st.lists(EVENTS, max_size=60))
def test_any_event_sequence_gives_finite_poses_and_unit_quaternions(events):
    s = SimulatorInput()
    for name, *args in events:
        getattr(s, name)(*args)
    for x in s.samples(1e4 + 1):
        x.validate()
        assert abs(math.sqrt(sum(q * q for q in x.quat)) - 1.0) < 1e-12
        assert all(math.isfinite(v) and abs(v) < 200 for v in x.pos)
    assert abs(s.pitch) <= PITCH_LIMIT and abs(s.wand_pitch) <= PITCH_LIMIT


def test_the_top_view_outlines_every_wall(default_config_path):
    config = load_config(default_config_path)
    edges = wall_outlines(config)
    assert len(edges) == 4 * len(config.walls)
    assert all(len(a) == 3 and len(b) == 3 for a, b in edges)
    assert wall_outlines(None) == []


def test_importing_the_module_loads_no_window_library():
    code = "import sys, tracking.simulator; print('glfw' in sys.modules, 'moderngl' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=scaled(60))
    assert r.stdout.split() == ["False", "False"], r.stderr


# ---------------------------------------------------------------------------------- the source, on a fake glfw
class FakeGlfw:
    """The glfw calls SimulatorSource makes on a window it is given, with a clock that the waits move."""

    def __init__(self):
        import glfw

        for name in dir(glfw):
            if name.isupper():
                setattr(self, name, getattr(glfw, name))
        self.now = 100.0
        self.callbacks: dict[str, object] = {}
        self.close = False
        self.waits: list[float] = []
        self.pending: list = []  # events delivered at the next poll or wait

    def clock(self) -> float:
        return self.now

    def _set(self, kind, callback):
        previous, self.callbacks[kind] = self.callbacks.get(kind), callback
        return previous

    def set_key_callback(self, window, callback):
        return self._set("key", callback)

    def set_mouse_button_callback(self, window, callback):
        return self._set("mouse_button", callback)

    def set_cursor_pos_callback(self, window, callback):
        return self._set("cursor", callback)

    def set_scroll_callback(self, window, callback):
        return self._set("scroll", callback)

    def set_window_focus_callback(self, window, callback):
        return self._set("focus", callback)

    def _deliver(self):
        for kind, args in self.pending:
            self.callbacks[kind]("window", *args)
        self.pending.clear()

    def poll_events(self):
        self._deliver()

    def wait_events_timeout(self, wait):
        self.waits.append(wait)
        self._deliver()
        self.now += wait

    def window_should_close(self, window):
        return self.close


@pytest.fixture
def fake_glfw(monkeypatch):
    fake = FakeGlfw()
    monkeypatch.setitem(sys.modules, "glfw", fake)
    return fake


def test_the_source_gives_head_and_wand_at_its_rate_stamped_with_its_clock(fake_glfw):
    from tracking.simulator import SimulatorSource

    src = SimulatorSource(window="window", rate=50.0, clock=fake_glfw.clock)
    first = src.read(1.0)
    assert [s.sensor for s in first] == ["head", "wand"] and first[0].t == 100.0
    assert src.read(0.0) == []  # not due yet, and no waiting for it
    second = src.read(1.0)
    assert second[0].t == pytest.approx(100.02) and fake_glfw.waits[-1] == pytest.approx(0.02)
    assert src.read(0.005) == [] and fake_glfw.now == pytest.approx(100.025)  # waited out only the timeout
    fake_glfw.now += 5.0  # a stalled loop: one pair, then the rate again (no burst of catch-up samples)
    assert len(src.read(0.0)) == 2 and src.read(0.0) == []
    assert src.status == "running" and not src.finished and src.problems == []


def test_the_sources_callbacks_drive_the_input_and_chain_to_the_windows_own(fake_glfw):
    from tracking.simulator import SimulatorSource

    heard = []
    fake_glfw.set_key_callback("window", lambda *args: heard.append(args))
    src = SimulatorSource(window="window", rate=10.0, clock=fake_glfw.clock)
    z0 = src.read(1.0)[0].pos[2]
    fake_glfw.pending += [("key", (fake_glfw.KEY_W, 0, fake_glfw.PRESS, 0)),
                          ("mouse_button", (fake_glfw.MOUSE_BUTTON_LEFT, fake_glfw.PRESS, 0)),
                          ("key", (fake_glfw.KEY_RIGHT, 0, fake_glfw.PRESS, 0))]  # fmt: skip
    head, wand = src.read(1.0)
    assert head.pos[2] == pytest.approx(z0 - 0.1)  # 0.1 s of walking forward at 1 m/s
    assert (wand.buttons, wand.axes) == (1, (1.0, 0.0))
    assert heard == [("window", fake_glfw.KEY_W, 0, fake_glfw.PRESS, 0), ("window", fake_glfw.KEY_RIGHT, 0, fake_glfw.PRESS, 0)]
    fake_glfw.pending.append(("focus", (0,)))  # focus lost: nothing stays held
    src.read(1.0)
    assert src.read(1.0)[1].buttons == 0
    src.close()
    assert fake_glfw.callbacks["key"] is not None and fake_glfw.callbacks["key"].__name__ == "<lambda>"
    assert fake_glfw.callbacks["cursor"] is None  # the window's own callbacks back


def test_an_event_handler_that_fails_is_a_problem_line_not_an_exception(fake_glfw):
    from tracking.simulator import SimulatorSource

    src = SimulatorSource(window="window", clock=fake_glfw.clock)
    src.sim.cursor = None  # a broken handler
    fake_glfw.pending.append(("cursor", (1.0, 2.0)))
    assert len(src.read(1.0)) == 2
    assert len(src.problems) == 1 and "cursor event failed" in src.problems[0]


def test_a_closed_window_finishes_the_source(fake_glfw):
    from tracking.simulator import SimulatorSource

    src = SimulatorSource(window="window", clock=fake_glfw.clock)
    assert src.read(1.0)
    fake_glfw.close = True
    assert src.read(1.0) == [] and src.finished
    assert src.read(1.0) == [] and fake_glfw.now < 101.0  # finished: no more waiting either


def test_without_polling_the_source_sleeps_and_leaves_the_events_to_the_windows_owner(fake_glfw):
    from tracking.simulator import SimulatorSource

    slept = []

    def sleep(s):
        slept.append(s)
        fake_glfw.now += s

    src = SimulatorSource(window="window", rate=20.0, poll=False, clock=fake_glfw.clock, sleep=sleep)
    src.read(1.0)
    fake_glfw.pending.append(("key", (fake_glfw.KEY_W, 0, fake_glfw.PRESS, 0)))
    assert src.read(1.0)[0].t == pytest.approx(100.05)
    assert slept == [pytest.approx(0.05)] and fake_glfw.waits == [] and fake_glfw.pending  # not delivered


def test_the_source_records_what_it_produced_as_a_readable_tracking_log(fake_glfw, tmp_path):
    from cave.wire.tracklog import read_header, read_log
    from tracking.simulator import SimulatorSource
    from tracking.sources import Stages

    path = tmp_path / "sim.jsonl"
    src = SimulatorSource(window="window", record=str(path), clock=fake_glfw.clock)
    fake_glfw.pending.append(("key", (fake_glfw.KEY_D, 0, fake_glfw.PRESS, 0)))
    produced = [s for _ in range(5) for s in src.read(1.0)]
    src.close()
    got, problems = read_log(path)
    assert got == produced and len(got) == 10 and problems.total == 0
    header = read_header(path)
    assert header["frame"] == "cave" and header["source"] == "simulator"
    assert Stages.from_header(header, str(path)) == Stages(True)


@pytest.mark.parametrize("rate", [0, -5.0, math.nan, math.inf, "60"])
def test_a_bad_rate_is_one_clear_line(fake_glfw, rate):
    from tracking.simulator import SimulatorSource

    with pytest.raises(SimulatorError, match="simulator rate"):
        SimulatorSource(window="window", rate=rate, clock=fake_glfw.clock)


def test_the_registry_opens_the_simulator_as_a_cave_frame_source(fake_glfw, default_config_path, monkeypatch):
    import tracking.simulator as simulator
    from tracking.sources import SOURCES, open_source, servable

    assert "simulator" in SOURCES and "simulator" in servable()
    opened = {}

    class Recorder(simulator.SimulatorSource):
        def __init__(self, config=None, **kw):
            opened["config"] = config
            super().__init__(config, window="window", clock=fake_glfw.clock, **kw)

    monkeypatch.setattr(simulator, "SimulatorSource", Recorder)
    config = load_config(default_config_path)
    src = open_source(config, "simulator")
    assert opened["config"] is config
    assert src.upstream.calibrated and src.calibration is None  # no tracker -> CAVE calibration applied
    head = src.read(1.0)[0]
    assert head.pos == pytest.approx(SimulatorInput.from_config(config).start_head)
