"""Bad projector-output inputs as an operator writes them: one error line naming the key and the
value or file, exit 2 from ``cave check``, no traceback; and the good inputs beside them pass.

Each case is a variant of ``config/two_projectors.yaml`` (its front wall is ``walls[1]``) written
to a temporary folder, checked through ``cave check`` in this process.
"""

from __future__ import annotations

import copy
import zlib

import numpy as np
import pytest
import yaml

from cave import projectors as warp
from cave.config import ConfigError, parse_config
from tests.integration.helpers import ROOT
from tools.check import main as check_main

BASE = yaml.safe_load((ROOT / "config" / "two_projectors.yaml").read_text())
BASE["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
KEYSTONE = [[0.02, 0.01], [0.99, 0.03], [0.97, 0.99], [0.0, 0.96]]


def variant(tmp_path, edit) -> str:
    data = copy.deepcopy(BASE)
    edit(data)
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def check(capsys, path: str, *extra: str) -> tuple[int, list[str], str]:
    rc = check_main([path, *extra])
    out, err = capsys.readouterr()
    return rc, err.strip().splitlines(), out


def set_output(j: int, key: str, value):
    def edit(data):
        data["walls"][1]["outputs"][j][key] = value

    return edit


def assert_one_error(capsys, path: str, *needles: str) -> str:
    rc, err, _ = check(capsys, path)
    assert rc == 2 and len(err) == 1, err
    for needle in needles:
        assert needle in err[0], (needle, err[0])
    return err[0]


def png_bytes(width: int, height: int, depth: int, colour: int, rows: bytes | None = None) -> bytes:
    """A PNG file written by hand (so a bad one can be made): signature, IHDR, IDAT, IEND."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return len(data).to_bytes(4, "big") + kind + data + zlib.crc32(kind + data).to_bytes(4, "big")

    ihdr = width.to_bytes(4, "big") + height.to_bytes(4, "big") + bytes([depth, colour, 0, 0, 0])
    if rows is None:
        per_pixel = {0: 1, 2: 3, 4: 2, 6: 4}[colour] * depth // 8
        rows = b"".join(b"\0" + b"\x80" * (width * per_pixel) for _ in range(height))
    return warp.PNG_SIGNATURE + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


# --------------------------------------------------------------------------------------------
# Keystone corners
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("corners, why", [
    ([[0, 0], [1, 1], [1, 0], [0, 1]], "convex"),  # crossed: LR and UR swapped
    ([[0, 0], [1, 0], [0, 1], [1, 1]], "convex"),  # a bow tie
    ([[0, 0], [1, 0], [0.3, 0.3], [0, 1]], "convex"),  # concave
    ([[0, 0], [1e12, 0], [1e12, 1e12], [0, 1e12]], "outside"),
    ([[-3, -3], [1, 0], [1, 1], [0, 1]], "outside"),
])  # fmt: skip
def test_a_keystone_that_is_not_a_convex_quad_in_the_framebuffer_is_one_error(tmp_path, capsys, corners, why):
    line = assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", corners)),
                            "walls[1].outputs[0].warp", why)  # fmt: skip
    assert str(corners[1][0]) in line or "1000000000000.0" in line  # the value is shown


@pytest.mark.parametrize("corners", [
    KEYSTONE,
    [[0, 0], [0, 1], [1, 1], [1, 0]],  # convex, the other winding (the image transposed)
    [[-0.5, -0.5], [1.5, -0.5], [1.5, 1.5], [-0.5, 1.5]],  # a zoom within the reach
])  # fmt: skip
def test_convex_keystones_of_either_winding_are_accepted(tmp_path, capsys, corners):
    rc, err, _ = check(capsys, variant(tmp_path, set_output(0, "warp", corners)))
    assert rc == 0, err


def test_keystone_refuses_a_crossed_quad_and_keeps_a_convex_one():
    with pytest.raises(warp.WarpError, match="convex"):
        warp.keystone([[0, 0], [1, 1], [1, 0], [0, 1]])
    h = warp.keystone(KEYSTONE)
    assert np.allclose(warp.apply_homography(h, warp.UNIT_CORNERS), KEYSTONE)


# --------------------------------------------------------------------------------------------
# Warp maps (PFM)
# --------------------------------------------------------------------------------------------


def nodes(fill=None) -> np.ndarray:
    """A 9x9 map's (x, y, 0) nodes of a keystone, or all ``fill``."""
    mesh = warp.mesh_from_homography(warp.keystone(KEYSTONE), (9, 9))
    out = np.zeros((9, 9, 3), np.float32)
    out[..., 0], out[..., 1] = mesh.st[..., 0], 1.0 - mesh.st[..., 1]
    if fill is not None:
        out[..., :2] = fill
    return out


@pytest.mark.parametrize("make, why", [
    (lambda: nodes(np.nan), "every node of the warp map is NaN"),
    (lambda: nodes(np.inf), "infinite"),
    (lambda: nodes(50.0), "reach"),
    (lambda: nodes(1.9), "no node of the warp map lies on the image"),
    (lambda: nodes(0.0), "one line or point"),
])  # fmt: skip
def test_a_warp_map_that_cannot_show_the_image_is_one_error_naming_the_file(tmp_path, capsys, make, why):
    path = tmp_path / "map.pfm"
    warp.write_pfm(path, make())
    assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", str(path))),
                     "walls[1].outputs[0].warp", str(path), why)  # fmt: skip


def test_a_warp_map_with_more_data_than_its_header_says_is_refused(tmp_path, capsys):
    path = tmp_path / "map.pfm"
    warp.write_pfm(path, nodes())
    path.write_bytes(path.read_bytes() + b"\0" * 400)
    assert_one_error(capsys, variant(tmp_path, set_output(0, "warp", str(path))), str(path), "too long")


def test_a_warp_map_with_some_nan_nodes_is_accepted(tmp_path, capsys):
    data = nodes()
    data[0, :, :2] = np.nan  # MPCDI: no mapping for the bottom row
    path = tmp_path / "map.pfm"
    warp.write_pfm(path, data)
    rc, err, _ = check(capsys, variant(tmp_path, set_output(0, "warp", str(path))))
    assert rc == 0, err
    assert np.isnan(warp.read_warp_map(path).st[0]).all()


# --------------------------------------------------------------------------------------------
# Blend masks (PNG)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("content, why", [
    (b"", "not a PNG image (an empty file)"),
    (b"hello, this is text", "not a PNG image"),
    (b"\xff\xd8\xff\xe0 a JPEG", "not a PNG image"),
    (warp.PNG_SIGNATURE + b"\0\0", "broken PNG"),
    (png_bytes(1280, 1024, 8, 2), "RGB"),
    (png_bytes(1280, 1024, 8, 4), "grey with alpha"),
    (png_bytes(1280, 1024, 1, 0, rows=b"\0" * 1024), "1 bit"),
    (png_bytes(1280, 100, 8, 0), "1280x100 pixels, not the shape of its output (1280x1024)"),
    (png_bytes(1280, 1024, 8, 0)[:80], "truncated"),  # header fine, pixels cut: found by decoding
])  # fmt: skip
def test_a_blend_mask_that_is_not_a_grey_png_of_the_outputs_shape_is_one_error(tmp_path, capsys, content, why):
    path = tmp_path / "mask.png"
    path.write_bytes(content)
    assert_one_error(capsys, variant(tmp_path, set_output(0, "blend", str(path))),
                     "walls[1].outputs[0].blend", str(path), why)  # fmt: skip


def test_a_blend_mask_folder_is_named_a_folder(tmp_path, capsys):
    (tmp_path / "mask.png").mkdir()
    assert_one_error(capsys, variant(tmp_path, set_output(0, "blend", str(tmp_path / "mask.png"))),
                     "walls[1].outputs[0].blend", "is a folder")  # fmt: skip


@pytest.mark.parametrize("size, depth", [((1280, 1024), 8), ((1280, 1024), 16), ((640, 512), 8)])
def test_grey_masks_of_8_and_16_bits_and_of_the_outputs_shape_are_accepted(tmp_path, capsys, size, depth):
    path = tmp_path / "mask.png"
    path.write_bytes(png_bytes(*size, depth, 0))
    rc, err, _ = check(capsys, variant(tmp_path, set_output(0, "blend", str(path))))
    assert rc == 0, err


def test_a_steep_blend_exponent_gives_finite_weights_that_still_sum_to_one():
    regions = [(0.0, 0.0, 0.6, 1.0), (0.4, 0.0, 1.0, 1.0)]
    for exponent in (1.0, 400.0, 1e9):
        a = warp.blend_weights(regions, 0, (60, 8), (3.0, 2.4), exponent)
        b = warp.blend_weights(regions, 1, (60, 8), (3.0, 2.4), exponent)
        assert np.isfinite(a).all() and np.isfinite(b).all(), exponent
        # output 0's pixels 40..59 are the overlap (x 0.4..0.6); b sampled at the same wall points
        sa = a[:, 40:]
        sb = b[:, :20]
        assert np.allclose(sa + sb, 1.0), exponent
    linear = warp.blend_weights(regions, 0, (60, 8), (3.0, 2.4), 1.0)
    assert 0.05 < linear[0, 50] < 0.95  # a ramp, not a step


# --------------------------------------------------------------------------------------------
# Regions, windows, resolutions, names
# --------------------------------------------------------------------------------------------


def test_a_gap_between_the_regions_is_located_in_its_one_line(tmp_path, capsys):
    line = assert_one_error(capsys, variant(tmp_path, set_output(0, "region", [0.0, 0.0, 0.3, 1.0])),
                            "walls[1].outputs", "10 % of the wall uncovered", "x 0.3..0.4, y 0..1")  # fmt: skip
    assert "cave check" not in line  # cave check itself stops on it, it cannot list the regions


def test_uncovered_box_bounds_the_uncovered_cells():
    assert warp.uncovered_box([(0, 0, 0.3, 1), (0.4, 0, 1, 1)]) == (0.3, 0.0, 0.4, 1.0)
    assert warp.uncovered_box([(0, 0, 1, 0.5), (0, 0.5, 0.5, 1)]) == (0.5, 0.5, 1.0, 1.0)
    assert warp.uncovered_box([(0, 0, 1, 1)]) == warp.FULL  # nothing uncovered


def with_wall(key, value):
    def edit(data):
        data["walls"][1][key] = value

    return edit


@pytest.mark.parametrize("edit, needles", [
    (set_output(0, "resolution", [100000, 100000]), ("walls[1].outputs[0].resolution", "32768")),
    (with_wall("resolution", [40000, 1120]), ("walls[1].resolution", "[40000, 1120]")),
    (set_output(0, "window", [0.5, 0, 100, 100]), ("walls[1].outputs[0].window", "whole pixels")),
    (lambda d: d["walls"][1]["outputs"][0].pop("name"), ("walls[1].outputs[0].name", "missing value")),
    (with_wall("outputs", ["front_a"]), ("walls[1].outputs[0]", "expected a mapping")),
    (lambda d: d.__setitem__("walls", [d["walls"][0], "front"]), ("walls[1]", "expected a mapping")),
])  # fmt: skip
def test_bad_sizes_windows_and_entries_are_one_line_each(tmp_path, capsys, edit, needles):
    assert_one_error(capsys, variant(tmp_path, edit), *needles)


# --------------------------------------------------------------------------------------------
# Swap lock numbers
# --------------------------------------------------------------------------------------------


def cluster(**keys):
    data = copy.deepcopy(BASE)
    data["cluster"].update(keys)
    return parse_config(data, base=ROOT / "config")


@pytest.mark.parametrize("keys, needle", [
    ({"swap_barrier": 1}, "cluster.swap_barrier: 1 needs a cluster.swap_group"),
    ({"swap_group": 2**40}, "cluster.swap_group: 1099511627776 is beyond"),
    ({"swap_group": 1, "swap_barrier": 2**32}, "cluster.swap_barrier: 4294967296 is beyond"),
])  # fmt: skip
def test_swap_lock_numbers_the_driver_cannot_take_are_refused(keys, needle):
    with pytest.raises(ConfigError) as err:
        cluster(**keys)
    assert len(err.value.errors) == 1 and needle in err.value.errors[0], err.value.errors


def test_a_swap_group_with_a_barrier_is_accepted():
    c = cluster(swap_group=1, swap_barrier=1).cluster
    assert (c.swap_group, c.swap_barrier) == (1, 1)


# --------------------------------------------------------------------------------------------
# cave check --config
# --------------------------------------------------------------------------------------------


def test_cave_check_takes_config_as_an_option_like_the_other_commands(capsys):
    path = str(ROOT / "config" / "five_sided.yaml")
    assert check_main(["--config", path]) == 0
    out, _ = capsys.readouterr()
    assert "5 walls" in out and "seams: 8" in out
    rc = check_main([str(ROOT / "config" / "two_projectors.yaml"), "--config", path])
    _, err = capsys.readouterr()
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "two configuration files" in err
