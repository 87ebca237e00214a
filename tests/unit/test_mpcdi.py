"""VESA MPCDI packages (cave.projectors.mpcdi): both node layouts, the exact corner grid of a
cell-centred grid, write -> read round trips, and bad packages as one error line through
``cave check`` (``walls[1].outputs[0].warp: PACKAGE: ELEMENT ...``).

Packages are made by hand from the specification (tests/integration/mpcdi_spec.py), not by the
writer under test.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave import projectors as warp
from cave.config import dump_config, parse_config
from cave.projectors import mpcdi
from cave.projectors.warpmap import cell_centre_grid
from tests.integration import mpcdi_spec as spec
from tests.unit.test_outputs_inputs import BASE, KEYSTONE, assert_one_error, check, set_output, variant

H_INV = np.linalg.inv(warp.keystone(KEYSTONE))  # output (u, v) -> image (s, t) of KEYSTONE


def cell_sample(st: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """The reference: a cell-centred grid (node (i, j) at ((i + .5)/nx, (j + .5)/ny), row 0 at the
    bottom) bilinear between centres, held beyond the outer ones; NaN where a node of non-zero
    weight is NaN (a zero weight does not multiply)."""
    ny, nx = st.shape[:2]
    gx = np.clip(uv[..., 0] * nx - 0.5, 0.0, nx - 1.0)
    gy = np.clip(uv[..., 1] * ny - 0.5, 0.0, ny - 1.0)
    i0 = np.minimum(np.floor(gx).astype(int), nx - 2)
    j0 = np.minimum(np.floor(gy).astype(int), ny - 2)
    fx, fy = gx - i0, gy - j0
    out = np.zeros((*uv.shape[:-1], 2))
    for di, wx in ((0, 1 - fx), (1, fx)):
        for dj, wy in ((0, 1 - fy), (1, fy)):
            w = (wx * wy)[..., None]
            node = st[j0 + dj, i0 + di].astype(np.float64)
            out = out + np.where(w > 0, w * np.nan_to_num(node), 0.0)
            out[((w[..., 0] > 0) & np.isnan(node).any(axis=-1))] = np.nan
    return out


@pytest.mark.parametrize("shape", [(5, 7), (2, 2), (9, 3)])
def test_a_cell_centred_grid_is_exactly_its_corner_grid_of_2n_plus_1_nodes(shape):
    rng = np.random.default_rng(3)
    st = rng.uniform(0.0, 1.0, (*shape, 2)).astype(np.float32)
    st[1, 1] = np.nan  # a node without mapping
    corners = warp.corners_from_cell_centres(st)
    assert corners.shape == (2 * shape[0] + 1, 2 * shape[1] + 1, 2)
    assert np.array_equal(corners[1::2, 1::2], st, equal_nan=True)  # the odd nodes are the nodes, bit for bit
    uv = rng.uniform(0.0, 1.0, (20000, 2))
    uv[:200] = rng.uniform(0.0, 0.5 / max(shape), (200, 2))  # the held edges and corner
    a = cell_sample(st, uv)
    b = warp.WarpMesh(corners).sample(uv)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    assert np.isnan(a).any() and not np.isnan(a).all()
    ok = ~np.isnan(a)
    assert np.abs(a[ok] - b[ok]).max() < 2e-7  # float32 midpoints: equal to rounding


def test_one_node_across_is_a_constant():
    st = np.array([[[0.25, 0.75]]], np.float32)
    mesh = warp.WarpMesh(warp.corners_from_cell_centres(st))
    assert np.allclose(mesh.sample(np.random.default_rng(1).uniform(0, 1, (50, 2))), [0.25, 0.75])


def write(tmp_path, body: bytes, name: str = "cal.mpcdi") -> str:
    path = tmp_path / name
    path.write_bytes(body)
    return str(path)


def test_vesa_layout_first_stored_row_is_the_top_and_nodes_sit_at_cell_centres(tmp_path):
    nx, ny = 6, 4
    data = np.zeros((ny, nx, 3), np.float32)
    for r in range(ny):
        for i in range(nx):
            data[r, i] = (0.1 + 0.1 * i, 0.1 + 0.2 * r, 0.0)  # y grows down the stored rows
    members = {"mpcdi.xml": spec.mpcdi_xml(spec.region_xml("r", (60, 40), (0, 0, 1, 1)), spec.fileset_xml("r")),
               "warp.pfm": spec.pfm(data)}  # fmt: skip
    region = warp.read_package(write(tmp_path, spec.package(members)), "r")
    mesh = region.mesh
    for r in range(ny):
        for i in range(nx):
            uv = ((i + 0.5) / nx, 1.0 - (r + 0.5) / ny)  # stored row 0 at the top
            s, t = mesh.sample(np.array(uv))
            assert (s, t) == pytest.approx((data[r, i, 0], 1.0 - data[r, i, 1]), abs=1e-6)
    # held beyond the outer centres: the framebuffer's top-left corner shows node (0, 0)
    assert tuple(mesh.sample(np.array([0.0, 1.0]))) == pytest.approx((0.1, 0.9), abs=1e-6)
    cave = warp.read_package(write(tmp_path, spec.package(members)), "r", layout="cave")
    bare = tmp_path / "w.pfm"
    bare.write_bytes(members["warp.pfm"])
    assert np.array_equal(cave.mesh.st, warp.read_warp_map(bare).st)  # layout cave: the bare PFM reading
    assert np.array_equal(mesh.st, warp.read_warp_map(bare, "mpcdi").st)  # and a bare PFM read as VESA's


@pytest.mark.parametrize("res", ["xResolution", "XResolution", "Xresolution"])
def test_attribute_spellings_of_the_writers_are_all_read(tmp_path, res):
    body = spec.one_region("front_a", H_INV, res=res)
    region = warp.read_package(write(tmp_path, body), "front_a")
    assert region.size == (1280, 1024) and region.buffer_size == (1400, 1120)
    assert region.wall_region == (0.0, 0.0, 0.6, 1.0)


def test_the_package_warp_is_the_keystone_at_the_nodes_in_both_layouts(tmp_path):
    for layout, n in (("mpcdi", (33, 27)), ("cave", (33, 27))):
        region = warp.read_package(write(tmp_path, spec.one_region("front_a", H_INV, n=n, layout=layout)),
                                   "front_a", layout)  # fmt: skip
        uv = cell_centre_grid(n) if layout == "mpcdi" else np.stack(
            np.meshgrid(np.linspace(0, 1, n[0]), np.linspace(0, 1, n[1])), axis=-1)  # fmt: skip
        assert np.abs(region.mesh.sample(uv) - warp.apply_homography(H_INV, uv)).max() < 1e-6


def test_write_then_read_is_exact(tmp_path):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    cfg = parse_config(data, base=tmp_path)
    wall = cfg.walls[1]
    path = tmp_path / "front.mpcdi"
    ids = warp.write_package(path, wall, nodes=(40, 32))
    assert ids == ["front_a", "front_b"]
    from PIL import Image

    from wall_node.gl.present import warp_weights

    for plan in warp.plan_outputs(wall):
        region = warp.read_package(path, plan.name)
        assert region.size == plan.size and region.wall_region == pytest.approx(plan.region, abs=1e-15)
        # the nodes: the warp at the cell centres, top row first, (s, 1 - t, 0), bit for bit
        st = mpcdi.image_points(plan, cell_centre_grid((40, 32)))[::-1]
        want = np.stack([st[..., 0], 1.0 - st[..., 1], np.zeros(st.shape[:2])], axis=-1).astype(np.float32)
        assert np.array_equal(region.nodes, want)
        got = region.mesh.st[1::2, 1::2]  # the odd nodes of the corner grid: the stored ones
        assert np.array_equal(got[..., 0], region.nodes[::-1, :, 0])
        assert np.array_equal(got[..., 1], (1.0 - region.nodes[::-1, :, 1]).astype(np.float32))
        # the alpha map: the blend weights over the output's pixels, within 1/255 after its gamma
        assert region.alpha is not None and region.alpha.gamma == 2.2
        with Image.open(io.BytesIO(region.alpha.png)) as img:
            value = np.asarray(img, dtype=np.float64)[::-1] / 65535.0
        light = value**2.2
        w, h = plan.size
        u, v = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
        pst = mpcdi.image_points(plan, np.stack([u, v], axis=-1))
        inside = ((pst >= 0) & (pst <= 1)).all(axis=-1)
        expect = warp_weights(plan.weights(plan.size), plan.to_image, plan.size)
        assert np.abs(light - expect)[inside].max() <= 1 / 255
        assert (light[~inside] == 0).all()
        assert region.beta is not None  # black 0.004 where the output overlaps no other
        with Image.open(io.BytesIO(region.beta.png)) as img:
            beta = np.asarray(img, dtype=np.float64)[::-1] / 65535.0
        assert set(np.round(np.unique(beta) * 65535).astype(int)) <= {0, round(0.004 * 65535)}


def test_a_package_region_in_the_config_reads_dumps_and_plans(tmp_path, capsys):
    pkg = write(tmp_path, spec.one_region("front_a", H_INV))
    path = variant(tmp_path, set_output(0, "warp", {"mpcdi": pkg, "region": "front_a"}))
    rc, err, out = check(capsys, path)
    assert rc == 0, err
    assert "mpcdi:front_a" in out
    cfg = parse_config(yaml.safe_load(Path(path).read_text()), base=tmp_path)
    w = cfg.walls[1].outputs[0].warp
    assert w == warp.MpcdiRegion(pkg, "front_a", "mpcdi")
    again = parse_config(yaml.safe_load(dump_config(cfg)), base=tmp_path)
    assert again.walls[1].outputs[0].warp == w
    bare = tmp_path / "w.pfm"
    bare.write_bytes(zipfile.ZipFile(pkg).read("warp.pfm"))
    path = variant(tmp_path, set_output(0, "warp", {"map": str(bare), "layout": "mpcdi"}))
    cfg = parse_config(yaml.safe_load(Path(path).read_text()), base=tmp_path)
    assert cfg.walls[1].outputs[0].warp == warp.WarpMap(str(bare), "mpcdi")
    assert parse_config(yaml.safe_load(dump_config(cfg)), base=tmp_path).walls[1].outputs[0].warp.layout == "mpcdi"
    plan = warp.plan_outputs(cfg.walls[1])[0]
    assert plan.mesh is not None and plan.mesh.size == (67, 55)  # 2n + 1 corner nodes of 33 x 27


# --------------------------------------------------------------------------------------------
# Bad packages: one line, naming the key, the package and the element
# --------------------------------------------------------------------------------------------

GOOD_NODES = spec.pfm(spec.vesa_nodes(H_INV, (8, 6)))
REGION = spec.region_xml("front_a", (1280, 1024), (0, 0, 0.6, 1))
FILESET = spec.fileset_xml("front_a")


def members(xml=None, **extra):
    body = {"mpcdi.xml": xml if xml is not None else spec.mpcdi_xml(REGION, FILESET), "warp.pfm": GOOD_NODES}
    body.update(extra)
    return {k: v for k, v in body.items() if v is not None}


BAD = [
    ("missing", None, "does not exist"),
    ("not a zip", b"PK\x03\x04 this is no zip", "not a zip file"),
    ("no xml", spec.package({"warp.pfm": GOOD_NODES}), "no mpcdi.xml"),
    ("broken xml", spec.package(members("<MPCDI profile='2d'><display>")), "mpcdi.xml is not well-formed"),
    ("root", spec.package(members("<mpacs/>")), "the root element is <mpacs>"),
    ("profile", spec.package(members(spec.mpcdi_xml(REGION, FILESET, profile="3d"))), "profile='3d'"),
    ("no region", spec.package(members(spec.mpcdi_xml(spec.region_xml("other", (1280, 1024), (0, 0, 1, 1)),
                                                      FILESET))), "no <region id='front_a'>"),  # fmt: skip
    ("outside", spec.package(members(spec.mpcdi_xml(spec.region_xml("front_a", (1280, 1024), (0.5, 0, 0.6, 1)),
                                                    FILESET))), "lies outside its buffer"),  # fmt: skip
    ("empty", spec.package(members(spec.mpcdi_xml(spec.region_xml("front_a", (1280, 1024), (0, 0, 0, 1)),
                                                  FILESET))), "<region id='front_a'> is empty"),  # fmt: skip
    ("no attribute", spec.package(members(spec.mpcdi_xml(REGION.replace('x="0"', ""), FILESET))),
     "<region id='front_a'> has no x attribute"),
    ("huge region", spec.package(members(spec.mpcdi_xml(spec.region_xml("front_a", (99999, 1024), (0, 0, .6, 1)),
                                                        FILESET))), "xResolution='99999'"),  # fmt: skip
    ("no fileset", spec.package(members(spec.mpcdi_xml(REGION, ""))), "no <fileset region='front_a'>"),
    ("no warp file", spec.package(members(**{"warp.pfm": None})),
     "<fileset region='front_a'> <geometryWarpFile> names 'warp.pfm', which is not in the package"),
    ("cubic", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", interpolation="cubic")))),
     "<interpolation>cubic</interpolation> is not supported"),
    ("short pfm", spec.package(members(**{"warp.pfm": GOOD_NODES[:-40]})), "warp.pfm (<geometryWarpFile> of region 'front_a'): PFM data too short"),
    ("long pfm", spec.package(members(**{"warp.pfm": GOOD_NODES + b"\0" * 12})), "PFM data too long"),
    ("grey pfm", spec.package(members(**{"warp.pfm": spec.pfm(np.zeros((6, 8, 1)))})), "3-channel PFM"),
    ("huge pfm", spec.package(members(**{"warp.pfm": b"PF\n20000 20000\n-1\n" + b"\0" * 64})), "bad PFM header"),
    ("zero pfm", spec.package(members(**{"warp.pfm": spec.pfm(np.zeros((6, 8, 3)))})), "one line or point"),
    ("no alpha", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", alpha="a.png")))),
     "<alphaMap> names 'a.png', which is not in the package"),
    ("rgb alpha", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", alpha="a.png")),
                                       **{"a.png": spec.png_grey(np.ones((8, 10)), 8, 2)})), "RGB, 8 bit"),  # fmt: skip
    ("alpha depth", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", alpha="a.png", depth=16)),
                                         **{"a.png": spec.png_grey(np.ones((8, 10)), 8)})),
     "<bitDepth>16</bitDepth> does not match a.png"),  # fmt: skip
    ("alpha shape", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", alpha="a.png")),
                                         **{"a.png": spec.png_grey(np.ones((10, 10)), 8)})),
     "not the shape of its region"),  # fmt: skip
    ("beta not png", spec.package(members(spec.mpcdi_xml(REGION, spec.fileset_xml("front_a", beta="b.png")),
                                          **{"b.png": b"GIF89a"})), "the betaMap is not a PNG"),  # fmt: skip
    ("entities", spec.package(members('<?xml version="1.0"?><!DOCTYPE MPCDI [<!ENTITY a "aaaaaaaaaa">'
                                      '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]><MPCDI>&b;</MPCDI>')),
     "declares a DTD or entities"),  # fmt: skip
    ("utf-16", spec.package(members('<?xml version="1.0" encoding="UTF-16"?><!DOCTYPE MPCDI [<!ENTITY a "a">]>'
                                    '<MPCDI>&a;</MPCDI>'.encode("utf-16"))), "is not UTF-8"),  # fmt: skip
]


@pytest.mark.parametrize("body, why", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_a_bad_package_is_one_error_naming_the_key_the_file_and_the_element(tmp_path, capsys, body, why):
    pkg = str(tmp_path / "cal.mpcdi") if body is None else write(tmp_path, body)
    assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", {"mpcdi": pkg, "region": "front_a"})),
                     "walls[1].outputs[0].warp", pkg, why)  # fmt: skip


def test_a_package_over_the_size_limit_is_refused_before_it_is_unpacked(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(mpcdi, "MAX_TOTAL_BYTES", 1 << 20)
    pkg = write(tmp_path, spec.package(members(**{"pad.bin": b"\0" * (2 << 20)})))  # 2 MiB of zeros: 2 kB zipped
    assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", {"mpcdi": pkg, "region": "front_a"})),
                     "walls[1].outputs[0].warp", pkg, "uncompressed, more than 1048576")  # fmt: skip


@pytest.mark.parametrize("value, where, why", [
    ({"mpcdi": "cal.mpcdi"}, "warp.region", "expected the id of a region"),
    ({"mpcdi": "cal.mpcdi", "region": "front_a", "layout": "vesa"}, "warp.layout", "expected one of cave, mpcdi"),
    ({"mpcdi": "cal.mpcdi", "regoin": "front_a"}, "warp", "unknown key(s) regoin"),
    ({"map": 3}, "warp.map", "expected a file path"),
    ({"file": "x.pfm"}, "warp", "a warp mapping is"),
])  # fmt: skip
def test_bad_warp_mappings_are_one_error(tmp_path, capsys, value, where, why):
    write(tmp_path, spec.package(members()))
    assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", value)), f"walls[1].outputs[0].{where}", why)


def test_cave_pattern_exports_the_walls_as_packages_the_config_reads(tmp_path, capsys):
    from tools.pattern import main

    def small(data):
        for o in data["walls"][1]["outputs"]:
            o["resolution"] = [128, 96]

    cfg_path = variant(tmp_path, small)
    assert main(["--config", cfg_path, "--export-mpcdi", str(tmp_path / "out")]) == 0
    pkg = tmp_path / "out" / "front.mpcdi"
    assert str(pkg) in capsys.readouterr().out
    for name in ("front_a", "front_b"):
        region = warp.read_package(pkg, name)
        assert region.size == (128, 96) and region.nodes.shape == (96, 128, 3)

    def packaged(data):
        small(data)
        for o in data["walls"][1]["outputs"]:
            o.update(warp={"mpcdi": str(pkg), "region": o["name"]}, mirror="none", black_level=0.0)

    path = variant(tmp_path, packaged)
    rc, err, _ = check(capsys, path)
    assert rc == 0, err
