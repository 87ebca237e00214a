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
    """Sample positions and unit normals (object frame) with the per-point constants."""

    points: np.ndarray  # (S, 3)
    normals: np.ndarray  # (S, 3), unit or zero
    n_dot_p: np.ndarray  # (S,)
    p_dot_p: np.ndarray  # (S,)
    stacked: np.ndarray  # (S, 6): points | normals, for one matrix product per call


def _sample_points(points: np.ndarray, normals: np.ndarray) -> SamplePoints:
    points = np.ascontiguousarray(points, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)
    return SamplePoints(
        points,
        normals,
        np.einsum("ij,ij->i", normals, points),
        np.einsum("ij,ij->i", points, points),
        np.ascontiguousarray(np.hstack([points, normals])),
    )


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
        centroids = tri.mean(axis=1)
        centroid_normals = _unit_rows(self.vertex_normals[f].sum(axis=1))
        self.samples = _sample_points(
            np.vstack([v, centroids]), np.vstack([self.vertex_normals, centroid_normals])
        )
        self._grids: dict[int, SamplePoints] = {}
        self._csr: tuple[np.ndarray, np.ndarray] | None = None

    # Topology ---------------------------------------------------------------------------
    @property
    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Face adjacency across shared edges as CSR (indptr, indices), built on first use."""
        if self._csr is None:
            import trimesh

            tm = trimesh.Trimesh(self.mesh.vertices, self.mesh.faces, process=False, validate=False)
            pairs = np.asarray(tm.face_adjacency, dtype=np.int64).reshape(-1, 2)
            both = np.vstack([pairs, pairs[:, ::-1]])
            order = np.argsort(both[:, 0], kind="stable")
            both = both[order]
            counts = np.bincount(both[:, 0], minlength=self.n_faces)
            indptr = np.concatenate([[0], np.cumsum(counts)])
            self._csr = (indptr, np.ascontiguousarray(both[:, 1]))
        return self._csr

    def sample_set(self, mode: str) -> SamplePoints:
        """The sample points of ``mode``: vertices first, then centroids (views, no copies)."""
        s, nv = self.samples, self.n_vertices
        if mode == "vertices+centroid":
            return s
        part = slice(0, nv) if mode == "vertices" else slice(nv, None)
        return SamplePoints(s.points[part], s.normals[part], s.n_dot_p[part], s.p_dot_p[part], s.stacked[part])

    def grid_samples(self, k: int) -> SamplePoints:
        """k*k barycentric samples per face, face-major (face i owns rows i*k*k ...)."""
        if k not in self._grids:
            w = barycentric_grid(k)
            f = self.mesh.faces
            tri = self.mesh.vertices[f]
            pts = np.einsum("sk,fkc->fsc", w, tri).reshape(-1, 3)
            nrm = _unit_rows(np.einsum("sk,fkc->fsc", w, self.vertex_normals[f]).reshape(-1, 3))
            self._grids[k] = _sample_points(pts, nrm)
        return self._grids[k]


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


def saturated_points(samples: SamplePoints, eye, material, lights) -> np.ndarray:
    """Boolean mask: which sample points' unclamped Phong colour reaches 1 in r, g and b.

    ``eye`` and the light positions must be in the same frame as the samples.
    """
    kd, ks, ka, n = _material_arrays(material)
    lpos, lint = _light_arrays(lights)
    count = len(samples.points)
    if (ka >= 1.0).all():
        return np.ones(count, dtype=bool)
    threshold = _rv_threshold(kd, ks, ka, n, lint)
    if threshold is None or len(lpos) == 0:
        return np.zeros(count, dtype=bool)
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    if not np.isfinite(eye).all() or not np.isfinite(lpos).all() or not np.isfinite(lint).all():
        raise ValueError("eye and light positions must be finite")
    # One product gives p.e, n.e, p.lp and n.lp for every point and light.
    z = np.zeros(3)
    cols = [np.concatenate([eye, z]), np.concatenate([z, eye])]
    for lp in lpos:
        cols += [np.concatenate([lp, z]), np.concatenate([z, lp])]
    dots = samples.stacked @ np.array(cols).T  # (S, 2 + 2L)
    npp, pp = samples.n_dot_p, samples.p_dot_p
    ndv = dots[:, 1] - npp
    vv = np.maximum(eye @ eye - 2.0 * dots[:, 0] + pp, 0.0)
    per_light = []
    candidate = np.zeros(count, dtype=bool) if threshold > -np.inf else np.ones(count, dtype=bool)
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
        return candidate
    vlen = np.sqrt(vv[idx])
    colour = np.broadcast_to(ka, (len(idx), 3)).copy()
    for (ndl, ll, x, lit), intensity in zip(per_light, lint):
        llen = np.sqrt(ll[idx])
        on = lit[idx]
        cos_d = np.divide(ndl[idx], llen, out=np.zeros(len(idx)), where=on)
        rv = np.divide(x[idx], llen * vlen, out=np.zeros(len(idx)), where=on & (vlen > 1e-12))
        spec = np.where(on, np.power(np.clip(rv, 0.0, 1.0), n), 0.0)
        colour += intensity * (kd * cos_d[:, None] + ks * spec[:, None])
    result = np.zeros(count, dtype=bool)
    result[idx] = (colour >= 1.0).all(axis=1)
    return result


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
        starts, ends = indptr[frontier], indptr[frontier + 1]
        lengths = ends - starts
        total = int(lengths.sum())
        if total == 0:
            break
        offsets = np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(total)
        near = np.unique(indices[offsets])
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
    nf, nv = prepared.n_faces, prepared.n_vertices
    if samples.startswith("grid:"):
        k = int(samples[5:])
        pts = prepared.grid_samples(k)
    elif samples in SAMPLE_MODES:
        pts = prepared.sample_set(samples)
    else:
        raise ValueError(f"samples must be one of {', '.join(SAMPLE_MODES)} or grid:K, got {samples!r}")

    scale = _similarity(model)
    if scale is not None:
        inverse = np.linalg.inv(model)
        eye_o = inverse[:3, :3] @ eye + inverse[:3, 3]
        light_o = lpos @ inverse[:3, :3].T + inverse[:3, 3]
        flags = saturated_points(pts, eye_o, material, (light_o, lint))
    else:
        normal_matrix = np.linalg.inv(model[:3, :3]).T
        world = _sample_points(
            pts.points @ model[:3, :3].T + model[:3, 3], _unit_rows(pts.normals @ normal_matrix.T)
        )
        flags = saturated_points(world, eye, material, (lpos, lint))

    if samples.startswith("grid:"):
        highlighted = flags.reshape(nf, -1).any(axis=1)
    else:
        highlighted = np.zeros(nf, dtype=bool)
        if "vertices" in samples:
            highlighted |= flags[:nv][prepared.mesh.faces].any(axis=1)
        if "centroid" in samples:
            highlighted |= flags[-nf:]
    if rings > 0 and highlighted.any():
        neighbour = expand_rings(prepared.adjacency, highlighted, rings)
    else:
        neighbour = np.zeros(nf, dtype=bool)
    return Classification(highlighted, neighbour)
