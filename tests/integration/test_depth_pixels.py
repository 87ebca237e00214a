"""Depth range on the GL renderer (issue 21, point 9): small viewports, face-id images.

An object scaled about the eye covers the same pixels at every scale (same angles), so the
face-id image of a sphere 150 m away, or 2 cm from the eye, must equal the image of the same
sphere at 1.5 m; before reversed-Z depth the first was culled by the 100 m far plane and the
second sliced by the 5 cm near plane. The ``ctx`` fixture is in ``tests/conftest.py``.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from tests.integration import glscene as gs

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

EYE = np.array([0.1, 1.2, 0.4])
SIZE = (64, 48)


def setup(ctx, n=1):
    from wall_node.compute import load_scene
    from wall_node.gl import GLRenderer

    cfg = gs.config(resolution=SIZE, objects=[{"name": f"o{i}", "mesh": "builtin:sphere"} for i in range(n)])
    items = load_scene(cfg)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    assert ctx.error == "GL_NO_ERROR"
    return cfg, items, r


def about_eye(centre_at_1m, scale, radius=0.25):
    """A sphere of ``radius`` (m) at ``centre_at_1m`` from the eye, scaled by ``scale`` about the eye."""
    m = gs.translate(*(EYE + scale * np.asarray(centre_at_1m, float)), scale=scale * radius)
    return m


def face_ids(ctx, cfg, items, r, models, eye=EYE):
    from wall_node.compute import WallComputer

    wf = WallComputer(cfg, cfg.wall("front"), items).compute(0, gs.frame(cfg, eye, eye, models))
    r.render(wf)
    obj, face = r.face_ids(wf, "left")
    assert ctx.error == "GL_NO_ERROR"
    return obj, face


def sphere_models(items, scale):
    radius = items[0].radius
    return [about_eye([0.05, -0.02, -1.5], scale, 0.25 / radius)]


@pytest.mark.parametrize("scale", [100.0, 1e3, 1e6 / 1.5])
def test_a_sphere_beyond_the_old_far_plane_covers_its_pixels_with_its_visible_faces(ctx, scale):
    cfg, items, r = setup(ctx)
    ref_obj, ref_face = face_ids(ctx, cfg, items, r, sphere_models(items, 1.0))
    obj, face = face_ids(ctx, cfg, items, r, sphere_models(items, scale))
    shown = ref_obj == 0
    assert shown.sum() > 100
    assert np.array_equal(obj == 0, shown)  # no pixel lost, none gained
    assert (face[shown] == ref_face[shown]).mean() >= 0.99  # the visible surface: the front faces
    r.close()


def test_a_sphere_two_centimetres_from_the_eye_is_not_sliced(ctx):
    cfg, items, r = setup(ctx)
    ref_obj, ref_face = face_ids(ctx, cfg, items, r, sphere_models(items, 1.0))
    obj, face = face_ids(ctx, cfg, items, r, sphere_models(items, 0.03 / 1.5))  # centre 3 cm, front 2.5 cm away
    shown = ref_obj == 0
    assert np.array_equal(obj == 0, shown)
    assert (face[shown] == ref_face[shown]).mean() >= 0.99
    r.close()


def square_items(ctx):
    from wall_node.gl import GLRenderer

    cfg = gs.config(resolution=SIZE, objects=[{"name": "behind", "mesh": "builtin:sphere"},
                                              {"name": "front", "mesh": "builtin:sphere"}])  # fmt: skip
    square = gs.quads([([-0.5, -0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])])  # facing the eye (+z)
    items = gs.items_for(cfg, [square, square])
    return cfg, items, GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)


@pytest.mark.parametrize("front_to_back", [True, False])
@pytest.mark.parametrize("distance", [1.0, 1e3, 9e5])  # (a model beyond 1e6 m is not drawn: MAX_MODEL_OFFSET_M)
def test_the_nearer_of_two_squares_1e4_apart_wins_at_every_distance(ctx, distance, front_to_back):
    """A square 1e-4 of the distance in front of a larger one: it wins all its pixels, in either draw order."""
    cfg, items, r = square_items(ctx)
    r.eye_renderer.front_to_back = front_to_back  # False: the one behind is drawn first

    def squares(k):
        return [about_eye([0.0, 0.0, -1.5 * (1 + 1e-4)], k, 0.8), about_eye([0.02, 0.01, -1.5], k, 0.3)]

    obj, _ = face_ids(ctx, cfg, items, r, squares(distance / 1.5))
    ref_obj, _ = face_ids(ctx, cfg, items, r, squares(1.0))
    assert (ref_obj == 1).sum() > 50 and (ref_obj == 0).sum() > 50
    assert np.array_equal(obj, ref_obj)  # the front square wins all of its pixels, the other keeps the rest
    r.close()


def test_clip_control_is_put_back_after_each_eye(ctx):
    from wall_node.gl.depth import GL_CLIP_DEPTH_MODE, GL_NEGATIVE_ONE_TO_ONE, depth_mode

    cfg, items, r = setup(ctx)
    if not r.depth.reversed:
        pytest.skip("this GL has no glClipControl: the fixed-range fallback draws (tested below)")
    face_ids(ctx, cfg, items, r, sphere_models(items, 1e3))
    value = ctypes.c_int(0)
    depth_mode(ctx)._gl["glGetIntegerv"](GL_CLIP_DEPTH_MODE, ctypes.byref(value))  # type: ignore[index]
    assert value.value == GL_NEGATIVE_ONE_TO_ONE
    r.close()


def test_without_clip_control_the_fitted_range_still_draws_far_and_near_objects(ctx, monkeypatch):
    from wall_node.gl.depth import DepthMode

    mode = DepthMode(ctx)
    mode.reversed = False  # a GL without glClipControl
    monkeypatch.setattr(ctx, "_cave_depth_mode", mode, raising=False)
    cfg, items, r = setup(ctx)
    assert not r.depth.reversed
    ref_obj, ref_face = face_ids(ctx, cfg, items, r, sphere_models(items, 1.0))
    for scale in (100.0, 0.03 / 1.5):
        obj, face = face_ids(ctx, cfg, items, r, sphere_models(items, scale))
        shown = ref_obj == 0
        assert np.array_equal(obj == 0, shown)
        assert (face[shown] == ref_face[shown]).mean() >= 0.99
    r.close()
