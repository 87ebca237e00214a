"""Projector outputs on headless EGL: regions, warp, blend and colour against the maths of cave.warp.

The ``ctx`` fixture (one EGL context per module) is in ``tests/conftest.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cave import warp
from cave.config import parse_config
from cave.meshes import sphere
from tests.integration import glscene as gs
from tests.integration.helpers import ROOT

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

EMISSIVE = {"diffuse": [0, 0, 0], "specular": [0, 0, 0], "ambient": [1, 1, 1], "shininess": 1}
METAL = {"diffuse": [0.7, 0.5, 0.3], "specular": [1, 1, 1], "shininess": 30}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]
EYES = ((-0.032, 1.55, 0.3), (0.032, 1.55, 0.3))


def config(outputs=None, resolution=(160, 128), objects=None, lights=LIGHT, stereo="quad_buffer", tmp=None):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    wall = next(w for w in data["walls"] if w["name"] == "front")
    wall.update(resolution=list(resolution), stereo=stereo)
    if outputs is not None:
        wall["outputs"] = outputs
    data["walls"] = [wall]
    data["render"]["msaa"] = 0
    data["scene"]["objects"] = objects or [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    data["scene"]["lights"] = lights
    return parse_config(data, base=tmp or ROOT / "config")


def render(ctx, cfg, meshes, models, output=None):
    from wall_node.gl import GLRenderer
    from wall_node.gl.outputs import headless_output

    items = gs.items_for(cfg, meshes)
    wall = cfg.wall("front")
    r = GLRenderer(cfg, wall, items, ctx=ctx, output=output or headless_output(wall))
    fr = gs.frame(cfg, *EYES, models)
    r.render(gs.compute(cfg, "front", items, fr))
    assert ctx.error == "GL_NO_ERROR"
    return r


def ball():
    return [sphere(4)], [gs.translate(0.0, 1.3, -0.7, 0.5)]


def test_one_output_with_an_identity_warp_is_the_unwarped_image_bit_for_bit(ctx):
    meshes, models = ball()
    plain = render(ctx, config(), meshes, models)
    identity = warp.UNIT_CORNERS.tolist()
    warped = render(ctx, config([{"name": "p", "warp": identity}]), meshes, models)
    for eye in ("left", "right"):
        img = plain.image(eye)
        assert (img > 0).any() and img.std() > 10  # a real picture, not a blank one
        assert np.array_equal(warped.output.image("p", eye), img)
    plain.close()
    warped.close()


def test_the_homography_path_with_the_identity_is_the_image_bit_for_bit(ctx):
    """Forced through the warping branch of the shader (bilinear sampling at texel centres)."""
    from wall_node.gl.outputs import ProjectorOutputs

    meshes, models = ball()
    cfg = config([{"name": "p"}])
    out = ProjectorOutputs(cfg.wall("front"))
    out.plans = (warp.OutputPlan(**{**out.plans[0].__dict__, "to_image": np.eye(3)}),)
    r = render(ctx, cfg, meshes, models, output=out)
    plain = render(ctx, config(), meshes, models)
    assert r.output._passes["p/left"].geometry == 1
    assert np.array_equal(out.image("p", "left"), plain.image("left"))
    r.close()
    plain.close()


def dots_scene(n=5):
    """Small emissive squares on a grid, 2 mm in front of the front wall; their wall fractions."""
    size = 0.03
    rects, fractions = [], []
    for i in range(n):
        for j in range(n):
            fx, fy = (i + 1) / (n + 1), (j + 1) / (n + 1)
            x, y = -1.5 + 3.0 * fx, 2.4 * fy
            rects.append(((x - size / 2, y - size / 2, -1.5 + 2e-3), (size, 0, 0), (0, size, 0)))
            fractions.append((fx, fy))
    return gs.quads(rects), np.array(fractions)


def blobs(img, threshold=20):
    """Centroids (x right, y up; pixel units, origin at the lower-left corner) of bright blobs."""
    from scipy import ndimage

    grey = img[::-1, :, 0].astype(float)  # rows bottom up
    labels, n = ndimage.label(grey > threshold)
    centres = ndimage.center_of_mass(grey, labels, range(1, n + 1))
    return np.array([(x + 0.5, y + 0.5) for y, x in centres])


def test_a_keystone_moves_a_rendered_grid_where_the_homography_puts_it(ctx):
    pytest.importorskip("scipy")
    mesh, _ = dots_scene()
    objects = [{"name": "dots", "mesh": "builtin:cube", "material": EMISSIVE}]
    corners = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
    size = (320, 256)
    plain = render(ctx, config(resolution=size, objects=objects), [mesh], [np.eye(4)])
    warped = render(ctx, config([{"name": "k", "warp": corners}], resolution=size, objects=objects),
                    [mesh], [np.eye(4)])  # fmt: skip
    h = warp.keystone(corners)
    src = blobs(plain.image("left"))
    dst = blobs(warped.output.image("k", "left"))
    assert len(src) == 25 and len(dst) == 25
    expected = warp.apply_homography(h, src / size) * size
    # each expected point has its measured blob within half a pixel
    dist = np.linalg.norm(expected[:, None, :] - dst[None, :, :], axis=-1).min(axis=1)
    assert dist.max() <= 0.5, dist.max()
    plain.close()
    warped.close()


def test_a_mesh_warp_from_a_file_draws_like_the_same_keystone(ctx, tmp_path):
    objects = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    corners = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
    path = tmp_path / "warp.pfm"
    warp.write_warp_map(path, warp.mesh_from_homography(warp.keystone(corners), (65, 65)))
    meshes, models = ball()
    k = render(ctx, config([{"name": "k", "warp": corners}], objects=objects), meshes, models)
    m = render(ctx, config([{"name": "k", "warp": str(path)}], objects=objects, tmp=tmp_path), meshes, models)
    a = k.output.image("k", "left").astype(int)
    b = m.output.image("k", "left").astype(int)
    assert a.std() > 10
    # bilinear between 65x65 nodes is not the exact projective map: a small, bounded difference
    assert np.abs(a - b).mean() < 1.0 and np.percentile(np.abs(a - b), 99) <= 12
    k.close()
    m.close()


def test_mirror_x_flips_the_output(ctx):
    meshes, models = ball()
    plain = render(ctx, config(), meshes, models)
    flipped = render(ctx, config([{"name": "rear", "mirror": "x"}]), meshes, models)
    assert np.array_equal(flipped.output.image("rear", "left"), plain.image("left")[:, ::-1])
    plain.close()
    flipped.close()


def test_two_blended_outputs_sum_in_light_to_the_single_output_render(ctx):
    size = (240, 128)
    meshes, models = ball()
    regions = [[0.0, 0.0, 0.6, 1.0], [0.4, 0.0, 1.0, 1.0]]  # 144 pixels each, 48 overlapping
    two = render(ctx, config([{"name": "a", "region": regions[0]}, {"name": "b", "region": regions[1]}],
                             resolution=size), meshes, models)  # fmt: skip
    one = render(ctx, config(resolution=size), meshes, models)
    for eye in ("left", "right"):
        whole = one.image(eye).astype(float) / 255
        a = two.output.image("a", eye).astype(float) / 255
        b = two.output.image("b", eye).astype(float) / 255
        assert a.shape == b.shape == (128, 144, 3)
        light = np.zeros_like(whole)
        light[:, :144] += warp.to_light(a)
        light[:, 96:] += warp.to_light(b)
        summed = warp.from_light(light)
        overlap = slice(96, 144)
        assert whole[:, overlap].std() > 0.05  # the ball crosses the overlap
        # the blend itself: the two weighted outputs sum, in light, to the image they both show
        # (their own region renders, unweighted), within 1/255 (8-bit rounding of each output)
        ra = two.image(f"a/{eye}").astype(float) / 255
        rb = two.image(f"b/{eye}").astype(float) / 255
        assert np.abs(ra[:, 96:] - rb[:, :48]).max() <= 1 / 255 + 1e-9
        wa = warp.blend_weights(regions, 0, (144, 128), (3.0, 2.4))[::-1, 96:, None]  # rows top down
        wb = warp.blend_weights(regions, 1, (144, 128), (3.0, 2.4))[::-1, :48, None]
        assert np.allclose(wa + wb, 1.0)
        shown = warp.from_light(wa * warp.to_light(ra[:, 96:]) + wb * warp.to_light(rb[:, :48]))
        assert np.abs(summed[:, overlap] - shown).max() <= 1 / 255 + 1e-9
        # against the single-output render of the wall: within 1/255, but for the rare pixel where
        # the region's own frustum rounds its shading one level off the wall's (counted, bounded)
        err = np.abs(summed - whole)
        assert np.mean(err[:, overlap] > 1 / 255 + 1e-9) <= 1e-3
        assert err.max() <= 2 / 255 + 1e-9
        assert np.abs(ra - whole[:, :144]).max() <= 1 / 255 + 1e-9  # outside the overlap: the wall's pixels
        # the blend really ramps: in the overlap neither output shows the full picture
        assert (a[:, 96:144] < whole[:, 96:144] - 2 / 255).any()
    two.close()
    one.close()


def test_gain_gamma_and_black_level_follow_the_formula(ctx):
    meshes, models = ball()
    out = [{"name": "p", "gain": [0.8, 1.0, 0.6], "gamma": 2.4, "black_level": 0.02}]
    plain = render(ctx, config(), meshes, models)
    graded = render(ctx, config(out), meshes, models)
    c = plain.image("left").astype(float) / 255
    expected = warp.present_colour(c, 1.0, (0.8, 1.0, 0.6), 2.4, 0.02)
    got = graded.output.image("p", "left").astype(float) / 255
    assert np.abs(got - expected).max() <= 1 / 255 + 1e-6
    assert np.abs(got - c).max() > 0.05  # it changed something
    plain.close()
    graded.close()


def test_pngs_are_written_per_output_and_eye(ctx, tmp_path):
    from wall_node.gl.outputs import headless_output

    meshes, models = ball()
    cfg = config([{"name": "a", "region": [0, 0, 0.6, 1]}, {"name": "b", "region": [0.4, 0, 1, 1]}])
    r = render(ctx, cfg, meshes, models, output=headless_output(cfg.wall("front"), folder=tmp_path))
    r.present(0)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["frame000000_a_left.png", "frame000000_a_right.png",
                     "frame000000_b_left.png", "frame000000_b_right.png"]  # fmt: skip
    r.close()


# --------------------------------------------------------------------------------------------
# The two example configurations
# --------------------------------------------------------------------------------------------


def test_cave_check_accepts_both_examples_and_reports_the_overlap(capsys):
    from tools.check import main as check_main

    assert check_main([str(ROOT / "config" / "five_sided.yaml")]) == 0
    out = capsys.readouterr().out
    assert "5 walls" in out and "seams: 8" in out and "front.bottom = floor.top" in out
    assert check_main([str(ROOT / "config" / "two_projectors.yaml")]) == 0
    out = capsys.readouterr().out
    assert "outputs cover 100.0 % of the wall, 1 overlap(s)" in out
    assert "overlap front_a / front_b: 0.600 m x 2.400 m" in out


def test_cave_render_draws_the_five_sided_cave(tmp_path):
    """As a command, in its own process (its own EGL context: this module's stays current)."""
    import subprocess
    import sys

    from PIL import Image

    r = subprocess.run([sys.executable, "-m", "tools.cli", "render", "--config", str(ROOT / "config" / "five_sided.yaml"),
                        "--out", str(tmp_path), "--resolution", "80x64", "--msaa", "0"],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert r.returncode == 0, r.stderr
    names = {p.name for p in tmp_path.iterdir()}
    for wall in ("left", "front", "right", "floor", "ceiling"):
        assert {f"{wall}_left.png", f"{wall}_right.png"} <= names
    preview = np.asarray(Image.open(tmp_path / "preview.png"))
    assert preview.shape[0] > 3 * 64  # ceiling, walls and floor stacked


def test_a_line_across_the_front_floor_seam_of_the_five_sided_cave_is_continuous(ctx):
    from wall_node.gl import GLRenderer

    data = yaml.safe_load((ROOT / "config" / "five_sided.yaml").read_text())
    for w in data["walls"]:
        w["resolution"] = [160, 160] if w["name"] in ("floor", "ceiling") else [160, 128]
    data["render"]["msaa"] = 0
    data["scene"]["objects"] = [{"name": "line", "mesh": "builtin:cube", "material": EMISSIVE}]
    cfg = parse_config(data, base=ROOT / "config")
    eye = np.array([0.1, 1.6, 0.4])
    seam = np.array([0.3, 0.0, -1.5])  # on the edge the front wall shares with the floor
    p = eye + 0.7 * (seam - eye)
    d = np.array([0.4, -1.0, -1.0]) / np.linalg.norm([0.4, -1.0, -1.0])
    side = np.cross(d, seam - eye)
    side = 0.012 * side / np.linalg.norm(side)
    line = gs.quads([(p - 0.5 * d - side, d, 2 * side)])
    items = gs.items_for(cfg, [line])
    fr = gs.frame(cfg, eye, eye, [np.eye(4)])
    crossing = {}
    for wall, row_of_edge in (("front", 128.0), ("floor", 0.0)):  # image rows top down
        r = GLRenderer(cfg, cfg.wall(wall), items, ctx=ctx)
        r.render(gs.compute(cfg, wall, items, fr))
        img = r.image("left")[..., 0].astype(float)
        h = img.shape[0]
        near = np.arange(h)[np.abs(np.arange(h) + 0.5 - row_of_edge) < 40]
        rows = [y for y in near if img[y].sum() > 0]
        assert len(rows) > 20, f"the line does not reach the seam on the {wall}"
        centre_cols = [np.average(np.arange(160) + 0.5, weights=img[y]) for y in rows]
        slope, offset = np.polyfit(np.array(rows) + 0.5, centre_cols, 1)
        crossing[wall] = slope * row_of_edge + offset  # the column where the line meets the edge
        r.close()
    assert abs(crossing["front"] - crossing["floor"]) <= 1.0, crossing  # both walls are 160 px over 3 m


def test_a_blend_mask_image_weighs_the_light(ctx, tmp_path):
    from PIL import Image

    meshes, models = ball()
    w, h = 160, 128
    ramp = np.tile(np.linspace(0.0, 1.0, w), (h, 1))  # weights in light, rows top down
    Image.fromarray((ramp * 65535).round().astype(np.uint16)).save(tmp_path / "mask.png")
    plain = render(ctx, config(), meshes, models)
    masked = render(ctx, config([{"name": "p", "blend": "mask.png"}], tmp=tmp_path), meshes, models)
    c = plain.image("left").astype(float) / 255
    weights = np.round(ramp * 65535) / 65535
    expected = warp.from_light(weights[..., None] * warp.to_light(c))
    got = masked.output.image("p", "left").astype(float) / 255
    assert np.abs(got - expected).max() <= 1 / 255 + 1e-6
    assert np.abs(got - c).max() > 0.1
    plain.close()
    masked.close()
