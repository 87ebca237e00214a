"""Depth precision (issue 21, point 9), headless on EGL (Mesa llvmpipe on this machine).

    python benchmarks/bench_depth.py [--quick] [--size WxH] [--mesh PATH]

The cow (``../shared/data/cow.obj``, 1 m long) is drawn on the front wall of the bundled CAVE
and the visible surface of every pixel (``GLRenderer.face_ids``: which face the pixel shows) is
compared with a **float64 reference**: a ray cast in numpy (Moller-Trumbore, every ray from the
eye through a pixel centre, nearest hit, all in float64 from the eye and the model matrix, so
it is exact to ~1e-16 of the distance at any distance). ``correct`` is the fraction of the
reference's cow pixels on which GL shows the same face; ``lost`` the fraction on which GL shows
no cow at all (clipped or culled). A pixel centre within float32 rounding of an edge between two
faces may go either way, so a perfect renderer scores a little under 100 % (the 1 m row).

Cases:

* ``distance D``: the eye D m from the cow, looking at it through the front wall (the eye at
  z = D - 2, the cow 0.5 m behind the wall; 1 m long, it fills about a third of the window at
  every distance). ``D = 1e6``: the eye is 1e6 m from the CAVE origin (it may be 1e7).
* ``nav scale s``: the world (the cow 1.5 m ahead of the eye, 1 m long) scaled by ``s`` about
  the eye, as a navigation scale gesture made at the eyes: the image is the same at every
  scale, only the depth changes (at 1e-3 the cow is 1 mm long, 1.5 mm from the eye).
* ``mixed``: two cows in one eye, one at nav scale 1e-2 (1.5 cm away), one at 1e5 (150 km):
  one depth range must hold both.

Paths (the old ones are kept here only, to compare):

* ``before``: the old path: the projection of ``render.near``/``render.far`` (0.05 / 100 m),
  culling against those planes, a 24-bit fixed-point depth buffer, LESS;
* ``before, far 2e6``: the same with ``render.far: 2e6`` (what the issue tried);
* ``fallback``: what a GL without ``glClipControl`` draws now: the near/far fitted to the
  visible bounding spheres per eye and frame (``EyeView.near/far``), 24-bit depth, LESS;
* ``after``: the renderer as it is: reversed-Z, float32 depth, no far plane, the near plane
  fitted to the visible objects (down to 1 mm).

A second table times a frame of the after path against the fallback (float32 depth and clip
control against 24-bit depth), interleaved, in one context.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
COW = ROOT.parent / "shared" / "data" / "cow.obj"

from cave.config import parse_config  # noqa: E402
from cave.geometry.projection import frustum_planes, sphere_visible, with_depth_range  # noqa: E402
from cave.wire.protocol import Frame, ObjectState  # noqa: E402
from wall_node.compute import WallComputer, load_scene  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402

DISTANCES = (1.0, 100.0, 1e3, 1e6)
NAV_SCALES = (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3)
MATTE = {"diffuse": [0.7, 0.7, 0.7], "specular": [0.0, 0.0, 0.0], "shininess": 1}


def config(mesh: Path, size: tuple[int, int], far: float | None = None, objects: int = 1):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, resolution=list(size), stereo="mono") for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = 0
    if far is not None:
        data["render"]["far"] = far
    data["scene"]["objects"] = [{"name": f"cow{i}", "mesh": str(mesh), "material": MATTE} for i in range(objects)]
    return parse_config(data, base=ROOT / "config")


def cow_model(item, centre, length: float, pivot=None, scale: float = 1.0) -> np.ndarray:
    """The model placing the cow's bounding sphere at ``centre``, ``length`` m across, turned 30 degrees
    about y; then scaled by ``scale`` about ``pivot``."""
    mesh_centre, radius = item.mesh.bounding_sphere
    a = np.radians(30.0)
    m = np.eye(4)
    m[:3, :3] = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]) * (length / (2 * radius))
    m[:3, 3] = np.asarray(centre, float) - m[:3, :3] @ np.asarray(mesh_centre, float)
    if pivot is not None:
        s = np.eye(4)
        s[:3, :3] *= scale
        s[:3, 3] = np.asarray(pivot, float) * (1.0 - scale)
        m = s @ m
    return m


def cases(item):
    out = []
    for d in DISTANCES:
        eye = np.array([0.0, 1.2, -2.0 + d])
        out.append((f"distance {d:g} m", eye, [cow_model(item, [0.0, 1.2, -2.0], 1.0)]))
    eye = np.array([0.0, 1.2, 0.3])
    for s in NAV_SCALES:
        out.append((f"nav scale {s:g}", eye, [cow_model(item, [0.05, 1.1, -1.2], 1.0, eye, s)]))
    near_cow = cow_model(item, [-0.45, 1.15, -1.2], 0.6, eye, 1e-2)  # 9 mm long, 1.5 cm away
    far_cow = cow_model(item, [0.45, 1.15, -1.2], 0.6, eye, 1e5)  # 60 km long, 150 km away
    out.append(("mixed: 1.5 cm and 150 km", eye, [near_cow, far_cow]))
    return out


# ---------------------------------------------------------------- the float64 reference


def ray_cast(wall, size, eye, mesh, models) -> np.ndarray:
    """Face per pixel (object * F + face; rows top to bottom, -1: nothing) of the nearest hit, in float64."""
    w, h = size
    b = wall.basis
    eye = np.asarray(eye, float)
    verts = np.concatenate([(m[:3, :3] @ mesh.vertices.T).T + m[:3, 3] for m in models])
    faces = np.concatenate([mesh.faces + k * len(mesh.vertices) for k in range(len(models))])
    tri = verts[faces]  # (F, 3, 3)
    # pixel coordinates of every vertex on the screen plane (rays from the eye), for each face's pixel box
    rel = verts - eye
    along = rel @ b.normal
    plane = (b.pa - eye) @ b.normal
    hit = eye + rel * (plane / along)[:, None]
    px = ((hit - b.pa) @ b.right) / b.width * w - 0.5
    py = ((hit - b.pa) @ b.up) / b.height * h - 0.5
    depth = np.full((h, w), np.inf)
    face = np.full((h, w), -1, dtype=np.int64)
    cols, rows = np.arange(w), np.arange(h)
    for f in range(len(faces)):
        idx = faces[f]
        if (along[idx] >= 0).any():
            continue  # a vertex behind the eye: none here (every case keeps the cow ahead)
        x0, x1 = int(np.floor(px[idx].min())), int(np.ceil(px[idx].max()))
        y0, y1 = int(np.floor(py[idx].min())), int(np.ceil(py[idx].max()))
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w - 1), min(y1, h - 1)
        if x0 > x1 or y0 > y1:
            continue
        cx, cy = np.meshgrid(cols[x0 : x1 + 1], rows[y0 : y1 + 1])
        points = b.pa + np.outer((cx.ravel() + 0.5) / w * b.width, b.right) + np.outer((cy.ravel() + 0.5) / h * b.height, b.up)
        d = points - eye
        v0, v1, v2 = tri[f]
        e1, e2 = v1 - v0, v2 - v0
        pvec = np.cross(d, e2)
        det = pvec @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tvec = eye - v0
            u = (pvec @ tvec) * inv
            qvec = np.cross(tvec, e1)
            v = (d @ qvec) * inv
            t = (qvec @ e2) * inv
        ok = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        yy, xx = cy.ravel()[ok], cx.ravel()[ok]
        nearer = t[ok] < depth[yy, xx]
        depth[yy[nearer], xx[nearer]] = t[ok][nearer]
        face[yy[nearer], xx[nearer]] = f
    return face[::-1]  # rows top to bottom, as the face-id images


# ---------------------------------------------------------------- the GL paths


class OldTarget:
    """A 24-bit fixed-point depth target (moderngl's own depth renderbuffer), cleared to 1, LESS."""

    def __init__(self, ctx, size):
        self.ctx, self.size = ctx, size
        self.fbo = ctx.framebuffer(color_attachments=[ctx.texture(size, 4)], depth_attachment=ctx.depth_renderbuffer(size))

    def face_ids(self, renderer, wf, ev) -> np.ndarray:
        self.fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        renderer.eye_renderer.draw(wf, ev, face_ids=True)
        rgba = np.frombuffer(self.fbo.read(components=4), np.uint8).reshape(self.size[1], self.size[0], 4)[::-1]
        rgba = rgba.astype(np.int64)
        f = rgba[..., 0] | (rgba[..., 1] << 8) | (rgba[..., 2] << 16)
        return combined(rgba[..., 3] - 1, f - 1, renderer.items[0].mesh)


def combined(obj, face, mesh) -> np.ndarray:
    """object * F + face where a face shows, else -1 (the numbering of :func:`ray_cast`)."""
    return np.where((obj >= 0) & (face >= 0), obj * len(mesh.faces) + face, -1)


def old_view(ev, items, models):
    """The old path's eye: the configured near/far projection (as built), culled against its planes."""
    seen = []
    for item, model in zip(items, models):
        centre = model[:3, :3] @ np.asarray(item.centre) + model[:3, 3]
        stretch = float(np.linalg.svd(model[:3, :3], compute_uv=False).max())
        seen.append(sphere_visible(frustum_planes(ev.projection, ev.view), centre, item.radius * stretch))
    return replace(ev, visible=seen)


def measure(a) -> list[tuple]:
    size = a.size
    ctx = standalone_context()
    rows = []
    setups = {}
    for name, eye, models in cases(load_scene(config(a.mesh, size))[0]):
        n_obj = len(models)
        if n_obj not in setups:
            cfg, cfg_far = config(a.mesh, size, objects=n_obj), config(a.mesh, size, far=2e6, objects=n_obj)
            items = load_scene(cfg)
            r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
            if not r.depth.reversed:
                print("note: this GL has no glClipControl; 'after' is the fixed-range fallback", file=sys.stderr)
            setups[n_obj] = (cfg, cfg_far, items, r, OldTarget(ctx, size))
        cfg, cfg_far, items, r, old = setups[n_obj]
        wall, mesh = cfg.wall("front"), items[0].mesh
        t0 = time.perf_counter()
        ref = ray_cast(wall, size, eye, mesh, models)
        frame = Frame(0.0, tuple(eye), (0.0, 0.0, 0.0, 1.0), tuple(eye), tuple(eye),
                      objects=tuple(ObjectState(tuple(m.ravel()), "none") for m in models))  # fmt: skip
        wf = WallComputer(cfg, wall, items).compute(0, frame)
        wf_far = WallComputer(cfg_far, wall, items).compute(0, frame)
        ev, ev_far = wf.eyes[0], wf_far.eyes[0]
        images = {
            "before": old.face_ids(r, wf, old_view(ev, items, models)),
            "before, far 2e6": old.face_ids(r, wf_far, old_view(ev_far, items, models)),
            "fallback": old.face_ids(r, wf, replace(ev, projection=with_depth_range(ev.projection, ev.fixed_near, ev.far))),
            "after": combined(*r.face_ids(wf, ev.eye), mesh),
        }
        shown = ref >= 0
        n = int(shown.sum())
        scores = {k: ((img[shown] == ref[shown]).mean(), (img[shown] < 0).mean()) if n else (np.nan, np.nan)
                  for k, img in images.items()}  # fmt: skip
        rows.append((name, n, scores, ev.near, time.perf_counter() - t0))
        print(f"  {name}: {n} px, {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    for setup in setups.values():
        setup[3].close()
    return rows


def timing(a, rounds: int, frames: int) -> dict[str, list[float]]:
    """Frame time (ms: compute + render + finish) of the after path and the fixed-point fallback,
    the cow 1.5 m ahead at ``--timing-size``, interleaved round by round in one context."""
    from wall_node.gl.depth import _ATTR, DepthMode

    size = a.timing_size
    ctx = standalone_context()
    cfg = config(a.mesh, size)
    items = load_scene(cfg)
    wall = cfg.wall("front")
    after = GLRenderer(cfg, wall, items, ctx=ctx)
    mode = getattr(ctx, _ATTR)
    fixed = DepthMode(ctx)
    fixed.reversed = False  # as on a GL without glClipControl
    setattr(ctx, _ATTR, fixed)
    fallback = GLRenderer(cfg, wall, items, ctx=ctx)
    setattr(ctx, _ATTR, mode)
    eye = np.array([0.0, 1.2, 0.3])
    model = cow_model(items[0], [0.05, 1.1, -1.2], 1.0)
    frame = Frame(0.0, tuple(eye), (0.0, 0.0, 0.0, 1.0), tuple(eye), tuple(eye),
                  objects=(ObjectState(tuple(model.ravel()), "none"),))  # fmt: skip
    computer = WallComputer(cfg, wall, items)
    out: dict[str, list[float]] = {"after": [], "fallback": []}
    for r in (after, fallback):  # warm up
        r.render(computer.compute(0, frame))
        ctx.finish()
    for _ in range(rounds):
        for name, r in (("after", after), ("fallback", fallback)):
            for _ in range(frames):
                t0 = time.perf_counter()
                r.render(computer.compute(0, frame))
                ctx.finish()
                out[name].append(1e3 * (time.perf_counter() - t0))
    after.close()
    fallback.close()
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="80x64 pixels instead of 240x192")
    p.add_argument("--size", help="WxH (default 240x192; quick 80x64)")
    p.add_argument("--mesh", type=Path, default=COW)
    p.add_argument("--timing-size", default="640x512", help="WxH of the frame-time table (default 640x512)")
    p.add_argument("--rounds", type=int, help="frame-time rounds (default 9, quick 3), 5 frames per path each")
    a = p.parse_args()
    a.size = tuple(int(v) for v in a.size.split("x")) if a.size else ((80, 64) if a.quick else (240, 192))
    a.timing_size = tuple(int(v) for v in a.timing_size.split("x"))
    rows = measure(a)
    paths = ("before", "before, far 2e6", "fallback", "after")
    print(f"Depth precision: {a.mesh.name}, front wall {a.size[0]}x{a.size[1]}, against a float64 ray cast")
    print("(correct: pixels showing the reference's face; lost: pixels where the object vanished)\n")
    print("| case | object px | near (m, after) | " + " | ".join(f"{k} correct / lost" for k in paths) + " |")
    print("|---|---:|---:|" + "---:|" * len(paths))
    for name, n, scores, near, _ in rows:
        cells = " | ".join(f"{100 * c:.1f} % / {100 * lost:.1f} %" for c, lost in (scores[k] for k in paths))
        print(f"| {name} | {n} | {near:.3g} | {cells} |")
    times = timing(a, a.rounds or (3 if a.quick else 9), 5)
    w, h = a.timing_size
    print(f"\nFrame time (ms; compute + render + finish, mono, MSAA 0), the cow at {w}x{h}, interleaved:\n")
    print("| path | median | min | max |\n|---|---:|---:|---:|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.2f} | {min(values):.2f} | {max(values):.2f} |")
    ratio = statistics.median(times["after"]) / statistics.median(times["fallback"])
    print(f"\nafter / fallback: {ratio:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
