"""Window checks run in their own process (GLX there, never beside EGL): prints one JSON object.

DISPLAY=:N python tests/integration/window_checks.py quad_buffer|frame_sequential
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cave.meshes import sphere  # noqa: E402
from tests.integration import glscene as gs  # noqa: E402

METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1, 1, 1], "shininess": 40}


def scene(stereo):
    cfg = gs.config(resolution=(64, 48), stereo=stereo, lights=[{"position": [0.3, 2.6, 0.6]}],
                    objects=[{"name": "ball", "mesh": "builtin:sphere", "material": METAL}])  # fmt: skip
    return cfg, gs.items_for(cfg, [sphere(3)])


def quad_buffer() -> dict:
    from wall_node.gl import WindowOutput

    cfg, _ = scene("quad_buffer")
    try:
        WindowOutput(cfg.wall("front"), size=(64, 48), fullscreen=False)
    except RuntimeError as exc:
        return {"error": str(exc)}
    return {"error": None}


def frame_sequential() -> dict:
    from wall_node.gl import GLRenderer, WindowOutput

    cfg, items = scene("frame_sequential")
    wall = cfg.wall("front")
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    frames = [gs.compute(cfg, "front", items, gs.frame(cfg, (-0.1, 1.5, 0.3), (0.1, 1.5, 0.3), [model],
                                                       parity=k % 2), number=k) for k in range(4)]  # fmt: skip
    window = WindowOutput(wall, size=(64, 48), fullscreen=False)
    offscreen = GLRenderer(cfg, wall, items, ctx=window.ctx, msaa=0)  # reference images, same context
    offscreen.render(frames[0])
    references = {e: offscreen.image(e).astype(int) for e in ("left", "right")}
    r = GLRenderer(cfg, wall, items, window=window)
    shots = []
    for k, wf in enumerate(frames):
        r.render(wf)
        shots.append(window.read().astype(int))  # the back buffer about to be shown
        r.present(k)
    out = {
        "shown": window.shown,
        "same_eye_max_diff": [int(np.abs(shots[0] - shots[2]).max()), int(np.abs(shots[1] - shots[3]).max())],
        "eyes_mean_diff": float(np.abs(shots[0] - shots[1]).mean()),
        "vs_reference": [
            float(np.abs(shots[0] - references["left"]).mean()),
            float(np.abs(shots[1] - references["right"]).mean()),
        ],  # fmt: skip
    }
    offscreen.close()
    r.close()
    return out


if __name__ == "__main__":
    print(json.dumps({"quad_buffer": quad_buffer, "frame_sequential": frame_sequential}[sys.argv[1]]()))
