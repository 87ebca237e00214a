"""The screen protector: the walls' decision from the FRAME (cave.frame.protector), and the grid the
renderer draws (wall_node.gl.post) where the pattern's grid is."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from cave.config import load_config
from cave.frame import protector
from cave.wire.protocol import Frame
from tests.integration.helpers import ROOT

CFG = load_config(ROOT / "config" / "walls.yaml")


def with_distance(cfg, d):
    return replace(cfg, viewer=replace(cfg.viewer, protect_distance=d))


def frame(head=(0.0, 1.6, 0.0), wand=(0.0, 0.0, 0.0), wand_quat=(0.0, 0.0, 0.0, 1.0), valid=True):
    l, r = (head[0] - 0.032, head[1], head[2]), (head[0] + 0.032, head[1], head[2])
    return Frame(0.0, head, (0.0, 0.0, 0.0, 1.0), l, r, wand, wand_quat, head_valid=valid)


def walls_protecting(cfg, fr):
    return {w.name for w in cfg.walls if protector.protecting(cfg, w, fr)}


def test_off_by_default_and_at_zero():
    assert CFG.viewer.protect_distance == 0.0
    assert walls_protecting(CFG, frame(head=(0.0, 1.6, -1.45))) == set()


@pytest.mark.parametrize(
    "head,wand,expect",
    [
        ((0.0, 1.6, 0.0), (0.0, 0.0, 0.0), set()),  # at the centre, 1.5 m from every wall
        ((0.0, 1.6, -1.25), (0.0, 0.0, 0.0), {"front"}),  # eyes 0.25 m from the front screen
        ((-1.3, 1.6, -1.3), (0.0, 0.0, 0.0), {"front", "left"}),  # in the corner: both walls
        ((0.0, 1.6, 0.0), (1.35, 1.0, 0.2), {"right"}),  # the wand near the right wall
        ((0.0, 2.6, -1.4), (0.0, 0.0, 0.0), {"front"}),  # above the screen's top edge, still near it
        ((0.0, 3.6, -1.4), (0.0, 0.0, 0.0), set()),  # 1.2 m above the top edge: not near
    ],
)
def test_every_wall_decides_the_same_from_the_frame(head, wand, expect):
    cfg = with_distance(CFG, 0.3)
    assert walls_protecting(cfg, frame(head, wand, (0.0, 0.0, 0.38268343, 0.92387953))) == expect


def test_an_invalid_head_and_the_no_wand_placeholder_are_not_watched_and_the_distance_is_to_the_rectangle():
    cfg = with_distance(CFG, 0.3)
    five = replace(cfg, walls=(*cfg.walls, replace(cfg.wall("front"), name="floor",
                   corners=replace(cfg.wall("front").corners, lower_left=(-1.5, 0.0, 1.5), lower_right=(1.5, 0.0, 1.5),
                                   upper_left=(-1.5, 0.0, -1.5)))))  # fmt: skip
    assert walls_protecting(five, frame()) == set()  # the wand at the origin, identity: not tracked yet
    assert walls_protecting(five, frame(wand_quat=(0.0, 0.0, 0.38268343, 0.92387953))) == {"floor"}
    assert walls_protecting(cfg, frame(head=(0.0, 1.6, -1.45), valid=False)) == set()
    front = cfg.wall("front")
    assert protector.distance_to_screen(front.basis, np.array([0.0, 1.0, -1.0])) == pytest.approx(0.5)
    assert protector.distance_to_screen(front.basis, np.array([2.5, 1.0, -1.5])) == pytest.approx(1.0)


def test_the_wand_tip_counts(monkeypatch):
    cfg = with_distance(CFG, 0.2)
    cfg = replace(cfg, tracking=replace(cfg.tracking, wand_to_tip=(0.0, 0.0, -0.5)))
    fr = frame(wand=(0.0, 1.0, -0.9), wand_quat=(0.0, 0.0, 0.0, 1.0))  # sensor 0.6 m away, tip 0.1 m
    assert protector.closest(cfg, cfg.wall("front"), fr)[0] == "wand tip"
    assert walls_protecting(cfg, fr) == {"front"}


@pytest.mark.gl
def test_the_renderer_draws_the_protector_grid_where_the_pattern_grid_is(ctx):
    from cave.geometry.meshes import sphere
    from cave.projectors.patterns import MAJOR_PX, frame_of, grid_mask
    from tests.integration import glscene as gs
    from wall_node.gl import GLRenderer
    from wall_node.gl.post import GRID_COLOUR

    size = (150, 120)
    cfg = with_distance(gs.config(resolution=size), 0.5)
    items = gs.items_for(cfg, [sphere(2)])
    wall = cfg.wall("front")
    r = GLRenderer(cfg, wall, items, ctx=ctx)
    far = gs.compute(cfg, "front", items, gs.frame(cfg, (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3), [gs.translate(0, 1.3, -3, 0.1)]))
    near = gs.compute(cfg, "front", items, gs.frame(cfg, (0.27, 1.5, -1.2), (0.33, 1.5, -1.2), [gs.translate(0, 1.3, -3, 0.1)]))
    colour = np.round(np.array(GRID_COLOUR) * 255).astype(int)
    r.render(far)
    assert not (np.abs(r.image("left").astype(int) - colour).max(axis=2) <= 1).any()  # 1.8 m away: no grid
    r.render(near)
    want = grid_mask(*frame_of(wall.basis), size, protector.GRID_SPACING_M, MAJOR_PX)
    for eye in ("left", "right"):
        got = (np.abs(r.image(eye).astype(int) - colour).max(axis=2) <= 1)
        assert want.sum() > 500 and (got == want).mean() > 0.995, eye  # the same pixels (float32 ties aside)
    assert r.post.protecting
    r.close()
