"""Eye order without GL: the stereo table with a wall's ``swap_eyes`` (wall_node.gl.stereo)."""

import itertools

import pytest

from cave.config import Eye
from wall_node.gl import stereo
from wall_node.gl.stereo import BACK, BACK_LEFT, BACK_RIGHT, Pass, StereoError

SIZES = [(2, 1), (65, 48), (1920, 1200)]
CASES = list(itertools.product(stereo.MODES, SIZES, (0, 1)))


@pytest.mark.parametrize("mode,size,parity", CASES)
def test_swapping_changes_only_the_eye_of_each_pass(mode, size, parity):
    plain = stereo.passes(mode, size, parity)
    swapped = stereo.passes(mode, size, parity, swap_eyes=True)
    assert [(p.draw_buffer, p.viewport) for p in swapped] == [(p.draw_buffer, p.viewport) for p in plain]
    other = {Eye.LEFT: Eye.RIGHT, Eye.RIGHT: Eye.LEFT, Eye.CENTRE: Eye.CENTRE}
    assert [p.eye for p in swapped] == [other[p.eye] for p in plain]
    assert stereo.passes(mode, size, parity, swap_eyes=False) == plain


@pytest.mark.parametrize("size", SIZES)
def test_swapped_quad_buffer_puts_the_right_eye_in_back_left(size):
    whole = (0, 0, *size)
    assert stereo.passes("quad_buffer", size, 0, True) == (Pass("right", BACK_LEFT, whole),
                                                          Pass("left", BACK_RIGHT, whole))  # fmt: skip


@pytest.mark.parametrize("size", SIZES)
def test_swapped_frame_sequential_shows_the_right_eye_on_even_frames(size):
    whole = (0, 0, *size)
    assert stereo.passes("frame_sequential", size, 0, True) == (Pass("right", BACK, whole),)
    assert stereo.passes("frame_sequential", size, 1, True) == (Pass("left", BACK, whole),)


def test_swapped_side_by_side_puts_the_right_eye_in_the_left_half():
    left_half, right_half = stereo.passes("side_by_side", (65, 48), 0, True)
    assert (left_half.eye, left_half.viewport) == ("right", (0, 0, 32, 48))
    assert (right_half.eye, right_half.viewport) == ("left", (32, 0, 33, 48))
    assert left_half.draw_buffer == right_half.draw_buffer == BACK


def test_a_mono_wall_has_nothing_to_swap():
    assert stereo.passes("mono", (8, 8), 1, True) == stereo.passes("mono", (8, 8), 1)


@pytest.mark.parametrize("value", [1, "yes", None])
def test_swap_eyes_must_be_a_boolean(value):
    with pytest.raises(StereoError, match="swap_eyes"):
        stereo.passes("quad_buffer", (8, 8), 0, value)
