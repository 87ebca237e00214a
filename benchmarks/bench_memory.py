"""Memory of a wall holding a ~1M-face mesh (issue 15), headless on EGL.

    python benchmarks/bench_memory.py [--quick]

A torus of 1000 x 500 sections (1 000 000 faces, 500 000 vertices; --quick: 300 x 150) is
saved as binary PLY in a temporary folder and loaded by a fresh process the way a wall loads
its scene: trimesh imported without scipy (``cave.geometry.meshes.import_trimesh_without_scipy``, as
``cave wall`` does), ``wall_node.compute.load_scene`` (mesh, prepared data, sample points,
adjacency), then a ``GLRenderer`` (the GL upload; offscreen 480x384, stereo), then two frames
computed and drawn. Table 1: the process's resident memory after each stage and its peak during
the stage (``VmRSS``/``VmHWM`` of /proc, the peak reset before each stage). Table 2: what the
wall holds, array by array (``nbytes``; an array that is a view of another one counts once) and
the GL buffers (their sizes; llvmpipe keeps them in process memory). Table 3: where the resident
memory of the last stage sits (glibc's ``mallinfo2``: heap in use and free pages it keeps;
/proc/self/smaps: other anonymous memory, LLVM, other libraries). Table 4: the same process in
variants, each its own run: the mesh drawn (as above); the frames computed but the mesh not drawn
(the eyes cleared only: the difference is the GL driver's working memory for drawing the mesh,
on llvmpipe its triangle bins, which a GPU keeps in video memory); llvmpipe rasterising on the
calling thread (``LP_NUM_THREADS=0``) or one thread; glibc with two malloc arenas
(``MALLOC_ARENA_MAX=2``). Its "draw ms" is the median time of a drawn stereo frame over 6 frames
(measured on a loaded machine it is only a rough guide; bench_render measures speed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
MiB = 1024 * 1024


def _status() -> tuple[float, float]:
    """(VmRSS, VmHWM) of this process, MiB."""
    values = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) / 1024
    return values["VmRSS"], values["VmHWM"]


def _reset_peak() -> None:
    try:
        Path("/proc/self/clear_refs").write_text("5")  # resets VmHWM to the current RSS
    except OSError:
        pass


def _arrays(obj, prefix: str, seen: set[int], out: list[tuple[str, str, int]], depth: int = 0) -> None:
    """(name, dtype/shape, bytes) of every numpy array reachable from obj's attributes."""
    if isinstance(obj, np.ndarray):
        base = obj
        while isinstance(base.base, np.ndarray):
            base = base.base
        key = id(base)
        if key in seen:
            out.append((prefix, f"{obj.dtype} {obj.shape} (view)", 0))
            return
        seen.add(key)
        out.append((prefix, f"{obj.dtype} {obj.shape}", int(base.nbytes)))
        return
    if depth > 3:
        return
    if isinstance(obj, dict):
        items = [(str(k), v) for k, v in obj.items()]
    elif isinstance(obj, tuple | list):
        items = [(str(i), v) for i, v in enumerate(obj)]
    elif hasattr(obj, "__dict__") or hasattr(obj, "__dataclass_fields__"):
        names = list(getattr(obj, "__dict__", {})) or list(obj.__dataclass_fields__)
        items = [(n, getattr(obj, n)) for n in names]
    else:
        return
    for name, value in items:
        _arrays(value, f"{prefix}.{name}", seen, out, depth + 1)


def _where() -> dict[str, float]:
    """Resident memory by kind, MiB: malloc's heap in use and kept free, other anonymous, libraries."""
    import ctypes

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
                     "fordblks", "keepcost")]  # fmt: skip

    out: dict[str, float] = {}
    try:
        info = ctypes.CDLL("libc.so.6").mallinfo2
        info.restype = MallInfo2
        m = info()
        out["malloc: in use (brk heap + mmapped chunks)"] = (m.uordblks + m.hblkhd) / MiB
    except (OSError, AttributeError):
        pass
    kinds: dict[str, float] = {}
    name = ""
    for line in Path("/proc/self/smaps").read_text().splitlines():
        first = line.split(maxsplit=1)[0]
        if "-" in first and not first.endswith(":"):
            parts = line.split()
            path = parts[5] if len(parts) > 5 else ""
            name = ("anonymous and [heap]" if path in ("", "[heap]") or path.startswith("[anon")
                    else "libLLVM" if "LLVM" in path
                    else "Mesa (libgallium, dri)" if "gallium" in path or "/dri/" in path
                    else "[stack]" if path.startswith("[stack") else "other files and libraries")  # fmt: skip
        elif first == "Rss:":
            kinds[name] = kinds.get(name, 0.0) + int(line.split()[1]) / 1024
    anon = kinds.pop("anonymous and [heap]", 0.0)
    if "malloc: in use (brk heap + mmapped chunks)" in out:
        used = out["malloc: in use (brk heap + mmapped chunks)"]
        out["anonymous beyond malloc's in-use (free pages kept, thread stacks, driver maps)"] = anon - used
    else:
        out["anonymous and [heap]"] = anon
    out.update(sorted(kinds.items(), key=lambda kv: -kv[1]))
    return out


def child(mesh_path: str, variant: str) -> None:
    """The measured process: prints one JSON object."""
    stages = []
    _reset_peak()
    from cave.geometry.meshes import import_trimesh_without_scipy

    import_trimesh_without_scipy()  # as cave wall does
    import time

    import yaml

    from cave.config import parse_config
    from cave.frame.compose import FrameComposer
    from cave.geometry.samples import make_sample
    from wall_node.compute import WallComputer, load_scene
    from wall_node.gl import GLRenderer, standalone_context
    from wall_node.host import release_free_heap

    ctx = standalone_context()
    stages.append(("imports + GL context", *_status()))
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [w for w in data["walls"] if w["name"] == "front"]
    data["scene"]["objects"] = [{"name": "torus", "mesh": mesh_path, "position": [0.0, 1.3, -0.7], "scale": 0.5,
                                 "material": {"diffuse": [0.7, 0.7, 0.7], "specular": [1.0, 1.0, 1.0],
                                              "shininess": 40}}]  # fmt: skip
    cfg = parse_config(data, base=ROOT / "config")
    _reset_peak()
    items = load_scene(cfg)
    release_free_heap()  # as cave wall does after loading
    stages.append(("load_scene (mesh, prepared, samples, adjacency)", *_status()))
    _reset_peak()
    wall = cfg.walls[0]
    r = GLRenderer(cfg, wall, items, ctx=ctx, size=(480, 384))
    ctx.finish()
    release_free_heap()
    stages.append(("GL upload (GLRenderer)", *_status()))
    _reset_peak()
    computer = WallComputer(cfg, wall, items)
    fc = FrameComposer(cfg)
    draw_s = []
    for k, x in enumerate((0.05, -0.1, 0.0, 0.1, -0.05, 0.08)):
        fc.update(make_sample(0.01 * k, "head", (x, 1.6, 0.4)))
        wf = computer.compute(k, fc.compose(k))
        if variant == "not drawn":
            for ev in wf.eyes:
                ev.visible = [False] * len(ev.visible)
        t0 = time.perf_counter()
        r.render(wf)
        ctx.finish()
        draw_s.append(time.perf_counter() - t0)
        if k == 1:
            highlighted = [int(c.highlighted.sum()) for ev in wf.eyes for c in ev.classes if c is not None]
            stages.append(("two frames computed and drawn", *_status()))
    where = _where()
    held: list[tuple[str, str, int]] = []
    seen: set[int] = set()
    item = items[0]
    _arrays(item.mesh, "mesh", seen, held)
    _arrays(item.prepared, "prepared", seen, held)
    gl = []
    for o in r.scene.objects:
        for name in ("vbo", "ibo", "emph_ibo"):
            buf = getattr(o, name, None)
            if buf is not None:
                gl.append((f"GL {name}", int(buf.size)))
        tex = getattr(o, "classes", None)
        if tex is not None:
            gl.append(("GL class texture", int(tex.width * tex.height * tex.components)))
    print(json.dumps({"faces": len(item.mesh.faces), "vertices": len(item.mesh.vertices), "stages": stages,
                      "held": held, "gl": gl, "highlighted": highlighted, "where": where,
                      "draw_ms": 1e3 * float(np.median(draw_s)), "scipy": "scipy" in sys.modules}))  # fmt: skip


#: Table 4's runs: (name, environment variables set for the measured process)
VARIANTS = (("mesh drawn", {}), ("not drawn", {}), ("LP_NUM_THREADS=0", {"LP_NUM_THREADS": "0"}),
            ("LP_NUM_THREADS=1", {"LP_NUM_THREADS": "1"}), ("MALLOC_ARENA_MAX=2", {"MALLOC_ARENA_MAX": "2"}))  # fmt: skip


def _run(path: Path, variant: str, env: dict[str, str]) -> dict:
    import os

    out = subprocess.run([sys.executable, __file__, "--child", str(path), "--variant", variant], capture_output=True,
                         text=True, check=False, env={**os.environ, **env})  # fmt: skip
    if out.returncode != 0:
        sys.exit(f"the measured process ({variant}) failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a 90 000-face torus instead of 1 000 000")
    p.add_argument("--child", help=argparse.SUPPRESS)
    p.add_argument("--variant", default="mesh drawn", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        child(a.child, a.variant)
        return
    import trimesh

    from cave.geometry.meshes import torus

    major, minor = (300, 150) if a.quick else (1000, 500)
    m = torus(1.0, 0.4, major, minor)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "torus.ply"
        trimesh.Trimesh(m.vertices, m.faces, process=False).export(path)
        del m
        runs = {name: _run(path, name, env) for name, env in VARIANTS}
    d = runs["mesh drawn"]
    print(f"\nTable 1. Wall process memory, torus {major}x{minor} ({d['faces']:,} faces, {d['vertices']:,} vertices)"
          f"{'' if not d['scipy'] else ' (scipy was imported)'}")  # fmt: skip
    print(f"{'stage':<50} {'RSS MiB':>8} {'peak MiB':>9}")
    for name, rss, peak in d["stages"]:
        print(f"{name:<50} {rss:>8.1f} {peak:>9.1f}")
    print("\nTable 2. What the wall holds (arrays by nbytes; views count once; GL buffer sizes)")
    print(f"{'structure':<40} {'dtype and shape':<32} {'MiB':>7}")
    total = 0
    for name, what, nbytes in d["held"]:
        total += nbytes
        print(f"{name:<40} {what:<32} {nbytes / MiB:>7.1f}")
    for name, nbytes in d["gl"]:
        total += nbytes
        print(f"{name:<40} {'':<32} {nbytes / MiB:>7.1f}")
    print(f"{'total':<40} {'':<32} {total / MiB:>7.1f}")
    print("\nTable 3. Where the resident memory sits after two frames (MiB)")
    for name, mib in d["where"].items():
        print(f"{name:<80} {mib:>7.1f}")
    print(f"{'total (VmRSS)':<80} {d['stages'][-1][1]:>7.1f}")
    print("\nTable 4. Variants, each its own process: RSS after two frames, malloc in use, draw time")
    print(f"{'variant':<22} {'RSS MiB':>8} {'malloc MiB':>11} {'libLLVM MiB':>12} {'draw ms':>8}")
    for name, _ in VARIANTS:
        r = runs[name]
        print(f"{name:<22} {r['stages'][-1][1]:>8.1f} {r['where'].get('malloc: in use (brk heap + mmapped chunks)', 0):>11.1f} "
              f"{r['where'].get('libLLVM', 0):>12.1f} {r['draw_ms']:>8.1f}")  # fmt: skip
    share = runs["mesh drawn"]["stages"][-1][1] - runs["not drawn"]["stages"][-1][1]
    print(f"GL driver's working memory for drawing the mesh (mesh drawn - not drawn): {share:.1f} MiB")
    print(f"\nhighlighted faces per eye in the last frame: {d['highlighted']}")


if __name__ == "__main__":
    main()
