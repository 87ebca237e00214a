"""Triangle meshes: the generated built-ins and files read through trimesh (imported only for
a file, the torus and the cube: the spheres and beads are made here, as trimesh makes them).

A :class:`Mesh` holds float64 vertices ``(V, 3)`` and int32 faces ``(F, 3)`` (int64 from 2**31
vertices on; products of two vertex indices must widen to int64 first) in the object's own
frame (units as the file has them; the scene's ``scale`` maps them to metres). It is compared and hashed by identity, so per-mesh caches (topology, GPU buffers) can key on it.
"""

from __future__ import annotations

import gc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cave.errors import CaveError


class MeshError(CaveError, ValueError):
    """A mesh file could not be read or holds no usable triangles."""


def import_trimesh_without_scipy() -> bool:
    """Import trimesh with scipy hidden from it, where neither is imported yet; True if so.

    trimesh imports scipy.spatial (and through it most of scipy) at import time, for kd-trees,
    convex hulls and sparse graphs: 42 MiB of a wall's memory. What a wall calls (the readers
    with ``process=False``, ``merge_vertices``, the built-ins) needs none of it, so ``cave wall``
    imports trimesh this way before loading its scene: trimesh then holds its own placeholders
    for the scipy names, and a reader that did need scipy raises ImportError (a MeshError
    naming it in :func:`load_mesh`). scipy itself stays importable for other code.
    """
    import sys

    if "trimesh" in sys.modules or "scipy" in sys.modules:
        return False
    sys.modules["scipy"] = None  # type: ignore[assignment]  # makes ``import scipy...`` raise ImportError
    try:
        import trimesh  # noqa: F401
    finally:
        del sys.modules["scipy"]
    return True


#: set by :func:`trimesh_without_scipy_when_needed`
_HIDE_SCIPY = False


def trimesh_without_scipy_when_needed() -> None:
    """Import trimesh as :func:`import_trimesh_without_scipy` does, when a mesh first needs it.

    ``cave wall`` calls this instead of importing trimesh up front: the built-in spheres and
    beads (:func:`icosphere`) need no trimesh, so a wall showing only those never imports it
    (a third of its start-up imports); a mesh file, the torus or the cube imports it then.
    """
    global _HIDE_SCIPY
    _HIDE_SCIPY = True


def _trimesh() -> Any:
    """The trimesh module (imported without scipy after :func:`trimesh_without_scipy_when_needed`)."""
    if _HIDE_SCIPY:
        import_trimesh_without_scipy()
    import trimesh

    return trimesh


def vertex_components(n_vertices: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected-component label of each vertex of the graph with edges ``a[k] - b[k]``.

    The label is the smallest vertex index of the component (union-find by hooking each edge's
    larger root onto the smaller one, then pointer jumping, repeated until no edge joins two
    roots; numpy only). Labels and the work arrays are int32 below 2**31 vertices.
    """
    index: type[np.signedinteger[Any]] = np.int32 if int(n_vertices) < 2**31 else np.int64
    parent = np.arange(int(n_vertices), dtype=index)
    a, b = np.asarray(a).astype(index, copy=False).ravel(), np.asarray(b).astype(index, copy=False).ravel()
    while True:
        ra, rb = parent[a], parent[b]
        join = ra != rb
        if not join.any():
            return parent
        lo, hi = np.minimum(ra[join], rb[join]), np.maximum(ra[join], rb[join])
        np.minimum.at(parent, hi, lo)
        while True:  # pointer jumping: every vertex to its root
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up


def part_spheres(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A bounding sphere ``(centres (K, 3), radii (K,))`` per connected part of a mesh (its
    vertices joined by its faces' edges; a vertex no face uses is a part of its own): the centre
    of the part's bounding box and the largest distance of its vertices from it (float64).
    Ten beads on a circle are ten small spheres where the mesh's one sphere holds the circle."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces).reshape(-1, 3)
    label = vertex_components(len(v), f[:, [0, 1, 2]].ravel(), f[:, [1, 2, 0]].ravel())
    _, part = np.unique(label, return_inverse=True)
    k = int(part.max()) + 1 if len(part) else 0
    lo, hi = np.full((k, 3), np.inf), np.full((k, 3), -np.inf)
    np.minimum.at(lo, part, v)
    np.maximum.at(hi, part, v)
    centres = 0.5 * (lo + hi)
    radii = np.zeros(k)
    np.maximum.at(radii, part, np.linalg.norm(v - centres[part], axis=1))
    return centres, radii


@dataclass(frozen=True, eq=False)
class Mesh:
    vertices: np.ndarray
    faces: np.ndarray
    name: str = ""

    @property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (object frame) and radius of a sphere holding every vertex."""
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        centre = 0.5 * (lo + hi)
        return centre, float(np.linalg.norm(self.vertices - centre, axis=1).max())


def make_mesh(vertices, faces, name: str = "") -> Mesh:
    """Validate and wrap arrays; raises :class:`MeshError` naming the problem."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    where = f"mesh {name!r}" if name else "mesh"
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise MeshError(f"{where}: expected vertices of shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise MeshError(f"{where}: expected triangle faces of shape (F, 3), got {f.shape}")
    if not np.isfinite(v).all():
        bad = int(np.flatnonzero(~np.isfinite(v).all(axis=1))[0])
        raise MeshError(f"{where}: vertex {bad} is not finite: {v[bad].tolist()}")
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{where}: face indices must lie in [0, {len(v) - 1}], got {f.min()}..{f.max()}")
    if len(v) < 2**31:
        f = f.astype(np.int32)  # half the memory; every index fits
    v.setflags(write=False)
    f.setflags(write=False)
    return Mesh(v, f, name)


def torus(major_radius=1.0, minor_radius=0.4, major_sections=96, minor_sections=48) -> Mesh:
    """A closed torus around the y axis (outward normals), 2 * major * minor faces."""
    m = _trimesh().creation.torus(
        major_radius=major_radius,
        minor_radius=minor_radius,
        major_sections=major_sections,
        minor_sections=minor_sections,
    )
    # trimesh builds it around z; turn it so the ring lies in the x-z plane (axis +y).
    rot = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    return make_mesh(m.vertices @ rot.T, m.faces, "builtin:torus")


def ring(major_radius=1.0, minor_radius=0.09, major_sections=256, minor_sections=32) -> Mesh:
    """A thin torus (a metal ring), 1 m across by default: big enough to surround the viewer."""
    m = torus(major_radius, minor_radius, major_sections, minor_sections)
    return Mesh(m.vertices, m.faces, "builtin:ring")


#: trimesh's icosahedron (``trimesh.creation.icosahedron``, from its resources), which
#: :func:`icosphere` subdivides
ICOSAHEDRON_VERTICES = (
    (-0.5257311121191336, 0.85065080835204, 0.0), (0.5257311121191336, 0.85065080835204, 0.0),
    (-0.5257311121191336, -0.85065080835204, 0.0), (0.5257311121191336, -0.85065080835204, 0.0),
    (0.0, -0.5257311121191336, 0.85065080835204), (0.0, 0.5257311121191336, 0.85065080835204),
    (0.0, -0.5257311121191336, -0.85065080835204), (0.0, 0.5257311121191336, -0.85065080835204),
    (0.85065080835204, 0.0, -0.5257311121191336), (0.85065080835204, 0.0, 0.5257311121191336),
    (-0.85065080835204, 0.0, -0.5257311121191336), (-0.85065080835204, 0.0, 0.5257311121191336),
)  # fmt: skip
ICOSAHEDRON_FACES = (
    (0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6),
    (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10),
    (8, 6, 7), (9, 8, 1),
)  # fmt: skip


def _subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every face into four, as ``trimesh.remesh.subdivide``: one midpoint per edge, appended in
    the order of trimesh's row hash of the sorted edge, which orders by (larger, smaller) index."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape((-1, 2)), axis=1)
    key = edges[:, 1] * (int(edges.max()) + 1) + edges[:, 0]
    _, unique, inverse = np.unique(key, return_index=True, return_inverse=True)
    mid = vertices[edges[unique]].mean(axis=1)
    m = inverse.reshape((-1, 3)) + len(vertices)
    f = np.column_stack([faces[:, 0], m[:, 0], m[:, 2], m[:, 0], faces[:, 1], m[:, 1], m[:, 2], m[:, 1],
                         faces[:, 2], m[:, 0], m[:, 1], m[:, 2]]).reshape((-1, 3))  # fmt: skip
    return np.vstack((vertices, mid)), f


def icosphere(subdivisions: int = 3, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The vertices (float64) and faces (int64) of ``trimesh.creation.icosphere``, bit for bit,
    computed the same way without importing trimesh (a third of a wall's start-up imports)."""
    radius, subdivisions = float(radius), int(subdivisions)
    vertices = np.array(ICOSAHEDRON_VERTICES, dtype=np.float64)
    faces = np.array(ICOSAHEDRON_FACES, dtype=np.int64)
    for _ in range(max(1, subdivisions)):
        if subdivisions > 0:
            vertices, faces = _subdivide(vertices, faces)
        scalar = np.sqrt(np.dot(vertices**2, [1, 1, 1]))
        unit = vertices / scalar.reshape((-1, 1))
        vertices += unit * (radius - scalar).reshape((-1, 1))
    return vertices, faces


def beads(
    count: int = 10, circle_radius: float = 1.0, bead_radius: float = 0.15, subdivisions: int = 3
) -> Mesh:
    """Metal beads on a horizontal circle around the viewer (one object, one mesh).

    Each bead is a sphere, so each shows its own highlight from any light and eye: the object
    appears, highlighted, on every wall around the user.
    """
    ball_vertices, ball_faces = icosphere(subdivisions=subdivisions, radius=bead_radius)
    verts, faces = [], []
    for k in range(count):
        a = 2 * np.pi * (k + 0.5) / count
        verts.append(ball_vertices + [circle_radius * np.sin(a), 0.0, -circle_radius * np.cos(a)])
        faces.append(ball_faces + k * len(ball_vertices))
    return make_mesh(np.vstack(verts), np.vstack(faces), "builtin:beads")


def sphere(subdivisions: int = 4, radius: float = 1.0) -> Mesh:
    vertices, faces = icosphere(subdivisions=subdivisions, radius=radius)
    return make_mesh(vertices, faces, "builtin:sphere")


def cube(size: float = 1.0) -> Mesh:
    m = _trimesh().creation.box(extents=(size, size, size))
    return make_mesh(m.vertices, m.faces, "builtin:cube")


def load_mesh(spec: str) -> Mesh:
    """A built-in (``builtin:torus``, ``builtin:sphere``, ``builtin:cube``) or a mesh file.

    Files are read with trimesh without merging vertices (``process=False``), so the vertices
    are the file's vertices that some face uses, in the file's order: trimesh's OBJ reader drops
    the ones no face references (the Stanford bunny: 35947 ``v`` lines, 34834 used), which
    changes neither the faces nor the shading; scenes with several geometries are concatenated. STL is the
    exception: it stores every triangle with its own three vertices, so it is *welded* (equal
    positions merged, trimesh's ``merge_vertices``) and its triangles get neighbours. File
    meshes are moved so that their bounding-box centre is the object origin: an object's
    ``position`` in walls.yaml is where its centre goes (the built-ins are centred already).
    """
    if spec.startswith("builtin:"):
        makers: dict[str, Callable[[], Mesh]] = {
            "builtin:torus": torus, "builtin:ring": ring, "builtin:beads": beads,
            "builtin:sphere": sphere, "builtin:cube": cube,
        }  # fmt: skip
        if spec not in makers:
            raise MeshError(f"unknown builtin mesh {spec!r} (known: {', '.join(makers)})")
        return makers[spec]()
    trimesh = _trimesh()

    path = Path(spec)
    if not path.is_file():
        raise MeshError(f"mesh file {spec!r} does not exist")
    stl = path.suffix.lower() == ".stl"
    if stl:
        _check_stl(path)
    try:
        loaded = trimesh.load(str(path), process=False, force="mesh")
        if stl and isinstance(loaded, trimesh.Trimesh) and len(loaded.faces):
            loaded.merge_vertices()
    except ImportError as exc:  # a reader's optional dependency: the file is not what it claims
        raise MeshError(f"mesh file {spec!r} could not be read as {path.suffix or 'a mesh'} "
                        f"(trimesh's reader needs {exc.name or exc}; is it a mesh file?)") from None  # fmt: skip
    except Exception as exc:  # trimesh raises many types for broken files
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MeshError(f"mesh file {spec!r} could not be read: {first}") from None
    faces = getattr(loaded, "faces", None)
    if faces is None or len(faces) == 0:
        raise MeshError(f"mesh file {spec!r} holds no triangles (is it a mesh file?)")
    vertices = np.asarray(getattr(loaded, "vertices", ()), dtype=np.float64)
    if len(vertices) and np.isfinite(vertices).all():
        vertices = vertices - 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    mesh = make_mesh(vertices, faces, path.name)
    del loaded, faces, vertices
    gc.collect()  # trimesh's objects sit in reference cycles: free them (1M faces: ~170 MB) before the caller works
    return mesh


def _check_stl(path: Path) -> None:
    """Refuse a file that is neither binary STL (84-byte header, 50 bytes per triangle) nor ASCII
    STL (``solid`` …, plain text) before trimesh guesses at it."""
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(84)
        if size >= 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little"):
            return  # binary STL: the triangle count fits the file size
        text = head + f.read(4096)
    try:
        ascii_text = text.decode("ascii")
    except UnicodeDecodeError:
        ascii_text = ""
    if not ascii_text.lstrip().lower().startswith("solid"):
        raise MeshError(
            f"mesh file {str(path)!r} is not STL: not binary STL (its {size} bytes are not 84 + 50 "
            "per triangle) and not ASCII STL (it does not begin with 'solid')"
        )


@dataclass(frozen=True)
class MeshReport:
    """What ``cave check`` says about a mesh: its size and the edges that stop neighbour rings.

    ``extent``: bounding-box size in the mesh's own units (times the object's ``scale``: metres).
    ``boundary_edges``: edges of one triangle only (open seams, holes); ``nonmanifold_edges``:
    edges of three or more; ``isolated_faces``: triangles that share no edge with another (a
    triangle soup: they get no neighbour faces, so no emphasis).
    """

    vertices: int
    faces: int
    extent: tuple[float, float, float]
    boundary_edges: int
    nonmanifold_edges: int
    isolated_faces: int

    def warnings(self) -> list[str]:
        """One line per problem that stops the neighbour rings (empty for a closed manifold)."""
        out = []
        if self.isolated_faces:
            out.append(f"{self.isolated_faces} of {self.faces} triangles share no edge with another "
                       "(unconnected: they get no neighbour faces and no emphasis)")  # fmt: skip
        if self.boundary_edges:
            out.append(f"{self.boundary_edges} boundary edges (open seams or holes: neighbour rings stop there)")
        if self.nonmanifold_edges:
            out.append(f"{self.nonmanifold_edges} non-manifold edges (shared by 3 or more triangles; "
                       "every triangle on one is a neighbour of all the others there)")  # fmt: skip
        return out


def inspect_mesh(mesh: Mesh) -> MeshReport:
    """Edge counts by how many triangles share each edge (vertex indices, as the renderer sees them)."""
    f = mesh.faces.astype(np.int64)  # the keys below multiply two vertex indices
    edges = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2), axis=1)
    keys = edges[:, 0] * (len(mesh.vertices) + 1) + edges[:, 1]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    per_face = counts[inverse].reshape(-1, 3)
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    extent = tuple(float(v) for v in hi - lo)
    return MeshReport(
        vertices=len(mesh.vertices),
        faces=len(f),
        extent=(extent[0], extent[1], extent[2]),
        boundary_edges=int((counts == 1).sum()),
        nonmanifold_edges=int((counts > 2).sum()),
        isolated_faces=int((per_face == 1).all(axis=1).sum()),
    )
