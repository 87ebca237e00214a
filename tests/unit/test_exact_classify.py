"""The exact classifier (``highlight.sample_points: exact``, :mod:`cave.model.exact`) against dense
float64 sampling of every triangle: it never misses a face a dense sample finds saturated, and
it flags no face whose true maximum (dense samples + local optimisation) is below 1 - 1e-3."""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import minimize

from cave.config import Light, Material, parse_config
from cave.geometry.meshes import icosphere, load_mesh, make_mesh
from cave.model import exact
from cave.model.highlight import barycentric_grid, classify, expand_rings, prepare
from cave.model.saturation import phong_colour
from tests.conftest import shared_mesh


def dense_weights(rng, k=32, extra=600):
    """grid:k, the corners, the edge midpoints and ``extra`` random barycentric points."""
    r = rng.dirichlet((1.0, 1.0, 1.0), extra)
    corners = np.eye(3)
    mids = 0.5 * (corners[[0, 1, 2]] + corners[[1, 2, 0]])
    edges = rng.uniform(size=(60, 1))
    edge_pts = np.vstack([edges * corners[i] + (1 - edges) * corners[(i + 1) % 3] for i in range(3)])
    return np.vstack([barycentric_grid(k), corners, mids, edge_pts, r])


def margins(v, nrm, faces, w, eye, material, lights):
    """min_c colour_c - 1 at barycentric ``w`` of every face, ``(F, S)`` (float64 reference)."""
    out = np.empty((len(faces), len(w)))
    for s in range(0, len(faces), 200):
        g = faces[s : s + 200]
        p = np.einsum("sk,fkc->fsc", w, v[g]).reshape(-1, 3)
        n = np.einsum("sk,fkc->fsc", w, nrm[g].astype(np.float64)).reshape(-1, 3)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, length, out=np.zeros_like(n), where=length > 1e-300)
        out[s : s + 200] = phong_colour(p, n, eye, material, lights).min(axis=1).reshape(len(g), -1) - 1.0
    return out


def true_max(v, nrm, face, eye, material, lights, rng):
    """Max of min_c colour_c - 1 over one triangle: dense samples, a zooming search around the best
    (the normal can swing over a tiny region where the vertex normals nearly cancel), Nelder-Mead."""
    w = dense_weights(rng, 48, 2000)

    def at(b):
        return margins(v, nrm, face[None], b, eye, material, lights)[0]

    m = at(w)
    scale = 0.05
    for _ in range(14):  # zoom: 200 points about each of the best 10, the radius shrinking
        top = w[np.argsort(m)[-10:]]
        near = np.abs(np.repeat(top, 200, axis=0) + rng.normal(scale=scale, size=(2000, 3)))
        near /= near.sum(axis=1, keepdims=True)
        w, m = np.vstack([top, near]), np.concatenate([m[np.argsort(m)[-10:]], at(near)])
        scale *= 0.5

    def f(x):
        b = np.abs(x) / max(np.abs(x).sum(), 1e-300)
        return -at(b[None])[0]

    best = float(m.max())
    for i in np.argsort(m)[-3:]:
        r = minimize(f, w[i], method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 400})
        best = max(best, -float(r.fun))
    return best


def random_case(rng):
    """A perturbed icosphere (or a triangle soup) with random normals, material, lights and eye."""
    kind = rng.integers(3)
    if kind == 0:
        v, f = icosphere(int(rng.integers(1, 3)))
        v = v * rng.uniform(0.2, 2.0) + rng.normal(scale=0.03, size=v.shape)
        n = v / np.linalg.norm(v, axis=1, keepdims=True)
    elif kind == 1:  # a rough sheet: normals tilted up to ~60 degrees
        g = 6
        x, y = np.meshgrid(np.linspace(-1, 1, g), np.linspace(-1, 1, g))
        v = np.column_stack([x.ravel(), y.ravel(), 0.1 * rng.normal(size=g * g)])
        q = np.arange(g * g).reshape(g, g)
        f = np.vstack([np.column_stack([q[:-1, :-1].ravel(), q[1:, :-1].ravel(), q[:-1, 1:].ravel()]),
                       np.column_stack([q[1:, :-1].ravel(), q[1:, 1:].ravel(), q[:-1, 1:].ravel()])])  # fmt: skip
        n = np.column_stack([rng.normal(scale=0.6, size=(g * g, 2)), np.ones(g * g)])
    else:  # a soup of random triangles with random normals
        v = rng.normal(size=(60, 3))
        f = rng.integers(0, 60, size=(40, 3))
        n = rng.normal(size=(60, 3))
    n = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    material = SimpleNamespace(diffuse=tuple(rng.uniform(0, 1, 3)), specular=tuple(rng.uniform(0, 1.5, 3)),
                  ambient=tuple(rng.uniform(0, 0.3, 3)), shininess=float(rng.choice([0, 1, 5, 60, 500])))  # fmt: skip
    count = int(rng.integers(1, 4))
    lights = (rng.normal(size=(count, 3)) * rng.uniform(0.8, 4.0), rng.uniform(0.3, 1.5, (count, 3)))
    eye = rng.normal(size=3) * rng.uniform(0.8, 4.0)
    return np.asarray(v, np.float64), n, np.asarray(f), material, lights, eye


def check(v, n, f, material, lights, eye, rng, over=True):
    chunks = exact.build(v, n, f)
    got = exact.saturated_faces(chunks, eye, material, lights)
    w = dense_weights(rng)
    m = margins(v, n, f, w, eye, material, lights)
    found = (m >= 0.0).any(axis=1)
    assert not (found & ~got).any(), f"missed faces {np.flatnonzero(found & ~got)}"
    if over:
        for i in np.flatnonzero(got & ~found):
            assert true_max(v, n, f[i], eye, material, lights, rng) >= -1e-3, f"face {i} flagged"
    return int(found.sum()), int(got.sum())


def test_random_meshes_never_missed_never_grossly_added():
    rng = np.random.default_rng(23)
    found = flagged = 0
    for _ in range(60):
        a, b = check(*random_case(rng), rng)
        found, flagged = found + a, flagged + b
    assert found > 100  # the cases do saturate
    assert flagged - found < 0.05 * found + 5


def test_cow_metal_many_eyes():
    mesh = load_mesh(str(shared_mesh("cow.obj")))
    p = prepare(mesh)
    rng = np.random.default_rng(5)
    mat = Material(diffuse=(0.3, 0.3, 0.3), specular=(1, 1, 1), shininess=60)
    c, r = mesh.bounding_sphere
    f = mesh.faces
    w = dense_weights(rng, 32, 100)
    total = 0
    for _ in range(4):
        eye = c + rng.normal(size=3) * 3 * r
        lights = (np.array([c + rng.normal(size=3) * 3 * r]), np.ones((1, 3)))
        got = classify(p, np.eye(4), mat, [Light(tuple(lights[0][0]))], eye, 0, "exact").highlighted
        assert (got == exact.saturated_faces(p.exact, eye, mat, lights)).all()
        near = np.flatnonzero(expand_rings(p.adjacency, got, 4) | got)  # dense only near: far faces are bounded
        far = np.setdiff1d(np.arange(len(f)), near)
        ub = exact.upper_margin(p.exact.face_centre[far].astype(float), p.exact.face_radius[far].astype(float),
                                p.exact.face_axis[far].astype(float), p.exact.face_cone[far].astype(float),
                                eye, *lights, *exact._material_arrays(mat)[:3], 60.0)  # fmt: skip
        m = margins(mesh.vertices, p.vertex_normals, f[near], w, eye, mat, lights)
        assert not ((m >= 0).any(axis=1) & ~got[near]).any()
        assert (ub < 0).all() or not (margins(mesh.vertices, p.vertex_normals, f[far[ub >= 0]], w, eye, mat,
                                              lights) >= 0).any()  # fmt: skip
        total += int(got.sum())
    assert total > 20


def test_exact_finds_what_the_vertices_and_a_fine_grid_find():
    mesh = load_mesh(str(shared_mesh("cow.obj")))
    p = prepare(mesh)
    rng = np.random.default_rng(9)
    mat = Material(diffuse=(0.3, 0.3, 0.3), specular=(1, 1, 1), shininess=60)
    c, r = mesh.bounding_sphere
    for _ in range(3):
        eye = c + rng.normal(size=3) * 3 * r
        lights = [Light(tuple(c + rng.normal(size=3) * 3 * r))]
        ex = classify(p, np.eye(4), mat, lights, eye, 1, "exact")
        for mode in ("vertices+centroid", "grid:8"):
            assert not (classify(p, np.eye(4), mat, lights, eye, 1, mode).highlighted & ~ex.highlighted).any()


@pytest.mark.parametrize("shininess", [0.0, 1e6])
def test_extreme_shininess(shininess):
    rng = np.random.default_rng(int(shininess) % 97)
    for _ in range(15):
        v, n, f, mat, lights, eye = random_case(rng)
        mat.shininess = shininess
        check(v, n, f, mat, lights, eye, rng, over=shininess == 0.0)


def test_eye_or_light_on_the_face_plane_and_on_the_face():
    rng = np.random.default_rng(3)
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    f = np.array([[0, 1, 2], [1, 3, 2]])
    n = np.tile(np.float32([0, 0, 1]), (4, 1))
    n[3] = np.float32([0.6, 0.0, 0.8])
    mat = SimpleNamespace(diffuse=(0.5, 0.5, 0.5), specular=(1, 1, 1), ambient=(0, 0, 0), shininess=20.0)
    cases = [
        (np.array([3.0, 0.5, 0.0]), np.array([[0.4, 0.4, 2.0]])),  # eye in the plane
        (np.array([0.4, 0.4, 2.0]), np.array([[3.0, 0.5, 0.0]])),  # light in the plane
        (np.array([0.3, 0.3, 0.0]), np.array([[0.4, 0.4, 2.0]])),  # eye on the face
        (np.array([0.4, 0.4, 2.0]), np.array([[0.3, 0.3, 0.0]])),  # light on the face
        (np.array([0.3, 0.3, 0.5]), np.array([[0.3, 0.3, 0.5]])),  # light at the eye
    ]
    for eye, lp in cases:
        lights = (lp, np.ones((1, 3)))
        got = exact.saturated_faces(exact.build(v, n, f), eye, mat, lights)
        assert got.dtype == bool and got.shape == (2,)
        check(v, n, f, mat, lights, eye, rng, over=False)


def test_degenerate_faces_and_normals():
    rng = np.random.default_rng(4)
    v = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 0]])
    f = np.array([[0, 1, 2], [0, 0, 0], [0, 1, 3], [0, 4, 3], [1, 2, 3]])  # a segment, a point, real ones
    n = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 0], [0, 0, -1], [0, 0, 0]], dtype=np.float32)  # zero and opposite
    mat = SimpleNamespace(diffuse=(0.8, 0.8, 0.8), specular=(1, 1, 1), ambient=(0.1, 0.1, 0.1), shininess=30.0)
    for _ in range(20):
        eye = rng.normal(size=3) * 2
        lights = (rng.normal(size=(2, 3)) * 2, np.ones((2, 3)))
        check(v, n, f, mat, lights, eye, rng, over=False)
    dead = exact.build(v[:3], np.zeros((3, 3), np.float32), f[:1])
    assert not exact.saturated_faces(dead, np.array([0, 0, 1.0]), mat, (np.array([[0, 0, 1.0]]), np.ones((1, 3))))[0]


def test_materials_that_cannot_saturate_and_ambient_that_does():
    v, f = icosphere(2)
    n = v.astype(np.float32)
    chunks = exact.build(v, n, f)
    eye, lights = np.array([0, 0, 3.0]), (np.array([[0, 0, 3.0]]), np.ones((1, 3)))
    grey = SimpleNamespace(diffuse=(0.3, 0.3, 0.3), specular=(0.5, 0.5, 0.5), ambient=(0, 0, 0), shininess=10.0)
    assert not exact.saturated_faces(chunks, eye, grey, lights).any()  # 0.3 + 0.5 < 1 everywhere
    black = SimpleNamespace(diffuse=(0, 0, 0), specular=(1, 1, 1), ambient=(0, 0, 0), shininess=10.0)
    assert exact.saturated_faces(chunks, eye, black, lights).any()  # the specular alone reaches 1
    red = SimpleNamespace(diffuse=(1, 0, 0), specular=(0, 0, 0), ambient=(0, 0, 0), shininess=10.0)
    assert not exact.saturated_faces(chunks, eye, red, lights).any()  # ks = 0 and g, b never reach 1
    bright = SimpleNamespace(diffuse=(0, 0, 0), specular=(0, 0, 0), ambient=(1, 1, 1), shininess=10.0)
    assert exact.saturated_faces(chunks, eye, bright, lights).all()
    diffuse = SimpleNamespace(diffuse=(1.2, 1.2, 1.2), specular=(0, 0, 0), ambient=(0, 0, 0), shininess=10.0)
    got = exact.saturated_faces(chunks, eye, diffuse, lights)
    assert got.any() and not got.all()  # ks = 0: only diffuse saturates, the faces facing the light
    check(v, n, f, diffuse, lights, eye, np.random.default_rng(0))


def test_outputs_are_nan_free_and_stats_are_counted():
    rng = np.random.default_rng(8)
    for _ in range(10):
        v, n, f, mat, lights, eye = random_case(rng)
        chunks = exact.build(v, n, f)
        for arr in (chunks.radius, chunks.cone, chunks.face_radius, chunks.face_cone):
            assert np.isfinite(arr).all()
        st = exact.Stats()
        exact.saturated_faces(chunks, eye, mat, lights, stats=st)
        assert st.at_limit == 0  # no light or eye on a face: every face decided before the depth limit
        c, r, a, k = exact._face_bounds(v[f], n[f].astype(np.float64))
        assert np.isfinite(exact.upper_margin(c, r, a, k, eye, *lights, *exact._material_arrays(mat))).all()


def test_non_similarity_model_matches_the_world_frame():
    rng = np.random.default_rng(11)
    mesh = make_mesh(*icosphere(2))
    p = prepare(mesh)
    mat = Material(diffuse=(0.5, 0.5, 0.5), specular=(1, 1, 1), shininess=40)
    model = np.diag([0.3, 0.8, 0.5, 1.0])
    model[:3, 3] = (0.1, 1.2, -0.4)
    world = mesh.vertices @ model[:3, :3].T + model[:3, 3]
    normals = (p.vertex_normals.astype(np.float64) @ np.linalg.inv(model[:3, :3])).astype(np.float64)
    for _ in range(5):
        eye = rng.normal(size=3) * 2 + (0, 1.2, 0)
        lights = [Light(tuple(rng.normal(size=3) * 2 + (0, 1.2, 0)))]
        got = classify(p, model, mat, lights, eye, 0, "exact").highlighted
        lt = (np.array([lights[0].position]), np.ones((1, 3)))
        m = margins(world, normals, mesh.faces, dense_weights(rng, 16, 50), eye, mat, lt)
        assert not ((m >= 0).any(axis=1) & ~got).any()


def test_config_accepts_exact():
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[2]
    data = yaml.safe_load((root / "config" / "walls.yaml").read_text())
    data["highlight"]["sample_points"] = "exact"
    assert parse_config(data, base=root / "config").highlight.sample_points == "exact"
    m = make_mesh(*icosphere(2))
    assert prepare(m).warm("exact").exact is prepare(m).exact


def test_reuse_of_a_kept_classification_gives_the_fresh_answer():
    """The eye walks in steps of 0 to 5 mm (and jumps): the kept classification answers most
    faces, and the answer is the fresh one (a disagreement only on a float32 tie)."""
    mesh = load_mesh(str(shared_mesh("cow.obj")))
    p = prepare(mesh)
    rng = np.random.default_rng(12)
    mat = Material(diffuse=(0.3, 0.3, 0.3), specular=(1, 1, 1), shininess=60)
    c, r = mesh.bounding_sphere
    lights = (np.array([c + np.array([0.5, 2.0, 1.0]) * 3 * r]), np.ones((1, 3)))
    kept: list = []
    reused = 0
    eye = c + np.array([1.0, 0.5, 2.0]) * 3 * r
    for k in range(40):
        eye = eye + rng.normal(size=3) * (r * (0.5 if k % 13 == 12 else 0.002))  # a jump every 13th
        st = exact.Stats()
        got = exact.saturated_faces(p.exact, eye, mat, lights, reuse=kept, stats=st)
        fresh = exact.saturated_faces(p.exact, eye, mat, lights)
        for i in np.flatnonzero(got != fresh):
            assert abs(true_max(mesh.vertices, p.vertex_normals, mesh.faces[i], eye, mat, lights, rng)) < 1e-3
        reused += st.reused
    assert reused > 0.5 * 40 * len(mesh.faces)
    assert len(kept) <= exact.REUSE_KEPT


def test_reuse_only_for_the_same_material_and_lights_and_a_small_move():
    rng = np.random.default_rng(2)
    v, n, f, mat, lights, eye = random_case(rng)
    mat.shininess = 20.0
    chunks = exact.build(v, n, f)
    kept: list = []
    exact.saturated_faces(chunks, eye, mat, lights, reuse=kept)
    st = exact.Stats()
    exact.saturated_faces(chunks, eye, mat, (lights[0] + 0.01, lights[1]), reuse=kept, stats=st)
    assert st.reused == 0  # another light position: a full classification, kept as well
    assert len(kept) == 2
    st = exact.Stats()
    exact.saturated_faces(chunks, eye + 10.0, mat, lights, reuse=kept, stats=st)
    assert st.reused == 0  # moved far: every certificate is within the motion bound
    for _ in range(20):  # small moves on random meshes: never a missed face, never a gross addition
        v, n, f, mat, lights, eye = random_case(rng)
        chunks, kept = exact.build(v, n, f), []
        exact.saturated_faces(chunks, eye, mat, lights, reuse=kept)
        moved = eye + rng.normal(size=3) * 1e-3
        got = exact.saturated_faces(chunks, moved, mat, lights, reuse=kept)
        m = margins(v, n, f, dense_weights(rng), moved, mat, lights)
        assert not ((m >= 0).any(axis=1) & ~got).any()
        for i in np.flatnonzero(got & ~(m >= 0).any(axis=1)):
            assert true_max(v, n, f[i], moved, mat, lights, rng) >= -1e-3


def test_motion_bound():
    ks, lint = np.array([1.0, 0.5, 0.2]), np.array([[1.0, 1.0, 1.0], [0.5, 0.5, 0.5]])
    assert exact._motion_bound(ks, lint, 60.0, 0.0, 1.0) == 0.0
    assert exact._motion_bound(ks, lint, 60.0, 2.0, 1.0) == np.inf
    assert exact._motion_bound(ks, lint, 0.0, 0.1, 1.0) == 0.0
    b = exact._motion_bound(ks, lint, 60.0, 0.01, 1.0)
    assert b == pytest.approx(1.5 * 60 * np.arcsin(0.01), rel=1e-6) and b >= 1.5 * 60 * np.arcsin(0.01)
    # the bound holds at random points: the margin moves by no more
    rng = np.random.default_rng(3)
    mat = SimpleNamespace(diffuse=(0.3, 0.3, 0.3), specular=(1.0, 0.5, 0.2), ambient=(0, 0, 0), shininess=60.0)
    pts, nrm = rng.normal(size=(2000, 3)) * 0.1, rng.normal(size=(2000, 3))
    eye = np.array([0.0, 0.0, 2.0])
    for _ in range(20):
        moved = eye + rng.normal(size=3) * 0.01
        delta = float(np.linalg.norm(moved - eye))
        change = np.abs(exact.margin(pts, nrm, moved, np.array([[1.0, 1, 1]]), lint[:1], *exact._material_arrays(mat))
                        - exact.margin(pts, nrm, eye, np.array([[1.0, 1, 1]]), lint[:1], *exact._material_arrays(mat)))  # fmt: skip
        reach = float(np.linalg.norm(pts - eye, axis=1).min())
        assert change.max() <= exact._motion_bound(np.array(mat.specular), lint[:1], 60.0, delta, reach)
