"""Window checks run in their own process (GLX there, never beside EGL): prints one JSON object.

DISPLAY=:N python tests/integration/window_checks.py quad_buffer|frame_sequential|layout MODE WxH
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


def frames(cfg, items, n):
    model = gs.translate(0.0, 1.3, -0.7, 0.35)
    return [gs.compute(cfg, "front", items, gs.frame(cfg, (-0.1, 1.5, 0.3), (0.1, 1.5, 0.3), [model],
                                                     parity=k % 2), number=k) for k in range(n)]  # fmt: skip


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
    window = WindowOutput(wall, size=(64, 48), fullscreen=False)
    offscreen = GLRenderer(cfg, wall, items, ctx=window.ctx, msaa=0)  # reference images, same context
    four = frames(cfg, items, 4)
    offscreen.render(four[0])
    references = {e: offscreen.image(e).astype(int) for e in ("left", "right")}
    r = GLRenderer(cfg, wall, items, output=window)
    shots = []
    for k, wf in enumerate(four):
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


def layout(mode: str, size: str) -> dict:
    """Two frames (parity 0, 1) in a window of ``size``: each pass's region of the back buffer
    against that eye's offscreen image at the table's size, drawn in the same context."""
    from wall_node.gl import GLRenderer, WindowOutput, stereo

    w, h = (int(v) for v in size.split("x"))
    cfg, items = scene(mode)
    wall = cfg.wall("front")
    window = WindowOutput(wall, size=(w, h), fullscreen=False)
    r = GLRenderer(cfg, wall, items, output=window)
    out: dict = {"window": list(window.size), "frames": []}
    for k, wf in enumerate(frames(cfg, items, 2)):
        r.render(wf)
        shot = window.read().astype(int)
        r.present(k)
        covered = np.zeros(shot.shape[:2], dtype=int)
        regions = []
        for p in stereo.passes(mode, window.size, wf.frame.parity):
            x, y, vw, vh = p.viewport
            rows = slice(window.size[1] - y - vh, window.size[1] - y)  # GL rows go bottom-up
            covered[rows, x : x + vw] += 1
            reference = GLRenderer(cfg, wall, items, ctx=window.ctx, size=(vw, vh), msaa=0)
            reference.render(wf)
            diff = np.abs(shot[rows, x : x + vw] - reference.image(p.eye).astype(int))
            regions.append({"eye": str(p.eye), "viewport": list(p.viewport), "max_diff": int(diff.max())})
            reference.close()
        out["frames"].append({"regions": regions, "covered_once": bool((covered == 1).all())})
    out["shown"] = window.shown
    r.close()
    return out


if __name__ == "__main__":
    checks = {"quad_buffer": quad_buffer, "frame_sequential": frame_sequential, "layout": layout}
    print(json.dumps(checks[sys.argv[1]](*sys.argv[2:])))
