"""The emphasised highlight model of Watanabe & Makino, §2.2: which faces saturate.

A face is *highlighted* for an eye when the unclamped Phong colour (ambient + diffuse +
specular, summed over the lights) reaches 1 in all three channels at any of its sample points;
its *neighbours* are the faces within ``rings`` edge-adjacency rings of a highlighted face that
are not highlighted themselves. The renderer darkens the neighbours (see :mod:`cave.color`)
by :func:`table2_darkening` unless the configuration gives a fraction.

Shading (the same formula as the renderer's fragment shader), per light with position ``lp``
and intensity ``I``, at a point ``p`` with unit normal ``N`` and eye ``e``::

    L = (lp - p)/|lp - p|,  V = (e - p)/|e - p|,  R = 2 (N.L) N - L
    colour += I * (kd * max(N.L, 0) + ks * max(R.V, 0)^n * [N.L > 0])

plus ``ambient``. A light or eye lying on the surface contributes nothing (no direction). The
normal at a sample point is the normalised barycentric blend of the vertex normals (area-
weighted face normals), as the renderer's interpolation gives.

Speed: all work happens in the object's frame when the model matrix is a similarity (rotation,
translation, uniform scale), where every dot product above is a linear function of the
per-point constants ``N.p`` and ``p.p``; one matrix product then gives them for every point.
Only points that can still saturate (a necessary bound on ``R.V`` from the material and lights)
pay for the square roots and the power. Non-uniform scales take the general path (points and
normals transformed to the world first).
"""

from __future__ import annotations

import weakref
import zlib
from dataclasses import dataclass

import numpy as np

from cave.meshes import Mesh

SAMPLE_MODES = ("centroid", "vertices", "vertices+centroid")

#: Paper, Table 2, rows "feel highlight emphasized": votes per darkening level, per reflectivity.
TABLE2_LEVELS = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30)
TABLE2_EMPHASIZED_VOTES = {0.7: (0, 11, 4, 0, 0, 0), 0.5: (0, 5, 10, 0, 0, 0), 0.3: (0, 3, 5, 6, 1, 0)}

_TINY = 1e-24  # squared length (m^2) below which a direction is undefined


def table2_darkening(diffuse_rgb) -> float:
    """Default darkening fraction for a diffuse reflectivity, from the paper's Table 2.

    For each reflectivity the paper tested (0.7, 0.5, 0.3) the fraction is the vote-weighted
    mean of the "feel highlight emphasized" row: 0.7 -> 11.33 %, 0.5 -> 13.33 %, 0.3 -> 16.67 %.
    Between them it is interpolated linearly in the mean of r, g, b; outside [0.3, 0.7] it is
    held at the end values.
    """
    d = np.asarray(diffuse_rgb, dtype=np.float64).reshape(3)
    if not np.isfinite(d).all():
        raise ValueError(f"diffuse reflectivity is not finite: {d.tolist()}")
    levels = np.array(TABLE2_LEVELS)
    xs = sorted(TABLE2_EMPHASIZED_VOTES)
    ys = [float(levels @ np.array(TABLE2_EMPHASIZED_VOTES[x]) / sum(TABLE2_EMPHASIZED_VOTES[x])) for x in xs]
    return float(np.interp(float(d.mean()), xs, ys))


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-300)


def barycentric_grid(k: int) -> np.ndarray:
    """Weights ``(k*k, 3)`` of the centroids of the k^2 sub-triangles of a regular subdivision."""
    if k < 1:
        raise ValueError(f"k must be at least 1, got {k}")
    out = []
    for i in range(k):
        for j in range(k - i):
            out.append(((i + 1 / 3) / k, (j + 1 / 3) / k))  # upward sub-triangle
            if j < k - i - 1:
                out.append(((i + 2 / 3) / k, (j + 2 / 3) / k))  # downward sub-triangle
    uv = np.array(out)
    return np.column_stack([1.0 - uv.sum(axis=1), uv[:, 0], uv[:, 1]])


@dataclass(frozen=True, eq=False)
class SamplePoints:
    """Sample positions and unit normals (object frame), sorted into spatial patches.

    ``points``/``normals`` keep the caller's order; the evaluation arrays are sorted along a
    Morton curve and padded to whole patches of ``block`` rows, ``order`` mapping each sorted
    row back to its sample index. Each patch has a bounding sphere (``centre``, ``radius``)
    and a normal cone (``axis``, half-angle ``cone`` in rad) for the culling bound.
    """

    points: np.ndarray  # (S, 3)
    normals: np.ndarray  # (S, 3), unit or zero
    order: np.ndarray  # (S_pad,) sample index of each sorted row
    stacked: np.ndarray  # (S_pad, 6): points | normals, for one matrix product per call
    n_dot_p: np.ndarray  # (S_pad,)
    p_dot_p: np.ndarray  # (S_pad,)
    block: int
    centre: np.ndarray  # (P, 3)
    radius: np.ndarray  # (P,)
    axis: np.ndarray  # (P, 3)
    cone: np.ndarray  # (P,)


PATCH_BLOCK = 64
#: Below this many samples the patch test costs more than it saves (see the benchmark).
CULL_MIN_SAMPLES = 20000


def _morton_order(points: np.ndarray) -> np.ndarray:
    lo, hi = points.min(axis=0), points.max(axis=0)
    q = ((points - lo) / np.maximum(hi - lo, 1e-300) * 1023.0).astype(np.uint64)

    def spread(x):
        x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
        x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
        x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
        return (x | (x << np.uint64(2))) & np.uint64(0x09249249)

    code = spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1)) | (spread(q[:, 2]) << np.uint64(2))
    return np.argsort(code, kind="stable")


def _sample_points(points: np.ndarray, normals: np.ndarray, patches: bool = True) -> SamplePoints:
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    count = len(points)
    block = PATCH_BLOCK if patches else max(count, 1)
    order = _morton_order(points) if patches and count > 1 else np.arange(count)
    pad = (-count) % block
    order = np.concatenate([order, np.repeat(order[-1:], pad)])
    p, nrm = points[order], normals[order]
    tiles_p = p.reshape(-1, block, 3)
    tiles_n = nrm.reshape(-1, block, 3)
    centre = 0.5 * (tiles_p.min(axis=1) + tiles_p.max(axis=1))
    radius = np.linalg.norm(tiles_p - centre[:, None], axis=2).max(axis=1) * (1 + 1e-9) + 1e-12
    mean = tiles_n.sum(axis=1)
    mean_len = np.linalg.norm(mean, axis=1)
    axis = np.divide(mean, mean_len[:, None], out=np.zeros_like(mean), where=mean_len[:, None] > 1e-9)
    cosines = np.einsum("pbc,pc->pb", tiles_n, axis)
    nonzero = np.linalg.norm(tiles_n, axis=2) > 0.5
    cosines = np.where(nonzero, cosines, 1.0)
    cone = np.arccos(np.clip(cosines.min(axis=1), -1.0, 1.0)) + 1e-9
    cone = np.where(mean_len > 1e-9, cone, np.pi)
    return SamplePoints(
        points, normals, order,
        np.ascontiguousarray(np.hstack([p, nrm])),
        np.einsum("ij,ij->i", nrm, p), np.einsum("ij,ij->i", p, p),
        block, centre, radius, axis, cone,
    )  # fmt: skip


class PreparedMesh:
    """Per-mesh data the classification reuses: normals, sample points, face adjacency."""

    def __init__(self, mesh: Mesh):
        self.mesh = mesh
        v, f = mesh.vertices, mesh.faces
        tri = v[f]
        face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # |n| = 2 * area
        acc = np.zeros_like(v)
        for corner in range(3):
            np.add.at(acc, f[:, corner], face_normals)
        self.vertex_normals = _unit_rows(acc)
        self.face_normals = _unit_rows(face_normals)
        self.n_vertices, self.n_faces = len(v), len(f)
        self.centroids = tri.mean(axis=1)
        self.centroid_normals = _unit_rows(self.vertex_normals[f].sum(axis=1))
        # vertex -> faces (CSR), to turn saturated vertices into faces without a full gather
        flat = f.ravel()
        by_vertex = np.argsort(flat, kind="stable")
        self._vertex_faces = (
            np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=len(v)))]),
            by_vertex // 3,
        )
        self._sets: dict[str, SamplePoints] = {}
        self._csr: tuple[np.ndarray, np.ndarray] | None = None

    # Topology ---------------------------------------------------------------------------
    @property
    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Face adjacency across shared edges as CSR (indptr, indices), built on first use."""
        if self._csr is None:
            import trimesh

            tm = trimesh.Trimesh(self.mesh.vertices, self.mesh.faces, process=False, validate=False)
            pairs = np.asarray(tm.face_adjacency, dtype=np.int64).reshape(-1, 2)
            self._csr = _csr(pairs, self.n_faces)
        return self._csr

    def warm(self, samples: str = "vertices+centroid") -> PreparedMesh:
        """Build the adjacency and the sample set now, so no frame pays for them."""
        _ = self.adjacency
        self.sample_set(samples)
        return self

    def faces_of_vertices(self, vertex_ids: np.ndarray) -> np.ndarray:
        """Indices of the faces that use any of the given vertices."""
        indptr, faces = self._vertex_faces
        return faces[_gather_ranges(indptr, vertex_ids)]

    def sample_set(self, mode: str) -> SamplePoints:
        """Sample points of ``mode`` (``vertices``, ``centroid``, ``vertices+centroid`` or
        ``grid:K``); built once. Sample ids: vertices first, then faces (or K*K per face)."""
        if mode not in self._sets:
            if mode == "vertices":
                pts, nrm = self.mesh.vertices, self.vertex_normals
            elif mode == "centroid":
                pts, nrm = self.centroids, self.centroid_normals
            elif mode == "vertices+centroid":
                pts = np.vstack([self.mesh.vertices, self.centroids])
                nrm = np.vstack([self.vertex_normals, self.centroid_normals])
            elif mode.startswith("grid:") and mode[5:].isdigit():
                w = barycentric_grid(int(mode[5:]))
                f = self.mesh.faces
                pts = np.einsum("sk,fkc->fsc", w, self.mesh.vertices[f]).reshape(-1, 3)
                nrm = _unit_rows(np.einsum("sk,fkc->fsc", w, self.vertex_normals[f]).reshape(-1, 3))
            else:
                raise ValueError(f"samples must be one of {', '.join(SAMPLE_MODES)} or grid:K, got {mode!r}")
            self._sets[mode] = _sample_points(pts, nrm)
        return self._sets[mode]

    @property
    def samples(self) -> SamplePoints:
        return self.sample_set("vertices+centroid")


def _csr(pairs: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    both = np.vstack([pairs, pairs[:, ::-1]])
    both = both[np.argsort(both[:, 0], kind="stable")]
    indptr = np.concatenate([[0], np.cumsum(np.bincount(both[:, 0], minlength=count))])
    return indptr, np.ascontiguousarray(both[:, 1])


def _gather_ranges(indptr: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Concatenated ``range(indptr[i], indptr[i + 1])`` for every i in ids (vectorised)."""
    starts, lengths = indptr[ids], indptr[ids + 1] - indptr[ids]
    total = int(lengths.sum())
    return np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(total)


_PREPARED: weakref.WeakKeyDictionary[Mesh, PreparedMesh] = weakref.WeakKeyDictionary()


def prepare(mesh: Mesh) -> PreparedMesh:
    """The cached :class:`PreparedMesh` of a mesh (built once per mesh object)."""
    prepared = _PREPARED.get(mesh)
    if prepared is None:
        prepared = _PREPARED[mesh] = PreparedMesh(mesh)
    return prepared


def _light_arrays(lights) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(lights, tuple) and len(lights) == 2 and isinstance(lights[0], np.ndarray):
        pos, inten = lights
    else:
        pos = np.array([lt.position for lt in lights], dtype=np.float64).reshape(-1, 3)
        inten = np.array([lt.intensity for lt in lights], dtype=np.float64).reshape(-1, 3)
    return np.asarray(pos, np.float64).reshape(-1, 3), np.asarray(inten, np.float64).reshape(-1, 3)


def _material_arrays(material):
    kd = np.asarray(material.diffuse, dtype=np.float64)
    ks = np.asarray(material.specular, dtype=np.float64)
    ka = np.asarray(getattr(material, "ambient", (0.0, 0.0, 0.0)), dtype=np.float64)
    n = float(material.shininess)
    if not (np.isfinite(kd).all() and np.isfinite(ks).all() and np.isfinite(ka).all()):
        raise ValueError("material coefficients must be finite")
    if not np.isfinite(n) or n < 0:
        raise ValueError(f"shininess must be finite and >= 0, got {n}")
    return kd, ks, ka, n


def _rv_threshold(kd, ks, ka, n, intensities) -> float | None:
    """A lower bound on max R.V that a saturating point must reach; None = nothing saturates.

    In a channel c where even full diffuse cannot saturate (need_c > 0), the specular term
    ``ks_c * sum(I_c) * m^n`` must make up ``need_c``, so ``m >= (need_c / (ks_c sum I_c))^(1/n)``.
    Returns ``-inf`` when diffuse and ambient alone can saturate every channel.
    """
    total = intensities.sum(axis=0)
    need = 1.0 - ka - kd * total
    threshold = -np.inf
    for c in range(3):
        if need[c] <= 0:
            continue
        supply = ks[c] * total[c]
        if supply <= 0 or need[c] > supply:
            return None
        if n > 0:
            threshold = max(threshold, (need[c] / supply) ** (1.0 / n) * (1.0 - 1e-9))
        else:
            threshold = max(threshold, 0.0)
    return threshold


def _patch_candidates(
    samples: SamplePoints, eye: np.ndarray, lpos: np.ndarray, threshold: float
) -> np.ndarray:
    """Patches where some point may reach ``R.V >= threshold`` for some light (conservative).

    For unit L, V and N with gamma = angle(L, V) and psi = angle(N, H), H = (L + V)/|L + V|:
    ``R.V = 2 (N.L)(N.V) - L.V <= 1 - 2 cos^2(gamma/2) sin^2(psi)`` (AM-GM on the product).
    Over a patch, L and V stay within asin(radius/distance) of their directions to the centre,
    which bounds gamma from above and psi from below through the normal cone.
    """
    c, rho = samples.centre, samples.radius
    v = eye - c
    dv = np.linalg.norm(v, axis=1)
    ok = np.zeros(len(c), dtype=bool)
    for lp in lpos:
        lv = lp - c
        dl = np.linalg.norm(lv, axis=1)
        inside = (dl <= rho) | (dv <= rho)
        dl_s, dv_s = np.maximum(dl, rho), np.maximum(dv, rho)
        spread_l = np.arcsin(np.minimum(rho / dl_s, 1.0))
        spread_v = np.arcsin(np.minimum(rho / dv_s, 1.0))
        lc, vc = lv / dl_s[:, None], v / dv_s[:, None]
        gamma = np.arccos(np.clip(np.einsum("ij,ij->i", lc, vc), -1.0, 1.0))
        gamma_max = np.minimum(np.pi, gamma + spread_l + spread_v)
        h = lc + vc
        h_len = np.linalg.norm(h, axis=1)
        eps = 2.0 * np.sin(0.5 * spread_l) + 2.0 * np.sin(0.5 * spread_v)
        spread_h = np.where(eps < h_len, np.arcsin(np.minimum(eps / np.maximum(h_len, 1e-300), 1.0)), np.pi)
        hc = h / np.maximum(h_len, 1e-300)[:, None]
        angle = np.arccos(np.clip(np.einsum("ij,ij->i", samples.axis, hc), -1.0, 1.0))
        psi_min = np.maximum(0.0, angle - samples.cone - spread_h)
        psi_max = np.minimum(np.pi, angle + samples.cone + spread_h)
        sin2 = np.minimum(np.sin(psi_min) ** 2, np.sin(psi_max) ** 2)
        bound = 1.0 - 2.0 * np.cos(0.5 * gamma_max) ** 2 * sin2
        ok |= inside | (h_len < 1e-9) | (bound >= threshold - 1e-9)
    return ok


def saturated_indices(samples: SamplePoints, eye, material, lights, cull: bool = True) -> np.ndarray:
    """Sorted sample indices whose unclamped Phong colour reaches 1 in r, g and b.

    ``eye`` and the light positions must be in the samples' frame. ``cull=False`` evaluates
    every point (the reference the culling is tested against).
    """
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    count = len(samples.points)
    if (ka >= 1.0).all():
        return np.arange(count)
    threshold = _rv_threshold(kd, ks, ka, n, lint)
    if threshold is None or len(lpos) == 0:
        return np.zeros(0, dtype=np.int64)
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    if not np.isfinite(eye).all() or not np.isfinite(lpos).all() or not np.isfinite(lint).all():
        raise ValueError("eye and light positions must be finite")
    if cull and threshold > 0 and len(samples.order) >= CULL_MIN_SAMPLES:
        keep = _patch_candidates(samples, eye, lpos, threshold)
        rows = np.flatnonzero(np.repeat(keep, samples.block))
        stacked, npp, pp = samples.stacked[rows], samples.n_dot_p[rows], samples.p_dot_p[rows]
        ids = samples.order[rows]
    else:
        stacked, npp, pp, ids = samples.stacked, samples.n_dot_p, samples.p_dot_p, samples.order
    if len(ids) == 0:
        return ids
    # One product gives p.e, n.e, p.lp and n.lp for every point and light.
    z = np.zeros(3)
    cols = [np.concatenate([eye, z]), np.concatenate([z, eye])]
    for lp in lpos:
        cols += [np.concatenate([lp, z]), np.concatenate([z, lp])]
    dots = stacked @ np.array(cols).T  # (rows, 2 + 2L)
    ndv = dots[:, 1] - npp
    vv = np.maximum(eye @ eye - 2.0 * dots[:, 0] + pp, 0.0)
    per_light = []
    candidate = np.zeros(len(ids), dtype=bool) if threshold > -np.inf else np.ones(len(ids), dtype=bool)
    for j, lp in enumerate(lpos):
        pl = dots[:, 2 + 2 * j]
        ndl = dots[:, 3 + 2 * j] - npp
        ll = np.maximum(lp @ lp - 2.0 * pl + pp, 0.0)
        ldv = lp @ eye - dots[:, 0] - pl + pp
        x = 2.0 * ndl * ndv - ldv  # (R.V) * |l| * |v| for a unit normal
        lit = (ndl > 0.0) & (ll > _TINY)
        per_light.append((ndl, ll, x, lit))
        if threshold > -np.inf:
            if threshold > 0:
                candidate |= lit & (x > 0.0) & (x * x >= threshold * threshold * ll * vv)
            else:
                candidate |= lit
    idx = np.flatnonzero(candidate)
    if len(idx) == 0:
        return idx
    vlen = np.sqrt(vv[idx])
    colour = np.broadcast_to(ka, (len(idx), 3)).copy()
    for (ndl, ll, x, lit), intensity in zip(per_light, lint):
        llen = np.sqrt(ll[idx])
        on = lit[idx]
        cos_d = np.divide(ndl[idx], llen, out=np.zeros(len(idx)), where=on)
        rv = np.divide(x[idx], llen * vlen, out=np.zeros(len(idx)), where=on & (vlen > 1e-12))
        spec = np.where(on, np.power(np.clip(rv, 0.0, 1.0), n), 0.0)
        colour += intensity * (kd * cos_d[:, None] + ks * spec[:, None])
    return np.unique(ids[idx[(colour >= 1.0).all(axis=1)]])


def saturated_points(samples: SamplePoints, eye, material, lights, cull: bool = True) -> np.ndarray:
    """Boolean mask over the samples (in their own order) of :func:`saturated_indices`."""
    mask = np.zeros(len(samples.points), dtype=bool)
    mask[saturated_indices(samples, eye, material, lights, cull)] = True
    return mask


def phong_colour(points, normals, eye, material, lights) -> np.ndarray:
    """Unclamped Phong colour ``(N, 3)`` at points with unit normals (reference formula)."""
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    v = _unit_rows(np.asarray(eye, dtype=np.float64) - points)
    colour = np.broadcast_to(ka, points.shape).copy()
    for lp, intensity in zip(lpos, lint):
        raw = lp - points
        lit_dir = _unit_rows(raw)
        ndl = np.einsum("ij,ij->i", normals, lit_dir)
        r = 2.0 * ndl[:, None] * normals - lit_dir
        rv = np.clip(np.einsum("ij,ij->i", r, v), 0.0, 1.0)
        on = ndl > 0
        spec = np.where(on, np.power(rv, n), 0.0)
        colour += intensity * (kd * np.maximum(ndl, 0.0)[:, None] + ks * spec[:, None])
    return colour


@dataclass(frozen=True)
class Classification:
    """Per-face flags for one object and one eye."""

    highlighted: np.ndarray  # (F,) bool
    neighbour: np.ndarray  # (F,) bool

    def digest(self) -> int:
        """CRC-32 of both flag arrays: equal on every host that computed the same faces."""
        crc = zlib.crc32(np.packbits(self.highlighted).tobytes())
        return zlib.crc32(np.packbits(self.neighbour).tobytes(), crc)

    @property
    def counts(self) -> tuple[int, int]:
        return int(self.highlighted.sum()), int(self.neighbour.sum())


def expand_rings(adjacency: tuple[np.ndarray, np.ndarray], highlighted: np.ndarray, rings: int) -> np.ndarray:
    """Faces within ``rings`` adjacency steps of a highlighted face, highlighted ones excluded."""
    indptr, indices = adjacency
    reached = highlighted.copy()
    frontier = np.flatnonzero(highlighted)
    for _ in range(rings):
        if len(frontier) == 0:
            break
        near = np.unique(indices[_gather_ranges(indptr, frontier)])
        frontier = near[~reached[near]]
        reached[frontier] = True
    return reached & ~highlighted


def _similarity(model: np.ndarray) -> float | None:
    """The uniform scale of a similarity transform's 3x3 block, or None."""
    a = model[:3, :3]
    gram = a.T @ a
    s2 = float(np.trace(gram) / 3.0)
    if s2 <= 0 or not np.allclose(gram, s2 * np.eye(3), rtol=1e-9, atol=1e-12 * s2):
        return None
    return float(np.sqrt(s2))


def classify(
    mesh: Mesh | PreparedMesh,
    model,
    material,
    lights,
    eye,
    rings: int = 1,
    samples: str = "vertices+centroid",
    cull: bool = True,
) -> Classification:
    """Highlighted and neighbour faces of ``mesh`` placed by ``model`` (4x4, object -> CAVE).

    ``eye`` and the lights are in the CAVE frame; ``samples`` is one of ``centroid``,
    ``vertices``, ``vertices+centroid`` or ``grid:K`` (K*K barycentric samples per face).
    """
    prepared = mesh if isinstance(mesh, PreparedMesh) else prepare(mesh)
    model = np.asarray(model, dtype=np.float64)
    if model.shape != (4, 4) or not np.isfinite(model).all():
        raise ValueError("model matrix must be a finite 4x4 array")
    lpos, lint = _light_arrays(lights)
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    pts = prepared.sample_set(samples)
    if _similarity(model) is not None:
        inverse = np.linalg.inv(model)
        eye_o = inverse[:3, :3] @ eye + inverse[:3, 3]
        light_o = lpos @ inverse[:3, :3].T + inverse[:3, 3]
        ids = saturated_indices(pts, eye_o, material, (light_o, lint), cull)
    else:  # non-uniform scale: angles change, so shade in the CAVE frame (no culling)
        normal_matrix = np.linalg.inv(model[:3, :3]).T
        world = _sample_points(
            pts.points @ model[:3, :3].T + model[:3, 3],
            _unit_rows(pts.normals @ normal_matrix.T),
            patches=False,
        )
        ids = saturated_indices(world, eye, material, (lpos, lint), cull=False)

    nf, nv = prepared.n_faces, prepared.n_vertices
    highlighted = np.zeros(nf, dtype=bool)
    if samples.startswith("grid:"):
        highlighted[ids // (len(pts.points) // nf)] = True
    elif samples == "centroid":
        highlighted[ids] = True
    else:
        vertex_ids = ids[ids < nv]
        highlighted[prepared.faces_of_vertices(vertex_ids)] = True
        highlighted[ids[ids >= nv] - nv] = True
    if rings > 0 and highlighted.any():
        neighbour = expand_rings(prepared.adjacency, highlighted, rings)
    else:
        neighbour = np.zeros(nf, dtype=bool)
    return Classification(highlighted, neighbour)
