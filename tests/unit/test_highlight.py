import numpy as np
import pytest

from cave.config import Light, Material
from cave.geometry.meshes import load_mesh, make_mesh, sphere, torus
from cave.model.highlight import (
    barycentric_grid,
    classify,
    expand_rings,
    phong_colour,
    prepare,
    saturated_points,
    table2_darkening,
)
from tests.conftest import shared_mesh

METAL = Material(diffuse=(0.7, 0.7, 0.7), specular=(1, 1, 1), shininess=60)
LIGHTS = [Light((0.0, 2.8, 0.5))]


def placed(scale=0.3, pos=(0, 1.2, -0.5)):
    m = np.eye(4)
    m[:3, :3] *= scale
    m[:3, 3] = pos
    return m


def reference_classify(mesh, model, material, lights, eye, samples):
    """Straightforward per-point evaluation in the world frame (no pruning, no object space)."""
    p = prepare(mesh)
    nv = p.n_vertices
    pts = np.vstack([mesh.vertices, p.centroids]) @ model[:3, :3].T + model[:3, 3]
    nm = np.vstack([p.vertex_normals, p.centroid_normals]) @ np.linalg.inv(model[:3, :3])
    nm = nm / np.maximum(np.linalg.norm(nm, axis=1, keepdims=True), 1e-300)
    sat = (phong_colour(pts, nm, eye, material, lights) >= 1.0).all(axis=1)
    out = np.zeros(len(mesh.faces), bool)
    if "vertices" in samples:
        out |= sat[:nv][mesh.faces].any(axis=1)
    if "centroid" in samples:
        out |= sat[nv:]
    return out


def test_table2_values_and_interpolation():
    assert table2_darkening((0.7, 0.7, 0.7)) == pytest.approx(0.11333, abs=1e-4)
    assert table2_darkening((0.5, 0.5, 0.5)) == pytest.approx(0.13333, abs=1e-4)
    assert table2_darkening((0.3, 0.3, 0.3)) == pytest.approx(0.16667, abs=1e-4)
    assert table2_darkening((0.6, 0.6, 0.6)) == pytest.approx(0.12333, abs=1e-4)
    assert table2_darkening((0.9, 0.6, 0.6)) == pytest.approx(0.11333, abs=1e-4)  # mean 0.7
    assert table2_darkening((1, 1, 1)) == pytest.approx(table2_darkening((0.7, 0.7, 0.7)), abs=1e-15)
    assert table2_darkening((0, 0, 0)) == pytest.approx(table2_darkening((0.3, 0.3, 0.3)), abs=1e-15)


@pytest.mark.parametrize("samples", ["vertices", "centroid", "vertices+centroid"])
def test_matches_reference_evaluation(samples):
    mesh = sphere(3)
    rng = np.random.default_rng(2)
    found = 0
    for _ in range(10):
        eye = rng.uniform([-1, 1, 0], [1, 2, 1])
        model = placed(0.3 + rng.random() * 0.2)
        got = classify(mesh, model, METAL, LIGHTS, eye, rings=0, samples=samples)
        want = reference_classify(mesh, model, METAL, LIGHTS, eye, samples)
        assert np.array_equal(got.highlighted, want)
        found += got.highlighted.any()
    assert found >= 5


def test_non_uniform_scale_takes_general_path_and_agrees():
    mesh = sphere(3)
    model = placed()
    model[:3, :3] = np.diag([0.2, 0.4, 0.3])
    eye = np.array([0.3, 1.5, 0.6])
    got = classify(mesh, model, METAL, LIGHTS, eye, rings=0)
    assert np.array_equal(
        got.highlighted, reference_classify(mesh, model, METAL, LIGHTS, eye, "vertices+centroid")
    )


def test_highlight_sits_at_the_mirror_direction():
    mesh = sphere(4)
    eye = np.array([0.0, 1.2, 1.0])
    light = [Light((0.0, 1.2, 1.0))]  # light at the eye: the highlight faces the eye
    c = classify(mesh, placed(0.3), METAL, light, eye, rings=0)
    centres = prepare(mesh).centroids[c.highlighted]
    assert len(centres) > 0
    assert (centres[:, 2] > 0.9).all()  # all on the side of the sphere facing +z


def test_neighbour_rings():
    mesh = torus(1.0, 0.4, 32, 16)
    p = prepare(mesh)
    h = np.zeros(len(mesh.faces), bool)
    h[100] = True
    one = expand_rings(p.adjacency, h, 1)
    indptr, idx = p.adjacency
    assert set(np.flatnonzero(one)) == set(idx[indptr[100] : indptr[101]])
    assert one.sum() == 3 and not one[100]
    two = expand_rings(p.adjacency, h, 2)
    assert two.sum() > one.sum() and (two | ~one).all()
    assert not expand_rings(p.adjacency, h, 0).any()


def test_no_specular_means_nothing_highlighted():
    mesh = sphere(3)
    matte = Material(diffuse=(0.7, 0.7, 0.7), specular=(0, 0, 0), shininess=60)
    c = classify(mesh, placed(), matte, LIGHTS, [0, 1.5, 0.5])
    assert not c.highlighted.any() and not c.neighbour.any()


def test_shininess_extremes_are_finite_and_sensible():
    mesh = sphere(3)
    eye = [0.0, 1.6, 0.6]
    zero = classify(mesh, placed(), Material(shininess=0), LIGHTS, eye, rings=0)
    huge = classify(mesh, placed(), Material(shininess=1e6), LIGHTS, eye, rings=0)
    normal = classify(mesh, placed(), METAL, LIGHTS, eye, rings=0)
    # n = 0: the specular term is k_s wherever lit, so every lit face saturates
    assert zero.highlighted.sum() > normal.highlighted.sum() >= huge.highlighted.sum()
    assert huge.highlighted.sum() <= 2


def test_light_or_eye_on_the_surface_is_finite():
    mesh = sphere(2)
    p = prepare(mesh)
    on_surface = mesh.vertices[0]
    mat = Material(diffuse=(0.7, 0.7, 0.7), specular=(1, 1, 1), shininess=10)
    c1 = classify(mesh, np.eye(4), mat, [Light(tuple(on_surface))], [0, 0, 3])
    c2 = classify(mesh, np.eye(4), mat, [Light((0, 0, 3))], on_surface)
    for c in (c1, c2):
        assert c.highlighted.dtype == bool and c.highlighted.shape == (len(mesh.faces),)
    colour = phong_colour(p.samples.points, p.samples.normals, on_surface, mat, [Light(tuple(on_surface))])
    assert np.isfinite(colour).all()


def test_zero_area_faces_and_cow_nonmanifold_vertex():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0, 0]], float)
    f = np.array([[0, 1, 2], [0, 1, 3]])  # the second face has zero area
    mesh = make_mesh(v, f)
    c = classify(mesh, np.eye(4), METAL, [Light((0.2, 0.2, 1.0))], [0.2, 0.2, 1.0])
    assert c.highlighted.shape == (2,) and np.isfinite(prepare(mesh).vertex_normals).all()
    cow = load_mesh(str(shared_mesh("cow.obj")))
    assert len(cow.faces) == 5804
    model = placed(0.1)
    c = classify(cow, model, METAL, LIGHTS, [0.3, 1.6, 0.5])
    assert c.highlighted.any() and c.neighbour.any()
    assert not (c.highlighted & c.neighbour).any()
    assert c.digest() == classify(cow, model, METAL, LIGHTS, [0.3, 1.6, 0.5]).digest()


def test_grid_samples_cover_triangle():
    w = barycentric_grid(4)
    assert w.shape == (16, 3) and np.allclose(w.sum(axis=1), 1) and (w > 0).all()
    assert np.allclose(w.mean(axis=0), 1 / 3)


def test_grid_classification_contains_centroid_classification():
    mesh = sphere(3)
    eye = [0.1, 1.5, 0.6]
    g = classify(mesh, placed(), METAL, LIGHTS, eye, rings=0, samples="grid:3")
    c = classify(mesh, placed(), METAL, LIGHTS, eye, rings=0, samples="centroid")
    assert (g.highlighted | ~c.highlighted).all()  # k=3 includes the centroid sample


def test_pruning_bound_never_loses_a_saturated_point():
    mesh = sphere(4)
    p = prepare(mesh)
    rng = np.random.default_rng(5)
    for _ in range(20):
        mat = Material(
            diffuse=tuple(rng.random(3)),
            specular=tuple(rng.random(3)),
            shininess=float(rng.choice([0, 1, 5, 50, 500])),
            ambient=tuple(rng.random(3) * 0.3),
        )
        lights = [Light(tuple(rng.uniform(-3, 3, 3)), tuple(rng.random(3) * 1.5)) for _ in range(2)]
        eye = rng.uniform(-3, 3, 3)
        got = saturated_points(p.samples, eye, mat, lights)
        want = (phong_colour(p.samples.points, p.samples.normals, eye, mat, lights) >= 1).all(axis=1)
        assert np.array_equal(got, want)
        assert np.array_equal(saturated_points(p.samples, eye, mat, lights, cull=False), want)


def test_patch_culling_is_exact_on_large_meshes_and_many_views():
    mesh = torus(1.0, 0.4, 200, 100)
    p = prepare(mesh)
    rng = np.random.default_rng(9)
    hits = 0
    for _ in range(30):
        mat = Material(shininess=float(rng.choice([5, 60, 600, 1e5])))
        lights = [Light(tuple(rng.uniform(-4, 4, 3)))]
        eye = rng.uniform(-4, 4, 3)
        culled = saturated_points(p.samples, eye, mat, lights, cull=True)
        full = saturated_points(p.samples, eye, mat, lights, cull=False)
        assert np.array_equal(culled, full)
        hits += int(full.sum())
    assert hits > 0
