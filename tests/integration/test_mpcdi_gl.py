"""MPCDI packages through the real renderer (headless EGL): a package made by hand from the
specification draws as the equivalent keystone or PFM config, in both node layouts; its alpha and
beta maps draw as the equivalent blend and black level; a wall written as a package and read back
draws as the wall.
"""

from __future__ import annotations

import numpy as np
import pytest

from cave import projectors as warp
from tests.integration import mpcdi_spec as spec
from tests.integration.test_outputs import METAL, ball, config, render

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

CORNERS = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
TO_IMAGE = np.linalg.inv(warp.keystone(CORNERS))
OBJECTS = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]


def images(ctx, outputs, tmp_path, fold=True, resolution=(160, 128), names=("k",)):
    from wall_node.gl.outputs import ProjectorOutputs

    cfg = config(outputs, objects=OBJECTS, tmp=tmp_path, resolution=resolution)
    meshes, models = ball()
    r = render(ctx, cfg, meshes, models, output=ProjectorOutputs(cfg.wall("front"), fold=fold))
    out = {(n, eye): r.output.image(n, eye).astype(int) for n in names for eye in ("left", "right")}
    passes = {n: r.output._passes[f"{n}/left"] for n in names}
    r.close()
    return out, passes


def same(a: dict, b: dict) -> None:
    for key in a:
        assert a[key].std() > 10, key  # a real picture
        assert np.array_equal(a[key], b[key]), (key, np.abs(a[key] - b[key]).max())


def test_a_vesa_package_with_a_node_per_pixel_draws_as_its_keystone(ctx, tmp_path):
    """Nodes at the pixel centres (VESA's layout: the top row first) hold the homography there."""
    (tmp_path / "k.mpcdi").write_bytes(spec.one_region("k", TO_IMAGE, n=(160, 128), size=(160, 128), rect=(0, 0, 1, 1)))
    key, _ = images(ctx, [{"name": "k", "warp": CORNERS}], tmp_path, fold=False)  # the resampling pass
    pkg, passes = images(ctx, [{"name": "k", "warp": {"mpcdi": "k.mpcdi", "region": "k"}}], tmp_path)
    assert passes["k"].geometry == 2
    for k in key:
        d = np.abs(key[k] - pkg[k])
        assert key[k].std() > 10
        # float32 image points from the mesh texture vs the shader's homography: at most one level
        assert d.max() <= 1 and (d == 0).mean() > 0.99, (d.max(), (d == 0).mean())
    folded, _ = images(ctx, [{"name": "k", "warp": CORNERS}], tmp_path, fold=True)
    for k in key:  # and as the folded keystone (rendered straight in output pixels): as close as the resampling
        d = np.abs(folded[k] - pkg[k])
        assert d.mean() < 1.0 and np.percentile(d, 99) <= 12


@pytest.mark.parametrize("layout", ["mpcdi", "cave"])
def test_a_package_draws_bit_for_bit_as_the_bare_pfm_config_of_its_warp_file(ctx, tmp_path, layout):
    body = spec.one_region("k", TO_IMAGE, n=(33, 27), size=(160, 128), rect=(0, 0, 1, 1), layout=layout)
    (tmp_path / "k.mpcdi").write_bytes(body)
    import zipfile

    (tmp_path / "k.pfm").write_bytes(zipfile.ZipFile(tmp_path / "k.mpcdi").read("warp.pfm"))
    pkg, _ = images(ctx, [{"name": "k", "warp": {"mpcdi": "k.mpcdi", "region": "k", "layout": layout}}], tmp_path)
    bare, _ = images(ctx, [{"name": "k", "warp": {"map": "k.pfm", "layout": layout}}], tmp_path)
    same(pkg, bare)
    if layout == "cave":  # the bare string: this project's own layout
        same(pkg, images(ctx, [{"name": "k", "warp": "k.pfm"}], tmp_path)[0])
    else:  # VESA's grid is its corner grid of 2n + 1 nodes, written in this project's layout
        mesh = warp.read_package(tmp_path / "k.mpcdi", "k").mesh
        assert mesh.size == (67, 55)
        warp.write_warp_map(tmp_path / "corners.pfm", mesh)
        same(pkg, images(ctx, [{"name": "k", "warp": "corners.pfm"}], tmp_path)[0])
    key, _ = images(ctx, [{"name": "k", "warp": CORNERS}], tmp_path, fold=False)
    for k in key:  # bilinear between 33 x 27 nodes is not the projective map: small, bounded
        d = np.abs(key[k] - pkg[k])
        assert d.mean() < 1.0 and np.percentile(d, 99) <= 12


def test_the_package_read_in_the_wrong_layout_is_upside_down(ctx, tmp_path):
    """The orientation matters: VESA nodes read as this project's are flipped (the issue's worry)."""
    (tmp_path / "k.mpcdi").write_bytes(spec.one_region("k", np.eye(3), n=(160, 128), size=(160, 128), rect=(0, 0, 1, 1)))
    right, _ = images(ctx, [{"name": "k", "warp": {"mpcdi": "k.mpcdi", "region": "k"}}], tmp_path)
    wrong, _ = images(ctx, [{"name": "k", "warp": {"mpcdi": "k.mpcdi", "region": "k", "layout": "cave"}}], tmp_path)
    plain, _ = images(ctx, [{"name": "k"}], tmp_path)
    same(right, plain)  # VESA's identity at the pixel centres: the image, bit for bit
    for k in plain:
        assert np.abs(wrong[k] - plain[k][::-1]).mean() < 2.0  # flipped (and half a node off: resampled)
        assert np.abs(wrong[k] - plain[k]).mean() > 5.0


def test_alpha_and_beta_maps_draw_as_the_blend_and_black_level_they_hold(ctx, tmp_path):
    size = (240, 128)
    regions = [[0.0, 0.0, 0.6, 1.0], [0.4, 0.0, 1.0, 1.0]]  # 144 pixels each, 48 overlapping
    black = 0.02
    outputs, packaged = [], []
    for i, (name, reg) in enumerate(zip("ab", regions)):
        w = warp.blend_weights(regions, i, (144, 128), (3.0, 2.4))  # rows bottom up: over the output (identity)
        beta = np.where(w >= warp.NO_OVERLAP, black, 0.0)
        rect = (reg[0], 1 - reg[3], reg[2] - reg[0], reg[3] - reg[1])
        (tmp_path / f"{name}.mpcdi").write_bytes(spec.one_region(name, np.eye(3), n=(144, 128), size=(144, 128),
                                                                 rect=rect, alpha=w, beta=beta))  # fmt: skip
        outputs.append({"name": name, "region": reg, "black_level": black, "gamma": 2.4, "gain": [0.9, 1.0, 0.8]})
        packaged.append({**outputs[-1], "black_level": 0.0, "warp": {"mpcdi": f"{name}.mpcdi", "region": name}})
    want, _ = images(ctx, outputs, tmp_path, resolution=size, names=("a", "b"))
    got, passes = images(ctx, packaged, tmp_path, resolution=size, names=("a", "b"))
    assert passes["a"].colour_kind == 2 and passes["a"]._beta is not None and passes["a"]._mask is not None
    for k in want:
        d = np.abs(want[k] - got[k])
        assert want[k].std() > 10
        assert d.max() <= 1, d.max()  # 16-bit maps, float rounding: within one level


def test_a_wall_written_as_a_package_and_read_back_draws_as_the_wall(ctx, tmp_path):
    size = (240, 128)
    outputs = [{"name": "a", "region": [0.0, 0.0, 0.6, 1.0], "warp": CORNERS, "black_level": 0.01},
               {"name": "b", "region": [0.4, 0.0, 1.0, 1.0], "warp": [[0.01, 0.03], [0.98, 0.0], [1.0, 0.97],
                                                                     [0.03, 0.99]], "mirror": "x", "black_level": 0.01}]  # fmt: skip
    cfg = config(outputs, objects=OBJECTS, tmp=tmp_path, resolution=size)
    assert warp.write_package(tmp_path / "wall.mpcdi", cfg.wall("front")) == ["a", "b"]
    packaged = [{"name": o["name"], "region": o["region"], "warp": {"mpcdi": "wall.mpcdi", "region": o["name"]}}
                for o in outputs]  # fmt: skip
    want, _ = images(ctx, outputs, tmp_path, fold=False, resolution=size, names=("a", "b"))
    got, _ = images(ctx, packaged, tmp_path, resolution=size, names=("a", "b"))
    for k in want:
        d = np.abs(want[k] - got[k])
        assert want[k].std() > 10
        # one node per pixel; the blend weights resampled once into the output's pixels
        assert d.max() <= 2 and (d == 0).mean() > 0.98, (k, d.max(), (d == 0).mean())
