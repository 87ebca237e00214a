"""Window checks run in their own process (GLX there, never beside EGL): prints one JSON object.

DISPLAY=:N python tests/integration/window_checks.py quad_buffer|frame_sequential|layout MODE WxH
DISPLAY=:N python tests/integration/window_checks.py output_windows MODE LAYOUT (LAYOUT: two | mixed)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from cave.geometry.meshes import sphere  # noqa: E402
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


def outputs_scene(mode: str, layout: str):
    """A front wall of two overlapping outputs (blend auto): ``two`` gives each its own window at a
    rectangle; ``mixed`` gives only the second one, the first stays in the wall's window."""
    import yaml

    from cave.config import parse_config
    from tests.integration.helpers import ROOT

    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    wall = next(w for w in data["walls"] if w["name"] == "front")
    a = {"name": "a", "region": [0.0, 0.0, 0.6, 1.0]}
    b = {"name": "b", "region": [0.4, 0.0, 1.0, 1.0], "window": [200, 40, 64, 48], "gain": [0.9, 1.0, 0.8]}
    if layout == "two":
        a["window"] = [10, 20, 56, 48]
    wall.update(resolution=[96, 48], stereo=mode, display="window", window=[300, 100, 96, 48], outputs=[a, b])
    data["walls"] = [wall]
    data["render"]["msaa"] = 0
    data["scene"]["objects"] = [{"name": "ball", "mesh": "builtin:sphere", "material": METAL}]
    data["scene"]["lights"] = [{"position": [0.3, 2.6, 0.6]}]
    cfg = parse_config(data, base=ROOT / "config")
    return cfg, gs.items_for(cfg, [sphere(3)])


def output_windows(mode: str, layout: str) -> dict:
    """Two frames (parity 0, 1) on a wall whose outputs have windows of their own: per window, its
    place and size, and per stereo pass the largest difference of its viewport of the back buffer
    from the headless image of that output and eye (ProjectorOutputs at the pass's size, drawn in
    the same context)."""
    from wall_node.gl import GLRenderer, WindowOutput, stereo
    from wall_node.gl.outputs import ProjectorOutputs

    cfg, items = outputs_scene(mode, layout)
    wall = cfg.wall("front")
    window = WindowOutput(wall, fullscreen=False)
    r = GLRenderer(cfg, wall, items, output=window, msaa=0)
    glfw = window.glfw
    out: dict = {"windows": [], "frames": [], "errors": []}
    for s in window.surfaces:
        out["windows"].append({"outputs": [p.name for p in s.plans], "pos": list(glfw.get_window_pos(s.window)),
                               "size": list(s.size)})  # fmt: skip
    references: dict = {}
    for k, wf in enumerate(frames(cfg, items, 2)):
        r.render(wf)
        for s in window.surfaces:  # each window's context's GL errors after drawing into it (before any read)
            glfw.make_context_current(s.window)
            out["errors"].append(s.ctx.error)
        glfw.make_context_current(window.window)
        shots = [window.read(i).astype(int) for i in range(len(window.surfaces))]
        for s in window.surfaces:  # reading the default framebuffer back sets GL_INVALID_OPERATION on Mesa
            glfw.make_context_current(s.window)  # (the single-window read does too): not the drawing's error
            _ = s.ctx.error
        glfw.make_context_current(window.window)
        r.present(k)
        passes = []
        for i, s in enumerate(window.surfaces):
            for plan in s.plans:
                x0, y0, w, h = s.viewports[plan.name]
                for p in stereo.passes(mode, (w, h), wf.frame.parity):
                    x, y, vw, vh = p.viewport
                    x, y = x0 + x, y0 + y
                    scale = (vw / plan.size[0], vh / plan.size[1])
                    if scale not in references:
                        ref = ProjectorOutputs(wall, scale)
                        references[scale] = (GLRenderer(cfg, wall, items, ctx=window.ctx, output=ref, msaa=0), ref)
                    ref_r, ref = references[scale]
                    ref_r.render(wf)
                    image = ref.image(plan.name, str(p.eye)).astype(int)
                    rows = slice(s.size[1] - y - vh, s.size[1] - y)  # GL rows go bottom-up
                    part = shots[i][rows, x : x + vw]
                    passes.append({"window": i, "output": plan.name, "eye": str(p.eye), "viewport": [x, y, vw, vh],
                                   "shape": list(image.shape[:2]), "max_diff": int(np.abs(part - image).max()),
                                   "mean": float(part.mean())})  # fmt: skip
        out["frames"].append(passes)
    for ref_r, _ in references.values():
        ref_r.close()
    r.close()
    return out


if __name__ == "__main__":
    checks = {"quad_buffer": quad_buffer, "frame_sequential": frame_sequential, "layout": layout,
              "output_windows": output_windows}  # fmt: skip
    print(json.dumps(checks[sys.argv[1]](*sys.argv[2:])))
