"""The instrument of ``benchmarks/bench_exact.py`` is right and can fail (issue 23).

A flat plane lit by a light at the eye (a headlight) saturates on a disk known in closed form:
at the angle theta from the plane's foot, N.L = N.V = cos theta and R.V = 2 cos^2 theta - 1, so
the colour ``kd cos theta + ks (2 cos^2 theta - 1)^n`` falls with theta and reaches 1 at one
angle. The ray caster's saturated samples (pixel centres and GL's 4x pattern) must be exactly the
samples whose analytic colour reaches 1 (float32 ties aside); a classifier that drops one face
must miss exactly that face's saturated samples, and one that drops none must miss none.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from cave.geometry.screens import screen_basis

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("bench_exact_under_test", ROOT / "benchmarks" / "bench_exact.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    saved = list(sys.path)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path[:] = saved  # the script puts the repository and benchmarks/ on the path
    yield module
    sys.modules.pop(spec.name, None)


SIZE = (320, 256)  # 320 px per metre both ways on a 1 m x 0.8 m screen in the plane z = 0
BASIS = screen_basis(np.array([-0.5, -0.4, 0.0]), np.array([0.5, -0.4, 0.0]), np.array([-0.5, 0.4, 0.0]))
EYE = np.array([0.0137, -0.0211, 1.0])  # off the pixel grid's symmetry
PLANE_Z = -1.0  # the lit plane, normal +z: 2 m from the eye, the screen halfway
MATERIAL = SimpleNamespace(diffuse=(0.3, 0.3, 0.3), specular=(1.0, 1.0, 1.0), shininess=5.0, ambient=(0.0, 0.0, 0.0))
LIGHTS = [SimpleNamespace(position=tuple(EYE), intensity=(1.0, 1.0, 1.0))]


def analytic_colour(rho: np.ndarray) -> np.ndarray:
    """The colour on the plane at distance ``rho`` from the eye's foot, in closed form."""
    d = EYE[2] - PLANE_Z
    c = d / np.sqrt(d * d + rho * rho)
    return MATERIAL.diffuse[0] * c + MATERIAL.specular[0] * np.clip(2 * c * c - 1, 0, 1) ** MATERIAL.shininess


def disk_radius() -> float:
    """rho at which the analytic colour is 1 (bisection; the colour falls with rho)."""
    lo, hi = 0.0, 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if analytic_colour(np.array(mid)) >= 1.0 else (lo, mid)
    return lo


def sample_rho(bench, hits) -> np.ndarray:
    """rho of every sample of ``hits``: the screen point, then the ray to the plane (no caster)."""
    x, y, s = hits.pixel_of(np.arange(len(hits.face)))
    off = np.asarray(hits.offsets)[s]
    sx = BASIS.pa[0] + (x + off[:, 0]) / SIZE[0] * BASIS.width
    sy = BASIS.pa[1] + (y + off[:, 1]) / SIZE[1] * BASIS.height
    scale = (EYE[2] - PLANE_Z) / EYE[2]  # screen at z = 0, plane at z = PLANE_Z
    return scale * np.hypot(sx - EYE[0], sy - EYE[1])


def plane_mesh(cells: int) -> tuple[np.ndarray, np.ndarray]:
    """A square of the plane, 1.6 m wide around the eye's foot, in cells x cells x 2 triangles."""
    g = np.linspace(-0.8, 0.8, cells + 1)
    xx, yy = np.meshgrid(g + EYE[0] + 0.0031, g + EYE[1] - 0.0017)
    vertices = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, PLANE_Z)])
    faces = []
    for j in range(cells):
        for i in range(cells):
            a = j * (cells + 1) + i
            faces += [(a, a + 1, a + cells + 2), (a, a + cells + 2, a + cells + 1)]  # counter-clockwise from +z
    return vertices, np.array(faces)


def cast(bench, vertices, faces, msaa: int, budget: int = 1 << 20):
    normals = bench.vertex_normals(vertices, faces)
    tri, corner_n = bench.world(vertices, faces, normals, np.eye(4))
    hits = bench.ray_cast(BASIS, SIZE, EYE, tri, bench.OFFSETS[msaa], budget=budget)
    return hits, bench.saturated(hits, tri, corner_n, EYE, MATERIAL, LIGHTS)


@pytest.mark.parametrize("msaa", [0, 4])
def test_one_big_triangle_saturates_on_the_analytic_disk(bench, msaa):
    vertices = np.array([[-5.0, -5.0, PLANE_Z], [5.0, -5.0, PLANE_Z], [0.0, 5.0, PLANE_Z]])
    hits, sat = cast(bench, vertices, np.array([[0, 1, 2]]), msaa)
    assert hits.skipped == 0 and (hits.face == 0).all()  # the triangle covers the whole screen
    colour = analytic_colour(sample_rho(bench, hits))
    analytic = colour >= 1.0
    analytic_ties = np.abs(colour - 1.0) < bench.COLOUR_TIE
    mine = np.zeros(len(hits.face), dtype=bool)
    mine[sat.index] = True
    tie = analytic_ties.copy()
    tie[sat.index[sat.tie]] = True
    assert np.array_equal(mine & ~tie, analytic & ~tie)
    assert abs(int(mine.sum()) - int(analytic.sum())) <= int(tie.sum())
    # and the count is the disk's area in samples (the disk on the screen is half as wide)
    area = np.pi * (0.5 * disk_radius() * SIZE[0] / BASIS.width) ** 2 * len(bench.OFFSETS[msaa])
    assert analytic.sum() > 3000
    assert abs(int(mine.sum()) - area) < 0.02 * area


def test_a_dropped_face_is_missed_exactly_and_only_it(bench):
    vertices, faces = plane_mesh(10)
    hits, sat = cast(bench, vertices, faces, 4)
    # the tessellation changes nothing on a plane: the same saturated samples as in closed form
    colour = analytic_colour(sample_rho(bench, hits))
    mine = np.zeros(len(hits.face), dtype=bool)
    mine[sat.index] = True
    tie = np.abs(colour - 1.0) < bench.COLOUR_TIE
    tie[sat.index[sat.tie]] = True
    assert np.array_equal(mine & ~tie, (colour >= 1.0) & ~tie)
    assert sat.tie.any()  # samples on the shared edges are ties
    oracle = np.zeros(len(faces), dtype=bool)
    oracle[sat.face] = True
    assert oracle.sum() >= 4  # the disk spans several faces
    assert bench.missed(sat, oracle) == (0, 0)
    counts = np.bincount(sat.face, minlength=len(faces))
    drop = int(np.argmax(counts))
    dropped = oracle.copy()
    dropped[drop] = False
    firm, ties = bench.missed(sat, dropped)
    on_face = sat.face == drop
    assert (firm, ties) == (int((on_face & ~sat.tie).sum()), int((on_face & sat.tie).sum()))
    assert firm + ties == counts[drop] > 0
    assert sum(bench.missed(sat, np.zeros(len(faces), dtype=bool))) == len(sat.face)


@pytest.mark.parametrize("budget", [4096, 1 << 20])  # every face its own chunk; all in one
def test_the_nearer_face_hides_the_farther(bench, budget):
    vertices, faces = plane_mesh(2)
    # a small triangle nearer the eye, over the disk's centre (its own colour does not matter), its
    # lower edge 1e-4 px above the pixel centres of row ROW: those centres are just outside it
    row = 110
    edge_y = EYE[1] + 1.2 * (BASIS.pa[1] + (row + 0.5 + 1e-4) / SIZE[1] * BASIS.height - EYE[1])
    cover = np.array([[EYE[0] - 0.05, edge_y, -0.2], [EYE[0] + 0.05, edge_y, -0.2],
                      [EYE[0], edge_y + 0.1, -0.2]])  # fmt: skip
    # the cover first: the nearest hit must win within a chunk of (face, pixel) pairs and across
    # chunks, not the last one cast
    faces = np.vstack([[[len(vertices), len(vertices) + 1, len(vertices) + 2]], faces])
    vertices = np.vstack([vertices, cover])
    hits, _ = cast(bench, vertices, faces, 0, budget=budget)
    x, y, s = hits.pixel_of(np.arange(len(hits.face)))
    sx = BASIS.pa[0] + (x + 0.5) / SIZE[0] * BASIS.width
    sy = BASIS.pa[1] + (y + 0.5) / SIZE[1] * BASIS.height
    # the screen point's ray meets z = -0.2 at eye + (screen - eye) * 1.2
    px, py = EYE[0] + 1.2 * (sx - EYE[0]), EYE[1] + 1.2 * (sy - EYE[1])
    a, b, c = cover[:, :2]

    def side(p, q, ux, uy):
        return (q[0] - p[0]) * (uy - p[1]) - (q[1] - p[1]) * (ux - p[0])

    inside = (side(a, b, px, py) > 1e-9) & (side(b, c, px, py) > 1e-9) & (side(c, a, px, py) > 1e-9)
    assert inside.sum() > 100
    assert (hits.face[inside] == 0).all()
    assert (hits.face[~inside & ~hits.edge] != 0).all()
    # the row under the edge: the plane behind shows, but a nearer face passes 1e-4 px away: ties
    under = (y == row) & (np.abs(px - EYE[0]) < 0.04)
    assert under.sum() > 10
    assert (hits.face[under] != 0).all() and (hits.face[under] >= 0).all() and hits.edge[under].all()
    assert not hits.edge[(y == row - 2) & (np.abs(px - EYE[0]) < 0.04)].any()


def test_back_faces_of_a_closed_mesh_are_culled_as_the_renderer_culls(bench):
    tetra = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    outward = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    assert bench.closed_sign(tetra[outward], outward) == 1
    assert bench.closed_sign(tetra[outward[:, ::-1]], outward[:, ::-1]) == -1
    assert bench.closed_sign(tetra[outward[:3]], outward[:3]) == 0  # open: drawn two-sided
    # a face turned away from the eye, nearer than the lit plane: culled it hides nothing
    vertices = np.array([[-5.0, -5.0, PLANE_Z], [5.0, -5.0, PLANE_Z], [0.0, 5.0, PLANE_Z],
                         [-0.2, -0.2, -0.5], [0.0, 0.2, -0.5], [0.2, -0.2, -0.5]])  # fmt: skip
    faces = np.array([[0, 1, 2], [3, 4, 5]])  # the second wound clockwise seen from the eye
    tri = vertices[faces]
    both = bench.ray_cast(BASIS, SIZE, EYE, tri, bench.OFFSETS[0])
    culled = bench.ray_cast(BASIS, SIZE, EYE, tri, bench.OFFSETS[0], cull=1)
    assert (both.face == 1).sum() > 100
    assert (culled.face == 0).all()


def test_as_gl_shades_under_msaa_every_sample_takes_its_pixel_centre_colour(bench):
    vertices = np.array([[-5.0, -5.0, PLANE_Z], [5.0, -5.0, PLANE_Z], [0.0, 5.0, PLANE_Z]])
    faces = np.array([[0, 1, 2]])
    normals = bench.vertex_normals(vertices, faces)
    tri, corner_n = bench.world(vertices, faces, normals, np.eye(4))
    centres = bench.ray_cast(BASIS, SIZE, EYE, tri, bench.OFFSETS[0])
    samples = bench.ray_cast(BASIS, SIZE, EYE, tri, bench.OFFSETS[4])
    at_centre = bench.saturated(centres, tri, corner_n, EYE, MATERIAL, LIGHTS)
    own = bench.saturated(samples, tri, corner_n, EYE, MATERIAL, LIGHTS)
    shaded = bench.saturated(samples, tri, corner_n, EYE, MATERIAL, LIGHTS, per_pixel=(BASIS, SIZE))
    assert np.array_equal(np.unique(shaded.index // 4), at_centre.index)  # whole pixels: their centres'
    assert len(shaded.index) == 4 * len(at_centre.index)
    assert not np.array_equal(np.sort(own.index), np.sort(shaded.index))  # the samples' own points differ
