"""A wall's projector outputs with windows of their own, under a real X server (Xvfb).

Each output that names its own ``window`` (or ``monitor``) gets a glfw window sharing the GL
objects of the wall's first window; the others stay viewports of the wall's window. Each window's
back buffer is read and compared, pass by pass of the wall's stereo table, with the headless image
of that output and eye (``ProjectorOutputs``, drawn in the same context). The check runs in its
own process (``window_checks.py output_windows``): GLX beside EGL in one process crashes Mesa.
"""

import pytest

from tests.integration.test_window import check

pytestmark = pytest.mark.gl

EYES = {"mono": [["centre"], ["centre"]], "side_by_side": [["left", "right"], ["left", "right"]],
        "frame_sequential": [["left"], ["right"]]}  # fmt: skip


def assert_each_window_shows_its_region(r, mode):
    assert set(r["errors"]) == {"GL_NO_ERROR"}, r["errors"]
    for parity, passes in enumerate(r["frames"]):
        for window, output in ((0, "a"), (1, "b")):
            mine = [p for p in passes if p["window"] == window]
            assert {p["output"] for p in mine} == {output}
            assert [p["eye"] for p in mine] == EYES[mode][parity]
            for p in mine:
                assert p["shape"] == p["viewport"][:1:-1], p  # the reference is the pass's size
                assert p["max_diff"] <= 1, p  # within 1/255 of the headless image of that output and eye
                assert p["mean"] > 5.0, p  # and that image is not black


@pytest.mark.parametrize("mode", ["mono", "side_by_side", "frame_sequential"])
def test_two_outputs_at_two_window_rectangles_open_two_windows_each_showing_its_region(display, mode):
    r = check("output_windows", display, mode, "two")
    assert r["windows"] == [{"outputs": ["a"], "pos": [10, 20], "size": [56, 48]},
                            {"outputs": ["b"], "pos": [200, 40], "size": [64, 48]}]  # fmt: skip
    assert_each_window_shows_its_region(r, mode)
    if mode == "side_by_side":  # the stereo table per window: halves of each window
        assert [p["viewport"] for p in r["frames"][0]] == [[0, 0, 28, 48], [28, 0, 28, 48],
                                                           [0, 0, 32, 48], [32, 0, 32, 48]]  # fmt: skip


@pytest.mark.parametrize("mode", ["mono", "side_by_side"])
def test_an_output_without_a_window_of_its_own_stays_a_viewport_of_the_walls_window(display, mode):
    r = check("output_windows", display, mode, "mixed")
    assert r["windows"] == [{"outputs": ["a"], "pos": [300, 100], "size": [96, 48]},  # the wall's window
                            {"outputs": ["b"], "pos": [200, 40], "size": [64, 48]}]  # fmt: skip
    assert_each_window_shows_its_region(r, mode)
    width = [p["viewport"][2] for p in r["frames"][0] if p["window"] == 0]
    assert sum(width) == round(0.6 * 96)  # output a's region: 60 % of the wall's window
