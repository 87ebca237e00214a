"""cave.projectors without GL: regions and their frusta, the DLT homography, warp maps, blend and colour."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from cave import projectors as warp
from cave.config import ConfigError, parse_config
from cave.geometry.projection import off_axis_basis
from cave.geometry.screens import screen_basis
from tests.integration.helpers import ROOT

FRONT = screen_basis([-1.5, 0, -1.5], [1.5, 0, -1.5], [-1.5, 2.4, -1.5])
FLOOR = screen_basis([-1.5, 0, 1.5], [1.5, 0, 1.5], [-1.5, 0, -1.5])


@pytest.mark.parametrize("basis", [FRONT, FLOOR])
@pytest.mark.parametrize("region", [(0, 0, 1, 1), (0.4, 0.1, 1.0, 0.7), (0.0, 0.55, 0.3, 1.0)])
def test_the_crop_of_the_walls_projection_is_the_off_axis_frustum_of_the_region(basis, region):
    eye = np.array([0.21, 1.63, 0.34])
    wall_p, wall_v = off_axis_basis(basis, eye, 0.05, 100.0)
    p, v = warp.region_frustum(basis, region, eye, 0.05, 100.0)
    assert np.allclose(v, wall_v, atol=1e-12)
    assert np.allclose(warp.crop_matrix(region) @ wall_p, p, atol=1e-9)
    # and the region's corners land on the corners of its clip square
    pa, pb, pc = warp.region_corners(basis, region)
    for corner, ndc in ((pa, (-1, -1)), (pb, (1, -1)), (pc, (-1, 1))):
        clip = p @ v @ np.r_[corner, 1.0]
        assert np.allclose(clip[:2] / clip[3], ndc, atol=1e-9)


def test_regions_that_are_empty_or_not_numbers_are_refused():
    for bad in ((0.5, 0, 0.5, 1), (0, 0, 1), ("a", 0, 1, 1), (0, float("nan"), 1, 1)):
        with pytest.raises(warp.WarpError):
            warp.check_region(bad)


def test_coverage_is_exact_and_names_overlaps_and_outsiders():
    cov = warp.coverage([(0, 0, 0.6, 1), (0.4, 0, 1, 1)])
    assert cov.uncovered == 0 and cov.outside == ()
    assert cov.overlaps == ((0, 1, (0.4, 0, 0.6, 1)),)
    cov = warp.coverage([(0, 0, 0.5, 1), (0.6, 0, 1, 0.5)])
    assert cov.uncovered == pytest.approx(0.1 * 1 + 0.4 * 0.5)
    assert warp.coverage([(0, 0, 1.2, 1)]).outside == (0,)


def test_the_dlt_homography_maps_the_four_corners_and_is_projective():
    rng = np.random.default_rng(3)
    for _ in range(20):
        dst = warp.UNIT_CORNERS + rng.uniform(-0.15, 0.15, (4, 2))
        h = warp.keystone(dst)
        assert np.allclose(warp.apply_homography(h, warp.UNIT_CORNERS), dst, atol=1e-12)
        # lines stay lines: the centre goes to the intersection of the mapped diagonals
        a, b, c, d = dst
        t = np.linalg.solve(np.c_[c - a, b - d], b - a)[0]
        assert np.allclose(warp.apply_homography(h, [[0.5, 0.5]])[0], a + t * (c - a), atol=1e-12)
    known = np.array([[1.2, 0.1, 0.05], [-0.05, 0.9, 0.02], [0.1, -0.2, 1.0]])
    src = np.array([[0.1, 0.2], [0.8, 0.1], [0.9, 0.7], [0.2, 0.9]])
    assert np.allclose(warp.homography(src, warp.apply_homography(known, src)), known, atol=1e-10)


def test_degenerate_corners_are_refused_in_one_line():
    with pytest.raises(warp.WarpError, match="one line"):
        warp.keystone([[0, 0], [0.5, 0.5], [1, 1], [0, 1]])
    with pytest.raises(warp.WarpError, match="four point pairs"):
        warp.keystone([[0, 0], [1, 0], [1, 1]])


def test_mirror_and_keystone_compose_into_output_to_image():
    h = warp.keystone([[0.1, 0.0], [1.0, 0.05], [0.95, 1.0], [0.0, 0.9]])
    m = warp.output_to_image(h, mirror_x=True)
    uv = np.array([[0.3, 0.6]])
    expected = warp.apply_homography(np.linalg.inv(h), [[1 - 0.3, 0.6]])
    assert np.allclose(warp.apply_homography(m, uv), expected)
    assert np.allclose(warp.output_to_image(None), np.eye(3))


def test_a_warp_map_round_trips_through_an_mpcdi_pfm_file(tmp_path):
    h = warp.keystone([[0.05, 0.02], [0.97, 0.0], [0.9, 1.0], [0.0, 0.95]])
    mesh = warp.mesh_from_homography(h, (17, 9))
    st = mesh.st.copy()
    st[0, 0] = np.nan  # an invalid node stays invalid
    mesh = warp.WarpMesh(st)
    path = tmp_path / "w.pfm"
    warp.write_warp_map(path, mesh)
    raw = path.read_bytes()
    assert raw.startswith(b"PF\n17 9\n-1.0\n") and len(raw) == len(b"PF\n17 9\n-1.0\n") + 17 * 9 * 12
    back = warp.read_warp_map(path)
    assert back.size == (17, 9)
    assert np.array_equal(np.isnan(back.st), np.isnan(mesh.st))
    assert np.allclose(np.nan_to_num(back.st), np.nan_to_num(mesh.st), atol=1e-6)  # 1 - t in float32
    # MPCDI's y runs down: the node at the top-left of the output holds y = 1 - t
    data = warp.read_pfm(path)
    assert data[-1, 1, 1] == pytest.approx(1.0 - mesh.st[-1, 1, 1], abs=1e-6)


def test_a_big_endian_pfm_reads_the_same(tmp_path):
    data = np.arange(2 * 3 * 3, dtype=np.float32).reshape(2, 3, 3)
    path = tmp_path / "be.pfm"
    path.write_bytes(b"PF\n3 2\n1.0\n" + data.astype(">f4").tobytes())
    assert np.array_equal(warp.read_pfm(path), data)


@pytest.mark.parametrize("content, why", [(b"P6\n1 1\n255\n", "not a PFM"), (b"PF\n2 2\n-1.0\n" + bytes(8), "too short"),
                                          (b"PF\n0 2\n-1.0\n", "bad PFM header"), (b"PF\n2", "ends early")])  # fmt: skip
def test_bad_warp_maps_give_one_line_naming_the_file(tmp_path, content, why):
    path = tmp_path / "bad.pfm"
    path.write_bytes(content)
    with pytest.raises(warp.WarpError, match=why) as err:
        warp.read_warp_map(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_the_mesh_samples_its_homography_between_nodes():
    h = warp.keystone([[0.05, 0.02], [0.97, 0.0], [0.9, 1.0], [0.0, 0.95]])
    mesh = warp.mesh_from_homography(h, (65, 65))
    uv = np.random.default_rng(1).uniform(0.05, 0.95, (200, 2))
    exact = warp.apply_homography(np.linalg.inv(h), uv)
    assert np.abs(mesh.sample(uv) - exact).max() < 2e-4


def test_auto_blend_weights_sum_to_one_in_the_overlap_and_are_one_outside():
    regions = [(0, 0, 0.6, 1), (0.4, 0, 1, 1)]
    wa = warp.blend_weights(regions, 0, (144, 10), (3.0, 2.4))
    wb = warp.blend_weights(regions, 1, (144, 10), (3.0, 2.4))
    assert np.all(wa[:, :96] == 1.0) and np.all(wb[:, 48:] == 1.0)
    assert np.allclose(wa[:, 96:] + wb[:, :48], 1.0)
    assert np.all(np.diff(wa[0, 96:]) < 0)  # a ramp down across the overlap
    x = (np.arange(96, 144) + 0.5) / 144 * 0.6  # pixel centres, wall fractions
    assert np.allclose(wa[0, 96:], (0.6 - x) / 0.2)  # linear in light across the 0.2-wide overlap
    curved = warp.blend_weights(regions, 0, (144, 10), (3.0, 2.4), exponent=2.0)
    curved_b = warp.blend_weights(regions, 1, (144, 10), (3.0, 2.4), exponent=2.0)
    assert np.allclose(curved[:, 96:] + curved_b[:, :48], 1.0)
    assert not np.allclose(curved, wa)


def test_a_lone_output_has_no_blend_and_two_stacked_ones_share_the_light():
    assert np.all(warp.blend_weights([(0, 0, 1, 1)], 0, (8, 4)) == 1.0)
    assert np.allclose(warp.blend_weights([(0, 0, 1, 1), (0, 0, 1, 1)], 1, (8, 4)), 0.5)


def test_the_colour_formula_is_the_identity_by_default_and_matches_in_light():
    c = np.random.default_rng(2).uniform(0, 1, (50, 3))
    assert np.allclose(warp.present_colour(c), c)
    # a projector of gamma 2.4 gets values that make it emit the reference light
    v = warp.present_colour(c, gamma=2.4)
    assert np.allclose(v ** 2.4, c ** 2.2)
    # half weight: half the light; black only where the output is alone
    assert np.allclose(warp.present_colour(c, 0.5) ** 2.2, 0.5 * c ** 2.2)
    assert np.allclose(warp.present_colour(np.zeros(3), 1.0, black=0.02) ** 2.2, 0.02)
    assert np.allclose(warp.present_colour(np.zeros(3), 0.5, black=0.02), 0.0)


def _config(outputs, tmp_path=None):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"][1]["outputs"] = outputs
    return parse_config(data, base=tmp_path or ROOT / "config")


def test_outputs_are_read_and_planned():
    cfg = _config([{"name": "a", "region": [0, 0, 0.6, 1], "warp": [[0, 0], [1, 0], [1, 1], [0, 1]]},
                   {"name": "b", "region": [0.4, 0, 1, 1], "mirror": "x", "gain": [0.9, 1, 1]}])  # fmt: skip
    wall = cfg.wall("front")
    plans = warp.plan_outputs(wall)
    assert [p.name for p in plans] == ["a", "b"]
    assert plans[0].size == (840, 1120) and plans[0].to_image is None  # the identity keystone is no warp
    assert plans[1].to_image is not None and plans[1].mirror == (True, False)
    assert warp.plan_outputs(cfg.wall("left"))[0].name == warp.WHOLE_WALL


def test_a_warp_is_one_of_three_variants_and_is_written_back_in_its_yaml_form(tmp_path):
    """``outputs[].warp``: keystone corners -> Keystone, a path -> WarpMap (resolved against the
    config's folder), "" / null / absent -> None; dump_config writes each back as it was read."""
    from cave.config import Keystone, WarpMap, config_data, dump_config

    mesh = warp.mesh_from_homography(np.eye(3), (5, 4))
    warp.write_warp_map(tmp_path / "m.pfm", mesh)
    corners = [[0.01, 0.0], [1.0, 0.02], [0.98, 1.0], [0.0, 0.97]]
    cfg = _config([{"name": "k", "region": [0, 0, 0.4, 1], "warp": corners},
                   {"name": "m", "region": [0.3, 0, 0.7, 1], "warp": "m.pfm"},
                   {"name": "e", "region": [0.6, 0, 0.8, 1], "warp": ""},
                   {"name": "n", "region": [0.7, 0, 0.9, 1], "warp": None},
                   {"name": "a", "region": [0.8, 0, 1, 1]}], tmp_path)  # fmt: skip
    k, m, *none = cfg.wall("front").outputs
    assert k.warp == Keystone(tuple(tuple(c) for c in corners))
    assert m.warp == WarpMap(str(tmp_path / "m.pfm"))
    assert [o.warp for o in none] == [None, None, None]
    written = config_data(cfg)["walls"][1]["outputs"]
    assert [o["warp"] for o in written] == [corners, str(tmp_path / "m.pfm"), "", "", ""]
    again = parse_config(yaml.safe_load(dump_config(cfg)), base=tmp_path)
    assert again.wall("front").outputs == cfg.wall("front").outputs
    plans = warp.plan_outputs(cfg.wall("front"))
    assert plans[0].to_image is not None and plans[0].mesh is None
    assert plans[1].mesh is not None and plans[1].to_image is None
    assert all(p.mesh is None and p.to_image is None for p in plans[2:])


def test_the_reference_names_the_warp_variants():
    from tools.reference import rows

    row = next(r for _, _, table in rows() for r in table if r.path == "walls[].outputs[].warp")
    assert row.type == ("keystone: list of 4 [u, v] or warp map: text (PFM path) or {map: PFM path, layout: cave | "
                        "mpcdi} or MPCDI package: {mpcdi: FILE.mpcdi, region: ID, layout: mpcdi | cave} or null")
    assert row.default == '`""`'


@pytest.mark.parametrize("outputs, message", [
    ([{"name": "a", "region": [0, 0, 0.5, 1]}], "uncovered"),
    ([{"name": "a", "region": [0, 0, 1.2, 1]}], "outputs[0].region: values must be within [0.0, 1.0]"),
    ([{"name": "a", "region": [0.5, 0, 0.5, 1]}], "empty region"),
    ([{"name": "a"}, {"name": "a"}], "duplicate output name"),
    ([{"name": "a", "warp": [[0, 0], [1, 1]]}], "expected four [u, v] corners"),
    ([{"name": "a", "warp": [[0, 0], [0.5, 0.5], [1, 1], [0, 1]]}], "one line"),
    ([{"name": "a", "warp": "missing.pfm"}], "cannot read the warp map"),
    ([{"name": "a", "blend": "missing.png"}], "blend mask"),
    ([{"name": "a", "mirror": "z"}], "expected one of none, x, y, xy"),
])  # fmt: skip
def test_bad_outputs_give_one_error_line_naming_the_key(outputs, message):
    with pytest.raises(ConfigError) as err:
        _config(outputs)
    assert len(err.value.errors) == 1, err.value.errors
    assert message in err.value.errors[0] and "walls[1].outputs" in err.value.errors[0]


def test_the_folded_projection_moves_ndc_by_the_keystone_and_keeps_the_depth_range():
    present = pytest.importorskip("wall_node.gl.present")  # maths only: no GL context is made
    corners = [[0.06, 0.03], [0.97, 0.0], [0.9, 0.98], [0.02, 0.92]]
    h = warp.keystone(corners)
    f = present.fold_matrix(h)
    p, _ = off_axis_basis(FRONT, np.array([0.2, 1.6, 0.3]), 0.05, 100.0)
    rng = np.random.default_rng(5)
    ndc = rng.uniform(-1, 1, (200, 2))
    z = rng.uniform(-1, 1, 200)
    w = rng.uniform(0.1, 50.0, 200)
    clip = np.c_[ndc * w[:, None], z * w, w]  # points inside the pre-warp clip volume
    moved = clip @ f.T
    got = moved[:, :2] / moved[:, 3:]
    frac = warp.apply_homography(h, (ndc + 1) / 2)
    assert np.allclose(got, 2 * frac - 1, atol=1e-9)  # NDC x, y moved where the keystone puts them
    depth = moved[:, 2] / moved[:, 3]
    assert (np.abs(depth) <= np.abs(z) + 1e-12).all()  # nothing in the old depth range is clipped
    # per pre-warp position (one output pixel) the depth is the old depth times one positive factor
    k = depth / z
    pos = np.c_[ndc, np.ones(200)] @ (present._TO_NDC @ h @ np.linalg.inv(present._TO_NDC))[2]
    assert np.allclose(k * pos, k[0] * pos[0], rtol=1e-9) and (k > 0).all()
    assert np.linalg.det(f @ p) != 0
    assert present.foldable_keystone(_plan(to_image=warp.output_to_image(h))) is not None
    assert present.foldable_keystone(_plan(to_image=warp.output_to_image(h, mirror_x=True), mirror=(True, False))) is None


def _plan(**kw):
    base = dict(name="a", index=0, region=(0.0, 0.0, 0.6, 1.0), size=(60, 40), window=None, to_image=None,
                mesh=None, mirror=(False, False), blend="auto", regions=((0.0, 0.0, 0.6, 1.0), (0.4, 0.0, 1.0, 1.0)),
                wall_size_m=(3.0, 2.4))  # fmt: skip
    return warp.OutputPlan(**{**base, **kw})


def test_the_masked_pass_covers_every_weight_below_one_and_little_else():
    present = pytest.importorskip("wall_node.gl.present")
    plan = _plan()
    w = plan.weights((60, 40))
    rects = present.below_one_rects(w, plan)
    covered = np.zeros(w.shape, bool)
    for x, y, rw, rh in rects:
        covered[y : y + rh, x : x + rw] = True
    assert (covered | (w >= 1.0)).all()  # every weight below 1 is drawn
    assert covered.sum() <= (w < 1.0).sum() + 2 * 40  # a column of margin each side at most
    odd = np.ones((40, 60))
    odd[10:12, 5:9] = 0.5  # a mask image: its bounding box
    assert present.below_one_rects(odd, plan) == [(5, 10, 4, 2)]
    assert present.below_one_rects(np.ones((40, 60)), plan) == []
