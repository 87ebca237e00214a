"""Window outputs under a real X server (Xvfb): quad-buffer refusal and frame-sequential stereo.

Each check runs in its own process (``window_checks.py``): a GLX window beside an EGL context in
one process crashes Mesa's dispatch, and the GL tests use EGL.
"""

import json
import os
import shutil
import subprocess
import sys

import pytest

from tests.integration.helpers import ROOT

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def display():
    if shutil.which("Xvfb") is None:
        pytest.skip("Xvfb is not installed")
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            pass_fds=(write,), stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()  # Xvfb writes its display number once it accepts clients
    yield f":{number}"
    proc.terminate()
    proc.wait(10)


def check(name, display):
    r = subprocess.run([sys.executable, str(ROOT / "tests" / "integration" / "window_checks.py"), name],
                       capture_output=True, text=True, timeout=120, env=dict(os.environ, DISPLAY=display))  # fmt: skip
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
