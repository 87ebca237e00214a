"""Curved walls on headless EGL: a point of the cylinder at its predicted pixel, seams and overlaps
continuous, the emphasis as classified for the facet views (docs/curved-screens.md).

The ``ctx`` fixture (one EGL context per module) is in ``tests/conftest.py``.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml

from cave.config import parse_config
from cave.geometry.curved import CylinderSurface, pixel_of, surface_points
from cave.geometry.meshes import icosphere, make_mesh, sphere
from cave.model.color import darken
from tests.integration import glscene as gs
from tests.integration.helpers import ROOT

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

EMISSIVE = {"diffuse": [0, 0, 0], "specular": [0, 0, 0], "ambient": [1, 1, 1], "shininess": 1}
METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1, 1, 1], "shininess": 40}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]


def curved_config(walls, objects, highlight=None, lights=None):
    """The cylinder example's file with these walls (name, angle range, resolution[, outputs])."""
    d = yaml.safe_load((ROOT / "config" / "cylinder_270.yaml").read_text())
    out = []
    for name, angles, res, *outputs in walls:
        w = {"name": name, "resolution": list(res),
             "surface": {"cylinder": {"radius": 3.0, "angle_range_deg": list(angles), "height_range": [0.0, 2.5]}}}
        if outputs:
            w["outputs"] = outputs[0]
        out.append(w)
    d["walls"] = out
    d["render"] = {"msaa": 0}
    d["scene"]["objects"] = objects
    if lights is not None:
        d["scene"]["lights"] = lights
    if highlight:
        d["highlight"].update(highlight)
    return parse_config(d, base=ROOT / "config")


def local(ctx, cfg, name, items, files=None):
    from wall_node.local import LocalWall

    lw = LocalWall.build(cfg, cfg.wall(name), items=items, ctx=ctx, msaa=0, with_app=False, files=files)
    assert type(lw.renderer).__name__ == "CurvedRenderer" and ctx.error == "GL_NO_ERROR"
    return lw


def draw(lw, cfg, left, right, models):
    fr = gs.frame(cfg, left, right, models)
    wf = lw.compute(0, fr)
    lw.draw(0, fr, wf)
    return wf


def centroid(img, background):
    """The brightness-weighted centre (column, row from the top; pixel centres at +0.5) of what is
    brighter than the background."""
    w = np.clip(img.astype(float).max(axis=-1) - background - 4, 0, None)
    ys, xs = np.nonzero(w)
    assert len(xs), "no marker in the image"
    return np.array([(xs + 0.5) @ w[ys, xs], (ys + 0.5) @ w[ys, xs]]) / w[ys, xs].sum()


def test_a_point_on_the_cylinder_lands_at_its_predicted_pixel_from_across_the_room(ctx):
    size = (192, 136)  # 18.4 mm pixels along the arc, 18.4 mm up
    cfg = curved_config([("c", (-67.5, 0.0), size)], [{"name": "m", "mesh": "builtin:sphere", "material": EMISSIVE}])
    s = cfg.wall("c").surface
    v, f = icosphere(2, 0.03)  # a marker of 1.6 px radius, centred on the surface point
    items = gs.items_for(cfg, [make_mesh(v, f)])
    lw = local(ctx, cfg, "c", items)
    bg = 255 * max(cfg.scene.background)
    heads = [np.array(p) for p in itertools.product((-1.2, 0.0, 1.2), (1.2, 1.8), (-1.2, 0.0, 1.2))]
    points = [(0.5, 0.5), (0.1, 0.8), (0.9, 0.2), (0.03, 0.05), (0.97, 0.95), (0.5, 0.02)]
    worst = 0.0
    for head, (u, t) in itertools.product(heads, points):
        p = surface_points(s, np.array(u), np.array(t))
        draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [gs.translate(*p)])
        want = pixel_of(s, p, size)
        for eye in ("left", "right"):  # a point on the screen has no parallax: both eyes alike
            got = centroid(lw.image(eye), bg)
            worst = max(worst, float(np.abs(got - want).max()))
            assert np.abs(got - want).max() <= 1.0, (head, (u, t), eye, got, want)
    assert worst < 1.0
    lw.close()


def bar_rows(img, cols, background):
    """The bar's centre row (brightness-weighted, from the top) in each column of ``cols``."""
    w = np.clip(img[:, cols].astype(float).max(axis=-1) - background - 4, 0, None)
    rows = (np.arange(img.shape[0]) + 0.5)[:, None]
    assert (w.sum(axis=0) > 0).all()
    return (rows * w).sum(axis=0) / w.sum(axis=0)


def slanted_bar(cfg, angle_deg, radius=2.2, rise=0.25, span_deg=14.0):
    """A thin emissive bar in front of the cylinder, crossing ``angle_deg`` and rising to the right."""
    s = CylinderSurface(radius, (angle_deg - span_deg / 2, angle_deg + span_deg / 2), (1.1, 1.1 + rise))
    a, b = surface_points(s, np.array(0.0), np.array(0.0)), surface_points(s, np.array(1.0), np.array(1.0))
    along = b - a
    side = np.cross(along, [0.0, 0.0, 1.0])
    side = 0.006 * side / np.linalg.norm(side)
    depth = 0.006 * np.cross(along, side) / np.linalg.norm(np.cross(along, side))
    box = gs.quads([(a - side - depth, along, 2 * side), (a - side + depth, along, 2 * side),
                    (a - side - depth, along, 2 * depth), (a + side - depth, along, 2 * depth)])  # fmt: skip
    return gs.items_for(cfg, [box])


def test_the_scene_is_continuous_across_two_walls_on_the_cylinder(ctx):
    size = (160, 226)
    cfg = curved_config([("a", (-67.5, 0.0), size), ("b", (0.0, 67.5), size)],
                        [{"name": "bar", "mesh": "builtin:cube", "material": EMISSIVE}])  # fmt: skip
    bg = 255 * max(cfg.scene.background)
    for head in (np.array([0.0, 1.6, 0.0]), np.array([0.9, 1.3, -0.6]), np.array([-1.0, 1.9, 0.8])):
        items = slanted_bar(cfg, 0.0, span_deg=40.0)
        walls = {n: local(ctx, cfg, n, items) for n in ("a", "b")}
        for lw in walls.values():
            draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [np.eye(4)])
        k = 12
        left = bar_rows(walls["a"].image("left"), np.arange(size[0] - k, size[0]), bg)
        right = bar_rows(walls["b"].image("left"), np.arange(k), bg)
        # each side's rows, fitted and extrapolated to the seam (column size[0] of a, column 0 of b)
        fa = np.polyfit(np.arange(size[0] - k, size[0]) + 0.5, left, 1)
        fb = np.polyfit(np.arange(k) + 0.5, right, 1)
        gap = abs(np.polyval(fa, size[0]) - np.polyval(fb, 0.0))
        assert gap <= 1.0, (head, gap)
        assert abs(fa[0] - fb[0]) < 0.1  # the same slope on both sides
        for lw in walls.values():
            lw.close()


def test_two_overlapping_outputs_show_the_same_pixels_in_their_overlap(ctx, tmp_path):
    outputs = [{"name": "p", "region": [0.0, 0.0, 0.6, 1.0], "blend": "none"},
               {"name": "q", "region": [0.4, 0.0, 1.0, 1.0], "blend": "none"}]  # fmt: skip
    cfg = curved_config([("w", (-30.0, 30.0), (200, 160), outputs)],
                        [{"name": "bar", "mesh": "builtin:cube", "material": EMISSIVE}])  # fmt: skip
    items = slanted_bar(cfg, 0.0, span_deg=20.0)
    lw = local(ctx, cfg, "w", items, files=tmp_path)  # the projector outputs (PNG files on present only)
    bg = 255 * max(cfg.scene.background)
    head = np.array([0.4, 1.5, -0.3])
    draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [np.eye(4)])
    p, q = lw.renderer.view_image("p/left"), lw.renderer.view_image("q/left")
    assert p.shape == q.shape == (160, 120, 3)
    overlap_p, overlap_q = p[:, 80:], q[:, :40]  # the same u: wall columns 80..119
    assert np.abs(overlap_p.astype(int) - overlap_q.astype(int)).max() <= 2
    rows = bar_rows(overlap_p, np.arange(40), bg) - bar_rows(overlap_q, np.arange(40), bg)
    assert np.abs(rows).max() <= 0.05
    presented = lw.renderer.output.image("q", "left")  # through the output pass (blend none: a copy)
    assert np.abs(presented.astype(int) - q.astype(int)).max() <= 1
    lw.close()


def test_the_emphasis_holds_on_a_curved_wall_as_classified_for_its_facet_views(ctx):
    fraction = 0.2
    objects = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    size = (240, 170)
    cfg = curved_config([("c", (-40.0, 40.0), size)], objects, {"darkening": fraction, "neighbour_rings": 2}, LIGHT)
    cfg0 = curved_config([("c", (-40.0, 40.0), size)], objects, {"darkening": 0.0, "neighbour_rings": 2}, LIGHT)
    mesh = sphere(4)
    model = gs.translate(0.05, 1.3, -1.2, 0.35)  # seen through both facets' seam region
    left, right = (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3)
    lw, lw0 = local(ctx, cfg, "c", gs.items_for(cfg, [mesh])), local(ctx, cfg0, "c", gs.items_for(cfg0, [mesh]))
    wf, _ = draw(lw, cfg, left, right, [model]), draw(lw0, cfg0, left, right, [model])
    assert len(wf.facets) == 2
    for eye in ("left", "right"):
        # each facet view classified the ball (cpu: the same eye, the same classes)
        classes = [next(e for e in f.eyes if e.eye == eye).classes[0] for f in wf.facets]
        assert all(c is not None for c in classes)
        c = classes[0]
        assert all((x.highlighted == c.highlighted).all() and (x.neighbour == c.neighbour).all() for x in classes)
        obj, face = lw.renderer.face_ids(wf, eye)
        fid = np.clip(face, 0, None)
        on = obj == 0
        img, img0 = lw.image(eye).astype(float) / 255.0, lw0.image(eye).astype(float) / 255.0
        # pixels whose 3x3 neighbourhood is all one class (the bilinear resample mixes no others)
        def inner(mask):
            m = np.zeros_like(mask)
            m[1:-1, 1:-1] = np.logical_and.reduce([mask[1 + dy:mask.shape[0] - 1 + dy, 1 + dx:mask.shape[1] - 1 + dx]
                                                   for dy in (-1, 0, 1) for dx in (-1, 0, 1)])  # fmt: skip
            return m

        neighbour = inner(on & c.neighbour[fid])
        highlighted = on & c.highlighted[fid]
        other = inner(on & ~c.neighbour[fid] & ~c.highlighted[fid])
        assert neighbour.sum() > 30 and highlighted.sum() > 3 and other.sum() > 100
        assert np.abs(img[neighbour] - darken(img0[neighbour], fraction)).max() <= 4.0 / 255.0  # darkened
        assert (img[highlighted] >= 254 / 255).all(axis=-1).sum() >= 0.5 * highlighted.sum()  # saturated
        assert np.abs(img[other] - img0[other]).max() <= 2.0 / 255.0  # the rest untouched
    lw.close()
    lw0.close()


def test_a_planar_wall_keeps_the_planar_renderer(ctx):
    from wall_node.local import LocalWall

    cfg = gs.config(resolution=(32, 24))
    lw = LocalWall.build(cfg, cfg.wall("front"), ctx=ctx, msaa=0, with_app=False)
    assert type(lw.renderer).__name__ == "GLRenderer" and type(lw.computer).__name__ == "WallComputer"
    lw.close()


@pytest.mark.parametrize("name", ["cylinder_270.yaml", "dome_half.yaml"])
def test_the_example_configs_check_and_render(name, tmp_path, capsys):
    from tools.check import main as check
    from tools.pattern import main as pattern
    from tools.render import main as render

    path = str(ROOT / "config" / name)
    assert check([path]) == 0
    out = capsys.readouterr().out
    kind = "cylinder" if "cylinder" in name else "sphere"
    assert f": {kind}, radius 3 m" in out and "pixel at the centre" in out and "facets" in out
    assert render(["--config", path, "--out", str(tmp_path / "r"), "--resolution", "96x64", "--msaa", "0"]) == 0
    pngs = sorted(p.name for p in (tmp_path / "r").glob("*.png"))
    from cave.config import load_config

    for wall in load_config(path).walls:
        assert f"{wall.name}_left.png" in pngs and f"{wall.name}_right.png" in pngs
    assert pattern(["--config", path, "--kind", "grid", "--out", str(tmp_path / "p")]) == 0
    assert list((tmp_path / "p").glob("*_grid_left.png"))


def test_a_mesh_screen_shows_its_points_where_its_texture_coordinates_say(ctx, tmp_path):
    """A screen mesh (a cylinder section of 24 quads, with vt): a marker on a vertex lands at the
    vertex's (u, v) pixel; the facets are the box faces around it and the room."""
    from tests.unit.test_curved import _write_obj

    s = CylinderSurface(3.0, (-40.0, 40.0), (0.2, 2.4))
    obj = tmp_path / "screen.obj"
    _write_obj(obj, s, with_uv=True)
    d = yaml.safe_load((ROOT / "config" / "cylinder_270.yaml").read_text())
    d["walls"] = [{"name": "m", "resolution": [160, 100], "surface": {"mesh": str(obj)}}]
    d["render"] = {"msaa": 0}
    d["scene"]["objects"] = [{"name": "dot", "mesh": "builtin:sphere", "material": EMISSIVE}]
    cfg = parse_config(d, base=ROOT / "config")
    v, f = icosphere(2, 0.04)
    lw = local(ctx, cfg, "m", gs.items_for(cfg, [make_mesh(v, f)]))
    assert len(lw.renderer.facets) >= 3
    bg = 255 * max(cfg.scene.background)
    for head in (np.array([0.0, 1.6, 0.0]), np.array([0.6, 1.3, 0.5])):
        for i, j in ((6, 0), (12, 1), (20, 1)):  # vertex i of the bottom (j 0) or top (j 1) row: u = i / 24
            p = surface_points(s, np.array(i / 24), np.array(float(j)))
            inward = 0.02 * (np.array([0.0, p[1], 0.0]) - p) / np.linalg.norm([p[0], 0.0, p[2]])
            draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [gs.translate(*(p + inward))])
            got = centroid(lw.image("left"), bg)
            want = pixel_of(s, p, (160, 100))
            assert abs(got[0] - want[0]) <= 1.5, (head, i, j, got, want)  # the marker half off the top/bottom edge
    lw.close()


@pytest.mark.parametrize("kind", ["cylinder", "dome"])
def test_the_grid_of_cells_resamples_as_the_per_pixel_pass(ctx, kind):
    """A parametric surface's cells (facet coordinates linear across up to 8 px; on a dome
    smaller toward the zenith) against the per-pixel pass a mesh takes, on the same facet images:
    the same pixels within 2/255 but on a few silhouette pixels (a few hundredths of a pixel of
    shift on a 200-level edge)."""
    from wall_node.curved import CurvedComputer
    from wall_node.gl.curved import CurvedRenderer

    objects = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    if kind == "cylinder":
        cfg = curved_config([("c", (-60.0, 30.0), (180, 120))], objects, lights=LIGHT)
        model = gs.translate(-0.3, 1.3, -1.3, 0.4)
    else:
        d = yaml.safe_load((ROOT / "config" / "dome_half.yaml").read_text())
        d["walls"] = [{"name": "c", "resolution": [192, 96], "surface": d["walls"][0]["surface"]}]
        d["render"] = {"msaa": 0}
        d["scene"] = dict(d["scene"], objects=objects, lights=LIGHT)
        cfg = parse_config(d, base=ROOT / "config")
        model = gs.translate(0.3, 2.6, -0.8, 0.4)  # high up the dome
    items = gs.items_for(cfg, [sphere(3)])
    fr = gs.frame(cfg, (0.3, 1.5, 0.4), (0.36, 1.5, 0.4), [model])
    wf = CurvedComputer(cfg, cfg.wall("c"), items).compute(0, fr)
    cells, pixels = (CurvedRenderer(cfg, cfg.wall("c"), items, ctx=ctx, msaa=0, grid=g) for g in (True, False))
    assert cells.grid and not pixels.grid
    for r in (cells, pixels):
        r.render(wf)
    for eye in ("left", "right"):
        d = np.abs(cells.image(eye).astype(int) - pixels.image(eye).astype(int)).max(axis=-1)
        assert d.max() <= 8 and (d > 2).mean() < 0.002
        assert (pixels.image(eye) != pixels.image(eye)[0, 0]).any(axis=-1).sum() > 100  # the ball is there
    cells.close()
    pixels.close()

def test_an_application_draws_once_per_facet_and_its_mesh_shows_as_the_scene_object(ctx):
    from cave.app import HighlightViewer
    from tests.integration.test_app_gl import OwnSphere
    from wall_node.app_host import WallAppHost
    from wall_node.curved import CurvedComputer
    from wall_node.gl.curved import CurvedRenderer

    model = gs.translate(0.1, 1.3, -1.4, 0.3)
    objects = [{"name": "o", "mesh": "builtin:sphere", "material": METAL}]
    cfg = curved_config([("c", (-40.0, 40.0), (160, 110))], objects, lights=LIGHT)
    fr = gs.frame(cfg, (-0.032, 1.5, 0.3), (0.032, 1.5, 0.3), [model])
    images, calls = {}, {}

    class Counting(OwnSphere):
        def draw(self, wall, eye):
            calls[eye.size] = calls.get(eye.size, 0) + 1
            super().draw(wall, eye)

    for name, app in (("builtin", HighlightViewer()), ("own", Counting({"model": model.tolist()}))):
        items = gs.items_for(cfg, [sphere()])
        host = WallAppHost(cfg, "c", app)
        r = CurvedRenderer(cfg, cfg.wall("c"), items, ctx=ctx, msaa=0)
        r.attach_app(host)
        host.receive(0, fr)
        r.render(CurvedComputer(cfg, cfg.wall("c"), items).compute(0, fr))
        images[name] = r.image("left"), r.image("right")
        r.close()
    assert sum(calls.values()) == 4 and len(calls) == 1  # two facets (of one size) x two eyes
    assert np.abs(images["own"][0].astype(int) - images["builtin"][0].astype(int)).max() <= 1
    assert (images["own"][0] != images["own"][0][0, 0]).any(axis=-1).sum() > 200  # the ball is there
    assert ctx.error == "GL_NO_ERROR"


def test_crosstalk_is_compensated_on_the_output_images(ctx):
    from dataclasses import replace

    from cave.projectors.crosstalk import compensate

    objects = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    cfg = curved_config([("c", (-40.0, 40.0), (120, 80))], objects, lights=LIGHT)
    cfg = replace(cfg, walls=(replace(cfg.walls[0], crosstalk=(0.05, 0.04)),))
    lw = local(ctx, cfg, "c", gs.items_for(cfg, [sphere(3)]))
    draw(lw, cfg, (-0.032, 1.5, 0.3), (0.032, 1.5, 0.3), [gs.translate(0.0, 1.3, -1.2, 0.4)])
    left, right = lw.image("left"), lw.image("right")  # as drawn
    shown = lw.renderer.output.shown
    want_l, want_r = compensate(left, right, 0.05, 0.04)
    assert np.abs(shown["left"].read() / 255.0 - want_l).max() <= 2.5 / 255.0
    assert np.abs(shown["right"].read() / 255.0 - want_r).max() <= 2.5 / 255.0
    assert np.abs(shown["left"].read().astype(int) - left.astype(int)).max() > 5  # it did change them
    lw.close()


def test_the_screen_protector_draws_its_grid_on_the_surface_when_the_head_comes_near(ctx):
    from dataclasses import replace

    from cave.frame.protector import GRID_SPACING_M
    from wall_node.gl.post import GRID_COLOUR

    cfg = curved_config([("c", (-30.0, 30.0), (180, 120))], [{"name": "m", "mesh": "builtin:sphere", "material": EMISSIVE}])
    cfg = replace(cfg, viewer=replace(cfg.viewer, protect_distance=0.4))
    lw = local(ctx, cfg, "c", gs.items_for(cfg, [sphere(1)]))
    far = gs.translate(0.0, -50.0, 0.0)  # the object out of sight
    orange = np.array(GRID_COLOUR) * 255
    for head, on in ((np.array([0.0, 1.5, 0.0]), False), (np.array([0.1, 1.5, -2.75]), True)):
        draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [far])
        img = lw.renderer.output.shown["left"].read().astype(float)
        lines = np.abs(img - orange).max(axis=-1) < 3
        assert lw.renderer.protecting == on and lines.any() == on
    # the vertical lines at arc lengths k * 0.2 m from angle 0: columns (arc / arc per pixel) from the left
    s = cfg.wall("c").surface
    arc_px = np.radians(60.0) * 3.0 / 180
    cols = np.nonzero(lines[60])[0]
    for k in range(-3, 4):
        want = (np.radians(30.0) * 3.0 + k * GRID_SPACING_M) / arc_px  # pixel-edge coordinate of the line
        assert np.abs(cols + 0.5 - want).min() <= 1.0, k
    assert s.radius == 3.0
    lw.close()


def test_an_application_overlay_draws_in_the_output_pixels(ctx):
    from tests.integration.test_app_gl import Box
    from wall_node.app_host import WallAppHost
    from wall_node.curved import CurvedComputer
    from wall_node.gl.curved import CurvedRenderer

    objects = [{"name": "o", "mesh": "builtin:sphere", "material": METAL}]
    cfg = curved_config([("c", (-40.0, 40.0), (96, 72))], objects, lights=LIGHT)
    items = gs.items_for(cfg, [sphere()])
    fr = gs.frame(cfg, (-0.032, 1.5, 0.3), (0.032, 1.5, 0.3), [gs.translate(0.1, 1.3, -1.4, 0.3)])
    host = WallAppHost(cfg, "c", Box())
    r = CurvedRenderer(cfg, cfg.wall("c"), items, ctx=ctx, msaa=0)
    r.attach_app(host)
    host.receive(0, fr)
    r.render(CurvedComputer(cfg, cfg.wall("c"), items).compute(0, fr))
    for eye in ("left", "right"):  # as on a planar wall (tests/integration/test_app_gl.py)
        img = r.image(eye)
        ys, xs = np.nonzero(np.all(img == (255, 0, 0), axis=2))
        assert (ys.min(), ys.max(), xs.min(), xs.max()) == (5, 12, 10, 29)
        ys, xs = np.nonzero(np.all(img == (0, 255, 0), axis=2))
        assert (ys.min(), ys.max(), xs.min(), xs.max()) == (30, 33, 40, 45)
    r.close()
    assert ctx.error == "GL_NO_ERROR"


def test_an_output_calibrated_to_the_screen_shows_the_points_its_grid_names(ctx, tmp_path):
    """``outputs[].surface_points``: a grid of the CAVE point each node over the output shows. A
    grid made from the surface and the region renders as the region does; a grid naming other
    points of the cylinder puts a marker where the grid says."""
    from cave.projectors.surface_points import write_point_nodes

    s = CylinderSurface(3.0, (-40.0, 40.0), (0.0, 2.5))
    nu, nv = 33, 17
    uu, vv = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv))
    same = tmp_path / "same.pfm"
    write_point_nodes(same, surface_points(s, 0.2 + 0.6 * uu, 0.1 + 0.8 * vv))  # the region [0.2, 0.1, 0.8, 0.9]
    shifted = tmp_path / "shifted.pfm"
    write_point_nodes(shifted, surface_points(s, 0.1 + 0.5 * uu, 0.2 + 0.6 * vv))  # other points of it
    objects = [{"name": "m", "mesh": "builtin:sphere", "material": EMISSIVE}]
    outputs = [{"name": "plain", "region": [0.2, 0.1, 0.8, 0.9], "resolution": [120, 90], "blend": "none"},
               {"name": "calibrated", "region": [0.2, 0.1, 0.8, 0.9], "resolution": [120, 90], "blend": "none",
                "surface_points": str(same)},
               {"name": "moved", "region": [0.0, 0.0, 1.0, 1.0], "resolution": [120, 90], "blend": "none",
                "surface_points": str(shifted)}]  # fmt: skip
    cfg = curved_config([("c", (-40.0, 40.0), (200, 150), outputs)], objects)
    v, f = icosphere(2, 0.03)
    lw = local(ctx, cfg, "c", gs.items_for(cfg, [make_mesh(v, f)]), files=tmp_path / "png")
    bg = 255 * max(cfg.scene.background)
    head = np.array([0.3, 1.6, -0.2])
    for u, t in ((0.5, 0.5), (0.3, 0.35), (0.55, 0.7)):
        p = surface_points(s, np.array(u), np.array(t))
        draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [gs.translate(*p)])
        plain, calibrated = lw.renderer.view_image("plain/left"), lw.renderer.view_image("calibrated/left")
        assert np.abs(centroid(plain, bg) - centroid(calibrated, bg)).max() <= 0.1
        mu, mt = (u - 0.1) / 0.5, (t - 0.2) / 0.6  # where the moved grid has the point
        want = np.array([mu * 120, (1 - mt) * 90])
        assert np.abs(centroid(lw.renderer.view_image("moved/left"), bg) - want).max() <= 1.0, (u, t)
    lw.close()


def test_surface_points_are_refused_on_a_planar_wall_and_when_not_a_grid_of_points(tmp_path):
    from cave.config import ConfigError
    from cave.projectors.surface_points import write_point_nodes

    grid = tmp_path / "g.pfm"
    write_point_nodes(grid, np.zeros((3, 3, 3)))
    d = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    d["walls"][1]["outputs"] = [{"name": "a", "surface_points": str(grid)}]
    with pytest.raises(ConfigError) as info:
        parse_config(d, base=ROOT / "config")
    assert info.value.errors == ["<memory>: walls[1].outputs[0].surface_points: a grid of surface points is for a "
                                 "curved wall: give the wall a surface (docs/curved-screens.md), or leave it out"]  # fmt: skip
    d = yaml.safe_load((ROOT / "config" / "cylinder_270.yaml").read_text())
    bad = tmp_path / "bad.pfm"
    bad.write_bytes(b"Pf\n2 2\n-1.0\n" + np.zeros(4, "<f4").tobytes())
    d["walls"][0]["outputs"] = [{"name": "a", "surface_points": str(bad)}]
    with pytest.raises(ConfigError) as info:
        parse_config(d, base=ROOT / "config")
    assert info.value.errors[0].startswith("<memory>: walls[0].outputs[0].surface_points: ")
    assert "3-channel" in info.value.errors[0]


def test_a_point_on_the_dome_lands_at_its_predicted_pixel(ctx):
    from cave.geometry.curved import SphereSurface

    d = yaml.safe_load((ROOT / "config" / "dome_half.yaml").read_text())
    d["walls"] = [{"name": "dome", "resolution": [192, 96], "surface": d["walls"][0]["surface"]}]
    d["render"] = {"msaa": 0}
    d["scene"]["objects"] = [{"name": "m", "mesh": "builtin:sphere", "material": EMISSIVE}]
    cfg = parse_config(d, base=ROOT / "config")
    s = cfg.wall("dome").surface
    assert isinstance(s, SphereSurface)
    v, f = icosphere(2, 0.04)
    lw = local(ctx, cfg, "dome", gs.items_for(cfg, [make_mesh(v, f)]))
    assert len(lw.renderer.facets) == 8
    bg = 255 * max(cfg.scene.background)
    for head in (np.array([0.0, 1.6, 0.0]), np.array([0.8, 1.3, -0.5]), np.array([-0.7, 1.8, 0.6])):
        # up to 63 deg of elevation: nearer the zenith a row of pixels closes into a small circle and
        # a 4 cm marker's image stretches over pixels of very unequal size (its centre is not its centroid)
        for u, t in ((0.5, 0.3), (0.1, 0.1), (0.85, 0.6), (0.3, 0.7)):
            p = surface_points(s, np.array(u), np.array(t))
            draw(lw, cfg, head - [0.032, 0, 0], head + [0.032, 0, 0], [gs.translate(*p)])
            got, want = centroid(lw.image("left"), bg), pixel_of(s, p, (192, 96))
            assert np.abs(got - want).max() <= 1.0, (head, (u, t), got, want)
    lw.close()
