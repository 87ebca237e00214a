"""Memory of a wall holding a ~1M-face mesh (issue 15), headless on EGL.

    python benchmarks/bench_memory.py [--quick]

A torus of 1000 x 500 sections (1 000 000 faces, 500 000 vertices; --quick: 300 x 150) is
saved as binary PLY in a temporary folder and loaded by a fresh process the way a wall loads
its scene: ``wall_node.compute.load_scene`` (mesh, prepared data, sample points, adjacency),
then a ``GLRenderer`` (the GL upload; offscreen 480x384, stereo), then two frames computed and
drawn. Table 1: the process's resident memory after each stage and its peak during the stage
(``VmRSS``/``VmHWM`` of /proc, the peak reset before each stage). Table 2: what the wall holds,
array by array (``nbytes``; an array that is a view of another one counts once) and the GL
buffers (their sizes; llvmpipe keeps them in process memory).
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


def child(mesh_path: str) -> None:
    """The measured process: prints one JSON object."""
    stages = []
    _reset_peak()
    import yaml

    from cave.compose import FrameComposer
    from cave.config import parse_config
    from cave.samples import make_sample
    from wall_node.compute import WallComputer, load_scene
    from wall_node.gl import GLRenderer, standalone_context
    from wall_node.main import release_free_heap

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
    for k, x in enumerate((0.05, -0.1)):
        fc.update(make_sample(0.01 * k, "head", (x, 1.6, 0.4)))
        wf = computer.compute(k, fc.compose(k))
        r.render(wf)
        ctx.finish()
    highlighted = [int(c.highlighted.sum()) for ev in wf.eyes for c in ev.classes if c is not None]
    stages.append(("two frames computed and drawn", *_status()))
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
                      "held": held, "gl": gl, "highlighted": highlighted}))  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a 90 000-face torus instead of 1 000 000")
    p.add_argument("--child", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        child(a.child)
        return
    import trimesh

    from cave.meshes import torus

    major, minor = (300, 150) if a.quick else (1000, 500)
    m = torus(1.0, 0.4, major, minor)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "torus.ply"
        trimesh.Trimesh(m.vertices, m.faces, process=False).export(path)
        del m
        out = subprocess.run([sys.executable, __file__, "--child", str(path)], capture_output=True, text=True,
                             check=False)  # fmt: skip
    if out.returncode != 0:
        sys.exit(f"the measured process failed:\n{out.stderr}")
    d = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"\nTable 1. Wall process memory, torus {major}x{minor} ({d['faces']:,} faces, {d['vertices']:,} vertices)")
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
    print(f"\nhighlighted faces per eye in the last frame: {d['highlighted']}")


if __name__ == "__main__":
    main()
