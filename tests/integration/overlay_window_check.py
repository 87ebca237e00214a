"""The statistics overlay in a real window (run in its own process: GLX never beside EGL).

DISPLAY=:N python tests/integration/overlay_window_check.py

Prints one JSON object: whether the frame number's pixels in the window's back buffer are white
exactly where :func:`wall_node.overlay.layout` puts them, before and after a press of O.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cave.geometry.meshes import sphere  # noqa: E402
from tests.integration import glscene as gs  # noqa: E402
from wall_node.overlay import MARGIN, OverlayStats, layout  # noqa: E402


def main() -> dict:
    from wall_node.gl import GLRenderer, WindowOutput

    size = (240, 180)
    cfg = gs.config(resolution=size, stereo="mono", objects=[{"name": "ball", "mesh": "builtin:sphere"}])
    cfg = replace(cfg, render=replace(cfg.render, overlay=True))
    items = gs.items_for(cfg, [sphere(3)])
    wall = cfg.wall("front")
    window = WindowOutput(wall, size=size, fullscreen=False)
    r = GLRenderer(cfg, wall, items, output=window)
    stats = OverlayStats("front", 907, 60.0, 2.5, 0.5, 9.0, 0.75, "left")
    x, y, digits, _ = layout(stats, window.size[1])[0]
    x, y = x + MARGIN, y + MARGIN
    wf = gs.compute(cfg, "front", items, gs.frame(cfg, (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3),
                                                  [gs.translate(0.0, 1.3, -0.7, 0.35)]))  # fmt: skip
    out = {}
    for k, when in enumerate(("configured", "after O")):
        if k:
            window.key(window.window, window.glfw.KEY_O, 0, window.glfw.PRESS, 0)  # what glfw calls on a press
        r.overlay_stats = stats
        r.render(wf)
        shot = window.read()
        r.present(k)
        white = (shot[y : y + digits.shape[0], x : x + digits.shape[1]] == 255).all(axis=2)
        out[when] = {"digits_exact": bool(np.array_equal(white, digits)), "white": int(white.sum()),
                     "digit_pixels": int(digits.sum())}  # fmt: skip
    r.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main()))
