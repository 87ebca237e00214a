"""`cave figures` (issue 13 part 4) and what the suppressed eye shows (part 5b), on rendered pixels.

The suppressed-eye test compares GLRenderer's image with a per-pixel reference from
``cave.model.saturation.phong_colour`` on a flat plate, where every pixel's surface point is the ray's
intersection with the plate (docs/model.md, "The eye without the highlight").
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cave.model.highlight import phong_colour
from tests.integration import glscene as gs

pytest.importorskip("moderngl")
# one xdist worker for the whole file: its module fixture (every figure of the cow) is made once
pytestmark = [pytest.mark.gl, pytest.mark.xdist_group("figures")]

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
COW = DATA / "cow.obj"

PLATE_Z = -1.0
PLATE = {"diffuse": [0.4, 0.4, 0.4], "specular": [1.0, 1.0, 1.0], "shininess": 40, "ambient": [0.1, 0.1, 0.1]}
#: A light close to the plate's left half saturates it with diffuse + ambient alone; the one above
#: the user gives a specular highlight on the right half, where diffuse + ambient stay below 0.9.
LIGHTS = [{"position": [-0.35, 1.5, -0.85], "intensity": [2.0, 2.0, 2.0]},
          {"position": [0.6, 2.4, 0.5], "intensity": [1.0, 1.0, 1.0]}]  # fmt: skip


def plate(n=24, width=1.4, height=1.0):
    """A flat n x n grid of squares (two triangles each) facing +z, centred at the origin."""
    xs, ys = np.linspace(-width / 2, width / 2, n + 1), np.linspace(-height / 2, height / 2, n + 1)
    v = np.array([[x, y, 0.0] for y in ys for x in xs])
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [[a, a + 1, a + n + 2], [a, a + n + 2, a + n + 1]]
    return gs.make_mesh(v, faces)


def pixel_points(ev, size, z):
    """World point on the plane ``z`` seen through each pixel centre (rows top to bottom)."""
    w, h = size
    inv = np.linalg.inv(ev.projection @ ev.view)
    xs = (np.arange(w) + 0.5) / w * 2 - 1
    ys = 1 - (np.arange(h) + 0.5) / h * 2
    gx, gy = np.meshgrid(xs, ys)
    ends = []
    for depth in (-1.0, 1.0):
        p = np.stack([gx, gy, np.full_like(gx, depth), np.ones_like(gx)], axis=-1) @ inv.T
        ends.append(p[..., :3] / p[..., 3:])
    d = ends[1] - ends[0]
    t = (z - ends[0][..., 2]) / d[..., 2]
    return ends[0] + t[..., None] * d


def test_the_suppressed_eye_loses_the_specular_term_and_keeps_diffuse_saturation(ctx):
    from wall_node.gl import GLRenderer

    size = (160, 128)
    material = dict(PLATE)
    cfg = gs.config(resolution=size, lights=LIGHTS, highlight={"darkening": 0.0},
                    objects=[{"name": "plate", "mesh": "builtin:cube", "material": material}])  # fmt: skip
    items = gs.items_for(cfg, [plate()])
    model = gs.translate(0.0, 1.5, PLATE_Z)
    fr = gs.frame(cfg, (-0.032, 1.55, 0.3), (0.032, 1.55, 0.3), [model], suppressed=["left"])
    wf = gs.compute(cfg, "front", items, fr)
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
    r.render(wf)
    m = cfg.scene.objects[0].material
    matte = type(m)(diffuse=m.diffuse, specular=(0.0, 0.0, 0.0), shininess=m.shininess, ambient=m.ambient)
    checked = {}
    for ev in wf.eyes:
        obj, face = r.face_ids(wf, ev.eye)
        inside = obj == 0
        inner = inside.copy()  # one pixel away from the plate's outline
        inner[1:-1, 1:-1] &= inside[:-2, 1:-1] & inside[2:, 1:-1] & inside[1:-1, :-2] & inside[1:-1, 2:]
        inner[[0, -1], :] = inner[:, [0, -1]] = False
        pts = pixel_points(ev, size, PLATE_Z)[inner]
        normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
        full = phong_colour(pts, normals, ev.position, m, cfg.scene.lights)
        diffuse = phong_colour(pts, normals, ev.position, matte, cfg.scene.lights)
        c = ev.classes[0]
        emphasised = (c.highlighted | c.neighbour)[face[inner]]
        saturating = (full >= 1.0).all(axis=1)
        if ev.eye == "left":  # suppressed: no specular on the emphasised region or where it would saturate
            expected = np.where((emphasised | saturating)[:, None], diffuse, full)
        else:
            expected = full
        expected = np.clip(expected, 0.0, 1.0)
        clear = np.abs(full.min(axis=1) - 1.0) > 2e-3  # off the saturation boundary (float32 vs float64)
        got = r.image(ev.eye)[inner].astype(float) / 255.0
        assert np.abs(got - expected)[clear].max() <= 3 / 255, ev.eye
        white = (r.image(ev.eye)[inner] >= 254).all(axis=1)
        checked[ev.eye] = (white, (diffuse >= 1.0).all(axis=1), diffuse.max(axis=1))
    white_l, diffuse_sat_l, _ = checked["left"]
    white_r, _, diffuse_r = checked["right"]
    assert diffuse_sat_l.sum() > 50 and white_l[diffuse_sat_l].mean() > 0.95  # diffuse saturation stays
    assert (~white_l | (checked["left"][2] >= 1 - 2 / 255)).all()  # nothing else is white
    assert (white_r & (diffuse_r < 0.9)).sum() > 20  # the other eye shows the specular highlight
    r.close()


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    if not COW.is_file():
        pytest.skip(f"{COW} missing")
    from tools.figures import main

    out = tmp_path_factory.mktemp("figures")
    assert main(["--mesh", str(COW), "--out", str(out), "--resolution", "200x150", "--msaa", "0"]) == 0
    return out


def _png(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def test_every_figure_is_written_at_its_size(figures):
    summary = json.loads((figures / "figures.json").read_text())
    names = summary["images"]["files"]
    assert set(names) >= {"fig6_left.png", "fig7_right.png", "fig6_left_suppressed.png", "fig7_right_suppressed.png",
                          "dark10_left.png", "dark20_left.png", "dark25_left.png", "regions_left.png",
                          "omega_trace.png", "table2.png"}  # fmt: skip
    for name in names:
        assert (figures / name).stat().st_size > 1000, name
        if name.startswith(("fig", "dark", "regions")):
            assert _png(figures / name).shape == (150, 200, 3), name
    assert summary["images"]["faces"] == 5804 and summary["images"]["highlighted_faces"] > 0
    assert summary["omega"]["samples"] > 1000 and summary["omega"]["eye_changes"] > 0


def test_the_eyes_differ_where_the_highlight_is_and_the_suppressed_eye_has_none(figures):
    left, right = _png(figures / "fig6_left.png"), _png(figures / "fig7_right.png")
    white = lambda img: (img >= 254).all(axis=-1)  # noqa: E731
    assert white(left).sum() > 10 and white(right).sum() > 10
    assert (white(left) != white(right)).sum() > 0.2 * white(left).sum()  # the highlight moved (parallax)
    for name, plain in (("fig6_left_suppressed.png", left), ("fig7_right_suppressed.png", right)):
        img = _png(figures / name)
        assert white(img).sum() == 0
        changed = np.abs(img.astype(int) - plain.astype(int)).max(axis=-1) > 2
        assert changed[white(plain)].all()  # every saturated pixel of that eye changed
        regions = _png(figures / "regions_left.png")
        if name.startswith("fig6"):  # the change lies on the emphasised region (+ saturating rim pixels)
            emphasised = (regions[..., 0] > 200) | (regions[..., 1] > 150)
            assert changed[emphasised].mean() > 0.3 and (changed & ~emphasised).sum() <= white(plain).sum()


def test_the_darkening_levels_lower_the_neighbour_regions_lightness_in_order(figures):
    regions = _png(figures / "regions_left.png")
    neighbour = (regions[..., 1] > 150) & (regions[..., 0] < 50)
    assert neighbour.sum() > 20
    means = []
    for img in ["fig6_left.png", "dark10_left.png", "dark20_left.png", "dark25_left.png"]:
        rgb = _png(figures / img).astype(float) / 255
        means.append(float((0.5 * (rgb.max(axis=-1) + rgb.min(axis=-1)))[neighbour].mean()))
    assert means[0] > means[1] > means[2] > means[3], means
    assert means[3] / means[0] == pytest.approx(0.75, abs=0.05)  # lightness times 1 - 0.25
    outside = ~neighbour & (regions[..., 0] < 50)  # neither neighbour nor highlighted: untouched
    a, b = _png(figures / "fig6_left.png"), _png(figures / "dark25_left.png")
    assert np.abs(a.astype(int) - b.astype(int))[outside].max() <= 2


def test_the_highlight_modes_each_have_both_eyes(figures):
    """mode_<mode>_<eye>.png: switch and binocular draw each eye's own highlight (as fig6/fig7 but
    with the configuration's darkening); zero_disparity draws both from the eyes' midpoint, so its
    two saturated spots are nearer each other than binocular's; microdisparity lies between."""
    white = lambda img: (img >= 254).all(axis=-1)  # noqa: E731

    def centroid(name):
        rows, cols = np.nonzero(white(_png(figures / name)))
        assert len(rows) > 3, name
        return np.array([cols.mean(), rows.mean()])

    gap = {m: np.linalg.norm(centroid(f"mode_{m}_left.png") - centroid(f"mode_{m}_right.png"))
           for m in ("switch", "binocular", "microdisparity", "zero_disparity")}  # fmt: skip
    assert gap["switch"] == pytest.approx(gap["binocular"], abs=1e-9)  # nothing suppressed in these images
    assert gap["zero_disparity"] < gap["microdisparity"] < gap["binocular"], gap
