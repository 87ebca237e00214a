"""How a wall stores a mesh (issue 15's memory): int32 indices, float32 sample rows relative to
their centre, a connected-component search without scipy, and trimesh imported without scipy."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cave.config import Light, Material
from cave.geometry.meshes import inspect_mesh, make_mesh, torus, vertex_components
from cave.model.highlight import _narrow, classify, prepare
from cave.model.saturation import _sample_points, phong_colour, saturated_points
from tests.timing import scaled

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
METAL = Material(diffuse=(0.7, 0.7, 0.7), specular=(1, 1, 1), shininess=60)


def test_prepared_torus_holds_narrow_indices_and_float32_rows():
    p = prepare(torus(1.0, 0.4, 200, 100)).warm()
    s = p.samples
    assert p.mesh.faces.dtype == np.int32
    assert s.stacked.dtype == np.float32 and s.stacked.shape == (len(s.order), 6)
    assert s.order.dtype == np.int32
    assert all(a.dtype == np.int32 for a in (*p.adjacency, *p._vertex_faces))
    assert not hasattr(s, "n_dot_p") and not hasattr(s, "p_dot_p")
    # the rows read back are the float32 values, and those are the float64 inputs to float32 precision
    want = np.vstack([p.mesh.vertices, p.centroids])
    assert np.abs(s.points - want).max() < 1e-6
    assert np.abs(s.normals - np.vstack([p.vertex_normals, p.centroid_normals])).max() < 1e-6
    assert np.abs(np.linalg.norm(s.normals, axis=1) - 1).max() < 1e-6


def test_rows_are_stored_relative_to_their_centre():
    """A mesh 10 km from its origin keeps sub-micrometre positions (absolute float32: ~1 mm)."""
    m = torus(1.0, 0.4, 40, 20)
    far = make_mesh(m.vertices + [1e4, -2e4, 5e3], m.faces)
    s = _sample_points(far.vertices, prepare(far).vertex_normals)
    assert np.allclose(s.origin, [1e4, -2e4, 5e3], atol=1e-9)
    assert np.abs(s.points - far.vertices).max() < 1e-6
    # and it is classified like the same mesh at the origin seen from the same relative eye
    eye, light = np.array([0.3, 2.0, 1.5]), [Light((0.0, 2.8, 0.5))]
    here = classify(m, np.eye(4), METAL, light, eye, rings=0)
    moved = np.eye(4)
    there = classify(far, moved, METAL, [Light(tuple(np.add((0.0, 2.8, 0.5), [1e4, -2e4, 5e3])))],
                     eye + [1e4, -2e4, 5e3], rings=0)  # fmt: skip
    assert here.highlighted.any()
    assert np.array_equal(here.highlighted, there.highlighted)


def test_float32_rows_evaluate_as_the_reference_on_the_same_rows():
    """Culled and whole evaluation of the stored rows equal the reference formula on them."""
    p = prepare(torus(1.0, 0.4, 240, 120))
    s = p.samples
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(12):
        eye, lights = rng.uniform(-3, 3, 3), [Light(tuple(rng.uniform(-3, 3, 3)))]
        want = (phong_colour(s.points, s.normals, eye, METAL, lights) >= 1).all(axis=1)
        assert np.array_equal(saturated_points(s, eye, METAL, lights, cull=True), want)
        assert np.array_equal(saturated_points(s, eye, METAL, lights, cull=False), want)
        hits += int(want.sum())
    assert hits > 0


def test_inspect_mesh_edge_keys_do_not_overflow_with_int32_faces():
    """With 2**17 vertices, int32 keys lo * 2**17 + hi would make edges (1, 40000) and
    (32769, 40000) one edge: the two separate triangles would share it."""
    vertices = np.random.default_rng(0).random((2**17 - 1, 3))
    m = make_mesh(vertices, [[1, 40000, 2], [32769, 40000, 32770]])
    assert m.faces.dtype == np.int32
    r = inspect_mesh(m)
    assert (r.boundary_edges, r.nonmanifold_edges, r.isolated_faces) == (6, 0, 2)


def test_narrow_keeps_int64_where_int32_would_overflow():
    assert _narrow(np.array([0, 2**31 - 1])).dtype == np.int32
    assert _narrow(np.array([0, 2**31])).dtype == np.int64
    assert _narrow(np.array([-(2**31) - 1, 0])).dtype == np.int64


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vertex_components_partition_equals_scipy(seed):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(seed)
    n = 3000
    a, b = rng.integers(0, n, 1500), rng.integers(0, n, 1500)
    label = vertex_components(n, a, b)
    count, ref = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    assert len(np.unique(label)) == count > 1
    assert len(np.unique(np.stack([label, ref], axis=1), axis=0)) == count  # the same partition
    assert (label <= np.arange(n)).all() and np.array_equal(label[label], label)  # smallest member, a root


def test_wall_imports_trimesh_without_scipy_and_reads_the_same_meshes():
    code = (
        "import sys, zlib\n"
        "from cave.geometry.meshes import import_trimesh_without_scipy, load_mesh\n"
        "print(import_trimesh_without_scipy())\n"
        "from wall_node.gl.scene import closed_orientation\n"
        "import wall_node.compute, wall_node.gl\n"
        "for spec in sys.argv[1:]:\n"
        "    m = load_mesh(spec)\n"
        "    print(zlib.crc32(m.vertices.tobytes()), zlib.crc32(m.faces.tobytes()),"
        " closed_orientation(m.vertices, m.faces))\n"
        "print('scipy' in sys.modules)\n"
    )
    specs = ["builtin:torus", "builtin:beads", str(DATA / "cow.obj"), str(DATA / "trimesh_torus.stl")]
    out = subprocess.run([sys.executable, "-c", code, *specs], capture_output=True, text=True, cwd=ROOT,
                         timeout=scaled(120), check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[0] == "True" and lines[-1] == "False"  # hidden, and nothing imported scipy later
    import zlib

    from cave.geometry.meshes import load_mesh
    from wall_node.gl.scene import closed_orientation

    want = []
    for spec in specs:
        m = load_mesh(spec)
        want += [str(zlib.crc32(m.vertices.tobytes())), str(zlib.crc32(m.faces.tobytes())),
                 str(closed_orientation(m.vertices, m.faces))]  # fmt: skip
    assert lines[1:-1] == want


def _reference_orientation(vertices: np.ndarray, faces: np.ndarray) -> int:
    """closed_orientation as first written: whole-array keys, scipy components, one volume pass."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    n_v = len(vertices)
    if (f[:, 0] == f[:, 1]).any() or (f[:, 1] == f[:, 2]).any() or (f[:, 0] == f[:, 2]).any():
        return 0
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    directed = np.sort(a * n_v + b)
    if (directed[1:] == directed[:-1]).any() or not np.array_equal(directed, np.sort(b * n_v + a)):
        return 0
    _, label = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n_v, n_v)), directed=False)
    v = np.asarray(vertices, dtype=np.float64)
    p0, p1, p2 = v[f[:, 0]] - v.mean(axis=0), v[f[:, 1]] - v.mean(axis=0), v[f[:, 2]] - v.mean(axis=0)
    vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2))
    part = np.bincount(label[f[:, 0]], weights=vol)[np.bincount(label[f[:, 0]]) > 0]
    scale = np.abs(vol).sum()
    return 1 if (part > 1e-9 * scale).all() else -1 if (part < -1e-9 * scale).all() else 0


def _orientation_cases() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    t = torus(1.0, 0.4, 300, 150)  # 90 000 faces: more than one block of the volume loop
    v, f = t.vertices, t.faces.astype(np.int64)
    shifted = np.vstack([v, v + [3.0, 0, 0]])
    flipped = f[:, ::-1]
    return {
        "closed": (v, f),
        "inward": (v, flipped),
        "open (one face removed)": (v, f[1:]),
        "one face flipped": (v, np.vstack([f[:1, ::-1], f[1:]])),
        "a face twice": (v, np.vstack([f, f[:1]])),
        "two parts outward": (shifted, np.vstack([f, f + len(v)])),
        "two parts, one inward": (shifted, np.vstack([f, flipped + len(v)])),
        "two parts inward, unused vertex": (np.vstack([shifted, [[9.0, 9, 9]]]), np.vstack([flipped, flipped + len(v)])),
        "degenerate face": (v, np.vstack([f, [[0, 0, 1], [0, 1, 0]]])),
        "fin (edge of four faces)": (v, np.vstack([f, f[:2], f[:2, ::-1]])),
    }


@pytest.mark.parametrize("case", list(_orientation_cases()))
def test_closed_orientation_equals_the_whole_array_reference(case):
    from wall_node.gl.scene import closed_orientation

    v, f = _orientation_cases()[case]
    got = closed_orientation(v, f)
    assert got == _reference_orientation(v, f)
    assert got == closed_orientation(v, f.astype(np.int32))
    want = {"closed": 1, "inward": -1, "two parts outward": 1, "two parts inward, unused vertex": -1}
    assert got == want.get(case, 0)


def test_blocked_prepared_arrays_equal_the_whole_array_formulas(monkeypatch):
    """Per-face arrays built in blocks are the unblocked formulas bit for bit (blocks of 1000 here)."""
    import cave.model.highlight as highlight
    import cave.model.saturation as saturation

    monkeypatch.setattr(highlight, "BLOCK", 1000)
    monkeypatch.setattr(saturation, "ROW_BLOCK", 1000)
    m = torus(1.0, 0.4, 90, 45)  # 8100 faces: 9 blocks, the last one short
    p = highlight.PreparedMesh(m)
    tri = m.vertices[m.faces]
    area = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.array_equal(p._area_normals(), area)
    assert np.array_equal(p.centroids, tri.mean(axis=1))
    acc = np.zeros_like(m.vertices)
    for corner in range(3):
        np.add.at(acc, m.faces[:, corner], area)
    assert p.vertex_normals.dtype == np.float32
    assert np.array_equal(p.vertex_normals, highlight._unit_rows(acc).astype(np.float32))
    wide = p.vertex_normals.astype(np.float64)
    assert np.array_equal(p.centroid_normals, highlight._unit_rows(wide[m.faces].sum(axis=1)))
    s = p.samples
    monkeypatch.setattr(saturation, "ROW_BLOCK", 1 << 30)  # one block: the whole-array computation
    whole = _sample_points(np.vstack([m.vertices, p.centroids]),
                           np.vstack([p.vertex_normals, p.centroid_normals.astype(np.float32)]))  # fmt: skip
    assert np.array_equal(s.order, whole.order) and np.array_equal(s.stacked, whole.stacked)
    assert np.array_equal(s.centre, whole.centre) and np.array_equal(s.cone, whole.cone)


def test_load_mesh_frees_the_readers_objects():
    """trimesh's mesh sits in reference cycles: load_mesh collects it, so only the Mesh's arrays stay."""
    import gc
    import tracemalloc

    from cave.geometry.meshes import load_mesh

    path = str(DATA / "stanford-bunny.obj")
    load_mesh(path)  # readers and caches imported first
    gc.disable()  # no automatic collection: only load_mesh's own
    try:
        tracemalloc.start()
        m = load_mesh(path)
        held, _ = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    finally:
        gc.enable()
    arrays = m.vertices.nbytes + m.faces.nbytes  # 1.7 MB; trimesh's leftovers would add ~8 MB
    assert arrays <= held < 1.2 * arrays


def test_warm_releases_the_vertex_normals_the_sample_set_holds():
    m = torus(1.0, 0.4, 120, 60)
    fresh = prepare(make_mesh(m.vertices, m.faces)).vertex_normals.copy()
    p = prepare(m)
    assert p._normals is not None
    p.warm()
    assert p._normals is None  # only the sample set holds them now
    back = p.vertex_normals
    assert back.dtype == np.float32 and np.array_equal(back, fresh)
    # sets built after the release read the same normals: classified as on a mesh that kept them
    eye, lights = np.array([0.3, 2.0, 1.5]), [Light((0.0, 2.8, 0.5))]
    other = prepare(make_mesh(m.vertices, m.faces))
    for mode in ("centroid", "vertices", "grid:2"):
        got = classify(p, np.eye(4), METAL, lights, eye, samples=mode)
        want = classify(other, np.eye(4), METAL, lights, eye, samples=mode)
        assert got.highlighted.any() and got.digest() == want.digest(), mode
