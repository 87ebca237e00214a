"""The statistics overlay drawn by the GL renderer: its digits land where the layout puts them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tests.integration import glscene as gs
from wall_node.overlay import AMBER, MARGIN, OverlayStats, layout

moderngl = pytest.importorskip("moderngl")
pytestmark = pytest.mark.gl

SIZE = (320, 240)
STATS = OverlayStats("front", 4821, 59.9, 3.25, 0.5, 11.0, 0.25, "front")


def draw(ctx, tmp_path, overlay: bool, stats=STATS, flips: int = 0):
    from PIL import Image

    from wall_node.gl import GLRenderer
    from wall_node.gl.outputs import PngOutput

    cfg = gs.config(resolution=SIZE, stereo="mono", objects=[{"name": "o", "mesh": "builtin:sphere"}])
    cfg = replace(cfg, render=replace(cfg.render, overlay=overlay))
    from cave.geometry.meshes import icosphere, make_mesh

    items = gs.items_for(cfg, [make_mesh(*icosphere(2))])
    folder = tmp_path / ("on" if overlay else "off") / str(flips)
    out = PngOutput(folder, SIZE)
    out.overlay_flips = flips  # what the window's O key counts
    r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, output=out)
    try:
        r.overlay_stats = stats
        fr = gs.frame(cfg, (-0.03, 1.6, 0.3), (0.03, 1.6, 0.3), [gs.translate(0, 1.5, -1.0, 0.3)])
        r.render(gs.compute(cfg, "front", items, fr, number=7))
        r.present(7)
        assert ctx.error == "GL_NO_ERROR"
        done = r.completed_at(7)
    finally:
        r.close()
    (png,) = folder.glob("frame000007_*.png")
    return np.asarray(Image.open(png).convert("RGB")), done


def test_the_frame_number_and_lines_are_drawn_where_the_layout_puts_them(ctx, tmp_path):
    img, _ = draw(ctx, tmp_path, True)
    plain, _ = draw(ctx, tmp_path, False)
    lines = layout(STATS, SIZE[1])
    (x, y, digits, _), rest = lines[0], lines[1:]
    x, y = x + MARGIN, y + MARGIN
    h, w = digits.shape
    assert h >= 35  # large digits: 7 font pixels of 5 px or more at 240 px
    white = (img[y : y + h, x : x + w] == 255).all(axis=2)
    assert np.array_equal(white, digits)  # every pixel of the frame number, and only those, is white
    # the box around the text darkens the scene; without the overlay the same pixels are the scene's
    box = (slice(MARGIN, y + h), slice(MARGIN, x + w))
    assert not np.array_equal(img[box], plain[box])
    assert not (plain[y : y + h, x : x + w][digits] == 255).all()
    # the last line names the wall whose READY came last, in amber on that wall itself
    lx, ly, mask, hot = rest[-1]
    assert hot
    region = img[ly + MARGIN : ly + MARGIN + mask.shape[0], lx + MARGIN : lx + MARGIN + mask.shape[1]]
    assert (region[mask] == AMBER[:3]).all()
    # far from the box the image is the scene's own
    assert np.array_equal(img[:, SIZE[0] // 2 :], plain[:, SIZE[0] // 2 :])


def test_other_numbers_draw_other_pixels_and_the_key_flips_it_off(ctx, tmp_path):
    a, done = draw(ctx, tmp_path, True)
    b, _ = draw(ctx, tmp_path, True, replace(STATS, frame=1111, last_wall="left"))
    assert not np.array_equal(a, b)
    off, _ = draw(ctx, tmp_path, True, flips=1)  # configured on, flipped off by one key press
    plain, _ = draw(ctx, tmp_path, False)
    assert np.array_equal(off, plain)
    on, _ = draw(ctx, tmp_path, False, flips=3)  # configured off, flipped on
    assert np.array_equal(on, a)
    # the GL's completion time of the frame, on the wall's monotonic clock (a timer query)
    import time

    assert done is not None and abs(done - time.monotonic()) < 60


def test_the_overlay_is_in_the_window_and_o_flips_it(display):
    import json
    import os
    import subprocess
    import sys

    from tests.integration.helpers import ROOT
    from tests.timing import scaled

    r = subprocess.run([sys.executable, str(ROOT / "tests" / "integration" / "overlay_window_check.py")],
                       capture_output=True, text=True, timeout=scaled(120), env=dict(os.environ, DISPLAY=display))  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["configured"]["digits_exact"] and out["configured"]["white"] > 100, out
    assert not out["after O"]["digits_exact"] and out["after O"]["white"] < out["configured"]["white"] // 4, out
