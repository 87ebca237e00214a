from pathlib import Path

import numpy as np
import pytest

from cave.config import load_config
from cave.frame.scene import SceneState
from cave.geometry.poses import quat_from_axis_angle
from cave.wire.protocol import Ready
from master.barrier import Barrier

ROOT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "walls.yaml"


def test_barrier_waits_for_live_walls_then_drops_the_late():
    b = Barrier(["left", "front", "right"], timeout_s=0.2)
    for w in ("left", "front", "right"):
        b.join(w)
    b.open(1, now=10.0)
    assert b.ready(1, Ready("left", 0, 1.0), 10.01) and b.ready(1, Ready("front", 0, 2.0), 10.03)
    assert not b.complete(10.05)
    assert not b.ready(0, Ready("right", 0, 1.0), 10.06)  # an old frame does not count
    assert b.complete(10.21)
    r = b.close(10.21)
    assert r.late == ["right"] and r.skew_s == pytest.approx(0.02) and b.live == {"left", "front"}
    b.open(2, now=11.0)
    assert b.ready(2, Ready("left", 0, 1), 11.0) and b.ready(2, Ready("front", 0, 1), 11.0)
    assert b.complete(11.0)  # the dropped wall is not waited for
    b.close(11.0)
    b.open(3, now=12.0)
    b.ready(3, Ready("right", 0, 1), 12.0)  # answers for the current frame: back in
    r = b.close(12.1)
    assert r.rejoined == ["right"] and "right" in b.live and r.late == ["front", "left"]


def test_barrier_reports_diverging_classifications_only_where_walls_overlap():
    b = Barrier(["a", "b", "c"], 1.0)
    for w in "abc":
        b.join(w)
    b.open(5, 0.0)
    b.ready(5, Ready("a", 0, 1, ((0, 0, 111), (0, 1, 222))), 0.0)
    b.ready(5, Ready("b", 0, 1, ((0, 0, 111), (0, 1, 999))), 0.0)
    b.ready(5, Ready("c", 0, 1, ((1, 0, 5),)), 0.0)  # object 1 only c saw: nothing to compare
    (line,) = b.close(0.1).divergence
    assert "object 0 right eye" in line and "000003e7" in line
    b.ready(5, Ready("unknown", 0, 1), 0.0)
    assert "unknown" not in b.live


def test_grab_keeps_the_offset_and_release_drops():
    c = load_config(ROOT_CONFIG)
    s = SceneState(c.scene)
    o = s.objects[0]
    start = o.position.copy()
    wand = start + np.array([0.1, 0.0, 0.25])
    q = np.array([0.0, 0.0, 0.0, 1.0])
    assert s.update_wand(start + [0.5, 0, 0], wand, q, 1) == []  # tip too far: no grab
    s.update_wand(start + [0.5, 0, 0], wand, q, 0)
    assert s.update_wand(start + [0.1, 0, 0.15], wand, q, 1) == ["grab metal"]
    turn = quat_from_axis_angle([0, 1, 0], np.pi / 2)
    s.update_wand(None, wand + [0.2, 0, 0], turn, 1)  # move and turn the wand
    # the object keeps its offset (0.1, 0, 0.25) from the wand, turned with it
    offset = o.position - (wand + [0.2, 0, 0])
    assert np.linalg.norm(offset) == pytest.approx(np.linalg.norm([0.1, 0, 0.25]))
    assert offset == pytest.approx([-0.25, 0.0, 0.1], abs=1e-9)
    assert s.update_wand(None, wand, q, 0) == ["release metal"]
    kept = o.position.copy()
    s.update_wand(None, wand + [1, 1, 1], q, 0)
    assert o.position == pytest.approx(kept)  # released: stays


def test_a_wall_that_does_not_receive_yet_is_not_waited_for_and_joins_with_its_first_ready():
    b = Barrier(["left", "front"], timeout_s=0.2)
    b.join("left")
    b.join("front", receiving=False)  # its subscription may still be connecting
    assert b.live == {"left"} and "front" in b.connected
    b.open(7, 0.0)
    b.ready(7, Ready("left", 0, 1), 0.01)
    assert b.complete(0.01)  # front is not waited for
    b.close(0.01)
    b.open(8, 0.02)
    assert not b.ready(7, Ready("front", 0, 1), 0.03)  # a late READY does not count for frame 8...
    assert "front" in b.live  # ...but proves front receives: it takes part from the next frame
    b.ready(8, Ready("left", 0, 1), 0.03)
    r = b.close(0.03)
    assert r.late == [] and r.rejoined == ["front"]
    b.open(9, 0.04)
    b.ready(9, Ready("left", 0, 1), 0.05)
    assert not b.complete(0.05)  # now front is waited for
    assert not b.ready(1, Ready("front", 0, 1), 0.06)  # a READY from long ago proves nothing new


def _flapping_session(readmit: int, readmit_max: int, frames: int = 2000):
    """Three walls; 'left' misses every 7th frame's barrier. Returns (barrier, timeouts waited)."""
    b = Barrier(["left", "front", "right"], timeout_s=0.2, readmit_frames=readmit, readmit_frames_max=readmit_max)
    for w in ("left", "front", "right"):
        b.join(w)
    timeouts = 0
    for f in range(frames):
        t = f * 1.0
        b.open(f, t)
        b.ready(f, Ready("front", 0, 1.0), t + 0.01)
        b.ready(f, Ready("right", 0, 1.0), t + 0.01)
        if f % 7:
            b.ready(f, Ready("left", 0, 1.0), t + 0.012)
        done = b.complete(t + 0.012)
        if not done:
            assert b.complete(t + 0.25)
            timeouts += 1
        b.close(t + (0.012 if done else 0.25))
    return b, timeouts


def test_a_flapping_wall_is_readmitted_with_back_off():
    eager, eager_timeouts = _flapping_session(1, 1)
    patient, patient_timeouts = _flapping_session(10, 640)
    # without back-off the wall is dropped at nearly every miss; each drop costs a timeout
    assert eager.drops["left"] >= 250 and eager_timeouts == eager.drops["left"]
    # with back-off it needs 10, 20, 40 ... clean frames in a row: a miss every 7th frame never
    # gives it 10, so after its first drop it stays out and the others keep the frame rate
    assert patient.drops["left"] == 1 and patient_timeouts == 1
    assert "left" in patient.dropped and patient.close(0.0).probation == ["left"]


def test_readmission_needs_consecutive_met_barriers_and_doubles_per_drop():
    b = Barrier(["a", "b"], timeout_s=0.2, readmit_frames=3, readmit_frames_max=8)
    b.join("a"), b.join("b")
    f = 0

    def frame(a_answers: bool, late_by: float = 0.0):
        nonlocal f
        b.open(f, float(f))
        b.ready(f, Ready("b", 0, 1.0), f + 0.01)
        if a_answers and late_by == 0.0:
            b.ready(f, Ready("a", 0, 1.0), f + 0.01)
        r = b.close(f + (0.01 if (a_answers and late_by == 0.0) or "a" not in b.live else 0.25))
        if a_answers and late_by:
            b.ready(f, Ready("a", 0, 1.0), f + late_by)  # after the close, for the same frame
        f += 1
        return r

    frame(False)  # dropped: needs 3 in a row
    assert "a" in b.dropped and b._need["a"] == 3
    frame(True), frame(True), frame(False), frame(True), frame(True)
    assert "a" in b.dropped  # the miss broke the run
    frame(True, late_by=0.15)  # within its frame's timeout, after the others: still met
    assert "a" in b.live
    frame(True, late_by=0.5)  # too late: a READY after the timeout is not a met barrier
    r = frame(False)
    assert "a" in b.dropped and b._need["a"] == 6 and b.drops["a"] == 2
    for _ in range(5):
        frame(True)
    assert "a" in b.dropped
    frame(True)
    assert "a" in b.live and r.late == []


def test_an_idle_wand_changes_nothing_and_a_press_still_grabs():
    from cave.frame.compose import FrameComposer
    from cave.geometry.samples import TrackerSample

    c = load_config(ROOT_CONFIG)
    fc = FrameComposer(c)
    o = fc.scene.objects[0]
    start = o.position.copy()
    assert fc.scene.idle(0) and not fc.scene.idle(1)
    for k in range(5):  # no button, nothing grabbed: skipped, nothing moves
        fc.update(TrackerSample(k * 0.01, "wand", tuple(start + [0.5, 0, 0]), (0, 0, 0, 1), 0))
    assert np.array_equal(o.position, start) and fc.scene.idle(0)
    tip_offset = np.array(c.tracking.wand_to_tip)
    wand = start - tip_offset  # the tip on the object's centre: a press grabs it
    fc.update(TrackerSample(1.0, "wand", tuple(wand), (0, 0, 0, 1), 1))
    assert o.grabbed and list(fc.interaction_events) == ["grab metal"] and not fc.scene.idle(0)
    fc.update(TrackerSample(1.1, "wand", tuple(wand + [0.2, 0, 0]), (0, 0, 0, 1), 1))
    assert o.position[0] == pytest.approx(start[0] + 0.2)
    fc.update(TrackerSample(1.2, "wand", tuple(wand), (0, 0, 0, 1), 0))
    assert not o.grabbed and fc.scene.idle(0)
