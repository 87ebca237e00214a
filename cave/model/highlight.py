"""The emphasised highlight model of Watanabe & Makino, §2.2: which faces saturate.

A face is *highlighted* for an eye when the unclamped Phong colour (ambient + diffuse +
specular, summed over the lights) reaches 1 in all three channels at any of its sample points;
its *neighbours* are the faces within ``rings`` edge-adjacency rings of a highlighted face that
are not highlighted themselves. The renderer darkens the neighbours (see :mod:`cave.model.color`)
by :func:`table2_darkening` unless the configuration gives a fraction.

Shading (the same formula as the renderer's fragment shader; evaluated by :mod:`cave.model.saturation`), per light with position ``lp``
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
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from cave.geometry.meshes import Mesh
from cave.model.exact import FaceChunks, Reuse, saturated_faces
from cave.model.exact import build as build_exact
from cave.model.saturation import (  # noqa: F401  (barycentric_grid, phong_colour, saturated_points: re-exported)
    SamplePoints,
    _light_arrays,
    _sample_points,
    _unit_rows,
    barycentric_grid,
    phong_colour,
    saturated_indices,
    saturated_points,
    sorted_unique,
)

SAMPLE_MODES = ("centroid", "vertices", "vertices+centroid")
#: Faces per block when building per-face arrays (bounds the temporaries: ~6 MB a block).
BLOCK = 1 << 16

#: Paper, Table 2, rows "feel highlight emphasized": votes per darkening level, per reflectivity.
TABLE2_LEVELS = (0.05, 0.10, 0.15, 0.20, 0.25, 0.30)
TABLE2_EMPHASIZED_VOTES = {0.7: (0, 11, 4, 0, 0, 0), 0.5: (0, 5, 10, 0, 0, 0), 0.3: (0, 3, 5, 6, 1, 0)}


def table2_darkening(diffuse_rgb, table: Sequence[tuple[float, float]] | None = None) -> float:
    """Default darkening fraction for a diffuse reflectivity, from the paper's Table 2.

    For each reflectivity the paper tested (0.7, 0.5, 0.3) the fraction is the vote-weighted
    mean of the "feel highlight emphasized" row: 0.7 -> 11.33 %, 0.5 -> 13.33 %, 0.3 -> 16.67 %.
    Between them it is interpolated linearly in the mean of r, g, b; outside [0.3, 0.7] it is
    held at the end values. ``table`` replaces the paper's rows with (reflectivity, fraction)
    rows, e.g. a study's (:mod:`cave.model.darkening`), interpolated the same way.
    """
    d = np.asarray(diffuse_rgb, dtype=np.float64).reshape(3)
    if not np.isfinite(d).all():
        raise ValueError(f"diffuse reflectivity is not finite: {d.tolist()}")
    if table is not None:
        xs, ys = [float(x) for x, _ in sorted(table)], [float(y) for _, y in sorted(table)]
        return float(np.interp(float(d.mean()), xs, ys))
    levels = np.array(TABLE2_LEVELS)
    xs = sorted(TABLE2_EMPHASIZED_VOTES)
    ys = [float(levels @ np.array(TABLE2_EMPHASIZED_VOTES[x]) / sum(TABLE2_EMPHASIZED_VOTES[x])) for x in xs]
    return float(np.interp(float(d.mean()), xs, ys))


class StudyTable(Protocol):
    """What :func:`object_darkening` reads of ``highlight.darkening: {from_study: FILE}``
    (:class:`cave.config.model.DarkeningTable`; the model does not import the configuration)."""

    @property
    def points(self) -> tuple[tuple[float, float], ...]: ...


def object_darkening(darkening: float | StudyTable | None, diffuse_rgb) -> float:
    """An object's darkening: ``highlight.darkening`` as configured, for the object's diffuse colour."""
    if darkening is None:
        return table2_darkening(diffuse_rgb)
    if isinstance(darkening, int | float):
        return float(darkening)
    return table2_darkening(diffuse_rgb, darkening.points)


class PreparedMesh:
    """Per-mesh data the classification reuses: normals, sample points, face adjacency.

    Held: the vertex normals (float32: the values the sample sets and the GL upload use; after
    :meth:`warm`, only in the vertex sample set), the vertex -> faces index and the face adjacency (CSR, both int32 where the counts fit) and what
    :meth:`warm` builds; face normals, centroids and centroid normals are computed when asked
    for (the sample sets hold the float32 copies the classification reads, see
    :class:`cave.model.saturation.SamplePoints`). Everything is built in blocks of :data:`BLOCK`
    faces, so the temporaries stay small (1M faces: tens of MB, not hundreds).
    """

    def __init__(self, mesh: Mesh):
        self.mesh = mesh
        v, f = mesh.vertices, mesh.faces
        acc = np.zeros_like(v)
        face_normals = self._area_normals()
        for corner in range(3):
            np.add.at(acc, f[:, corner], face_normals)
        del face_normals
        self._normals: np.ndarray | None = _unit_rows(acc).astype(np.float32)  # normalised in float64, rounded
        del acc
        self.n_vertices, self.n_faces = len(v), len(f)
        # vertex -> faces (CSR), to turn saturated vertices into faces without a full gather
        flat = f.ravel()
        by_vertex = np.argsort(flat, kind="stable")
        np.floor_divide(by_vertex, 3, out=by_vertex)
        self._vertex_faces = (
            _narrow(np.concatenate([[0], np.cumsum(np.bincount(flat, minlength=len(v)))])),
            _narrow(by_vertex),
        )
        del by_vertex
        self._sets: dict[str, SamplePoints] = {}
        self._exact: FaceChunks | None = None
        #: The exact classifier's last classifications, for the next eyes near them (cave.model.exact.Reuse).
        self.exact_kept: list[Reuse] = []
        self._csr: tuple[np.ndarray, np.ndarray] | None = None

    def _area_normals(self) -> np.ndarray:
        """Face normals of length 2 * area, ``(F, 3)``."""
        v, f = self.mesh.vertices, self.mesh.faces
        out = np.empty((len(f), 3))
        for s in range(0, len(f), BLOCK):
            g = f[s : s + BLOCK]
            p0 = v[g[:, 0]]
            out[s : s + BLOCK] = np.cross(v[g[:, 1]] - p0, v[g[:, 2]] - p0)
        return out

    @property
    def vertex_normals(self) -> np.ndarray:
        """Unit vertex normals ``(V, 3)`` float32 (area-weighted face normals, normalised in float64).

        Once :meth:`warm` has built a sample set of the vertices, that set holds them (the same
        float32 values) and this array is read back from it on each call (:meth:`_release_normals`).
        """
        if self._normals is not None:
            return self._normals
        held = self._sets.get("vertices+centroid") or self._sets["vertices"]  # one exists once released
        return held.stacked[held._rows()[: self.n_vertices], 3:]

    def _release_normals(self) -> None:
        """Drop the vertex normals' own array where a built sample set holds the same values."""
        if any(mode in self._sets for mode in ("vertices+centroid", "vertices")):
            self._normals = None

    @property
    def face_normals(self) -> np.ndarray:
        """Unit face normals ``(F, 3)`` (computed on each call)."""
        return _unit_rows(self._area_normals())

    @property
    def centroids(self) -> np.ndarray:
        """Face centroids ``(F, 3)`` (computed on each call): (v0 + v1 + v2) / 3."""
        v, f = self.mesh.vertices, self.mesh.faces
        out = np.empty((len(f), 3))
        for s in range(0, len(f), BLOCK):
            g = f[s : s + BLOCK]
            out[s : s + BLOCK] = (v[g[:, 0]] + v[g[:, 1]] + v[g[:, 2]]) / 3.0
        return out

    @property
    def centroid_normals(self) -> np.ndarray:
        """Normalised sums of each face's vertex normals ``(F, 3)``, float64 sums of the float32
        normals (computed on each call)."""
        n, f = self.vertex_normals, self.mesh.faces
        out = np.empty((len(f), 3))
        for s in range(0, len(f), BLOCK):
            g = f[s : s + BLOCK]
            out[s : s + BLOCK] = _unit_rows(
                n[g[:, 0]].astype(np.float64) + n[g[:, 1]].astype(np.float64) + n[g[:, 2]].astype(np.float64)
            )
        return out

    # Topology ---------------------------------------------------------------------------
    @property
    def adjacency(self) -> tuple[np.ndarray, np.ndarray]:
        """Face adjacency across shared edges as CSR (indptr, indices), built on first use
        (:func:`edge_adjacency`: an edge of three or more faces joins all of them)."""
        if self._csr is None:
            self._csr = _csr(edge_adjacency(self.mesh.faces, self.n_vertices), self.n_faces)
        return self._csr

    def warm(self, samples: str = "vertices+centroid") -> PreparedMesh:
        """Build the adjacency and the sample set now, so no frame pays for them."""
        _ = self.adjacency
        if samples == "exact":
            _ = self.exact
            return self
        self.sample_set(samples)
        self._release_normals()  # 1M faces: 6 MB the sample set holds already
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
                nrm = np.vstack([self.vertex_normals, self.centroid_normals.astype(np.float32)])  # as stored
            elif mode.startswith("grid:") and mode[5:].isdigit():
                w = barycentric_grid(int(mode[5:]))
                f = self.mesh.faces
                pts = np.einsum("sk,fkc->fsc", w, self.mesh.vertices[f]).reshape(-1, 3)
                nrm = _unit_rows(
                    np.einsum("sk,fkc->fsc", w, self.vertex_normals[f].astype(np.float64)).reshape(-1, 3)
                )
            else:
                raise ValueError(f"samples must be one of {', '.join(SAMPLE_MODES)} or grid:K, got {mode!r}")
            self._sets[mode] = _sample_points(pts, nrm)
        return self._sets[mode]

    @property
    def samples(self) -> SamplePoints:
        return self.sample_set("vertices+centroid")

    @property
    def exact(self) -> FaceChunks:
        """The face chunks of the exact classifier (:mod:`cave.model.exact`), built once."""
        if self._exact is None:
            self._exact = build_exact(self.mesh.vertices, self.vertex_normals, self.mesh.faces)
        return self._exact


def edge_adjacency(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of faces that share an edge (vertex indices, winding ignored).

    Every face on an edge is adjacent to every other face on it: a manifold edge gives one pair,
    a non-manifold edge of k >= 3 faces (a fin, two solids touching along a line) gives all
    k (k - 1) / 2 pairs, so the neighbour rings cross it (trimesh's ``face_adjacency`` leaves such
    edges out). Degenerate edges (both ends one vertex) join nothing; each pair is listed once.
    """
    f = np.asarray(faces)
    keys: np.ndarray = np.empty(3 * len(f), dtype=np.int64)  # edge k of face i at 3 i + k; -1: degenerate
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        a, b = f[:, i].astype(np.int64), f[:, j].astype(np.int64)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        keys[k::3] = np.where(lo != hi, lo * (int(n_vertices) + 1) + hi, -1)
    del a, b, lo, hi
    order = np.argsort(keys, kind="stable")  # stable: each key's faces in face order
    keys = keys[order]
    real = int(np.searchsorted(keys, 0))  # degenerate edges sort first and join nothing
    keys, owner = keys[real:], order[real:] // 3
    del order
    starts = np.flatnonzero(np.concatenate([[True], keys[1:] != keys[:-1]]))
    sizes = np.diff(np.append(starts, len(keys)))
    pairs = [np.stack([owner[starts[sizes == 2]], owner[starts[sizes == 2] + 1]], axis=1)]
    for k in sorted_unique(sizes[sizes > 2]):  # non-manifold edges, grouped by how many faces they join
        a, b = np.triu_indices(int(k), 1)
        group = owner[starts[sizes == k][:, None] + np.arange(k)]  # (edges, k) faces on each edge
        pairs.append(np.stack([group[:, a].ravel(), group[:, b].ravel()], axis=1))
    out = np.sort(np.concatenate(pairs), axis=1)
    out = out[out[:, 0] != out[:, 1]]
    flat = sorted_unique(out[:, 0] * len(f) + out[:, 1])  # each pair once, sorted
    return np.stack([flat // len(f), flat % len(f)], axis=1)


def _narrow(index: np.ndarray) -> np.ndarray:
    """An index array as int32 where its values fit (half the memory), else int64."""
    fits = len(index) == 0 or (int(index.min()) >= -(2**31) and int(index.max()) < 2**31)
    return index.astype(np.int32 if fits else np.int64, copy=False)


def _csr(pairs: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(indptr, indices) of the symmetric adjacency of ``pairs``, int32 where the counts fit."""
    rows = _narrow(np.concatenate([pairs[:, 0], pairs[:, 1]]))  # each pair both ways: (i, j) then (j, i)
    cols = _narrow(np.concatenate([pairs[:, 1], pairs[:, 0]]))
    del pairs
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=count))])
    indices = cols[np.argsort(rows, kind="stable")]
    return _narrow(indptr), indices


def _gather_ranges(indptr: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Concatenated ``range(indptr[i], indptr[i + 1])`` for every i in ids (vectorised)."""
    starts = indptr[ids].astype(np.int64)
    lengths = indptr[ids + 1] - starts
    total = int(lengths.sum())
    return np.repeat(starts - np.cumsum(lengths) + lengths, lengths) + np.arange(total)


_PREPARED: weakref.WeakKeyDictionary[Mesh, PreparedMesh] = weakref.WeakKeyDictionary()


def prepare(mesh: Mesh) -> PreparedMesh:
    """The cached :class:`PreparedMesh` of a mesh (built once per mesh object)."""
    prepared = _PREPARED.get(mesh)
    if prepared is None:
        prepared = _PREPARED[mesh] = PreparedMesh(mesh)
    return prepared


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
        near = sorted_unique(indices[_gather_ranges(indptr, frontier)])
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
    if samples == "exact":
        return _with_rings(prepared, _exact_faces(prepared, model, material, lpos, lint, eye), rings)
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
        highlighted[ids // (pts.count // nf)] = True
    elif samples == "centroid":
        highlighted[ids] = True
    else:
        vertex_ids = ids[ids < nv]
        highlighted[prepared.faces_of_vertices(vertex_ids)] = True
        highlighted[ids[ids >= nv] - nv] = True
    return _with_rings(prepared, highlighted, rings)


def _with_rings(prepared: PreparedMesh, highlighted: np.ndarray, rings: int) -> Classification:
    if rings > 0 and highlighted.any():
        neighbour = expand_rings(prepared.adjacency, highlighted, rings)
    else:
        neighbour = np.zeros(prepared.n_faces, dtype=bool)
    return Classification(highlighted, neighbour)


def _exact_faces(prepared: PreparedMesh, model: np.ndarray, material, lpos, lint, eye) -> np.ndarray:
    """Faces with any saturated point (:mod:`cave.model.exact`), the eye and lights in the CAVE frame."""
    if _similarity(model) is not None:
        inverse = np.linalg.inv(model)
        eye_o = inverse[:3, :3] @ eye + inverse[:3, 3]
        light_o = lpos @ inverse[:3, :3].T + inverse[:3, 3]
        return saturated_faces(prepared.exact, eye_o, material, (light_o, lint), reuse=prepared.exact_kept)
    return saturated_faces(prepared.exact, eye, material, (lpos, lint), transform=(model[:3, :3], model[:3, 3]))
