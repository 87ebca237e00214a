"""Curved screens (issue 26, part 3), headless on EGL (Mesa llvmpipe on this machine).

    python benchmarks/bench_curved.py [--size WxH] [--frames N]

Table 1 times a frame (compute + draw of both eyes, ``glFinish``ed; wall clock and the process's CPU time, llvmpipe's threads included,
the steadier number on a shared machine) of a curved wall against a
planar wall of the same output pixels, interleaved in one context: the wall ``cyl_front_left``
of ``config/cylinder_270.yaml`` (67.5 degrees of a 3 m cylinder: two chord facets) and the
bundled front wall (3 m x 2.4 m), both at ``--size``, the example's scene (ten metal beads around
the user), the head walking slowly. ``facets`` is the facets' pixels against the output's; the
``resample`` column times the output pass alone (both eyes).

Table 2 is the accuracy the tests check (tests/integration/test_curved_gl.py), measured over
more positions: a 3 cm emissive marker centred on a known point of the cylinder, found in the
image (brightness-weighted centre) against :func:`cave.geometry.curved.pixel_of`, for 18 head
positions across the room and 9 points of the wall, both eyes (192 x 136 output, 18 mm pixels).
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cave.config import parse_config  # noqa: E402
from cave.geometry.curved import pixel_of, surface_points  # noqa: E402
from cave.geometry.meshes import icosphere, make_mesh  # noqa: E402
from cave.model.highlight import prepare  # noqa: E402
from cave.wire.protocol import Frame, ObjectState  # noqa: E402
from wall_node.compute import SceneItem, load_scene  # noqa: E402
from wall_node.gl import standalone_context  # noqa: E402
from wall_node.local import LocalWall  # noqa: E402

EMISSIVE = {"diffuse": [0, 0, 0], "specular": [0, 0, 0], "ambient": [1, 1, 1], "shininess": 1}


def config(size: tuple[int, int], curved: bool, objects=None):
    d = yaml.safe_load((ROOT / "config" / "cylinder_270.yaml").read_text())
    if curved:
        d["walls"] = [dict(d["walls"][1], resolution=list(size))]
    else:
        front = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())["walls"]
        d["walls"] = [dict(next(w for w in front if w["name"] == "front"), resolution=list(size))]
    d["render"] = {"msaa": 0}
    if objects is not None:
        d["scene"]["objects"] = objects
    return parse_config(d, base=ROOT / "config")


def frame(cfg, head, models=None) -> Frame:
    head = np.asarray(head, float)
    left, right = tuple(head - [0.032, 0, 0]), tuple(head + [0.032, 0, 0])
    objs = tuple(ObjectState(tuple(np.asarray(m, float).ravel()), "none") for m in models) if models is not None \
        else tuple(ObjectState(tuple(o_model(o).ravel()), "none") for o in cfg.scene.objects)  # fmt: skip
    return Frame(0.0, tuple(head), (0.0, 0.0, 0.0, 1.0), left, right, parity=0, objects=objs)


def o_model(o) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] *= o.scale
    m[:3, 3] = o.position
    return m


def timing(size: tuple[int, int], frames: int) -> None:
    ctx = standalone_context()
    walls = {}
    for name, curved in (("curved", True), ("planar", False)):
        cfg = config(size, curved)
        walls[name] = (cfg, LocalWall.build(cfg, cfg.walls[0], items=load_scene(cfg), ctx=ctx, msaa=0, with_app=False))
    times: dict[str, list[float]] = {n: [] for n in walls}
    cpu: dict[str, list[float]] = {n: [] for n in walls}  # the process's CPU time (llvmpipe's threads too)
    resample: list[float] = []
    for i in range(frames + 2):
        head = (0.2 * np.sin(0.1 * i), 1.6, 0.1 * np.cos(0.1 * i))
        for name, (cfg, lw) in walls.items():
            fr = frame(cfg, head)
            t, c = time.perf_counter(), time.process_time()
            wf = lw.compute(i, fr)
            lw.draw(i, fr, wf)
            ctx.finish()
            if i >= 2:  # two warm-up frames
                times[name].append(time.perf_counter() - t)
                cpu[name].append(time.process_time() - c)
            if name == "curved" and i >= 2:
                r = lw.renderer
                vps = [np.asarray(e.projection) @ np.asarray(e.view) for f in wf.facets for e in f.eyes if e.eye == "left"]
                c = time.process_time()
                for eye in r.eyes:
                    r._resample(eye, vps, r.atlases[eye], (0, 0, 0, 1), r.targets[eye])
                ctx.finish()
                resample.append(time.process_time() - c)
    r = walls["curved"][1].renderer
    facet_px = sum(f.size[0] * f.size[1] for f in r.facets)
    print(f"Table 1: a frame (both eyes), {size[0]}x{size[1]} output, median of {frames}")
    print(f"{'wall':<8} {'frame (ms)':>11} {'cpu (ms)':>9} {'resample cpu (ms)':>18} {'facets':>24}")
    med = {n: (1e3 * statistics.median(times[n]), 1e3 * statistics.median(cpu[n])) for n in walls}
    print(f"{'planar':<8} {med['planar'][0]:>11.1f} {med['planar'][1]:>9.1f} {'-':>18} {'-':>24}")
    facets = f"{len(r.facets)}: {facet_px / (size[0] * size[1]):.2f}x the pixels"
    print(f"{'curved':<8} {med['curved'][0]:>11.1f} {med['curved'][1]:>9.1f} "
          f"{1e3 * statistics.median(resample):>18.1f} {facets:>24}")  # fmt: skip
    print(f"ratio curved / planar: {med['curved'][0] / med['planar'][0]:.2f} (frame), "
          f"{med['curved'][1] / med['planar'][1]:.2f} (cpu); GL renderer {ctx.info['GL_RENDERER']}")  # fmt: skip
    for _, lw in walls.values():
        lw.close()
    ctx.release()


def accuracy() -> None:
    ctx = standalone_context()
    size = (192, 136)
    cfg = config(size, True, [{"name": "m", "mesh": "builtin:sphere", "material": EMISSIVE}])
    wall = cfg.walls[0]
    s = wall.surface
    v, f = icosphere(2, 0.03)
    mesh = make_mesh(v, f)
    o = cfg.scene.objects[0]
    items = [SceneItem(0, o, mesh, prepare(mesh), mesh.bounding_sphere[1], 0.0, tuple(mesh.bounding_sphere[0]))]
    lw = LocalWall.build(cfg, wall, items=items, ctx=ctx, msaa=0, with_app=False)
    bg = 255 * max(cfg.scene.background)
    errors = []
    heads = list(itertools.product((-1.2, 0.0, 1.2), (1.2, 1.8), (-1.2, 0.0, 1.2)))
    for head, u, t in itertools.product(heads, (0.03, 0.5, 0.97), (0.05, 0.5, 0.95)):
        p = surface_points(s, np.array(u), np.array(t))
        m = np.eye(4)
        m[:3, 3] = p
        fr = frame(cfg, head, [m])
        wf = lw.compute(0, fr)
        lw.draw(0, fr, wf)
        want = pixel_of(s, p, size)
        for eye in ("left", "right"):
            img = lw.image(eye).astype(float).max(axis=-1)
            w = np.clip(img - bg - 4, 0, None)
            ys, xs = np.nonzero(w)
            got = np.array([(xs + 0.5) @ w[ys, xs], (ys + 0.5) @ w[ys, xs]]) / w[ys, xs].sum()
            errors.append(float(np.hypot(*(got - want))))
    e = np.array(errors)
    print(f"\nTable 2: marker on the cylinder, predicted vs found pixel, {len(e)} images (18 heads x 9 points x 2 eyes)")
    print(f"error (px): mean {e.mean():.3f}, p95 {np.percentile(e, 95):.3f}, max {e.max():.3f}")
    lw.close()
    ctx.release()


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="640x453", help="output pixels WxH (default 640x453)")
    p.add_argument("--frames", type=int, default=15, help="frames timed per wall (default 15)")
    a = p.parse_args(argv)
    size = tuple(int(x) for x in a.size.split("x"))
    timing((size[0], size[1]), a.frames)
    accuracy()


if __name__ == "__main__":
    main()
