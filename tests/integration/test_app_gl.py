"""The application API's drawing on headless EGL: the app's own meshes go through the same passes
as the walls.yaml scene (same pixels), the navigation places world meshes, the overlay draws in
pixels, darkening changes from the app, and a draw that raises still shows the scene.

The ``ctx`` fixture (one EGL context per module) is in ``tests/conftest.py``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cave.app import Application, HighlightViewer
from cave.geometry.meshes import sphere
from tests.integration import glscene as gs
from wall_node.app_host import WallAppHost

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1, 1, 1], "shininess": 40}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]
EYES = ((-0.032, 1.2, 0.3), (0.032, 1.2, 0.3))
AT = gs.translate(0.0, 1.2, -0.6, 0.25)


def draw(ctx, cfg, app, model=AT, navigation=None, items=None):
    """Both eyes of one frame of the front wall with ``app`` attached; (left, right) images."""
    from wall_node.gl import GLRenderer

    items = items if items is not None else gs.items_for(cfg, [sphere()] * len(cfg.scene.objects))
    host = WallAppHost(cfg, "front", app)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    r.attach_app(host)
    fr = gs.frame(cfg, *EYES, [model] * len(items))
    if navigation is not None:
        fr = replace(fr, navigation=tuple(np.asarray(navigation, float).ravel()))
    host.receive(0, fr)
    r.render(gs.compute(cfg, "front", items, fr))
    images = r.image("left"), r.image("right")
    assert ctx.error == "GL_NO_ERROR"
    r.close()
    return images, host


class OwnSphere(Application):
    """No walls.yaml scene: its own metal sphere at ``model`` in the world."""

    def __init__(self, options=None):
        super().__init__(options)
        self.model = np.asarray(self.options.get("model", AT.tolist()))

    def gl_setup(self, wall):
        self.mesh = wall.mesh(sphere(), material=METAL, name="ball")

    def draw(self, wall, eye):
        assert eye.draw_mesh(self.mesh, self.model, world=self.options.get("world", True))


def test_an_app_mesh_is_drawn_exactly_as_the_same_scene_object(ctx):
    scene_cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                          lights=LIGHT)  # fmt: skip
    builtin, _ = draw(ctx, scene_cfg, HighlightViewer())
    empty_cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                          lights=LIGHT)  # fmt: skip
    own, _ = draw(ctx, empty_cfg, OwnSphere())
    nothing, _ = draw(ctx, empty_cfg, Application())
    assert (builtin[0] != nothing[0]).any(axis=2).sum() > 200  # the sphere covers many pixels
    assert np.array_equal(own[0], builtin[0]) and np.array_equal(own[1], builtin[1])
    assert len(np.unique(nothing[0].reshape(-1, 3), axis=0)) == 1  # an app that draws nothing: background only


def test_world_meshes_follow_the_navigation_and_cave_meshes_do_not(ctx):
    cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                    lights=LIGHT)  # fmt: skip
    nav = gs.translate(0.3, 0.0, 0.0)  # the world moved 0.3 m to the right
    moved, _ = draw(ctx, cfg, OwnSphere({"model": AT.tolist()}), navigation=nav)
    placed, _ = draw(ctx, cfg, OwnSphere({"model": (nav @ AT).tolist()}))
    fixed, _ = draw(ctx, cfg, OwnSphere({"model": AT.tolist(), "world": False}), navigation=nav)
    still, _ = draw(ctx, cfg, OwnSphere({"model": AT.tolist()}))
    assert np.array_equal(moved[0], placed[0])
    assert np.array_equal(fixed[0], still[0]) and not np.array_equal(moved[0], still[0])


class Box(HighlightViewer):
    def overlay(self, wall, overlay):
        overlay.rect(10, 5, 20, 8, (1.0, 0.0, 0.0, 1.0))
        overlay.image(np.full((4, 6, 3), (0, 255, 0), np.uint8), 40, 30)


def test_the_overlay_draws_in_pixels_from_the_top_left(ctx):
    cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                    lights=LIGHT)  # fmt: skip
    (left, right), _ = draw(ctx, cfg, Box())
    for img in (left, right):
        red = np.all(img == (255, 0, 0), axis=2)
        ys, xs = np.nonzero(red)
        assert (ys.min(), ys.max(), xs.min(), xs.max()) == (5, 12, 10, 29)
        green = np.all(img == (0, 255, 0), axis=2)
        ys, xs = np.nonzero(green)
        assert (ys.min(), ys.max(), xs.min(), xs.max()) == (30, 33, 40, 45)


class Darker(HighlightViewer):
    def frame(self, wall, frame):
        wall.set_darkening("o", self.options.get("darkening"))


def test_darkening_set_by_the_app_changes_only_the_neighbour_faces(ctx):
    cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                    lights=LIGHT)  # fmt: skip
    auto, _ = draw(ctx, cfg, HighlightViewer())
    none, _ = draw(ctx, cfg, Darker({"darkening": None}))
    zero, _ = draw(ctx, cfg, Darker({"darkening": 0.0}))
    half, _ = draw(ctx, cfg, Darker({"darkening": 0.5}))
    assert np.array_equal(none[0], auto[0])
    changed = (zero[0] != half[0]).any(axis=2)
    assert changed.sum() > 5
    assert (half[0][changed].astype(int).sum(axis=1) <= zero[0][changed].astype(int).sum(axis=1)).all()


class Crashes(HighlightViewer):
    def draw(self, wall, eye):
        raise RuntimeError("author's bug")


def test_a_draw_that_raises_still_shows_the_scene(ctx, caplog):
    cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                    lights=LIGHT)  # fmt: skip
    good, _ = draw(ctx, cfg, HighlightViewer())
    shown, host = draw(ctx, cfg, Crashes())
    assert np.array_equal(shown[0], good[0]) and host.errors == 2  # once per eye
    assert sum("Crashes.draw failed" in r.message for r in caplog.records) == 1


class Switched(OwnSphere):
    def draw(self, wall, eye):
        eye.draw_mesh(self.mesh, self.model, switch="ball")


def test_draw_mesh_takes_the_highlight_from_the_eye_the_masters_switch_names(ctx):
    from dataclasses import replace as _replace

    cfg = gs.config(resolution=(96, 72), objects=[{"name": "o", "mesh": "builtin:sphere", "material": METAL}],
                    lights=LIGHT)  # fmt: skip
    plain, _ = draw(ctx, cfg, Switched())
    from wall_node.gl import GLRenderer

    items = gs.items_for(cfg, [sphere()])
    host = WallAppHost(cfg, "front", Switched())
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    r.attach_app(host)
    fr = gs.frame(cfg, *EYES, [AT])
    payload = b'{"app":"Switched","v":1,"state":{"eye_switch":{"ball":"left"}},"events":[]}'
    from cave.wire.protocol import Message, decode, encode

    fr = decode(encode(Message(_replace(fr, app=payload)))).body
    host.receive(0, fr)
    r.render(gs.compute(cfg, "front", items, fr))
    left, right = r.image("left"), r.image("right")
    r.close()
    assert np.array_equal(right, plain[1]) and not np.array_equal(left, plain[0])
    assert left.astype(int).sum() < plain[0].astype(int).sum()  # the highlight is gone from the left eye
