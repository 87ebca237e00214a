"""``cave pattern``: the patterns land where the configuration says (pixel checks on the PNGs)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image

from tests.integration.helpers import ROOT
from tools.cli import main as cave_main

W, H = 300, 240  # 1 cm per pixel on the 3 m x 2.4 m walls


def write_config(tmp_path, **front) -> str:
    d = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    d["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    d["walls"] = [dict(w, resolution=[W, H]) for w in d["walls"]]
    d["walls"][1].update(front)  # the front wall
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(d))
    return str(path)


def run(tmp_path, *args, **front) -> dict[str, np.ndarray]:
    out = tmp_path / "out"
    assert cave_main(["pattern", "--config", write_config(tmp_path, **front), "--out", str(out), *args]) == 0
    return {p.stem: np.asarray(Image.open(p)) for p in out.glob("*.png")}


def test_the_grid_lines_are_at_whole_metres_of_the_cave_frame(tmp_path):
    img = run(tmp_path, "--kind", "grid", "--wall", "front")["front_grid_left"]
    white = (img == 255).all(axis=2)
    # column i shows x = -1.5 + (i + 0.5) cm: x = -1, 0, 1 m fall between columns 49|50, 149|150, 249|250
    cols = np.flatnonzero(white.mean(axis=0) > 0.9)
    assert set(cols) == {49, 50, 149, 150, 249, 250}
    # row j shows y = 2.4 - (j + 0.5) cm: y = 1 and 2 m fall between rows 139|140 and 39|40, the floor
    # (y = 0) is half a pixel below the last row
    rows = np.flatnonzero(white.mean(axis=1) > 0.9)
    assert set(rows) == {39, 40, 139, 140, 239}
    grey = (img == 110).all(axis=2)  # minor lines every 0.25 m, e.g. x = -0.25 m between columns 124|125
    assert grey[:, 124].mean() > 0.9 and grey[:, 137].mean() < 0.1  # 137: only where horizontal lines cross


def test_horizontal_lines_continue_across_the_seam_onto_the_next_wall(tmp_path):
    imgs = run(tmp_path, "--kind", "grid")
    front, left = imgs["front_grid_left"], imgs["left_grid_left"]
    # the left wall's right edge is the front wall's left edge (x = -1.5, z = -1.5)
    for k in range(1, 20):  # columns near the seam on either side: the same horizontal lines
        np.testing.assert_array_equal((front[:, k] == 255).all(axis=1), (left[:, W - 1 - k] == 255).all(axis=1))
    assert (front[:, 10] == 255).all(axis=1).sum() == 5  # y = 2 m, 1 m (two pixels each), the floor's


@pytest.mark.parametrize(
    "stereo,swap,expect",
    [
        ("side_by_side", False, {"window0_back": ("L", "R")}),  # (left half, right half)
        ("side_by_side", True, {"window0_back": ("R", "L")}),
        ("frame_sequential", False, {"window0_back": ("L", "L"), "window1_back": ("R", "R")}),
        ("frame_sequential", True, {"window0_back": ("R", "R"), "window1_back": ("L", "L")}),
        ("quad_buffer", False, {"window0_back_left": ("L", "L"), "window0_back_right": ("R", "R")}),
        ("quad_buffer", True, {"window0_back_left": ("R", "R"), "window0_back_right": ("L", "L")}),
    ],
)
def test_the_eye_symbols_land_where_the_stereo_table_and_swap_eyes_put_them(tmp_path, stereo, swap, expect):
    imgs = run(tmp_path, "--kind", "eyes", "--wall", "front", stereo=stereo, swap_eyes=swap)
    colour = {"L": (255, 60, 60), "R": (60, 220, 255)}
    for name, halves in expect.items():
        img = imgs[f"front_eyes_{name}"]
        for half, letter in zip((img[:, : W // 2], img[:, W // 2 :]), halves):
            counts = {k: int((half == c).all(axis=2).sum()) for k, c in colour.items()}
            if stereo == "side_by_side":
                assert counts[letter] > 200 and counts["R" if letter == "L" else "L"] == 0, (name, counts)
            else:  # one symbol in the middle of the whole window: check the window holds it
                whole = {k: int((img == c).all(axis=2).sum()) for k, c in colour.items()}
                assert whole[letter] > 200 and whole["R" if letter == "L" else "L"] == 0, (name, whole)


def test_the_phase_block_is_on_the_eyes_side(tmp_path):
    imgs = run(tmp_path, "--kind", "phase", "--wall", "front", stereo="frame_sequential")
    even, odd = imgs["front_phase_window0_back"], imgs["front_phase_window1_back"]
    assert (even[: H // 2, : W // 2] == 255).all() and not (even[: H // 2, W // 2 :] == 255).all()
    assert (odd[: H // 2, W // 2 :] == 255).all() and not (odd[: H // 2, : W // 2] == 255).all()


def test_the_crosstalk_pattern_is_compensated_with_the_walls_coefficients(tmp_path):
    from cave.projectors.crosstalk import levels, perceived

    plain = run(tmp_path, "--kind", "crosstalk", "--wall", "front")
    comp = run(tmp_path, "--kind", "crosstalk", "--wall", "front", crosstalk=[0.1, 0.05])
    rows = slice(0, H // 2)  # above the grey band
    # uncompensated, the left eye sees 5 % of the right eye's white on its black half
    pl, _ = perceived(plain["front_crosstalk_left"][rows], plain["front_crosstalk_right"][rows], 0.1, 0.05)
    assert pl[:, W // 2 + 5].mean() == pytest.approx(0.05, abs=0.002)
    # compensated, it sees the raised black there and nothing more; its white half stays the top level
    lv = levels(0.1, 0.05)
    pl, pr = perceived(comp["front_crosstalk_left"][rows], comp["front_crosstalk_right"][rows], 0.1, 0.05)
    assert np.abs(pl[:, W // 2 :] - lv.black).max() < 0.01 and np.abs(pr[:, : W // 2] - lv.black).max() < 0.01
    assert np.abs(pl[:, : W // 2] - (lv.black + lv.gain)).max() < 0.01


def test_outputs_get_their_regions_and_the_grid_agrees_across_the_overlap(tmp_path):
    outputs = [{"name": "a", "region": [0.0, 0.0, 0.6, 1.0]}, {"name": "b", "region": [0.4, 0.0, 1.0, 1.0]}]
    imgs = run(tmp_path, "--wall", "front", outputs=outputs)
    a, b, wall = imgs["front.a_grid_left"], imgs["front.b_grid_left"], imgs["front_grid_left"]
    assert a.shape == b.shape == (H, 180, 3)
    np.testing.assert_array_equal(a[:, 120:], b[:, :60])  # the overlap shows the same lines
    np.testing.assert_array_equal(a, wall[:, :180])
    np.testing.assert_array_equal(b, wall[:, 120:])
    regions = imgs["front_regions_left"].astype(int)
    only_a, both, only_b = regions[H // 2, 60], regions[H // 2, 150], regions[H // 2, 250]
    assert both.sum() > only_a.sum() and both.sum() > only_b.sum()  # overlaps are brighter
    assert not (only_a == only_b).all()  # each output in its own colour


def test_window_needs_one_wall_and_png_needs_out(tmp_path, capsys):
    config = write_config(tmp_path)
    assert cave_main(["pattern", "--config", config, "--window"]) == 2
    assert "--wall" in capsys.readouterr().err
    assert cave_main(["pattern", "--config", config]) == 2
    assert "--out" in capsys.readouterr().err
    assert cave_main(["pattern", "--config", config, "--wall", "nosuch", "--out", str(tmp_path)]) == 2
    assert "nosuch" in capsys.readouterr().err
