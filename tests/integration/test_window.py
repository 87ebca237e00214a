"""Window outputs under a real X server (Xvfb): quad-buffer refusal and the stereo layouts.

Each check runs in its own process (``window_checks.py``): a GLX window beside an EGL context in
one process crashes Mesa's dispatch, and the GL tests use EGL.
"""

import json
import os
import subprocess
import sys

import pytest

from tests.integration.helpers import ROOT
from tests.timing import scaled

pytestmark = pytest.mark.gl


def check(name, display, *args):
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "integration" / "window_checks.py"), name, *args],
                       capture_output=True, text=True, timeout=scaled(120), env=dict(os.environ, DISPLAY=display))  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_quad_buffer_without_a_stereo_visual_fails_with_one_clear_line(display):
    text = check("quad_buffer", display)["error"]
    assert text and "\n" not in text and "quad-buffer" in text
    assert "frame_sequential" in text and "side_by_side" in text and "mono" in text


def test_frame_sequential_alternates_the_eye_on_successive_swaps(display):
    r = check("frame_sequential", display)
    assert r["shown"] == ["left", "right", "left", "right"]
    assert max(r["same_eye_max_diff"]) <= 1  # the same eye gives the same image
    assert r["eyes_mean_diff"] > 1.0  # and the two eyes really differ
    assert max(r["vs_reference"]) < 1.0  # each shot is that eye's offscreen image


@pytest.mark.parametrize(
    "mode,size,shown",
    [
        ("side_by_side", "65x48", ["left+right", "left+right"]),  # odd width: halves of 32 and 33
        ("mono", "64x48", ["centre", "centre"]),
        ("frame_sequential", "64x48", ["left", "right"]),
    ],
)
def test_the_window_shows_each_eye_image_where_the_stereo_table_puts_it(display, mode, size, shown):
    r = check("layout", display, mode, size)
    assert r["window"] == [int(v) for v in size.split("x")]
    assert r["shown"] == shown
    for frame in r["frames"]:
        assert frame["covered_once"]  # the passes tile the window
        for region in frame["regions"]:
            assert region["max_diff"] == 0, region  # pixel for pixel that eye's offscreen image
    if mode == "side_by_side":
        assert [g["viewport"] for g in r["frames"][0]["regions"]] == [[0, 0, 32, 48], [32, 0, 33, 48]]
