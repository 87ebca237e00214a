"""Missed displayed saturated samples: every classification mode against an independent ray caster (issue 23).

    python benchmarks/bench_exact.py [--quick] [--heads N] [--msaa 0 4] [--meshes cow teapot bunny sphere]

The instrument, independent of the project's classifiers (:mod:`cave.model.highlight`,
:mod:`cave.model.saturation`, :mod:`wall_node.gl.classify`): for the front wall (mono, centre
eye), a head and one dark metal object (the paper's cow C: diffuse 0.3, specular 1, shininess 60;
the set-up of ``bench_classify.py``: the object 1 m across at (0, 1.3, -0.5), one light at
(0.3, 2.6, 0.6), random heads with a fixed seed), the *displayed samples* are the pixel centres
(MSAA 0) or the 4 sample positions per pixel of GL's standard 4x pattern (MSAA 4: (0.375, 0.125),
(0.875, 0.375), (0.125, 0.625), (0.625, 0.875) in pixels from a pixel's lower-left corner; llvmpipe
reports exactly these through ``glGetMultisamplefv(GL_SAMPLE_POSITION)``, see
:func:`gl_sample_positions`). Each sample's ray, from the eye through its point on the wall's
rectangle (the off-axis frustum's window), is cast in float64 (Moller-Trumbore over every face
whose screen box holds the sample; :func:`ray_cast`) and its nearest face and barycentric hit
point shaded with the renderer's formula (:mod:`wall_node.shaders`: the normalised barycentric
blend of area-weighted unit vertex normals, per light ``kd max(N.L, 0) + ks max(R.V, 0)^n
[N.L > 0]``, plus ambient; :func:`shade`). A sample *saturates* when r, g and b are all >= 1; a
saturated sample is *missed* by a mode when its face is not among the mode's highlighted faces.
*Ties* (what float32 may decide either way): the colour's smallest channel within 1e-4 of 1, or
the sample within 1/64 px of an edge of its face or of a nearer face's edge (:data:`MARGIN_PX`).
Missed ties are counted apart.

GL without sample shading runs the fragment shader once per pixel and primitive, at the pixel
centre (extrapolated where the centre lies outside the face), and writes that colour to every
sample the face covers; llvmpipe does so (checked: ``gl_FragCoord`` and the interpolants read
back per sample are the pixel centre's). So at MSAA 4 a second count is kept, *as GL shades
them*: a sample saturates when its face's colour at its pixel's centre does
(:func:`centre_barycentrics`); *GL-shaded missed* are those a mode leaves out (ties apart).

Modes: ``highlight.sample_points`` centroid, vertices, vertices+centroid (the default), grid:2,
grid:4, grid:8 (``cave.model.highlight.classify`` with one neighbour ring); ``classify: gpu`` with
``coverage`` visible and all (``wall_node.gl.classify.EyeClassifier``); and any ``exact*`` value
``cave.config.model.SAMPLE_POINTS`` holds when the benchmark runs: through ``classify`` like the
other sample points where it takes the value, else through the wall's own pipeline
(``WallComputer.compute`` plus the GPU fill where it marks one, configured with each MSAA).
*missed*: saturated displayed samples (summed over the heads) whose face the mode leaves out,
ties apart (*ties missed*), *heads*: on how many heads it missed any (the share varies much from
head to head); *added faces*: faces the mode highlights that show at some displayed
sample but saturate at none (summed over the heads; over-emphasis a viewer may see).
*classify ms*: the classification alone per eye (gpu: the fill, gpu-all with its cpu pass;
pipeline: compute + fill), median over heads x rounds with the modes interleaved per round
(order reversed every other round, after one untimed warm-up round), the 25th-75th percentiles
beside it. Modes that do not depend on the MSAA are classified once per head and scored at both
sample sets (the same times in both tables). *GL agrees*: at MSAA 0, the share of object pixels
where llvmpipe's face-id image and the caster name the same face (the rest: edge ties, and
"elsewhere").
"""

from __future__ import annotations

import argparse
import ctypes
import statistics
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
DATA = ROOT.parent / "shared" / "data"

#: A sample this close (pixels) to an edge of its face, or of a nearer face, is a tie.
MARGIN_PX = 1.0 / 64.0
#: A sample whose smallest colour channel is this close to 1 is a tie.
COLOUR_TIE = 1e-4
#: Sample offsets (pixels, from the pixel's lower-left corner) per MSAA setting.
OFFSETS = {0: ((0.5, 0.5),), 4: ((0.375, 0.125), (0.875, 0.375), (0.125, 0.625), (0.625, 0.875))}
#: The sample-point modes measured always; ``exact*`` ones join when the configuration has them.
CPU_CHOICES = ("centroid", "vertices", "vertices+centroid", "grid:2", "grid:4", "grid:8")


# ---------------------------------------------------------------- the instrument (numpy, float64)


@dataclass
class Hits:
    """The nearest face per displayed sample of a region of the wall (samples ordered row, column,
    offset; rows from the bottom): ``face`` -1 where no face, ``u``, ``v`` its barycentric
    coordinates (hit = v0 + u (v1 - v0) + v (v2 - v0)), ``edge`` the 1/64 px edge ties."""

    face: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray
    edge: np.ndarray
    region: tuple[int, int, int, int]  # x0, y0, columns, rows
    offsets: tuple[tuple[float, float], ...]
    skipped: int  # faces with a vertex behind the eye (not cast)

    def pixel_of(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Column, row (from the bottom) and offset number of samples."""
        x0, y0, cols, _ = self.region
        s = index % len(self.offsets)
        p = index // len(self.offsets)
        return x0 + p % cols, y0 + p // cols, s


def closed_sign(tri: np.ndarray, faces: np.ndarray) -> int:
    """+1 where the mesh is closed and consistently wound outward (every edge once each way, the
    signed volume of ``tri`` positive), -1 wound inward, 0 open (the renderer draws it two-sided)."""
    f = np.asarray(faces, dtype=np.int64)
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    n = int(f.max()) + 1 if len(f) else 0
    directed = np.unique(a * n + b, return_counts=True)
    if len(f) == 0 or (directed[1] != 1).any() or (a == b).any():
        return 0
    reverse = np.sort(b * n + a)
    if not np.array_equal(np.sort(directed[0]), reverse):
        return 0
    centre = tri.reshape(-1, 3).mean(axis=0)
    p = tri - centre
    volume = float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum())
    return 1 if volume > 0 else -1 if volume < 0 else 0


def ray_cast(basis, size, eye, tri: np.ndarray, offsets, margin: float = MARGIN_PX, budget: int = 1 << 20,
             cull: int = 0) -> Hits:  # fmt: skip
    """Cast one float64 ray per displayed sample of the wall ``basis`` at ``size`` (columns, rows)
    from ``eye`` against the triangles ``tri`` ((F, 3, 3), CAVE frame); see :class:`Hits`.

    ``cull`` +1 / -1 (:func:`closed_sign`): faces turned away from the eye are not cast, as the
    renderer culls the back faces of a closed mesh it sees from outside."""
    w, h = size
    eye = np.asarray(eye, dtype=np.float64)
    tri = np.asarray(tri, dtype=np.float64)
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    n_off = len(off)
    rel = tri - eye
    along = rel @ basis.normal  # < 0: in front of the eye, toward the wall
    plane = float((basis.pa - eye) @ basis.normal)
    front = (along < 0).all(axis=1)
    skipped = int((~front).sum())
    with np.errstate(divide="ignore", invalid="ignore"):
        hit = eye + rel * (plane / along)[..., None]
    px = ((hit - basis.pa) @ basis.right) / basis.width * w  # continuous pixel coordinates
    py = ((hit - basis.pa) @ basis.up) / basis.height * h
    # 2D edge lines, inside positive: d_k(X, Y) = a_k X + b_k Y + c_k, in pixels
    ex = np.roll(px, -1, axis=1) - px
    ey = np.roll(py, -1, axis=1) - py
    area = ex[:, 0] * (py[:, 2] - py[:, 0]) - ey[:, 0] * (px[:, 2] - px[:, 0])  # twice the signed area
    orient = np.sign(area)
    length = np.hypot(ex, ey)
    ok = front & (orient != 0) & np.isfinite(px).all(axis=1) & np.isfinite(py).all(axis=1) & (length > 0).all(axis=1)
    if cull:
        facing = np.einsum("ij,ij->i", eye - tri[:, 0], np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
        ok &= cull * facing > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        ea = -orient[:, None] * ey / length
        eb = orient[:, None] * ex / length
    ec = -(ea * px + eb * py)
    # each face's box of pixels whose samples may lie within the margin
    big = np.iinfo(np.int64).max // 4
    x0 = np.where(ok, np.floor(np.nan_to_num(px.min(axis=1) - margin, nan=0.0, posinf=big, neginf=-big)), 0).astype(np.int64)
    x1 = np.where(ok, np.floor(np.nan_to_num(px.max(axis=1) + margin, nan=0.0, posinf=big, neginf=-big)), -1).astype(np.int64)
    y0 = np.where(ok, np.floor(np.nan_to_num(py.min(axis=1) - margin, nan=0.0, posinf=big, neginf=-big)), 0).astype(np.int64)
    y1 = np.where(ok, np.floor(np.nan_to_num(py.max(axis=1) + margin, nan=0.0, posinf=big, neginf=-big)), -1).astype(np.int64)
    x0, y0 = np.maximum(x0, 0), np.maximum(y0, 0)
    x1, y1 = np.minimum(x1, w - 1), np.minimum(y1, h - 1)
    nx, ny = np.maximum(x1 - x0 + 1, 0), np.maximum(y1 - y0 + 1, 0)
    count = nx * ny
    live = np.flatnonzero(count > 0)
    if len(live) == 0:
        rx0 = ry0 = cols = rows = 0
    else:
        rx0, ry0 = int(x0[live].min()), int(y0[live].min())
        cols, rows = int(x1[live].max()) - rx0 + 1, int(y1[live].max()) - ry0 + 1
    n = cols * rows * n_off
    best_t = np.full(n, np.inf)
    best_face = np.full(n, -1, dtype=np.int64)
    best_u, best_v = np.zeros(n), np.zeros(n)
    best_edge = np.zeros(n, dtype=bool)
    near_t = np.full(n, np.inf)  # nearest face passing within the margin outside
    # Moller-Trumbore constants per face
    v0 = tri[:, 0]
    e1, e2 = tri[:, 1] - v0, tri[:, 2] - v0
    tvec = eye - v0
    qvec = np.cross(tvec, e1)
    tq = np.einsum("ij,ij->i", e2, qvec)
    base = basis.pa - eye
    rx, ry = basis.right * (basis.width / w), basis.up * (basis.height / h)
    ends = np.cumsum(count[live])
    start = 0
    while start < len(live):
        stop = int(np.searchsorted(ends, (ends[start - 1] if start else 0) + budget, side="right"))
        stop = max(stop, start + 1)
        faces = live[start:stop]
        start = stop
        c = count[faces]
        fid = np.repeat(faces, c)
        local = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
        width_f = nx[fid]
        xs = x0[fid] + local % width_f
        ys = y0[fid] + local // width_f
        pix = ((ys - ry0) * cols + (xs - rx0)) * n_off
        for s, (ox, oy) in enumerate(off):
            X, Y = xs + ox, ys + oy
            d = ea[fid] * X[:, None] + eb[fid] * Y[:, None] + ec[fid]
            dmin = d.min(axis=1)
            cand = dmin > -margin
            if not cand.any():
                continue
            f = fid[cand]
            Xc, Yc = X[cand], Y[cand]
            D = base + Xc[:, None] * rx + Yc[:, None] * ry
            pvec = np.cross(D, e2[f])
            det = np.einsum("ij,ij->i", e1[f], pvec)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = 1.0 / det
                u = np.einsum("ij,ij->i", tvec[f], pvec) * inv
                v = np.einsum("ij,ij->i", D, qvec[f]) * inv
                t = tq[f] * inv
            forward = (det != 0) & (t > 0)
            inside = forward & (u >= 0) & (v >= 0) & (u + v <= 1)
            sid = pix[cand] + s
            miss = forward & ~inside
            if miss.any():
                np.minimum.at(near_t, sid[miss], t[miss])
            if not inside.any():
                continue
            sid_i, t_i = sid[inside], t[inside]
            order = np.lexsort((t_i, sid_i))
            first = np.ones(len(order), dtype=bool)
            first[1:] = sid_i[order[1:]] != sid_i[order[:-1]]
            pick = np.flatnonzero(inside)[order[first]]
            ids = sid[pick]
            better = t[pick] < best_t[ids]
            pick, ids = pick[better], ids[better]
            best_t[ids] = t[pick]
            best_face[ids] = f[pick]
            best_u[ids], best_v[ids] = u[pick], v[pick]
            best_edge[ids] = dmin[cand][pick] < margin
    edge = ((best_face >= 0) & best_edge) | (near_t < best_t)  # (no face hit, a face within the margin: a tie too)
    return Hits(best_face, best_u, best_v, best_t, edge, (rx0, ry0, cols, rows), tuple(map(tuple, off)), skipped)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals, the sum of the area-weighted normals of the faces around each vertex."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, f[:, k], fn)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.divide(acc, length, out=np.zeros_like(acc), where=length > 0)


def world(vertices, faces, normals, model) -> tuple[np.ndarray, np.ndarray]:
    """Triangles (F, 3, 3) and their corner normals (F, 3, 3, not unit) in the CAVE frame."""
    m = np.asarray(model, dtype=np.float64)
    v = np.asarray(vertices, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]
    n = np.asarray(normals, dtype=np.float64) @ np.linalg.inv(m[:3, :3])  # rows times the inverse transpose
    f = np.asarray(faces)
    return v[f], n[f]


def centre_barycentrics(hits: Hits, idx: np.ndarray, tri, basis, size, eye) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric coordinates (u, v) of each sample's face where the ray through the sample's
    *pixel centre* meets the face's plane (outside the face too): where GL evaluates a pixel's
    fragment shader under MSAA without sample shading, extrapolating the attributes."""
    x, y, _ = hits.pixel_of(idx)
    w, h = size
    eye = np.asarray(eye, dtype=np.float64)
    d = (basis.pa - eye) + ((x + 0.5) * (basis.width / w))[:, None] * basis.right
    d += ((y + 0.5) * (basis.height / h))[:, None] * basis.up
    f = hits.face[idx]
    v0 = tri[f, 0]
    e1, e2 = tri[f, 1] - v0, tri[f, 2] - v0
    pvec = np.cross(d, e2)
    inv = 1.0 / np.einsum("ij,ij->i", e1, pvec)  # the sample's ray meets the face: its plane is not edge-on
    tvec = eye - v0
    return np.einsum("ij,ij->i", tvec, pvec) * inv, np.einsum("ij,ij->i", d, np.cross(tvec, e1)) * inv


def shade(hits: Hits, tri, corner_normals, eye, material, lights, uv=None) -> tuple[np.ndarray, np.ndarray]:
    """The unclamped Phong colour (K, 3) at every sample that hit a face, and those samples' indices
    (at the samples' own hit points, or at barycentric ``uv`` given per such sample)."""
    idx = np.flatnonzero(hits.face >= 0)
    f, u, v = hits.face[idx], hits.u[idx], hits.v[idx]
    if uv is not None:
        u, v = uv
    w0 = 1.0 - u - v
    p = w0[:, None] * tri[f, 0] + u[:, None] * tri[f, 1] + v[:, None] * tri[f, 2]
    n = w0[:, None] * corner_normals[f, 0] + u[:, None] * corner_normals[f, 1] + v[:, None] * corner_normals[f, 2]
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    view = np.asarray(eye, dtype=np.float64) - p
    view /= np.maximum(np.linalg.norm(view, axis=1, keepdims=True), 1e-12)
    kd, ks = np.asarray(material.diffuse, float), np.asarray(material.specular, float)
    colour = np.tile(np.asarray(material.ambient, float), (len(idx), 1))
    for light in lights:
        lv = np.asarray(light.position, float) - p
        lv /= np.maximum(np.linalg.norm(lv, axis=1, keepdims=True), 1e-12)
        ndl = np.einsum("ij,ij->i", n, lv)
        rv = np.clip(np.einsum("ij,ij->i", 2.0 * ndl[:, None] * n - lv, view), 0.0, 1.0)
        spec = np.where(ndl > 0, 1.0 if material.shininess == 0 else rv**material.shininess, 0.0)
        colour += np.asarray(light.intensity, float) * (kd * np.maximum(ndl, 0.0)[:, None] + ks * spec[:, None])
    return colour, idx


@dataclass
class Saturated:
    """The saturated displayed samples: their indices (into :class:`Hits`), faces and ties."""

    index: np.ndarray
    face: np.ndarray
    tie: np.ndarray
    near: int  # samples within COLOUR_TIE below 1 (saturated in float32 perhaps; not counted)


def saturated(hits: Hits, tri, corner_normals, eye, material, lights, per_pixel: tuple | None = None) -> Saturated:
    """The saturated samples, shaded at their own hit points, or with ``per_pixel`` (the wall's
    basis and size) as GL shades under MSAA: each sample's face at its pixel's centre."""
    uv = None
    if per_pixel is not None:
        basis, size = per_pixel
        uv = centre_barycentrics(hits, np.flatnonzero(hits.face >= 0), tri, basis, size, eye)
    colour, idx = shade(hits, tri, corner_normals, eye, material, lights, uv)
    low = colour.min(axis=1)
    sat = low >= 1.0
    tie = (np.abs(low - 1.0) < COLOUR_TIE) | hits.edge[idx]
    near = int(((low < 1.0) & (low > 1.0 - COLOUR_TIE)).sum())
    return Saturated(idx[sat], hits.face[idx[sat]], tie[sat], near)


def missed(sat: Saturated, highlighted: np.ndarray) -> tuple[int, int]:
    """(saturated samples missed that are not ties, missed ties) for a highlighted-face mask."""
    gone = ~np.asarray(highlighted, dtype=bool)[sat.face]
    return int((gone & ~sat.tie).sum()), int((gone & sat.tie).sum())


def gl_sample_positions(ctx, samples: int = 4) -> list[tuple[float, float]] | None:
    """The sample positions GL reports for a ``samples``-sample framebuffer of ``ctx`` (EGL), or None."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        get = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_float))(
            egl.eglGetProcAddress(b"glGetMultisamplefv"))  # fmt: skip
        fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((8, 8), 4, samples=samples)])
        fbo.use()
        out = []
        for i in range(samples):
            v = (ctypes.c_float * 2)()
            get(0x8E50, i, v)  # GL_SAMPLE_POSITION
            out.append((float(v[0]), float(v[1])))
        fbo.release()
        return out
    except Exception:  # no EGL, no such entry point: the caller says so
        return None


# ---------------------------------------------------------------- the benchmark


def exact_modes() -> list[str]:
    from cave.config.model import SAMPLE_POINTS

    return [m for m in SAMPLE_POINTS if m == "exact" or m.startswith("exact")]


def run_mesh(ctx, name, mesh, resolution, n_heads: int, msaas: list[int], rounds: int, out: list[str]) -> None:
    from bench_classify import config, frame_for, heads, item, model_of

    from cave.geometry.projection import with_depth_range
    from cave.model.highlight import classify
    from wall_node.compute import WallComputer
    from wall_node.gl import GLRenderer
    from wall_node.gl.classify import EyeClassifier
    from wall_node.gl.eye import near_reach

    base_cfg = config(resolution, "vertices+centroid", 0)
    it = item(base_cfg, mesh)
    for c in CPU_CHOICES:
        it.prepared.sample_set(c)
    _ = it.prepared.adjacency
    model = model_of(mesh)
    wall = base_cfg.walls[0]
    material, lights = it.spec.material, base_cfg.scene.lights
    normals = vertex_normals(mesh.vertices, mesh.faces)
    tri, corner_n = world(mesh.vertices, mesh.faces, normals, model)
    sign = closed_sign(tri, mesh.faces)
    centre_o, radius_o = mesh.bounding_sphere
    centre_w = model[:3, :3] @ np.asarray(centre_o) + model[:3, 3]
    radius_w = float(radius_o) * float(np.sqrt((model[:3, :3] ** 2).sum()))  # the renderer's stretch bound
    offsets = tuple(o for m in msaas for o in OFFSETS[m])  # one cast for every sample set
    slices, k = {}, 0
    for m in msaas:
        slices[m] = (k, k + len(OFFSETS[m]))
        k += len(OFFSETS[m])
    # modes: (label, msaa it depends on or None, how it classifies)
    # the gpu modes classify with the display's samples (EyeClassifier(samples=)): one run per MSAA
    runners: list[tuple[str, int | None]] = [(c, None) for c in CPU_CHOICES]
    runners += [(g, m) for g in ("gpu-visible", "gpu-all") for m in msaas]
    notes: list[str] = []
    for e in exact_modes():  # a sample_points value: classify's own path where it takes it, else the pipeline's
        try:
            classify(it.prepared, model, material, lights, (0.0, 1.6, 0.5), 1, e)
            runners.append((e, None))
        except Exception as exc:  # noqa: BLE001  (whatever the new mode needs that classify lacks)
            notes.append(f"{e}: classify({e!r}) failed ({type(exc).__name__}: {exc}); through the pipeline")
            runners += [(e, m) for m in msaas]
    gpu = {cov: (config(resolution, f"gpu-{cov}", 0)) for cov in ("visible", "all")}
    computers = {cov: WallComputer(cfg, cfg.walls[0], [it]) for cov, cfg in gpu.items()}
    classifiers = {(cov, m): EyeClassifier(ctx, cfg, [it], samples=m) for cov, cfg in gpu.items() for m in msaas}
    exact = {}
    for e, dep in runners:
        if dep is not None and not e.startswith("gpu"):
            cfg = config(resolution, e, dep)
            exact[(e, dep)] = (WallComputer(cfg, cfg.walls[0], [it]), EyeClassifier(ctx, cfg, [it]))
    probe_computer = WallComputer(base_cfg, wall, [it])
    face_id = GLRenderer(base_cfg, wall, [it], ctx=ctx) if 0 in msaas else None

    def classify_with(label: str, m: int | None, fr, ev0) -> np.ndarray:
        if m is not None and not label.startswith("gpu"):  # the pipeline, configured with this MSAA
            comp, cls = exact[(label, m)]
            wf = comp.compute(0, fr)
            ev = wf.eyes[0]
            if ev.gpu and ev.gpu[0]:
                cls.fill(wf, ev, wall.resolution)
                ctx.finish()
            c = ev.classes[0]
            return c.highlighted if c is not None else np.zeros(len(mesh.faces), dtype=bool)
        if label.startswith("gpu"):
            cov = label[4:]
            wf = computers[cov].compute(0, fr)
            ev = wf.eyes[0]
            ev_c = replace(ev, classes=[None], base=[None])
            if cov == "all":
                ev_c.base = [classify(it.prepared, model, material, lights, ev.position, 1, "vertices+centroid")]
            classifiers[(cov, m or 0)].fill(wf, ev_c, wall.resolution)
            ctx.finish()
            done = ev_c.classes[0]
            assert done is not None
            return done.highlighted
        return classify(it.prepared, model, material, lights, ev0.position, 1, label).highlighted

    stats: dict[tuple[str, int | None], dict[str, Any]] = {r: {"times": [], "missed": {m: 0 for m in msaas}, "ties": {m: 0 for m in msaas},
                 "added": {m: 0 for m in msaas}, "px": {m: 0 for m in msaas},
                 "heads": {m: 0 for m in msaas}} for r in runners}  # fmt: skip
    totals = {m: {"sat": 0, "tie": 0, "px": 0, "heads": 0} for m in msaas}
    agree = [0, 0, 0]  # same face, differing (edge ties), differing (other), at MSAA 0 pixel centres
    seen, cast_s, skipped, culled = 0, 0.0, 0, 0
    for head in heads(n_heads):
        fr = frame_for(head, model)
        probe = probe_computer.compute(0, fr)
        ev0 = probe.eyes[0]
        if not ev0.visible[0]:
            continue
        seen += 1
        eye = np.asarray(ev0.position, dtype=np.float64)
        assert np.allclose(eye, head), "the mono eye is the head"
        t0 = time.perf_counter()
        # cull back faces where the renderer does: closed, the eye and near plane outside the sphere
        reach = near_reach(with_depth_range(ev0.projection, ev0.near, ev0.far))
        cull = sign if float(np.linalg.norm(centre_w - eye)) > radius_w + reach else 0
        culled += cull != 0
        hits = ray_cast(wall.basis, wall.resolution, eye, tri, offsets, cull=cull)
        sat = saturated(hits, tri, corner_n, eye, material, lights)
        sat_px = saturated(hits, tri, corner_n, eye, material, lights, per_pixel=(wall.basis, wall.resolution))
        cast_s += time.perf_counter() - t0
        skipped += hits.skipped
        s_of = sat.index % len(offsets)
        per, per_px, shown_faces, lit_faces = {}, {}, {}, {}
        for m in msaas:
            lo, hi = slices[m]
            keep = (s_of >= lo) & (s_of < hi)
            per[m] = Saturated(sat.index[keep], sat.face[keep], sat.tie[keep], 0)
            keep_px = (sat_px.index % len(offsets) >= lo) & (sat_px.index % len(offsets) < hi)
            per_px[m] = Saturated(sat_px.index[keep_px], sat_px.face[keep_px], sat_px.tie[keep_px], 0)
            totals[m]["px"] += int(keep_px.sum())
            shown_faces[m] = np.zeros(len(mesh.faces), dtype=bool)
            for j in range(lo, hi):
                f_j = hits.face[j :: len(offsets)]
                shown_faces[m][f_j[f_j >= 0]] = True
            lit_faces[m] = np.zeros(len(mesh.faces), dtype=bool)
            lit_faces[m][sat.face[keep]] = True
            totals[m]["sat"] += int(keep.sum())
            totals[m]["tie"] += int(sat.tie[keep].sum())
            totals[m]["heads"] += bool(keep.any())
        if face_id is not None:
            obj, face = face_id.face_ids(probe, "centre")
            gl_face = np.where(obj[::-1] == 0, face[::-1], -1)  # rows from the bottom
            x0, y0, cols, rows = hits.region
            lo = slices[0][0]
            mine = hits.face[lo :: len(offsets)].reshape(rows, cols) if cols else np.zeros((0, 0), int)
            edge = hits.edge[lo :: len(offsets)].reshape(rows, cols) if cols else np.zeros((0, 0), bool)
            theirs = gl_face[y0 : y0 + rows, x0 : x0 + cols]
            outside = int((gl_face >= 0).sum() - (theirs >= 0).sum())
            shown = (mine >= 0) | (theirs >= 0)
            differ = shown & (mine != theirs)
            agree[0] += int((shown & ~differ).sum())
            agree[1] += int((differ & edge).sum())
            agree[2] += int((differ & ~edge).sum()) + outside
        got: dict[tuple[str, int | None], np.ndarray] = {}
        if seen == 1:  # an untimed warm-up of every mode (first calls build what later calls reuse)
            for label, dep in list(runners):
                try:
                    classify_with(label, dep, fr, ev0)
                except Exception as exc:  # noqa: BLE001  (a mode under construction elsewhere: left out, said)
                    notes.append(f"{label}{'' if dep is None else f' (msaa {dep})'} left out: "
                                 f"{type(exc).__name__}: {exc}")  # fmt: skip
                    runners.remove((label, dep))
        for r in range(rounds):
            order = runners if r % 2 == 0 else runners[::-1]
            for label, dep in order:
                t = time.perf_counter()
                h = classify_with(label, dep, fr, ev0)
                stats[(label, dep)]["times"].append(time.perf_counter() - t)
                got.setdefault((label, dep), h)
        for key, h in got.items():
            for m in msaas:
                if key[1] is not None and key[1] != m:
                    continue
                firm, tie = missed(per[m], h)
                stats[key]["missed"][m] += firm
                stats[key]["ties"][m] += tie
                stats[key]["heads"][m] += firm > 0
                stats[key]["added"][m] += int((h & shown_faces[m] & ~lit_faces[m]).sum())
                stats[key]["px"][m] += missed(per_px[m], h)[0]
    for cls in classifiers.values():
        cls.release()
    for _, cls in exact.values():
        cls.release()
    if face_id is not None:
        face_id.close()
    object_px = sum(agree)
    out.append(f"\n{name}: {len(mesh.faces)} faces, {seen} heads, {resolution[0]}x{resolution[1]}; "
               f"ray cast + shading {cast_s / max(seen, 1):.1f} s a head ({len(offsets)} samples a pixel); "
               f"{'closed' if sign else 'open'}, back faces culled for {culled} heads"
               + (f"; {skipped} faces behind an eye not cast" if skipped else ""))  # fmt: skip
    out.extend(f"note: {n}" for n in notes)
    if object_px:
        out.append(f"GL agrees (msaa 0, face per object pixel): {100.0 * agree[0] / object_px:.3f} % of {object_px}; "
                   f"differ at edge ties {agree[1]}, elsewhere {agree[2]}")  # fmt: skip
    for m in msaas:
        tot = totals[m]
        out.append(f"msaa {m}: {tot['sat']} saturated displayed samples ({tot['heads']} heads with any), "
                   f"{tot['tie']} of them ties"
                   + (f"; {tot['px']} as GL shades them (each sample's face at the pixel centre)" if m else ""))
        out.append(f"{'mode':<18} {'missed':>8} {'%':>7} {'heads':>5} {'ties missed':>12} {'added faces':>12} "
                   f"{'classify ms':>12} {'p25-p75':>15}" + (f" {'GL-shaded missed':>17} {'%':>6}" if m else ""))
        for key in runners:
            if key[1] is not None and key[1] != m:
                continue
            s = stats[key]
            q = np.percentile(1e3 * np.array(s["times"]), [25, 75]) if s["times"] else [np.nan, np.nan]
            pct = 100.0 * s["missed"][m] / tot["sat"] if tot["sat"] else float("nan")
            med = 1e3 * statistics.median(s["times"]) if s["times"] else float("nan")
            label = key[0] if key[1] is None else f"{key[0]} (msaa {key[1]})"
            px = 100.0 * s["px"][m] / tot["px"] if tot["px"] else float("nan")
            out.append(f"{label:<18} {s['missed'][m]:>8} {pct:>7.2f} {s['heads'][m]:>5} {s['ties'][m]:>12} "
                       f"{s['added'][m]:>12} "
                       f"{med:>12.2f} {q[0]:>7.2f}-{q[1]:<7.2f}"
                       + (f" {s['px'][m]:>17} {px:>6.2f}" if m else ""))  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    from bench_classify import icosphere

    from cave.geometry.meshes import load_mesh
    from wall_node.gl import standalone_context

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--quick", action="store_true", help="2 heads, 320x256, the cow and an 82k-face sphere")
    p.add_argument("--heads", type=int, default=40, help="random head positions (fixed seed; the published table: 40)")
    p.add_argument("--rounds", type=int, default=2, help="timed rounds of every mode per head")
    p.add_argument("--msaa", type=int, nargs="+", default=[0, 4], choices=sorted(OFFSETS))
    p.add_argument("--resolution", default="1280x1024", help="the front wall's pixels, WxH")
    p.add_argument("--meshes", nargs="+", default=["cow", "teapot", "bunny", "sphere"],
                   choices=["cow", "teapot", "bunny", "sphere"])  # fmt: skip
    a = p.parse_args(argv)
    n_heads = 2 if a.quick else a.heads
    if n_heads < 1:
        p.error(f"--heads must be at least 1, got {n_heads}")
    resolution = (320, 256) if a.quick else tuple(int(x) for x in a.resolution.lower().split("x"))
    makers = {"cow": lambda: load_mesh(str(DATA / "cow.obj")),
              "teapot": lambda: load_mesh(str(DATA / "teapot.obj")),
              "bunny": lambda: load_mesh(str(DATA / "stanford-bunny.obj")),
              "sphere": lambda: icosphere(6 if a.quick else 8)}  # fmt: skip
    names = ["cow", "sphere"] if a.quick else a.meshes
    ctx = standalone_context()
    print(__doc__.split("\n\n")[0])
    print(f"renderer {ctx.info['GL_RENDERER']}; GL's 4x sample positions: {gl_sample_positions(ctx)}; "
          f"exact modes: {exact_modes() or 'none'}")  # fmt: skip
    for name in names:
        lines: list[str] = []
        run_mesh(ctx, name, makers[name](), resolution, n_heads, list(a.msaa), a.rounds, lines)
        for line in lines:
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
