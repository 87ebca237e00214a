"""Error against run time of every highlight classification choice (issue 13, part 2).

    python benchmarks/bench_classify.py [--quick]

One table per mesh (the cow, the Stanford bunny, a ~1.3M-face icosphere; ``--quick``: an 82k-face
one), one dark metal object (the paper's cow C: diffuse 0.3, specular 1, shininess 60) in front
of the front wall (mono, centre eye), seen from random heads in the CAVE (fixed seed).

Reference, per head: the faces the face-id image shows (at the wall's resolution) that have a
saturated point, found densely: ``grid:32`` (1024 points per face) on every visible face within
three adjacency rings of any face a method or the GPU at 8x supersampling flagged, united with
the GPU's 8x-supersampled visible fragments. Every method's highlighted faces are restricted to
the visible faces before they are compared (what a viewer can see): *missed* are reference faces
a method leaves out, *added* faces it flags that the reference does not have, as counts summed
over the heads and as % of the reference's total.

Columns: ``classify ms`` is the classification alone per eye (cpu: ``cave.model.highlight.classify``
with its rings; gpu: the depth pre-pass, the shading pass, the read-back and the rings; gpu-all
adds its cpu pass at ``vertices+centroid``); ``frame ms`` is ``WallComputer.compute`` +
``GLRenderer.render`` + ``ctx.finish()`` for the eye with that choice in the config. Medians over
the heads; the choices run interleaved per head (A/B/A/B), all in one process, llvmpipe here.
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
DATA = ROOT.parent / "shared" / "data"

from cave.config import parse_config  # noqa: E402
from cave.geometry.meshes import Mesh, load_mesh, make_mesh  # noqa: E402
from cave.model.highlight import classify, expand_rings, prepare, table2_darkening  # noqa: E402
from cave.model.saturation import _sample_points, _unit_rows, barycentric_grid, saturated_indices  # noqa: E402
from cave.wire.protocol import Frame, ObjectState  # noqa: E402
from wall_node.compute import SceneItem, WallComputer  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402
from wall_node.gl.classify import EyeClassifier, GPUClassifier  # noqa: E402

DARK_METAL = {"diffuse": [0.3, 0.3, 0.3], "specular": [1.0, 1.0, 1.0], "shininess": 60}
CPU_CHOICES = ("centroid", "vertices", "vertices+centroid", "grid:2", "grid:4", "grid:8", "exact")
CHOICES = (*CPU_CHOICES, "gpu-visible", "gpu-all")
POSITION = np.array([0.0, 1.3, -0.5])
SIZE_M = 1.0  # the object's bounding-sphere diameter


def config(resolution, choice: str, msaa: int):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, stereo="mono", resolution=list(resolution)) for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = msaa
    data["scene"]["objects"] = [{"name": "o", "mesh": "builtin:sphere", "material": DARK_METAL}]
    data["scene"]["lights"] = [{"position": [0.3, 2.6, 0.6]}]
    h = data["highlight"]
    if choice.startswith("gpu"):
        h.update(classify="gpu", coverage=choice[4:], sample_points="vertices+centroid")
    else:
        h.update(classify="cpu", sample_points=choice)
    return parse_config(data, base=ROOT / "config")


def item(cfg, mesh: Mesh) -> SceneItem:
    centre, radius = mesh.bounding_sphere
    o = cfg.scene.objects[0]
    return SceneItem(0, o, mesh, prepare(mesh), radius, table2_darkening(o.material.diffuse), tuple(centre))


def model_of(mesh: Mesh) -> np.ndarray:
    centre, radius = mesh.bounding_sphere
    s = SIZE_M / (2 * radius)
    m = np.eye(4)
    m[:3, :3] *= s
    m[:3, 3] = POSITION - s * np.asarray(centre)
    return m


def frame_for(head, model) -> Frame:
    h = tuple(map(float, head))
    return Frame(0.0, h, (0.0, 0.0, 0.0, 1.0), h, h, objects=(ObjectState(tuple(model.ravel()), "none"),))


def heads(count: int, seed: int = 13) -> np.ndarray:
    """Random heads in the CAVE in front of the object: x, z within the floor, y standing height."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.2, 1.2, count), rng.uniform(1.2, 1.9, count), rng.uniform(0.0, 1.3, count)])


def dense(prepared, faces: np.ndarray, model, material, lights, eye, k: int = 32) -> np.ndarray:
    """Faces among ``faces`` with a saturated point of a ``grid:k`` (computed for those faces only)."""
    out = np.zeros(prepared.n_faces, dtype=bool)
    if len(faces) == 0:
        return out
    w = barycentric_grid(k)
    f = prepared.mesh.faces
    inverse = np.linalg.inv(model)
    eye_o = inverse[:3, :3] @ eye + inverse[:3, 3]
    lpos = np.array([lt.position for lt in lights]) @ inverse[:3, :3].T + inverse[:3, 3]
    lint = np.array([lt.intensity for lt in lights])
    for chunk in np.array_split(faces, max(1, len(faces) // 2000)):
        pts = np.einsum("sk,fkc->fsc", w, prepared.mesh.vertices[f[chunk]]).reshape(-1, 3)
        nrm = _unit_rows(np.einsum("sk,fkc->fsc", w, prepared.vertex_normals[f[chunk]]).reshape(-1, 3))
        ids = saturated_indices(_sample_points(pts, nrm, patches=False), eye_o, material, (lpos, lint), cull=False)
        out[chunk[np.unique(ids // len(w))]] = True
    return out


def icosphere(subdivisions: int) -> Mesh:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return make_mesh(np.asarray(s.vertices), np.asarray(s.faces), name=f"icosphere:{subdivisions}")


def run_mesh(ctx, name: str, mesh: Mesh, resolution, n_heads: int, msaa: int) -> list[str]:
    cfgs = {c: config(resolution, c, msaa) for c in CHOICES}
    base_cfg = cfgs["vertices+centroid"]
    it = item(base_cfg, mesh)
    for c in CPU_CHOICES:
        it.prepared.warm(c)
    _ = it.prepared.adjacency
    model = model_of(mesh)
    wall = base_cfg.walls[0]
    material, lights = it.spec.material, base_cfg.scene.lights
    renderers = {c: GLRenderer(cfgs[c], wall, [it], ctx=ctx) for c in CHOICES}
    computers = {c: WallComputer(cfgs[c], wall, [it]) for c in CHOICES}
    fine = GPUClassifier(ctx, base_cfg, [it], supersample=8)
    stats = {c: {"missed": 0, "added": 0, "classify": [], "frame": []} for c in CHOICES}
    ref_total, seen_heads = 0, 0
    for head in heads(n_heads):
        fr = frame_for(head, model)
        probe = computers["vertices+centroid"].compute(0, fr)
        ev0 = probe.eyes[0]
        if not ev0.visible[0]:
            continue
        seen_heads += 1
        obj, face = renderers["vertices+centroid"].face_ids(probe, "centre")
        visible = np.zeros(it.prepared.n_faces, dtype=bool)
        visible[face[obj == 0]] = True
        gpu_ev = replace(ev0, gpu=[True])
        fine_flags = fine.highlighted(probe, gpu_ev, wall.resolution)[0] & visible
        got: dict[str, np.ndarray] = {}
        for c in CHOICES:  # interleaved: every choice once per head
            r = renderers[c]
            if c.startswith("gpu"):
                wf = computers[c].compute(0, fr)
                ev = wf.eyes[0]
                classifier = r.classifier
                assert isinstance(classifier, EyeClassifier) and classifier.gpu is not None
                t = time.perf_counter()
                ev_c = replace(ev, classes=[None], base=[None])
                if c == "gpu-all":
                    ev_c.base = [classify(it.prepared, model, material, lights, ev.position, 1, "vertices+centroid")]
                classifier.fill(wf, ev_c, wall.resolution)
                ctx.finish()
                stats[c]["classify"].append(time.perf_counter() - t)
                got[c] = ev_c.classes[0].highlighted
            else:
                t = time.perf_counter()
                got[c] = classify(it.prepared, model, material, lights, ev0.position, 1, c).highlighted
                stats[c]["classify"].append(time.perf_counter() - t)
            t = time.perf_counter()
            r.render(computers[c].compute(0, fr))
            ctx.finish()
            stats[c]["frame"].append(time.perf_counter() - t)
        flagged = fine_flags.copy()
        for g in got.values():
            flagged |= g
        near = visible & (flagged | expand_rings(it.prepared.adjacency, flagged, 3))
        ref = (dense(it.prepared, np.flatnonzero(near), model, material, lights, ev0.position) & visible) | fine_flags
        ref_total += int(ref.sum())
        for c in CHOICES:
            g = got[c] & visible
            stats[c]["missed"] += int((ref & ~g).sum())
            stats[c]["added"] += int((g & ~ref).sum())
    for r in renderers.values():
        r.close()
    fine.release()
    lines = [f"\n{name}: {mesh.faces.shape[0]} faces, {seen_heads} heads, {resolution[0]}x{resolution[1]}, "
             f"msaa {msaa}; reference {ref_total} visible saturated faces in all"]  # fmt: skip
    lines.append(f"{'choice':<18} {'missed':>7} {'%':>6} {'added':>6} {'%':>6} {'classify ms':>12} {'frame ms':>9}")
    for c in CHOICES:
        s = stats[c]
        pct = (lambda n: 100.0 * n / ref_total) if ref_total else (lambda n: float("nan"))
        lines.append(f"{c:<18} {s['missed']:>7} {pct(s['missed']):>6.1f} {s['added']:>6} {pct(s['added']):>6.1f} "
                     f"{1e3 * statistics.median(s['classify']):>12.2f} {1e3 * statistics.median(s['frame']):>9.2f}")  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--quick", action="store_true", help="4 heads, 512x410, an 82k-face sphere (checks it runs)")
    p.add_argument("--heads", type=int, default=20, help="random head positions (fixed seed)")
    p.add_argument("--msaa", type=int, default=0, help="samples per pixel of the frame's targets")
    a = p.parse_args(argv)
    n_heads = 4 if a.quick else a.heads
    if n_heads < 1:
        p.error(f"--heads must be at least 1, got {n_heads}")
    resolution = (512, 410) if a.quick else (1280, 1024)
    meshes = [("cow", lambda: load_mesh(str(DATA / "cow.obj"))),
              ("bunny", lambda: load_mesh(str(DATA / "stanford-bunny.obj"))),
              ("icosphere", lambda: icosphere(6 if a.quick else 8))]  # fmt: skip
    ctx = standalone_context()
    print(__doc__.split("\n\n")[0])
    for name, make in meshes:
        for line in run_mesh(ctx, name, make(), resolution, n_heads, a.msaa):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
