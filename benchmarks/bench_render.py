"""Benchmark of the wall renderer (issue 5), headless on EGL (Mesa llvmpipe on this machine).

    python benchmarks/bench_render.py [--quick]

Tables: (1) our frame with the emphasis (classification included) and without it (no
classification: the same frustum, drawn plain) against a bare moderngl Phong of the same formula
and vispy (``pip install vispy``; offscreen through EGL, ``EGL_PLATFORM=surfaceless``), cow and
bunny, 640x512 and 1280x1024, MSAA 4 and 0, measured interleaved round by round (``--rounds``
rounds of ``--frames`` frames per contender), ratios with the min..max of the per-round ratios
(``--quick``: 640x512 only, 11 rounds of 3 frames, about a minute); (2) against pyvista
(``pip install pyvista``); error against run time of
per-vertex / per-fragment shading and MSAA against a 4x4 supersampled reference; and the time
saved by leaving out what a scene does not need. Times are medians, in ms, measured side by side
in one process; GL work is synchronised with ``ctx.finish()`` (readback where marked). numpy's
BLAS is pinned to one thread for the whole process, as a wall process pins it
(``wall_node.host.pin_blas_threads``): every column runs with it alike.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import moderngl
import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
COW = ROOT.parent / "shared" / "data" / "cow.obj"

from cave.config import parse_config  # noqa: E402
from cave.frame.compose import FrameComposer  # noqa: E402
from cave.geometry.meshes import load_mesh, torus  # noqa: E402
from wall_node.compute import WallComputer, load_scene  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402
from wall_node.host import pin_blas_threads  # noqa: E402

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
    from cave.geometry.samples import make_sample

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
        wf = computer.compute(0, frame, defer=True)  # as a wall does
        r.render(wf)
        if readback:
            for eye in r.targets:
                r.image(eye)
        ctx.finish()

    ms = median_ms(run, repeat)
    return ms, r


BUNNY = ROOT.parent / "shared" / "data" / "stanford-bunny.obj"

BARE_VERTEX = """
#version 330
uniform mat4 mvp;
uniform mat4 model_rel;
uniform mat3 normal_matrix;
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_pos;
out vec3 v_normal;
void main() {
    gl_Position = mvp * vec4(in_pos, 1.0);
    v_pos = (model_rel * vec4(in_pos, 1.0)).xyz;
    v_normal = normal_matrix * in_normal;
}
"""

BARE_FRAGMENT = """
#version 330
uniform vec3 light_pos[N];
uniform vec3 light_int[N];
uniform vec3 kd, ks, ka;
uniform float shininess;
in vec3 v_pos;
in vec3 v_normal;
out vec4 frag_color;
void main() {  // Phong as a user writes it: the same formula, nothing specialised
    vec3 n = normalize(v_normal), v = normalize(-v_pos), c = ka;
    for (int i = 0; i < N; ++i) {
        vec3 l = normalize(light_pos[i] - v_pos);
        float ndl = dot(n, l);
        if (ndl > 0.0) c += light_int[i] * (kd * ndl + ks * pow(max(dot(reflect(-l, n), v), 0.0), shininess));
    }
    frag_color = vec4(clamp(c, 0.0, 1.0), 1.0);
}
"""


class BarePhong:
    """A bare moderngl Phong of our formula: same mesh, matrices, MSAA and readback; no culling."""

    def __init__(self, ctx, cfg, item, wf, size, msaa):
        from cave.geometry.projection import eye_relative_mvp

        self.ctx, self.size = ctx, size
        lights = cfg.scene.lights
        self.prog = ctx.program(vertex_shader=BARE_VERTEX, fragment_shader=BARE_FRAGMENT.replace("[N]", f"[{len(lights)}]")
                                .replace("< N", f"< {len(lights)}"))  # fmt: skip
        data = np.hstack([item.mesh.vertices, item.prepared.vertex_normals]).astype("f4")
        self.vbo, self.ibo = ctx.buffer(data.tobytes()), ctx.buffer(item.mesh.faces.astype("u4").tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f 3f", "in_pos", "in_normal")], index_buffer=self.ibo)
        ev, model = wf.eyes[0], wf.frame.objects[0].matrix
        eye = np.asarray(ev.position, float)
        rel = model.copy()
        rel[:3, 3] -= eye
        m = item.spec.material
        self.prog["mvp"].write(np.ascontiguousarray(eye_relative_mvp(ev.projection, ev.view, model).T, "f4"))
        self.prog["model_rel"].write(np.ascontiguousarray(rel.T, "f4"))
        self.prog["normal_matrix"].write(np.ascontiguousarray(np.linalg.inv(model[:3, :3]), "f4"))
        self.prog["light_pos"].write((np.array([lt.position for lt in lights]) - eye).astype("f4"))
        self.prog["light_int"].write(np.array([lt.intensity for lt in lights], "f4"))
        self.prog["kd"].value, self.prog["ks"].value, self.prog["ka"].value = m.diffuse, m.specular, m.ambient
        self.prog["shininess"].value = m.shininess
        self.out = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)])
        self.fbo = self.out
        if msaa:
            self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, samples=msaa)],
                                       depth_attachment=ctx.depth_renderbuffer(size, samples=msaa))  # fmt: skip
        else:
            self.out = self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)],
                                                  depth_attachment=ctx.depth_renderbuffer(size))  # fmt: skip
        self.bg = cfg.scene.background

    def frame(self) -> np.ndarray:
        self.fbo.use()
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.fbo.clear(*self.bg, 1.0, depth=1.0)
        self.vao.render()
        if self.fbo is not self.out:
            self.ctx.copy_framebuffer(self.out, self.fbo)
        data = self.out.read(components=3)
        return np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], 3)[::-1].copy()


class VispyPeer:
    """vispy's Mesh with its Phong shading filter, offscreen through EGL, readback included."""

    def __init__(self, mesh_item, size, coverage, material):
        from vispy import scene as vscene

        self.canvas = vscene.SceneCanvas(size=size, show=False, bgcolor=(0.05, 0.05, 0.08, 1.0))
        view = self.canvas.central_widget.add_view()
        verts = mesh_item.mesh.vertices - mesh_item.mesh.bounding_sphere[0]
        mesh = vscene.visuals.Mesh(vertices=verts, faces=mesh_item.mesh.faces, shading="smooth",
                                   color=(*material["diffuse"], 1.0), parent=view.scene)  # fmt: skip
        mesh.shading_filter.shininess = material["shininess"]
        mesh.shading_filter.specular_coefficient = 1.0
        view.camera = vscene.TurntableCamera(fov=45.0, elevation=20.0, azimuth=30.0)
        view.camera.set_range()
        self.view = view
        for _ in range(3):  # scale the distance to the coverage of our image
            got = self.coverage()
            view.camera.scale_factor = view.camera.scale_factor * np.sqrt(max(got, 1e-3) / coverage)
        self.got = self.coverage()

    def coverage(self) -> float:
        img = self.canvas.render(alpha=False)
        return float((np.abs(img[..., :3].astype(int) - [13, 13, 20]).max(axis=-1) > 2).mean())

    def frame(self) -> np.ndarray:
        self.canvas.set_current()  # vispy's own context; ours is made current again by `mine`
        return self.canvas.render(alpha=False)


def coverage(img: np.ndarray, bg=(13, 13, 20)) -> float:
    return float((np.abs(img.astype(int) - bg).max(axis=-1) > 2).mean())


def table_speed(ctx, quick: bool, rounds: int, frames: int):
    """Ours (emphasis on, with classification; off, without) against a bare Phong and vispy, interleaved."""
    print(
        "\nTable 1. Frame time (ms, median of rounds; readback included): ours with the emphasis"
        " (classification included) and without (no classification), a bare moderngl Phong of the same"
        " formula (no culling), vispy; ratios median [min..max of the per-round ratios];"
        f" {rounds} rounds of {frames} frames, numpy BLAS on one thread as in a wall"
    )
    vispy_note = None
    try:
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")  # vispy's EGL asks for the default display
        import vispy

        vispy.use(app="egl")
    except Exception as exc:  # vispy missing or no EGL display for it
        vispy_note = f"vispy unavailable: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
    if vispy_note:
        print(f"  ({vispy_note})")
    else:
        print("  (vispy's offscreen render() draws into a single-sample framebuffer: its column is MSAA 0 always)")
    print("  (on: as a wall draws, each object classified after its main pass while llvmpipe rasterises"
          " that pass, compute(defer=True); eager: the same, classified before drawing)")
    print(f"{'mesh':<6} {'size':>9} {'MSAA':>4} {'cover':>5} {'on':>7} {'eager':>7} {'off':>7} {'bare':>7} {'vispy':>7}"
          f"  {'on/bare':<20} {'on/vispy':<20} {'on/off':<20} {'eager/on':<20}")  # fmt: skip
    meshes = [("cow", COW)] + ([] if not BUNNY.is_file() else [("bunny", BUNNY)])
    sizes = [(640, 512)] if quick else [(640, 512), (1280, 1024)]
    for name, path in meshes:
        for size in sizes:
            for msaa in (4, 0):
                cfg = scene_config(str(path), msaa=msaa)
                items = load_scene(cfg)
                wall = cfg.walls[0]
                computer = WallComputer(cfg, wall, items)
                frame = one_frame(cfg)
                wf = computer.compute(0, frame)
                on_r = GLRenderer(cfg, wall, items, ctx=ctx, size=size, msaa=msaa)
                off_r = GLRenderer(cfg, wall, items, ctx=ctx, size=size, msaa=msaa, emphasis=False)
                eye = wall.eyes[0]

                def on(on_r=on_r, computer=computer, frame=frame, eye=eye):  # as a wall: classified after the main pass
                    on_r.render(computer.compute(0, frame, defer=True))
                    return on_r.image(eye)

                def eager(on_r=on_r, computer=computer, frame=frame, eye=eye):  # classified before drawing
                    on_r.render(computer.compute(0, frame))
                    return on_r.image(eye)

                def off(off_r=off_r, wf=wf, eye=eye):  # the same frustum, no classification
                    off_r.render(wf)
                    return off_r.image(eye)

                bare = BarePhong(ctx, cfg, items[0], wf, size, msaa)
                def mine(fn):
                    def run():
                        ctx.mglo.__enter__()  # our context current again (vispy has its own)
                        return fn()

                    return run

                contenders = {"on": mine(on), "eager": mine(eager), "off": mine(off), "bare": mine(bare.frame)}
                cov = coverage(on())
                peer = None
                if not vispy_note:
                    peer = VispyPeer(items[0], size, cov, METAL)
                    contenders["vispy"] = peer.frame
                    ctx.mglo.__enter__()
                times = {k: [] for k in contenders}
                for fn in contenders.values():
                    fn()  # warm
                for _ in range(rounds):
                    for k, fn in contenders.items():  # interleaved: every contender once per round
                        t = time.perf_counter()
                        for _ in range(frames):
                            fn()
                        times[k].append((time.perf_counter() - t) / frames * 1e3)

                def ratio(a, b):
                    if b not in times:
                        return "-"
                    r = [x / y for x, y in zip(times[a], times[b])]
                    return f"{statistics.median(r):.2f} [{min(r):.2f}..{max(r):.2f}]"

                med = {k: statistics.median(v) for k, v in times.items()}
                vis = f"{med['vispy']:>7.2f}" if "vispy" in med else f"{'-':>7}"
                print(f"{name:<6} {size[0]:>4}x{size[1]:<4} {msaa:>4} {cov:>5.3f} {med['on']:>7.2f} {med['eager']:>7.2f}"
                      f" {med['off']:>7.2f} {med['bare']:>7.2f} {vis}  {ratio('on', 'bare'):<20}"
                      f" {ratio('on', 'vispy'):<20} {ratio('on', 'off'):<20} {ratio('eager', 'on'):<20}")  # fmt: skip
                ctx.mglo.__enter__()
                on_r.close()
                off_r.close()
                if peer is not None:
                    peer.canvas.close()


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
    p.add_argument("--rounds", type=int, help="Table 1: interleaved rounds (default 15, quick 11)")
    p.add_argument("--frames", type=int, help="Table 1: frames per contender and round (default 5, quick 3)")
    a = p.parse_args()
    if not COW.is_file():
        print(f"the cow is not at {COW}")
        return 1
    blas = pin_blas_threads(1)  # as a wall process does (wall_node.host): for every column alike
    ctx = standalone_context()
    print(f"GL: {ctx.info['GL_RENDERER']}")
    print("numpy BLAS threads: " + (", ".join(f"{k} {v}" for k, v in blas.items()) if blas
                                    else "not pinned (threadpoolctl is not installed)"))  # fmt: skip
    repeat = a.repeat or (3 if a.quick else 7)
    sizes = [(640, 512)] if a.quick else [(640, 512), (1280, 1024), (1920, 1200)]
    if "1" in a.tables:
        table_speed(ctx, a.quick, a.rounds or (11 if a.quick else 15), a.frames or (3 if a.quick else 5))
    if "3" in a.tables:
        table_error(ctx, str(COW), repeat)
    if "4" in a.tables:
        table_savings(ctx, str(COW), repeat)
    if "2" in a.tables:
        table_peer(ctx, str(COW), sizes, repeat)  # last: VTK makes its own GL context current
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
