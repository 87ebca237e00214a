"""The stereo table (wall_node.gl.stereo) without GL: every mode x sizes x parities."""

import itertools

import numpy as np
import pytest

from cave.config import STEREO_MODES, Corners, StereoMode, Wall
from tests.timing import scaled
from wall_node.gl import stereo
from wall_node.gl.stereo import BACK, BACK_LEFT, BACK_RIGHT, Pass, StereoError

SIZES = [(2, 1), (3, 7), (64, 48), (1279, 1024), (1920, 1200)]
PARITIES = (0, 1)
CASES = list(itertools.product(stereo.MODES, SIZES, PARITIES))


def coverage(size, viewports) -> np.ndarray:
    w, h = size
    count = np.zeros((h, w), dtype=int)
    for x, y, vw, vh in viewports:
        count[y : y + vh, x : x + vw] += 1
    return count


def test_the_table_knows_exactly_the_modes_the_config_accepts():
    assert set(stereo.TABLE) == set(StereoMode) and set(stereo.MODES) == set(STEREO_MODES)


@pytest.mark.parametrize("mode,size,parity", CASES)
def test_every_pass_lies_inside_the_window_and_is_not_empty(mode, size, parity):
    ps = stereo.passes(mode, size, parity)
    assert ps and all(isinstance(p, Pass) for p in ps)
    w, h = size
    for p in ps:
        x, y, vw, vh = p.viewport
        assert all(isinstance(v, int) for v in p.viewport)
        assert vw >= 1 and vh >= 1 and 0 <= x <= w - vw and 0 <= y <= h - vh
        assert p.draw_buffer in (BACK, BACK_LEFT, BACK_RIGHT)


@pytest.mark.parametrize("mode,size,parity", CASES)
def test_each_draw_buffer_is_covered_exactly_once(mode, size, parity):
    ps = stereo.passes(mode, size, parity)
    for buffer in {p.draw_buffer for p in ps}:
        count = coverage(size, [p.viewport for p in ps if p.draw_buffer == buffer])
        assert (count == 1).all(), (mode, size, parity, buffer)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("parity", PARITIES)
def test_quad_buffer_puts_each_eye_in_its_own_back_buffer_whole(size, parity):
    whole = (0, 0, *size)
    assert stereo.passes("quad_buffer", size, parity) == (
        Pass("left", BACK_LEFT, whole),
        Pass("right", BACK_RIGHT, whole),
    )


@pytest.mark.parametrize("size", SIZES)
def test_frame_sequential_shows_the_eye_the_parity_picks(size):
    whole = (0, 0, *size)
    assert stereo.passes("frame_sequential", size, 0) == (Pass("left", BACK, whole),)
    assert stereo.passes("frame_sequential", size, 1) == (Pass("right", BACK, whole),)


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("parity", PARITIES)
def test_side_by_side_tiles_the_window_left_eye_left(size, parity):
    w, h = size
    left, right = stereo.passes("side_by_side", size, parity)
    assert (left.eye, right.eye) == ("left", "right")
    assert left.draw_buffer == right.draw_buffer == BACK
    assert left.viewport[0] == 0 and left.viewport[0] + left.viewport[2] == right.viewport[0]
    assert right.viewport[0] + right.viewport[2] == w
    assert left.viewport[2] == w // 2 and abs(left.viewport[2] - right.viewport[2]) <= 1  # halves
    assert left.viewport[1] == right.viewport[1] == 0 and left.viewport[3] == right.viewport[3] == h


@pytest.mark.parametrize("size", SIZES)
@pytest.mark.parametrize("parity", PARITIES)
def test_a_mono_wall_shows_only_the_centre_eye(size, parity):
    assert stereo.passes("mono", size, parity) == (Pass("centre", BACK, (0, 0, *size)),)
    assert stereo.eyes("mono") == ("centre",)


@pytest.mark.parametrize("mode", stereo.MODES)
def test_the_eyes_shown_are_the_eyes_the_wall_renders(mode):
    wall = Wall("w", Corners((0, 0, 0), (1, 0, 0), (0, 1, 0)), (64, 48), stereo=mode)
    assert stereo.eyes(mode) == tuple(wall.eyes)


@pytest.mark.parametrize("mode,size", list(itertools.product(stereo.MODES, SIZES)))
def test_eye_sizes_are_the_viewport_sizes_of_both_parities(mode, size):
    sizes = stereo.eye_sizes(mode, size)
    assert tuple(sizes) == stereo.eyes(mode)
    for parity in PARITIES:
        for p in stereo.passes(mode, size, parity):
            assert sizes[p.eye] == p.viewport[2:]
    if mode == "side_by_side":
        assert sizes["left"][0] + sizes["right"][0] == size[0]
    else:
        assert all(s == size for s in sizes.values())


def test_only_quad_buffer_needs_a_stereo_visual():
    assert {m for m in stereo.MODES if stereo.needs_stereo_visual(m)} == {"quad_buffer"}


def test_an_enum_mode_reads_as_its_value():
    class Mode:
        value = "side_by_side"

    assert stereo.passes(Mode(), (4, 2), 0) == stereo.passes("side_by_side", (4, 2), 0)


@pytest.mark.parametrize(
    "mode,size,parity,words",
    [
        ("top_bottom", (64, 48), 0, ["top_bottom", "quad_buffer", "mono"]),
        ("mono", (0, 48), 0, ["0x48"]),
        ("mono", (64, -1), 0, ["64x-1"]),
        ("mono", (64,), 0, ["(64,)"]),
        ("mono", "64x48", 0, ["'64x48'"]),
        ("frame_sequential", (64, 48), 2, ["parity", "2"]),
        ("frame_sequential", (64, 48), None, ["parity", "None"]),
        ("side_by_side", (1, 48), 0, ["side_by_side", "1x48"]),
    ],
)
def test_what_the_table_cannot_lay_out_is_one_clear_line(mode, size, parity, words):
    with pytest.raises(StereoError) as exc:
        stereo.passes(mode, size, parity)
    text = str(exc.value)
    assert "\n" not in text and all(w in text for w in words), text
    assert isinstance(exc.value, ValueError)


def test_the_table_loads_and_runs_without_moderngl():
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['moderngl'] = None; sys.modules['glfw'] = None\n"
        "from wall_node.gl import stereo\n"
        "print(stereo.passes('side_by_side', (5, 2), 1)[1].viewport)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=scaled(60))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "(2, 0, 3, 2)"
