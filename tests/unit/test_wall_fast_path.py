"""The wall's per-frame path (issue 23) gives what the per-eye numpy path gave, bit for bit.

:meth:`wall_node.compute.WallComputer.compute` (both eyes' frusta in one pass, plain floats,
per-object results kept while the object does not move) against
:class:`tests.unit.wall_reference.ReferenceComputer` (``compute`` as it was): the same frusta,
eyes, visibility, depth ranges, classifications, digests and counters, on the bundled session,
on random heads and objects, on the fuzzer's extreme FRAMEs, and through the cases that keep
a frustum (eye on the plane, behind it, NaN, too far). No timing here (benchmarks/bench_cluster.py).
"""

import logging
import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from cave.config import default_config_path, load_config
from cave.frame.compose import FrameComposer
from cave.geometry.projection import (
    MIN_NEAR_M,
    FrustumTracker,
    frustum_planes,
    reversed_infinite,
    update_frusta,
)
from cave.wire.protocol import Frame, Message, ObjectState, decode, encode
from cave.wire.tracklog import iter_log
from tests.unit.wall_reference import ReferenceComputer
from wall_node.compute import WallComputer, WallFrame, load_scene
from wall_node.fuzz import random_frame


@pytest.fixture(scope="module")
def config():
    return load_config(default_config_path())


@pytest.fixture(scope="module")
def scene(config):
    return load_scene(config)


@pytest.fixture(scope="module")
def oblique(tmp_path_factory):
    """Seven panels at odd angles around the viewer, turned and tilted, one of them mono: no
    axis-aligned wall, so every dot product and plane has three nonzero terms (the order of a
    sum matters); near and far so close that every depth range is fitted to the spheres."""
    data = yaml.safe_load(default_config_path().read_text())
    data["tracking"]["log"] = str(default_config_path().parent / data["tracking"]["log"])
    walls = []
    for k in range(7):
        a = 2 * math.pi * k / 7 + 0.1
        c, s = math.cos(a), math.sin(a)
        centre = np.array([2.0 * s, 1.3, -2.0 * c])
        right = np.array([c, 0.2, s]) / math.hypot(1.0, 0.2)  # turned about the normal
        up = np.array([0.3 * s, 1.0, -0.3 * c])  # leaning back
        up -= (up @ right) * right
        up /= np.linalg.norm(up)
        ll = centre - 0.7 * right - 0.6 * up
        walls.append({"name": f"w{k}", "corners": {"lower_left": ll.tolist(), "lower_right": (ll + 1.4 * right).tolist(),
                      "upper_left": (ll + 1.2 * up).tolist()}, "resolution": [64, 64],
                      "stereo": "mono" if k == 3 else "quad_buffer"})  # fmt: skip
    data["walls"] = walls
    data["render"].update(near=1.5, far=1.6)  # the depth range fitted to the spheres, not the configured one
    path = tmp_path_factory.mktemp("oblique") / "walls.yaml"
    path.write_text(yaml.safe_dump(data))
    config = load_config(path)
    return config, load_scene(config)


def _bits(a) -> bytes:
    a = np.asarray(a)
    return a.dtype.str.encode() + str(a.shape).encode() + a.tobytes()


def _same(fast: WallFrame, ref: WallFrame) -> None:
    """Every field of the two WallFrames equal, float64 arrays bit for bit (-0.0 is not 0.0)."""
    assert len(fast.eyes) == len(ref.eyes)
    for a, b in zip(fast.eyes, ref.eyes):
        assert a.eye == b.eye and a.fresh == b.fresh
        for name in ("position", "projection", "view"):
            assert _bits(getattr(a, name)) == _bits(getattr(b, name)), (a.eye, name)
        assert a.visible == b.visible and a.gpu == b.gpu, a.eye
        assert (a.near, a.far, a.fixed_near) == (b.near, b.far, b.fixed_near), a.eye
        assert sorted(a.pending) == sorted(b.pending)
    assert fast.entries == ref.entries and fast.digest == ref.digest
    assert fast.kept_frustum == ref.kept_frustum


def _pair(config, scene, wall):
    return WallComputer(config, wall, scene), ReferenceComputer(config, wall, scene)


def _counters(c: WallComputer) -> tuple:
    trackers = tuple((t.rejected, _bits(t.last_eye)) for t in c.trackers.values())
    return c.kept_frames, c.kept_episodes, tuple(c.undrawn), tuple(c.clipped), trackers


def _run(config, scene, frames, defer=False) -> int:
    """Every frame through both paths on every wall; the number of eye views compared."""
    pairs = [_pair(config, scene, w) for w in config.walls]
    seen = 0
    for number, frame in enumerate(frames):
        for fast, ref in pairs:
            a, b = fast.compute(number, frame, defer=defer), ref.compute(number, frame, defer=defer)
            _same(a, b)
            seen += len(a.eyes)
    for fast, ref in pairs:
        assert _counters(fast) == _counters(ref)
    return seen


def _session(config, every: int = 1) -> list[Frame]:
    composer, frames, last = FrameComposer(config), [], None
    for s in iter_log(config.tracking.log):
        composer.update(s)
        if last is None or s.t - last >= 1 / 60:
            last = s.t
            frames.append(composer.compose(len(frames)))
    return frames[::every]


def _moved(frame: Frame, models) -> Frame:
    return replace(frame, objects=tuple(ObjectState(tuple(float(v) for v in np.ravel(m))) for m in models))


def _eyes(frame: Frame, left, right) -> Frame:
    return replace(frame, eye_left=tuple(left), eye_right=tuple(right))


def test_bundled_session_the_same_bit_for_bit_deferred_or_not(config, scene, caplog):
    caplog.set_level(logging.CRITICAL)
    frames = [decode(encode(Message(f, frame=k))).body for k, f in enumerate(_session(config, every=6))]
    assert _run(config, scene, frames, defer=True) == len(frames) * 6
    assert _run(config, scene, frames[:40]) == 40 * 6


def test_random_heads_and_moving_objects_the_same(config, scene, caplog):
    caplog.set_level(logging.CRITICAL)
    rng = np.random.default_rng(23)
    base = _session(config)[0]
    frames = []
    model = np.array(base.objects[0].model).reshape(4, 4)
    for k in range(160):
        centre = rng.uniform([-1.4, 0.1, -1.4], [1.4, 2.3, 1.4])
        if k % 7 == 3:  # the eye out of the CAVE: behind a wall, far, on the plane of one
            centre = rng.choice([np.array([0.0, 1.6, -1.5]), np.array([-1.5, 1.2, 0.3]), rng.uniform(-9, 9, 3)])
        half = rng.normal(size=3)
        half *= 0.032 / np.linalg.norm(half)
        if k % 5 == 0:  # the object moves (rotated, scaled, translated); else it stays where it was
            angle = rng.uniform(0, 2 * math.pi)
            c, s = math.cos(angle), math.sin(angle)
            model = np.diag([1.0, 1.0, 1.0, 1.0]) * rng.choice([1.0, 0.3, 2.0])
            model[3, 3] = 1.0
            model[:3, :3] = model[:3, :3] @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            model[:3, 3] = rng.uniform([-2, 0, -2], [2, 2.5, 2])
        frames.append(_eyes(_moved(base, [model]), centre - half, centre + half))
    assert _run(config, scene, frames, defer=True) == 160 * 6


def test_oblique_walls_mono_and_stereo_the_same(oblique, caplog):
    caplog.set_level(logging.CRITICAL)
    config, scene = oblique
    frames = _session(config, every=10)
    rng = np.random.default_rng(3)
    for k in range(90):  # and heads all over the room, the object turned and moved now and then
        frame = frames[k]
        centre = rng.uniform([-1.2, 0.3, -1.2], [1.2, 2.0, 1.2])
        model = np.array(frame.objects[0].model).reshape(4, 4)
        if k % 3 == 1:
            model[:3, 3] += rng.normal(size=3) * 0.3
        elif k % 3 == 2:  # small and out past the walls: one sphere, beyond the near plane
            way = config.walls[k % 7].basis.centre - centre + rng.normal(size=3) * 0.2  # toward a wall
            model[:3, :3] *= 0.1
            model[:3, 3] = centre + way / np.linalg.norm(way) * rng.uniform(2.0, 3.0)
        frames.append(_eyes(_moved(frame, [model]), centre - (0.032, 0.0, 0.0), centre + (0.032, 0.01, 0.002)))
    eyes = sum(len(w.eyes) for w in config.walls)
    assert _run(config, scene, frames, defer=True) == len(frames) * eyes == len(frames) * 13


def test_fuzzed_extreme_frames_the_same(config, scene, caplog):
    caplog.set_level(logging.CRITICAL)
    rng = np.random.default_rng(5)
    frames = []
    while len(frames) < 150:
        try:
            frames.append(decode(encode(Message(random_frame(rng, len(scene)), frame=1))).body)
        except ValueError:
            continue  # the encoder or decoder refuses it: no wall sees it
    assert _run(config, scene, frames) == 150 * 6


def test_undecoded_nan_and_unusable_eyes_and_models_the_same(config, scene, caplog):
    """In-process FRAMEs the decoder would refuse: NaN and infinite eyes and models, a model that
    is not 16 numbers; the same kept frusta, the same undrawn objects, the same episode counts."""
    caplog.set_level(logging.CRITICAL)
    good = _session(config)[30]
    nan, inf = math.nan, math.inf
    model = np.array(good.objects[0].model).reshape(4, 4)
    singular = model.copy()
    singular[:3, :3] = 0.0
    frames = [
        good,
        _eyes(good, (nan, 1.6, 0.3), (0.03, 1.6, 0.3)),
        _eyes(good, (nan, nan, nan), (inf, 1.6, 0.3)),
        _eyes(good, (0.0, 1.6, -1.5), (0.064, 1.6, -1.5)),  # on the front wall's plane
        _eyes(good, (0.0, 1.6, -1.5005), (0.064, 1.6, -1.4995)),  # within 1 mm of it, both sides
        _eyes(good, (0.0, 1.6, -2.0), (0.0, 1.6, -1.6)),  # behind the front wall, in front of it
        _eyes(good, (2e7, 1.6, 0.0), (-2e7, 1.6, 0.0)),  # too far
        good,
        replace(good, objects=(ObjectState(tuple([nan] * 16)),)),
        _moved(good, [singular]),
        replace(good, objects=(ObjectState((1.0, 2.0)),)),
        replace(good, objects=(ObjectState(tuple(["x"] * 16)),)),  # type: ignore[arg-type]
        good,
        _eyes(good, (1e-300, 1.6, 5e-324), (-0.0, 1.6, 0.0)),
        good,
    ]
    assert _run(config, scene, frames) == len(frames) * 6


def test_an_object_that_moves_is_placed_anew_and_one_that_stays_is_not(config, scene, caplog):
    caplog.set_level(logging.CRITICAL)
    front = config.wall("front")
    fast, ref = _pair(config, scene, front)
    good = _session(config)[0]
    model = np.array(good.objects[0].model).reshape(4, 4)
    away = model.copy()
    away[:3, 3] = (0.0, 1.3, 30.0)  # far behind the viewer: the front wall does not see it
    _same(fast.compute(0, good), ref.compute(0, good))
    placed = fast._placements[0]
    assert placed is not None and fast.compute(1, good).eyes[0].visible == [True]
    assert fast._placements[0] is placed  # unchanged model: kept
    moved = _moved(good, [away])
    a, b = fast.compute(2, moved), ref.compute(2, moved)
    _same(a, b)
    assert fast._placements[0] is not placed and a.eyes[0].visible == [False]
    nudged = model.copy()
    nudged[0, 3] = np.nextafter(nudged[0, 3], np.inf)  # one ulp: another matrix, placed anew
    _same(fast.compute(3, _moved(good, [nudged])), ref.compute(3, _moved(good, [nudged])))
    assert not np.array_equal(fast._placements[0].centre, placed.centre)
    a, b = fast.compute(4, good), ref.compute(4, good)
    _same(a, b)
    assert a.eyes[0].visible == [True] and np.array_equal(fast._placements[0].centre, placed.centre)


def test_a_replaced_scene_item_is_placed_anew(config, scene, caplog):
    """An application may replace a wall's scene item (its list is shared with the renderer): the
    placement follows the new item even where the model matrix stays the same."""
    caplog.set_level(logging.CRITICAL)
    items = list(scene)
    fast = WallComputer(config, config.wall("front"), items)
    good = _session(config)[0]
    fast.compute(0, good)
    placed = fast._placements[0]
    items[0] = replace(items[0], radius=items[0].radius * 3.0, centre=(0.0, 0.5, 0.0))
    ref = ReferenceComputer(config, config.wall("front"), items)
    ref.compute(0, good)
    _same(fast.compute(1, good), ref.compute(1, good))
    assert fast._placements[0] is not placed and fast._placements[0].radius == placed.radius * 3.0


def test_update_frusta_is_update_and_frustum_planes_bit_for_bit(config, oblique):
    rng = np.random.default_rng(7)
    for wall in (*config.walls, *oblique[0].walls):
        b = wall.basis
        fast = [FrustumTracker(b.pa, b.pb, b.pc, 0.05, 100.0) for _ in range(2)]
        ref = [FrustumTracker(b.pa, b.pb, b.pc, 0.05, 100.0) for _ in range(2)]
        for k in range(300):
            eyes = [rng.uniform(-3, 3, 3) * (10.0 ** rng.integers(-4, 1)) for _ in range(2)]
            if k % 11 == 0:
                eyes[k % 2] = np.array([math.nan, 0.0, 0.0])
            results, planes = update_frusta(fast, eyes)
            for r, p, t, eye in zip(results, planes, ref, eyes):
                want = t.update(eye)
                assert (r.fresh, r.reason, type(r.error)) == (want.fresh, want.reason, type(want.error))
                assert _bits(r.projection) == _bits(want.projection) and _bits(r.view) == _bits(want.view)
                assert _bits(r.eye) == _bits(want.eye)
                assert _bits(p) == _bits(frustum_planes(reversed_infinite(want.projection, MIN_NEAR_M), want.view))
        assert [t.rejected for t in fast] == [t.rejected for t in ref]


def test_the_default_frustum_before_any_good_eye_has_its_planes(config):
    b = config.wall("left").basis
    t = FrustumTracker(b.pa, b.pb, b.pc, 0.05, 100.0)
    results, planes = update_frusta([t], [np.array([math.inf, 0.0, 0.0])])
    assert not results[0].fresh and "not finite" in results[0].reason
    assert _bits(planes[0]) == _bits(frustum_planes(reversed_infinite(t._last[0], MIN_NEAR_M), t._last[1]))
