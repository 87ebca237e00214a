"""Decoded-but-extreme FRAMEs and absurd samples never reach the maths as a crash (issue 10).

Fixed seeds and small counts here; ``python -m wall_node.fuzz N SEED`` runs the full count.
Numpy's RuntimeWarnings count as failures (they mean an overflow or a 0/0 somewhere).
"""

import json
import logging
import math
import sys
import warnings

import numpy as np
import pytest

import cave.frame.compose
from cave.config import default_config_path, load_config
from cave.errors import CaveError
from cave.frame.compose import FrameComposer
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import Frame, Message, ObjectState, decode, encode
from wall_node.compute import SceneMismatchError, WallComputer, load_scene
from wall_node.fuzz import crashes, fuzz_frames

BIG = sys.float_info.max


@pytest.fixture(scope="module")
def config():
    return load_config(default_config_path())


@pytest.fixture(scope="module")
def scene(config):
    return load_scene(config)


def _strict(call):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return call()


def _wire(frame: Frame) -> Frame:
    return decode(encode(Message(frame, frame=1))).body


@pytest.mark.slow
def test_thousands_of_extreme_frames_give_only_documented_outcomes(config, caplog):
    caplog.set_level(logging.CRITICAL)  # the episodes are logged; thousands of lines are noise here
    failures = []
    counts = fuzz_frames(800, seed=10, config=config, failures=failures)
    assert crashes(counts) == 0, [(w, repr(e)) for _, w, e in failures[:5]]
    computed = counts["fresh"] + counts["kept"]
    assert computed + sum(v for k, v in counts.items() if k.startswith("error:")) >= 2000
    # the fuzzer really reaches both sides: usable eyes and eyes the walls must refuse
    assert counts["fresh"] > 300 and counts["kept"] > 300 and counts["undecodable"] == 0


def test_fuzz_frames_is_reproducible_and_counts_by_outcome(config, caplog):
    caplog.set_level(logging.CRITICAL)
    a, b = fuzz_frames(40, seed=3, config=config), fuzz_frames(40, seed=3, config=config)
    assert a == b and sum(a.values()) >= 40 and set(a) <= {"fresh", "kept", "undecodable"} | {
        k for k in a if k.startswith("error:")
    }


def test_a_head_at_1e17_m_keeps_every_wall_presenting_from_its_last_good_frustum(config, scene):
    composer = FrameComposer(config)
    computers = [WallComputer(config, w, scene) for w in config.walls]
    composer.update(TrackerSample(1.0, "head", (0.1, 1.6, 0.2)))
    good = [c.compute(1, _wire(composer.compose(1))) for c in computers]
    assert all(not wf.kept_frustum for wf in good)
    composer.update(TrackerSample(1.01, "head", (1e17, 1.6, 0.2)))
    frame = _wire(composer.compose(2))
    for computer, before in zip(computers, good):
        wf = _strict(lambda c=computer: c.compute(2, frame))
        assert wf.kept_frustum
        for ev, old in zip(wf.eyes, before.eyes):
            assert np.array_equal(ev.projection, old.projection) and np.array_equal(ev.view, old.view)
            assert np.isfinite(ev.position).all() and np.abs(ev.position).max() < 10
    (event,) = composer.take_outside_events()
    assert event.kind == "outside" and event.wall == "right" and event.distance == pytest.approx(1e17)
    assert "1e+17 m behind wall 'right'" in event.text


def test_extreme_models_are_not_drawn_and_sane_ones_are(config, scene):
    computer = WallComputer(config, config.wall("front"), scene)
    eyes = dict(eye_left=(-0.032, 1.6, 0.3), eye_right=(0.032, 1.6, 0.3))

    def frame(block, offset=(0.0, 1.2, -0.5)):
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = block, offset
        return _wire(Frame(0.0, (0, 1.6, 0.3), (0, 0, 0, 1), objects=(ObjectState(tuple(m.ravel())),), **eyes))

    sane = _strict(lambda: computer.compute(1, frame(np.eye(3) * 0.5)))
    assert all(ev.visible == [True] and ev.classes[0] is not None for ev in sane.eyes)
    for block, offset in (
        (np.zeros((3, 3)), (0, 1.2, -0.5)),  # zero scale
        (np.diag([1.0, 1.0, 0.0]), (0, 1.2, -0.5)),  # flat: rank 2
        (np.eye(3) * 1e300, (0, 1.2, -0.5)),  # huge
        (np.eye(3) * 5e-324, (0, 1.2, -0.5)),  # tiny
        (np.ones((3, 3)), (0, 1.2, -0.5)),  # rank 1
        (np.eye(3), (BIG, -BIG, BIG)),  # at the end of the float range
    ):
        wf = _strict(lambda b=block, o=offset: computer.compute(2, frame(b, o)))
        assert all(ev.visible == [False] and ev.classes == [None] for ev in wf.eyes), block
    assert computer.undrawn == [6]
    mirrored = _strict(lambda: computer.compute(3, frame(np.diag([-0.5, 0.5, 0.5]))))
    assert all(ev.visible == [True] for ev in mirrored.eyes)


def test_a_frame_for_another_scene_is_a_documented_error(config, scene):
    computer = WallComputer(config, config.wall("front"), scene)
    with pytest.raises(SceneMismatchError):
        computer.compute(1, Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (0, 1.6, 0), (0, 1.6, 0)))
    assert issubclass(SceneMismatchError, CaveError) and issubclass(SceneMismatchError, ValueError)


def test_non_finite_eyes_and_models_handed_directly_keep_the_last_good_frustum(config, scene):
    computer = WallComputer(config, config.wall("front"), scene)
    model = tuple(np.diag([0.5, 0.5, 0.5, 1.0]).ravel())
    good = computer.compute(1, Frame(0.0, (0, 1.6, 0.3), (0, 0, 0, 1), (-0.03, 1.6, 0.3), (0.03, 1.6, 0.3),
                                     objects=(ObjectState(model),)))  # fmt: skip
    nan_model = tuple(v * math.nan for v in model)
    wf = _strict(lambda: computer.compute(2, Frame(0.0, (0, 1.6, 0.3), (0, 0, 0, 1), (math.nan, 1.6, 0.3),
                                                   (math.inf, 1, 1), objects=(ObjectState(nan_model),))))  # fmt: skip
    assert wf.kept_frustum and all(ev.visible == [False] for ev in wf.eyes)
    for ev, old in zip(wf.eyes, good.eyes):
        assert np.array_equal(ev.projection, old.projection) and np.array_equal(ev.position, old.position)


def test_a_rejected_frustum_is_logged_once_per_episode_with_a_count(config, scene, caplog):
    caplog.set_level(logging.INFO, logger="wall_node.compute")
    computer = WallComputer(config, config.wall("front"), scene)
    model = tuple(np.diag([0.5, 0.5, 0.5, 1.0]).ravel())

    def frame(z):
        return Frame(0.0, (0, 1.6, z), (0, 0, 0, 1), (-0.03, 1.6, z), (0.03, 1.6, z), objects=(ObjectState(model),))

    computer.compute(1, frame(0.3))
    for n in range(2, 7):  # 10 cm behind the front wall for five frames
        assert computer.compute(n, frame(-1.6)).kept_frustum
    computer.compute(7, frame(0.3))
    computer.compute(8, frame(-1.5))  # on its plane: a second episode
    lines = [r.getMessage() for r in caplog.records if r.name == "wall_node.compute"]
    assert len(lines) == 3, lines
    assert "wall front: from frame 2" in lines[0] and "0.1 m behind the screen" in lines[0]
    assert "frame 7 after 5 frames" in lines[1]
    assert "from frame 8" in lines[2] and "screen plane" in lines[2]
    assert computer.kept_frames == 6 and computer.kept_episodes == 2


def _samples(rng, n):
    mags = (0.0, 5e-324, 1e-300, 1e-3, 1.0, 1e6, 1e17, 1e300, BIG)
    for i in range(n):
        pos = tuple(float(rng.choice((-1, 1)) * rng.choice(mags)) if rng.random() < 0.5 else float(x)
                    for x in rng.normal([0, 1.6, 0], 0.5))  # fmt: skip
        q = rng.normal(size=4) * float(rng.choice((1.0, 1e-300, 1e300, 5e-324)))
        sensor = str(rng.choice(("head", "wand")))
        t = float(rng.choice((i * 0.01, -BIG, BIG, i * 1e-300, 1e300)))
        yield TrackerSample(t, sensor, pos, tuple(float(v) for v in q), int(rng.integers(0, 4)))


def test_absurd_samples_always_compose_a_frame_that_decodes(config):
    composer = FrameComposer(config)
    rng = np.random.default_rng(7)
    used = 0
    for number, s in enumerate(_samples(rng, 3000)):
        used += _strict(lambda s=s: composer.update(s))
        if number % 3 == 0:
            frame = _strict(lambda n=number: composer.compose(n))
            _wire(frame)  # a ProtocolError here means the master would send what walls refuse
    assert used > 2000  # tiny and huge quaternions are normalised, not dropped
    zero = TrackerSample(1.0, "head", (0, 1.6, 0), (0.0, 0.0, 0.0, 0.0))
    nan = TrackerSample(1.0, "wand", (math.nan, 1.6, 0))
    before = composer.rejected
    assert not composer.update(zero) and not composer.update(nan) and composer.rejected == before + 2


def test_head_outside_is_reported_once_per_episode_and_once_back(config):
    composer = FrameComposer(config)
    t = iter(np.arange(1000) * 0.01)

    def head(*pos):
        composer.update(TrackerSample(float(next(t)), "head", pos))

    head(0.0, 1.6, 0.2)
    head(0.0, 1.6, 1.7)  # 0.2 m out of the open back: within the 0.3 m margin
    head(0.0, 2.6, 0.0)  # 0.2 m above the walls: within the margin too
    assert composer.take_outside_events() == []
    for _ in range(5):
        head(0.0, 1.6, -1.6)  # 10 cm behind the front wall
    head(0.0, 1.6, -1.495)  # 5 mm in front: not yet back (1 cm of hysteresis)
    head(0.0, 1.6, 0.0)
    out, back = composer.take_outside_events()
    assert out.kind == "outside" and out.wall == "front" and out.distance == pytest.approx(0.1)
    assert out.position == (0.0, 1.6, -1.6) and "0.1 m behind wall 'front'" in out.text
    assert back.kind == "back" and back.samples == 6 and back.duration == pytest.approx(0.06)
    assert composer.take_outside_events() == []  # returned and cleared
    head(0.0, 1.6, 2.0)  # 0.5 m out of the open back
    head(0.0, 1.6, 2.1)
    (event,) = composer.take_outside_events()
    assert event.distance == pytest.approx(0.5) and "past the left edge of wall 'left'" in event.text
    assert composer.outside is event and composer.outside_episodes == 2
    json.dumps(event.as_dict())


def test_eyes_on_a_wall_plane_are_reported_though_the_head_is_inside(config):
    composer = FrameComposer(config)
    # facing the front wall, head sensor 2 cm in front of it: the eyes are 3 cm behind the plane
    composer.update(TrackerSample(0.0, "head", (0.0, 1.6, -1.48)))
    (event,) = composer.take_outside_events()
    assert event.wall == "front" and "eye at" in event.text and "behind wall 'front'" in event.text


def test_event_lists_are_bounded(config, monkeypatch):
    monkeypatch.setattr(cave.frame.compose, "EVENTS_KEPT", 5)
    composer = FrameComposer(config)
    obj = composer.scene.objects[0]
    tip_offset = np.asarray(config.tracking.wand_to_tip)
    for i in range(40):  # press and release on the object: a grab and a release each time
        composer.update(TrackerSample(i * 0.01, "wand", tuple(obj.position - tip_offset), buttons=(i + 1) % 2))
    assert len(composer.interaction_events) == 5
    for i in range(20):  # in and out of the CAVE, never taken
        composer.update(TrackerSample(1.0 + i * 0.01, "head", (0.0, 1.6, -1.6 if i % 2 else 0.0)))
    assert len(composer.take_outside_events()) == 5
    # a head turning fast, then still, over and over: the eye switches on and off
    q = [(0.0, float(np.sin(a / 2)), 0.0, float(np.cos(a / 2))) for a in np.linspace(0, 60, 600)]
    t = 10.0
    for burst in range(4):
        for k in range(0, 600, 3):
            t += 1 / 120
            composer.update(TrackerSample(t, "head", (0.0, 1.6, 0.0), q[k] if burst % 2 else q[0]))
    events = composer.switch_events
    assert isinstance(events, list) and len(events) == 5 and composer.switch_event_count > 5
    assert events == sorted(events, key=lambda e: e["t"])
    json.dumps(events)


def test_signed_distances_to_the_walls_of_the_bundled_cave(config):
    from cave.geometry.outside import constraints, describe, is_outside, locate

    cave = constraints([(w.name, w.basis) for w in config.walls])
    centre = locate((0.2, 1.6, -0.4), cave)
    assert centre.plane_distances() == pytest.approx({"left": 1.7, "front": 1.1, "right": 1.3})
    assert centre.worst[1] == pytest.approx(0.8)  # 0.8 m below the walls' top edge
    assert not is_outside(centre, 0.3)
    behind = locate((0.0, 1.6, -1.6), cave)
    assert behind.nearest_plane() == ("front", pytest.approx(-0.1)) and is_outside(behind, 0.3)
    wall, text, distance = describe(behind)
    assert (wall, distance) == ("front", pytest.approx(0.1)) and "0.1 m behind wall 'front'" in text
    for point, out in (((0.0, 1.6, 1.79), False), ((0.0, 1.6, 1.81), True), ((0.0, -0.29, 0.0), False),
                       ((0.0, -0.31, 0.0), True), ((1.4, 2.69, 1.79), False)):  # fmt: skip
        assert is_outside(locate(point, cave), 0.3) is out, point
    far = locate((BIG, -BIG, BIG), cave)
    assert np.isfinite(far.values).all() and far.nearest_plane()[0] == "right"
