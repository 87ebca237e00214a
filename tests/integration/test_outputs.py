"""Projector outputs on headless EGL: regions, warp, blend and colour against the maths of cave.projectors.

The ``ctx`` fixture (one EGL context per module) is in ``tests/conftest.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cave import projectors as warp
from cave.config import parse_config
from cave.geometry.meshes import sphere
from tests.integration import glscene as gs
from tests.integration.helpers import ROOT
from tests.timing import scaled

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

EMISSIVE = {"diffuse": [0, 0, 0], "specular": [0, 0, 0], "ambient": [1, 1, 1], "shininess": 1}
METAL = {"diffuse": [0.7, 0.5, 0.3], "specular": [1, 1, 1], "shininess": 30}
LIGHT = [{"position": [0.3, 2.6, 0.6]}]
EYES = ((-0.032, 1.55, 0.3), (0.032, 1.55, 0.3))


def config(outputs=None, resolution=(160, 128), objects=None, lights=LIGHT, stereo="quad_buffer", tmp=None, msaa=0):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    wall = next(w for w in data["walls"] if w["name"] == "front")
    wall.update(resolution=list(resolution), stereo=stereo)
    if outputs is not None:
        wall["outputs"] = outputs
    data["walls"] = [wall]
    data["render"]["msaa"] = msaa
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
        assert warped.output._passes[f"p/{eye}"].steps == ["blit"]  # no shader: glBlitFramebuffer
    plain.close()
    warped.close()


def test_the_homography_path_with_the_identity_is_the_image_bit_for_bit(ctx):
    """Forced through the warping branch of the shader (bilinear sampling at texel centres)."""
    from wall_node.gl.outputs import ProjectorOutputs

    meshes, models = ball()
    cfg = config([{"name": "p"}])
    out = ProjectorOutputs(cfg.wall("front"), fold=False)  # the resampling pass, not the folded projection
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


@pytest.mark.parametrize("fold", [True, False])
def test_a_keystone_moves_a_rendered_grid_where_the_homography_puts_it(ctx, fold):
    """Resampled by the pass, or folded into the projection (then each dot is rasterised afresh:
    MSAA 4 measures the blobs' centroids to a fraction of a pixel, as the pass's bilinear
    resampling of one image keeps its quantisation)."""
    from wall_node.gl.outputs import ProjectorOutputs

    pytest.importorskip("scipy")
    mesh, _ = dots_scene()
    objects = [{"name": "dots", "mesh": "builtin:cube", "material": EMISSIVE}]
    corners = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
    size = (320, 256)
    plain = render(ctx, config(resolution=size, objects=objects, msaa=4), [mesh], [np.eye(4)])
    cfg = config([{"name": "k", "warp": corners}], resolution=size, objects=objects, msaa=4)
    warped = render(ctx, cfg, [mesh], [np.eye(4)], output=ProjectorOutputs(cfg.wall("front"), fold=fold))
    assert warped.output._passes["k/left"].folded is fold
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
        # drawn as a blit and a masked pass over the overlap only (48 columns, a pixel of margin)
        pa, pb = two.output._passes[f"a/{eye}"], two.output._passes[f"b/{eye}"]
        assert pa.steps == pb.steps == ["blit", "mask rects"]
        assert pa.rects == [(95, 0, 49, 128)] and pb.rects == [(0, 0, 49, 128)]
    two.close()
    one.close()


@pytest.mark.parametrize("gain,gamma,black", [([0.8, 1.0, 0.6], 2.4, 0.02), ([0.8, 1.0, 0.6], 2.4, 0.0),
                                              ([0.7, 1.3, 0.6], 2.2, 0.0), ([1.0, 1.0, 1.0], 1.8, 0.0)])
def test_gain_gamma_and_black_level_follow_the_formula(ctx, gain, gamma, black):
    """The full formula (black level), and its separable form (black 0: with pow, and without at 2.2)."""
    meshes, models = ball()
    out = [{"name": "p", "gain": gain, "gamma": gamma, "black_level": black}]
    plain = render(ctx, config(), meshes, models)
    graded = render(ctx, config(out), meshes, models)
    assert graded.output._passes["p/left"].colour_kind == (2 if black else 1)
    c = plain.image("left").astype(float) / 255
    expected = warp.present_colour(c, 1.0, gain, gamma, black)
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
                       capture_output=True, text=True, timeout=scaled(120), cwd=ROOT)  # fmt: skip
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


def test_blend_with_gain_and_gamma_follows_the_formula_with_the_weights(ctx):
    """Two outputs with blend, gain and gamma (black 0: the separable form, w^(1/gamma) stored)."""
    meshes, models = ball()
    size = (240, 128)
    regions = [[0.0, 0.0, 0.6, 1.0], [0.4, 0.0, 1.0, 1.0]]
    gain, gamma = [0.9, 1.0, 0.7], 2.5
    two = render(ctx, config([{"name": "a", "region": regions[0], "gain": gain, "gamma": gamma},
                              {"name": "b", "region": regions[1]}], resolution=size), meshes, models)  # fmt: skip
    assert two.output._passes["a/left"].steps == ["pass"]
    c = two.image("a/left").astype(float) / 255  # the region's own render
    w = warp.blend_weights(regions, 0, (144, 128), (3.0, 2.4))[::-1]  # rows top down
    expected = warp.present_colour(c, w, gain, gamma, 0.0)
    got = two.output.image("a", "left").astype(float) / 255
    assert np.abs(got - expected).max() <= 1 / 255 + 1e-6
    assert np.abs(got[:, 100:] - c[:, 100:]).max() > 0.1  # the ramp is there
    two.close()


def test_a_folded_keystone_draws_like_the_resampling_pass_and_is_black_outside_its_quad(ctx):
    """With blend and colour too: the warped mask of the fold against the pass's mask lookup."""
    from wall_node.gl.outputs import ProjectorOutputs

    meshes, models = ball()
    corners = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
    outputs = [{"name": "k", "region": [0.0, 0.0, 0.6, 1.0], "warp": corners, "gain": [0.9, 0.95, 1.0]},
               {"name": "m", "region": [0.4, 0.0, 1.0, 1.0]}]  # fmt: skip
    cfg = config(outputs, resolution=(400, 256), msaa=4)
    images = {}
    for fold in (True, False):
        r = render(ctx, cfg, meshes, models, output=ProjectorOutputs(cfg.wall("front"), fold=fold))
        assert r.output._passes["k/left"].folded is fold
        images[fold] = r.output.image("k", "left").astype(int)
        r.close()
    a, b = images[True], images[False]
    assert a.std() > 10
    # one renders in output pixels, the other resamples a render: close, not equal
    assert np.abs(a - b).mean() < 1.0 and np.percentile(np.abs(a - b), 99) <= 12, np.abs(a - b).mean()
    h, w = a.shape[:2]
    u, v = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    st = warp.apply_homography(np.linalg.inv(warp.keystone(corners)), np.stack([u, v], -1))[::-1]  # rows top down
    outside = ((st < -0.01) | (st > 1.01)).any(axis=-1)
    assert outside.sum() > 500 and a[outside].max() == 0  # black outside the quad


def test_a_folded_keystone_keeps_the_depth_order(ctx):
    """A ball in front of a wall-sized quad: folded, the ball still hides the quad behind it."""
    from wall_node.gl.outputs import ProjectorOutputs

    back = gs.quads([((-1.5, 0.0, -1.4), (3.0, 0, 0), (0, 2.4, 0))])
    objects = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL},
               {"name": "back", "mesh": "builtin:cube", "material": EMISSIVE}]  # fmt: skip
    corners = [[0.1, 0.05], [0.95, 0.0], [0.85, 1.0], [0.0, 0.9]]
    cfg = config([{"name": "k", "warp": corners}], objects=objects, resolution=(320, 256), msaa=4)
    imgs = {}
    for fold in (True, False):
        r = render(ctx, cfg, [sphere(4), back], [gs.translate(0.0, 1.3, -0.7, 0.5), np.eye(4)],
                   output=ProjectorOutputs(cfg.wall("front"), fold=fold))  # fmt: skip
        imgs[fold] = r.output.image("k", "left").astype(int)
        r.close()
    diff = np.abs(imgs[True] - imgs[False])
    assert imgs[True].std() > 10 and diff.mean() < 1.5 and np.percentile(diff, 99) <= 16, diff.mean()


def test_the_screen_protector_grid_lands_on_the_same_screen_points_when_the_keystone_is_folded(ctx):
    """The grid is placed per pixel through the (projective) image-to-screen map of the frustum."""
    from dataclasses import replace

    from wall_node.gl.outputs import ProjectorOutputs

    corners = [[0.1, 0.05], [0.95, 0.0], [0.85, 1.0], [0.0, 0.9]]
    cfg = config([{"name": "k", "warp": corners}], resolution=(320, 256), msaa=4,
                 objects=[{"name": "ball", "mesh": "builtin:sphere", "material": EMISSIVE}])  # fmt: skip
    cfg = replace(cfg, viewer=replace(cfg.viewer, protect_distance=2.0))  # the head is 1.8 m from the front
    imgs = {}
    for fold in (True, False):
        r = render(ctx, cfg, [sphere(2)], [gs.translate(0.0, -5.0, 0.0, 0.01)],
                   output=ProjectorOutputs(cfg.wall("front"), fold=fold))  # fmt: skip
        imgs[fold] = r.output.image("k", "left")[..., 0].astype(int)
        r.close()
    on = {k: v > 100 for k, v in imgs.items()}
    assert on[False].sum() > 2000, "the protector grid is not drawn"
    agree = (on[True] & on[False]).sum() / max(on[False].sum(), 1)
    assert agree > 0.8, agree
