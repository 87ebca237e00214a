"""Issue 13 part 5: the numerical findings about the paper's model, each pinned by a test.

See docs/model.md for the decisions these tests hold: non-manifold edges join all their faces,
HLS darkening of a clipped coloured metal, formula (2) where the object crosses the line of
sight, the tracker-noise floor of omega, and the vertices an OBJ file keeps.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import parse_config
from cave.geometry.meshes import inspect_mesh, load_mesh, make_mesh
from cave.model.color import darken, rgb_to_hls
from cave.model.highlight import edge_adjacency, expand_rings, prepare, table2_darkening
from cave.model.switching import NO_EYE, EyeSwitch

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"

# a. non-manifold edges --------------------------------------------------------------------------

#: Three triangles on the edge (0, 1) (a fin: k = 3 faces on one edge), and a fourth triangle
#: sharing the manifold edge (0, 2) with the first.
FIN_VERTICES = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [-1, 1, 0]]
FIN_FACES = [[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 2, 5]]


def test_every_face_on_a_non_manifold_edge_is_adjacent_to_the_others():
    mesh = make_mesh(FIN_VERTICES, FIN_FACES)
    pairs = {tuple(p) for p in edge_adjacency(mesh.faces, len(mesh.vertices)).tolist()}
    assert pairs == {(0, 1), (0, 2), (1, 2), (0, 3)}
    indptr, indices = prepare(mesh).adjacency
    assert sorted(indices[indptr[1] : indptr[2]].tolist()) == [0, 2]
    start = np.array([False, True, False, False])  # a highlight on face 1 reaches 0 and 2 in one ring
    assert np.flatnonzero(expand_rings(prepare(mesh).adjacency, start, 1)).tolist() == [0, 2]
    assert np.flatnonzero(expand_rings(prepare(mesh).adjacency, start, 2)).tolist() == [0, 2, 3]


def test_k_faces_on_one_edge_give_all_k_choose_2_pairs_and_degenerate_edges_join_nothing():
    k = 5
    verts = [[0, 0, 0], [1, 0, 0]] + [[0, math.cos(a), math.sin(a)] for a in np.linspace(0, 3, k)]
    faces = [[0, 1, 2 + i] for i in range(k)] + [[2, 2, 3]]  # the last face is degenerate
    pairs = edge_adjacency(np.array(faces), len(verts))
    # the degenerate face lists its one real edge (2, 3) twice: a pair with itself, dropped
    assert {tuple(p) for p in pairs.tolist()} == {(a, b) for a in range(k) for b in range(a + 1, k)}
    assert all(a < b for a, b in pairs.tolist())


def test_manifold_meshes_get_the_same_adjacency_as_trimesh():
    trimesh = pytest.importorskip("trimesh")
    for name in ("cow.obj", "teapot.obj"):
        if not (DATA / name).is_file():
            pytest.skip(f"{DATA / name} missing")
        m = load_mesh(str(DATA / name))
        ours = edge_adjacency(m.faces, len(m.vertices))
        theirs = trimesh.Trimesh(m.vertices, m.faces, process=False, validate=False).face_adjacency
        theirs = np.unique(np.sort(np.asarray(theirs), axis=1), axis=0)
        assert np.array_equal(ours, theirs), name


def test_cave_check_counts_the_non_manifold_edges_of_each_mesh(tmp_path):
    from tools.check import check_meshes

    fin = tmp_path / "fin.obj"
    fin.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in FIN_VERTICES)
                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in FIN_FACES))  # fmt: skip
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["scene"]["objects"] = [{"name": "fin", "mesh": str(fin)}, {"name": "ball", "mesh": "builtin:sphere"}]
    result = check_meshes(parse_config(data, base=ROOT / "config"))
    assert inspect_mesh(load_mesh(str(fin))).nonmanifold_edges == 1
    lines = [w for w in result.warnings if "non-manifold" in w]
    assert len(lines) == 1 and "'fin'" in lines[0] and "1 non-manifold edges" in lines[0], result.warnings


# c. HLS darkening of a clipped coloured metal ---------------------------------------------------

COPPER = np.array([0.95, 0.64, 0.54])


def test_copper_clipping_makes_hls_saturation_one_and_shifts_the_hue_toward_yellow():
    h0, _, s0 = rgb_to_hls(COPPER)
    assert abs(s0 - 0.804) < 1e-3 and abs(h0 - 0.0407) < 1e-4  # copper's own hue and saturation
    hues = []
    for white in (0.1, 0.2, 0.3):  # white specular added: red clips at 1, green and blue do not
        c = np.clip(COPPER + white, 0.0, 1.0)
        h, _, s = rgb_to_hls(c)
        assert s == pytest.approx(1.0, abs=1e-12)
        hues.append(h)
        assert rgb_to_hls(COPPER + white)[0] == pytest.approx(h0, abs=1e-12)  # unclipped: hue kept
    assert h0 < hues[0] < hues[1] < hues[2]  # 0.0407 -> 0.0463, 0.0641, 0.1042 (docs/model.md)


def test_darkening_a_clipped_copper_keeps_red_at_one_and_raises_its_chroma():
    f = table2_darkening(COPPER)
    assert f == pytest.approx(0.1133, abs=1e-4)
    plain_gain = np.ptp(darken(COPPER, f)) / np.ptp(COPPER)  # unclipped: 0.410 -> 0.546
    for white in (0.1, 0.2, 0.3):
        c = np.clip(COPPER + white, 0.0, 1.0)
        d = darken(c, f)
        assert d[0] == pytest.approx(1.0, abs=1e-12)  # the clipped channel is not darkened at all
        assert rgb_to_hls(d)[0] == pytest.approx(rgb_to_hls(c)[0], abs=1e-9)  # hue held
        gain = np.ptp(d) / np.ptp(c)
        assert gain > plain_gain > 1.0  # 1.52, 1.76, 2.31 against 1.33 (docs/model.md)


def test_any_colour_with_a_channel_at_one_keeps_it_while_darkened_lightness_stays_above_half():
    rng = np.random.default_rng(3)
    c = rng.uniform(0.2, 0.99, (2000, 3))
    c[np.arange(len(c)), rng.integers(0, 3, len(c))] = 1.0
    f = rng.uniform(0.0, 0.3, len(c))
    d = darken(c, f)
    l_after = rgb_to_hls(c)[:, 1] * (1 - f)
    keep = l_after > 0.5
    assert keep.sum() > 1000
    assert np.allclose(d[keep].max(axis=1), 1.0, atol=1e-12)
    assert np.allclose(rgb_to_hls(d[keep])[:, 2], 1.0, atol=1e-9)


# d. formula (2) where the object crosses the line of sight --------------------------------------


def _sweep(switch: EyeSwitch, speed: float, rate: float = 120.0, seconds: float = 1.0):
    """The object sweeps across the line of sight (-z) at ``speed`` rad/s in the x-z plane; the
    crossing falls halfway between two samples, so theta is +a then +a (|phi| = a either side)."""
    dt = 1.0 / rate
    n = int(seconds * rate)
    out = []
    for k in range(n):
        phi = speed * ((k - n // 2) + 0.5) * dt
        st = switch.update(k * dt, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (math.sin(phi), 0.0, -math.cos(phi)))
        out.append((k * dt, phi, st))
    return out


def test_omega_of_formula_2_drops_to_zero_on_the_samples_that_cross_theta_0_or_pi():
    speed = 3 * math.pi  # above the 2 pi threshold all the time; 1 s sweeps phi over -1.5 pi .. 1.5 pi
    rows = _sweep(EyeSwitch(), speed)
    phi = np.array([r[1] for r in rows])
    omega = np.array([r[2].omega for r in rows])
    crossing = np.flatnonzero(np.sign(np.sin(phi[1:])) != np.sign(np.sin(phi[:-1]))) + 1
    assert [round(float(abs(phi[i])) / math.pi) for i in crossing] == [1, 0, 1]  # through pi, 0, pi
    assert np.allclose(omega[crossing], 0.0, atol=1e-9)  # |theta| the same on both sides
    rest = np.setdiff1d(np.arange(1, len(rows)), crossing)
    assert np.allclose(omega[rest], speed, rtol=1e-6)


def test_whole_steps_carry_switching_through_the_crossing_and_plain_switching_restarts():
    speed = 3 * math.pi
    whole = _sweep(EyeSwitch(whole_steps=True), speed)
    k = len(whole) // 2
    assert all(r[2].switching for r in whole[1:])  # no gap: the dip lasts one sample
    assert len({r[2].since for r in whole[1:]}) == 1  # one episode, so the eyes keep alternating
    plain = _sweep(EyeSwitch(whole_steps=False), speed)
    assert not plain[k][2].switching and plain[k][2].suppressed == NO_EYE  # the dip ends switching
    assert plain[k + 1][2].switching and plain[k + 1][2].since == plain[k + 1][0]  # and restarts it
    assert plain[k + 1][2].suppressed == "left"  # from the left eye again, whatever step it was in


def test_a_near_miss_dips_omega_below_the_threshold_around_closest_approach():
    """Passing 5 deg beside the line of sight at 3 pi rad/s, d(theta)/dt = v^2 t / theta falls to
    0 at closest approach: formula (2) measures the rate of the unsigned angle, not the angular
    speed of the object relative to the line of sight, so a near miss dips for several samples."""
    speed, miss, dt = 3 * math.pi, math.radians(5.0), 1.0 / 120
    sw, omegas = EyeSwitch(), []
    for k in range(60):
        phi = speed * (k - 30 + 0.5) * dt
        d = (math.cos(miss) * math.sin(phi), math.sin(miss), -math.cos(miss) * math.cos(phi))
        omegas.append(sw.update(k * dt, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), d).omega)
    low = [k for k, w in enumerate(omegas) if k and w < 2 * math.pi]
    assert low == [29, 30, 31], omegas  # three samples around closest approach at k = 30
    assert min(omegas[1:25] + omegas[36:]) > 2 * math.pi


# e. the tracker-noise floor of omega ------------------------------------------------------------


def test_omega_from_theta_noise_is_sqrt2_sigma_over_dt_not_sigma_over_dt():
    """Formula (2) differences two noisy angles: RMS(omega) = sqrt(2) sigma / dt (0.444 rad/s for
    the FASTRAK's 0.15 deg at 120 Hz), not sigma / dt (0.314, the figure the README quoted)."""
    sigma, dt = math.radians(0.15), 1.0 / 120
    rng = np.random.default_rng(11)
    sw, omegas = EyeSwitch(), []
    for k, noise in enumerate(rng.normal(0.0, sigma, 20001)):
        a = 0.4 + noise  # theta itself carries the noise: the target turns about the y axis
        omegas.append(sw.update(k * dt, (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (math.sin(a), 0.0, -math.cos(a))).omega)
    rms = float(np.sqrt(np.mean(np.square(omegas[1:]))))
    assert rms == pytest.approx(math.sqrt(2) * sigma / dt, rel=0.02)
    assert rms > 1.3 * sigma / dt


# f. the vertices an OBJ file keeps --------------------------------------------------------------


def test_the_bunny_keeps_the_vertices_its_faces_use_in_the_files_order():
    path = DATA / "stanford-bunny.obj"
    if not path.is_file():
        pytest.skip(f"{path} missing")
    lines = path.read_text().splitlines()
    v = np.array([[float(x) for x in ln.split()[1:4]] for ln in lines if ln.startswith("v ")])
    f = np.array([[int(t.split("/")[0]) - 1 for t in ln.split()[1:]] for ln in lines if ln.startswith("f ")])
    used = np.unique(f)
    mesh = load_mesh(str(path))
    assert (len(v), len(used)) == (35947, 34834)  # 1113 vertices no face uses
    assert len(mesh.vertices) == len(used) and len(mesh.faces) == len(f)
    kept = v[used] - 0.5 * (v[used].min(axis=0) + v[used].max(axis=0))
    assert np.array_equal(mesh.vertices, kept)
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    assert np.array_equal(mesh.faces, remap[f])
    assert inspect_mesh(mesh).vertices == len(used)
