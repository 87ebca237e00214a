"""Extra viewers (walls.yaml ``viewers:``): their own eye switch per object, in ``Frame.viewers``.

Expected values are computed here from first principles (numpy rotation matrices, the angle
between the line of sight and the object by ``arccos``, finite differences of it), not with
the composer's own helpers.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import ConfigError, ExtraViewer, parse_config
from cave.frame.compose import FrameComposer
from cave.geometry.samples import make_sample
from cave.wire.protocol import FRAME, FRAME_EXTENDED, HEADER, MAX_VIEWERS, Message, decode, encode

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "walls.yaml"
RATE = 120.0
HEAD = (0.0, 1.65, 0.5)
SECOND = (0.6, 1.6, 0.7)
AUDIENCE = (0.0, 1.7, 1.4)


def config(viewers: list[dict] | None = None, **tracking):
    data = yaml.safe_load(CONFIG.read_text())
    data["tracking"]["sensors"]["viewer2"] = 3
    data["tracking"].update(tracking)
    if viewers is not None:
        data["viewers"] = viewers
    return parse_config(data, base=CONFIG.parent, path=str(CONFIG))


def yaw(deg: float) -> tuple[float, float, float, float]:
    h = math.radians(deg) / 2
    return (0.0, math.sin(h), 0.0, math.cos(h))


def rot_y(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def theta(centre: np.ndarray, gaze: np.ndarray, target: np.ndarray) -> float:
    o = target - centre
    return math.acos(float(np.clip(o @ gaze / np.linalg.norm(o) / np.linalg.norm(gaze), -1, 1)))


def turning(composer: FrameComposer, turner: str, still: str, pos_turner, pos_still, n: int = 120,
            deg_per_s: float = 720.0) -> list:
    """``turner`` turns about +y at ``deg_per_s``, ``still`` stands; a frame after each pair of samples."""
    frames = []
    for k in range(n):
        t = k / RATE
        composer.update(make_sample(t, still, pos_still, (0.0, 0.0, 0.0, 1.0)))
        composer.update(make_sample(t, turner, pos_turner, yaw(30.0 + deg_per_s * t)))
        frames.append(composer.compose(k))
    return frames


def test_a_second_tracked_viewer_turning_fast_switches_while_the_main_one_stands_still():
    c = config([{"name": "second", "sensor": "viewer2", "eye_separation": 0.07}])
    frames = turning(FrameComposer(c), "viewer2", "head", SECOND, HEAD)
    last = frames[-1]
    assert [v.name for v in last.viewers] == ["second"] and last.viewers[0].head_valid
    main_states = {o.suppressed for f in frames for o in f.objects}
    assert main_states == {"none"} and all(o.omega < 1.0 for f in frames for o in f.objects)
    second = [f.viewers[0].objects[0] for f in frames]
    assert {o.suppressed for o in second} >= {"left", "right"}  # the eyes alternate for the second viewer only
    assert second[-1].switching and second[-1].omega > c.highlight.threshold_omega
    # omega by hand: the angle between the second viewer's line of sight (-z turned) and the object
    r = rot_y(30.0 + 720.0 * (len(frames) - 1) / RATE), rot_y(30.0 + 720.0 * (len(frames) - 2) / RATE)
    offset = np.array(c.viewers[0].head_to_eyes)
    obj = np.array(c.scene.objects[0].position)
    angles = [theta(np.array(SECOND) + m @ offset, m @ np.array([0.0, 0.0, -1.0]), obj) for m in r]
    assert second[-1].omega == pytest.approx(abs(angles[0] - angles[1]) * RATE, rel=1e-6)
    # its eyes: the midpoint at head_to_eyes in the turned head frame, 7 cm apart along its x axis
    m = r[0]
    centre = np.array(SECOND) + m @ offset
    np.testing.assert_allclose(last.viewers[0].eye_left, centre - m @ np.array([0.035, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(last.viewers[0].eye_right, centre + m @ np.array([0.035, 0, 0]), atol=1e-12)


def test_the_main_viewer_turning_fast_leaves_a_still_second_viewer_unswitched():
    c = config([{"name": "second", "sensor": "viewer2"}])
    frames = turning(FrameComposer(c), "head", "viewer2", HEAD, SECOND)
    assert frames[-1].objects[0].switching and {o.suppressed for f in frames for o in f.objects} >= {"left", "right"}
    assert {f.viewers[0].objects[0].suppressed for f in frames} == {"none"}
    assert all(f.viewers[0].objects[0].omega < 1.0 for f in frames)


def test_a_tracked_viewer_without_samples_is_not_valid_and_never_switches():
    c = config([{"name": "second", "sensor": "viewer2", "position": [0.3, 1.5, 0.9]}])
    frames = turning(FrameComposer(c), "head", "wand", HEAD, (0.0, 1.0, 0.0))
    v = frames[-1].viewers[0]
    assert not v.head_valid and {f.viewers[0].objects[0].omega for f in frames} == {0.0}
    # shown meanwhile from its configured pose
    np.testing.assert_allclose(0.5 * (np.array(v.eye_left) + np.array(v.eye_right)), [0.3, 1.42, 0.85], atol=1e-12)


def grab_and_sweep(composer: FrameComposer, head_samples: bool, n: int = 60, head_yaw_deg_per_s: float = 0.0):
    """The wand grabs the object at its centre and sweeps it sideways fast; a frame per step."""
    c = composer.config
    centre = np.array(c.scene.objects[0].position)
    tip = np.array(c.tracking.wand_to_tip)
    frames = []
    for k in range(n):
        t = k / RATE
        x = 0.8 * math.sin(2 * math.pi * 3.0 * t)  # up to 15 m/s 1.65 m from the audience: 9 rad/s
        composer.update(make_sample(t, "wand", centre - tip + np.array([x, 0.0, 0.0]), buttons=1))
        if head_samples:
            composer.update(make_sample(t, "head", HEAD, yaw(head_yaw_deg_per_s * t)))
        frames.append(composer.compose(k))
    return frames


def test_a_fixed_audience_viewer_gets_omega_from_the_objects_motion_on_the_head_samples_time():
    c = config([{"name": "audience", "position": list(AUDIENCE), "rotate_deg": [0.0, 20.0, 0.0],
                 "head_to_eyes": [0.0, 0.0, 0.0]}])  # fmt: skip
    frames = grab_and_sweep(FrameComposer(c), head_samples=True, head_yaw_deg_per_s=0.0)
    assert all(f.objects[0].grabbed for f in frames[1:])
    v = [f.viewers[0] for f in frames]
    assert all(x.head_valid for x in v)
    np.testing.assert_allclose(0.5 * (np.array(v[-1].eye_left) + np.array(v[-1].eye_right)), AUDIENCE, atol=1e-12)
    gaze = rot_y(20.0) @ np.array([0.0, 0.0, -1.0])
    positions = [f.objects[0].matrix[:3, 3] for f in frames]  # where the grab put the object (CAVE frame)
    angles = [theta(np.array(AUDIENCE), gaze, p) for p in positions]
    for k in range(2, len(frames)):
        assert v[k].objects[0].omega == pytest.approx(abs(angles[k] - angles[k - 1]) * RATE, rel=1e-6, abs=1e-9)
    assert any(x.objects[0].switching for x in v) and {x.objects[0].suppressed for x in v} >= {"left"}
    # the audience's omega is its own: the main viewer, 0.9 m closer and straight behind, measures another
    assert [x.objects[0].omega for x in v[2:]] != [f.objects[0].omega for f in frames[2:]]


def test_a_fixed_viewer_does_not_advance_without_head_samples_nor_with_the_head_turning():
    c = config([{"name": "audience", "position": list(AUDIENCE)}])
    frames = grab_and_sweep(FrameComposer(c), head_samples=False)
    assert {f.viewers[0].objects[0].omega for f in frames} == {0.0}  # wand samples alone: no head sample time
    still = config([{"name": "audience", "position": list(AUDIENCE)}])
    turned = turning(FrameComposer(still), "head", "viewer2", HEAD, SECOND)
    assert turned[-1].objects[0].switching  # the main head turns fast ...
    assert all(f.viewers[0].objects[0].omega == 0.0 for f in turned)  # ... the fixed head does not turn


def samples(with_viewer2: bool) -> list:
    out = []
    for k in range(90):
        t = k / RATE
        out.append(make_sample(t, "head", HEAD, yaw(400.0 * t)))
        out.append(make_sample(t, "wand", (0.1, 1.2, 0.0), buttons=0))
        if with_viewer2:
            out.append(make_sample(t, "viewer2", SECOND, yaw(-500.0 * t)))
            out.append(make_sample(t, "marker", (0.0, 0.0, 0.0)))
    return out


def frame_bytes(c, stream) -> list[bytes]:
    composer = FrameComposer(c)
    out = []
    for k, s in enumerate(stream):
        composer.update(s)
        if k % 3 == 0:
            out.append(encode(Message(composer.compose(k), frame=k, send_time=1.0)))
    return out


def test_without_viewers_the_frames_are_the_plain_layout_and_other_sensors_change_no_byte():
    c = config()
    plain = frame_bytes(c, samples(False))
    n_objects = len(c.scene.objects)
    for raw in plain:
        _, _, kind, flags, *_ = HEADER.unpack_from(raw)
        assert kind == FRAME and not flags & FRAME_EXTENDED
        assert len(raw) == HEADER.size + 8 * 21 + 4 + 1 + 1 + 2 + n_objects * (8 * 16 + 1 + 1 + 2 + 8)
    # a viewer2 sensor nobody configured as a viewer (and any marker) is dropped, as before: the
    # same head and wand samples give the same bytes with or without them
    a, b = FrameComposer(c), FrameComposer(c)
    others = iter(samples(True))
    for k, s in enumerate(samples(False)):
        a.update(s)
        while True:
            extra = next(others)
            b.update(extra)
            if extra == s:
                break
        if k % 5 == 0:
            assert encode(Message(a.compose(k), frame=k)) == encode(Message(b.compose(k), frame=k))
    assert "viewer2" not in b.latest and "marker" not in b.latest


def test_viewers_leave_every_byte_of_the_main_viewer_as_it_was():
    stream = samples(True)
    c = config()
    cv = config([{"name": "second", "sensor": "viewer2"}, {"name": "audience", "position": list(AUDIENCE)}])
    a, b = FrameComposer(c), FrameComposer(cv)
    switched = False
    for k, s in enumerate(stream):
        a.update(s)
        b.update(s)
        fa, fb = a.compose(k), b.compose(k)
        assert len(fb.viewers) == 2 and not fa.viewers
        assert encode(Message(replace(fb, viewers=()), frame=k)) == encode(Message(fa, frame=k))
        decoded = decode(encode(Message(fb, frame=k))).body
        assert decoded.viewers == fb.viewers and replace(decoded, viewers=()) == fa
        switched |= fb.viewers[0].objects[0].switching
    assert switched and a.switch_events == b.switch_events  # viewer2 turns at 500 deg/s: it switched


def errors_of(viewers, sensors=None) -> list[str]:
    data = yaml.safe_load(CONFIG.read_text())
    if sensors is not None:
        data["tracking"]["sensors"] = sensors
    data["viewers"] = copy.deepcopy(viewers)
    with pytest.raises(ConfigError) as info:
        parse_config(data, base=CONFIG.parent, path="t.yaml")
    return info.value.errors


def test_the_loader_checks_names_sensors_and_the_count():
    assert errors_of([{"name": "head"}]) == [
        "t.yaml: viewers[0].name: 'head' is the head-tracked viewer's name; give the extra viewer another"]
    assert errors_of([{"name": "a"}, {"name": "a"}]) == ["t.yaml: viewers[1].name: duplicate viewer name 'a' (also viewers[0])"]
    assert "is not a usable viewer name" in errors_of([{"name": "../x"}])[0]
    assert errors_of([{"name": "b", "sensor": "viewer9"}]) == [
        "t.yaml: viewers[0].sensor: 'viewer9' is not a role of tracking.sensors (head, wand); add it there with "
        "its station, or give \"\" for a fixed head"]  # fmt: skip
    assert "'head' is the main viewer's sensor" in errors_of([{"name": "b", "sensor": "head"}])[0]
    assert errors_of([{"name": f"v{i}"} for i in range(MAX_VIEWERS + 1)]) == [
        f"t.yaml: viewers: {MAX_VIEWERS + 1} extra viewers; a FRAME carries at most {MAX_VIEWERS}"]
    assert errors_of([{"name": "c", "eye_separation": 0}])[0].startswith("t.yaml: viewers[0].eye_separation:")
    assert errors_of([{"sensor": ""}]) == ["t.yaml: viewers[0].name: missing value"]
    assert errors_of({"name": "x"})[0].startswith("t.yaml: config.viewers: expected a list")


def test_the_loader_keeps_a_good_list_and_warns_of_an_odd_eye_separation():
    c = config([{"name": "second", "sensor": "viewer2", "eye_separation": 0.1}, {"name": "audience"}])
    assert c.viewers == (ExtraViewer("second", "viewer2", eye_separation=0.1), ExtraViewer("audience"))
    assert any(w.startswith("viewers[0].eye_separation: 0.1 m") for w in c.warnings)
    assert config().viewers == ()
