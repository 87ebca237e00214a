"""Benchmark of the wall renderer (issue 5), headless on EGL (Mesa llvmpipe on this machine).

    python benchmarks/bench_render.py [--quick]

Tables: frame time per eye, plain Phong against the emphasis; against a peer renderer (pyvista,
installed only for this benchmark: ``pip install pyvista``); error against run time of
per-vertex / per-fragment shading and MSAA against a 4x4 supersampled reference; and the time
saved by leaving out what a scene does not need. Times are medians, in ms, measured side by side
in one process; GL work is synchronised with ``ctx.finish()`` (readback where marked).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
COW = ROOT.parent / "shared" / "data" / "cow.obj"

from cave.compose import FrameComposer  # noqa: E402
from cave.config import parse_config  # noqa: E402
from cave.meshes import load_mesh, torus  # noqa: E402
from wall_node.compute import WallComputer, load_scene  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402

METAL = {"diffuse": [0.7, 0.7, 0.7], "specular": [1.0, 1.0, 1.0], "shininess": 40}


def scene_config(mesh_path: str, stereo="mono", material=METAL, position=(0.0, 1.3, -0.7), msaa=4, size=0.9):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, stereo=stereo) for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = msaa
    mesh = load_mesh(mesh_path)
    _, radius = mesh.bounding_sphere
    data["scene"]["objects"] = [{"name": "cow", "mesh": mesh_path, "position": list(position), "scale": size / (2 * radius),
                                 "rotate_deg": [0, 30, 0], "material": material}]  # fmt: skip
    return parse_config(data, base=ROOT / "config")


def one_frame(cfg):
    from cave.samples import make_sample

    fc = FrameComposer(cfg)
    fc.update(make_sample(0.0, "head", (0.05, 1.6, 0.4)))
    return fc.compose(0)


def median_ms(fn, repeat):
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def time_wall(ctx, cfg, items, size, repeat, emphasis=True, per_vertex=False, readback=False, msaa=None):
    wall = cfg.walls[0]
    computer = WallComputer(cfg, wall, items)
    r = GLRenderer(cfg, wall, items, ctx=ctx, size=size, emphasis=emphasis, per_vertex=per_vertex, msaa=msaa)
    frame = one_frame(cfg)

    def run():
        wf = computer.compute(0, frame)
        r.render(wf)
        if readback:
            for eye in r.targets:
                r.image(eye)
        ctx.finish()

    ms = median_ms(run, repeat)
    return ms, r


def table_emphasis(ctx, path, sizes, repeat):
    print(
        "\nTable 1. Frame time per eye (ms), the cow (5804 faces), MSAA 4, one eye, classification included"
    )
    print(f"{'resolution':>11} {'plain':>8} {'emphasis':>9} {'ratio':>6}   {'classify only':>13}")
    for size in sizes:
        plain_cfg = scene_config(path, material=dict(METAL, specular=[0.0, 0.0, 0.0]))
        cfg = scene_config(path)
        plain_items, items = load_scene(plain_cfg), load_scene(cfg)
        # the same shading, specular kept: plain = no classification, no emphasis shader
        plain, _ = time_wall(ctx, cfg, items, size, repeat, emphasis=False)
        emph, _ = time_wall(ctx, cfg, items, size, repeat, emphasis=True)
        computer = WallComputer(cfg, cfg.walls[0], items)
        frame = one_frame(cfg)
        classify = median_ms(lambda computer=computer, frame=frame: computer.compute(0, frame), repeat)
        del plain_items
        print(
            f"{size[0]:>5}x{size[1]:<5} {plain:>8.2f} {emph:>9.2f} {emph / plain:>6.3f}   {classify:>13.2f}"
        )


def table_peer(ctx, path, sizes, repeat):
    print(
        "\nTable 2. Against a peer renderer: pyvista (VTK) offscreen, same cow, same size, MSAA 4, readback included"
    )
    try:
        import pyvista as pv
    except ImportError:
        print("  (pyvista not installed: pip install pyvista)")
        return
    print(f"{'resolution':>11} {'ours ms':>8} {'pyvista ms':>11} {'ours/peer':>10}")
    cfg = scene_config(path)
    items = load_scene(cfg)
    mesh = pv.read(str(path))
    # ours first for every size: VTK makes its own GL context current once it renders
    ours_ms = {
        size: time_wall(ctx, cfg, items, size, repeat, emphasis=True, readback=True)[0] for size in sizes
    }
    for size in sizes:
        ours = ours_ms[size]
        p = pv.Plotter(off_screen=True, window_size=size)
        p.add_mesh(mesh, color=(0.7, 0.7, 0.7), specular=1.0, specular_power=40, smooth_shading=True)
        p.enable_anti_aliasing("msaa", multi_samples=4)

        def peer(p=p):
            p.render()
            p.screenshot(return_img=True)

        theirs = median_ms(peer, repeat)
        p.close()
        print(f"{size[0]:>5}x{size[1]:<5} {ours:>8.2f} {theirs:>11.2f} {ours / theirs:>10.3f}")


def table_error(ctx, path, repeat):
    print(
        "\nTable 3. Error against run time at 640x512 (reference: per-fragment at 2560x2048, no MSAA, 4x4 box filter)"
    )
    cfg = scene_config(path)
    items = load_scene(cfg)
    _, ref_r = time_wall(ctx, cfg, items, (2560, 2048), 1, msaa=0)
    ref = ref_r.image(ref_r.wall.eyes[0]).astype(float).reshape(512, 4, 640, 4, 3).mean(axis=(1, 3))
    print(f"{'shading':<14} {'MSAA':>4} {'ms':>7} {'mean err':>9} {'max err':>8}   (0-255 per channel)")
    for per_vertex in (False, True):
        for msaa in (0, 4):
            ms, r = time_wall(ctx, cfg, items, (640, 512), repeat, per_vertex=per_vertex, msaa=msaa)
            err = np.abs(r.image(r.wall.eyes[0]).astype(float) - ref)
            name = "per-vertex" if per_vertex else "per-fragment"
            print(f"{name:<14} {msaa:>4} {ms:>7.2f} {err.mean():>9.3f} {err.max():>8.1f}")


def table_savings(ctx, path, repeat):
    print(
        "\nTable 4. Leaving out what the scene does not need (640x512, MSAA 4; compute + draw per wall frame)"
    )
    print(f"{'case':<52} {'ms':>7} {'vs ref':>8}   (ref: the full case above it)")
    size = (640, 512)
    full_cfg = scene_config(path, stereo="quad_buffer")
    full, _ = time_wall(ctx, full_cfg, load_scene(full_cfg), size, repeat)
    rows = [("stereo wall, specular object in view (full)", full)]
    mono_cfg = scene_config(path, stereo="mono")
    rows.append(("mono wall: one eye", time_wall(ctx, mono_cfg, load_scene(mono_cfg), size, repeat)[0]))
    off_cfg = scene_config(path, stereo="quad_buffer", position=(0.0, 1.3, 2.5))
    rows.append(
        (
            "object behind the viewer: not drawn, not classified",
            time_wall(ctx, off_cfg, load_scene(off_cfg), size, repeat)[0],
        )
    )
    matte_cfg = scene_config(path, stereo="quad_buffer", material=dict(METAL, specular=[0.0, 0.0, 0.0]))
    rows.append(
        (
            "non-specular object: no classification, plain shader",
            time_wall(ctx, matte_cfg, load_scene(matte_cfg), size, repeat)[0],
        )
    )
    big = torus(1.0, 0.4, 400, 200)  # 160k faces: where classification matters
    big_path = Path("/tmp/cave-bench-torus.stl")
    import trimesh

    trimesh.Trimesh(big.vertices, big.faces, process=False).export(big_path)
    big_cfg = scene_config(str(big_path), stereo="quad_buffer")
    big_ms = time_wall(ctx, big_cfg, load_scene(big_cfg), size, repeat)[0]
    big_matte = scene_config(
        str(big_path), stereo="quad_buffer", material=dict(METAL, specular=[0.0, 0.0, 0.0])
    )
    rows.append(("  160k-face torus, specular", big_ms))
    rows.append(
        ("  160k-face torus, non-specular", time_wall(ctx, big_matte, load_scene(big_matte), size, repeat)[0])
    )
    for label, c in (
        ("  160k torus, specular: compute only", big_cfg),
        ("  160k torus, non-specular: compute only", big_matte),
    ):
        computer = WallComputer(c, c.walls[0], load_scene(c))
        frame = one_frame(c)
        rows.append(
            (label, median_ms(lambda computer=computer, frame=frame: computer.compute(0, frame), repeat))
        )
    compute_ref = rows[-2][1]
    for name, ms in rows:
        ref = compute_ref if "compute only" in name else big_ms if name.startswith("  ") else full
        print(f"{name:<52} {ms:>7.2f} {ms / ref:>7.2f}x")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--tables", default="1234", help="which tables to run, e.g. 1 or 24")
    p.add_argument("--repeat", type=int, help="timing repeats (default 7, quick 3)")
    a = p.parse_args()
    if not COW.is_file():
        print(f"the cow is not at {COW}")
        return 1
    ctx = standalone_context()
    print(f"GL: {ctx.info['GL_RENDERER']}")
    repeat = a.repeat or (3 if a.quick else 7)
    sizes = [(640, 512)] if a.quick else [(640, 512), (1280, 1024), (1920, 1200)]
    if "1" in a.tables:
        table_emphasis(ctx, str(COW), sizes, repeat)
    if "3" in a.tables:
        table_error(ctx, str(COW), repeat)
    if "4" in a.tables:
        table_savings(ctx, str(COW), repeat)
    if "2" in a.tables:
        table_peer(ctx, str(COW), sizes, repeat)  # last: VTK makes its own GL context current
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
