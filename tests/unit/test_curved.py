"""Curved screens, pure geometry: (u, v) <-> points, pixels, facets that cover every view, the schema."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import ConfigError, load_config
from cave.config.load import dump_config, parse_config
from cave.geometry.curved import (
    CylinderSurface,
    MeshSurface,
    SphereSurface,
    describe,
    facets,
    mesh_point_map,
    pixel_of,
    pixel_uv,
    point_map,
    proxy_corners,
    read_screen_mesh,
    surface_points,
    surface_uv,
)

ROOT = Path(__file__).resolve().parents[2]
CYL = CylinderSurface(3.0, (-67.5, 0.0), (0.0, 2.5))
TILTED = CylinderSurface(2.0, (90.0, 250.0), (-1.0, 1.5), axis_point=(0.3, 1.2, -0.4), axis_dir=(0.2, 1.0, 0.1))
DOME = SphereSurface(3.0, (-90.0, 90.0), (0.0, 90.0))


@pytest.mark.parametrize("s", [CYL, TILTED, DOME, SphereSurface(2.0, (150.0, 240.0), (-30.0, 40.0), (0.1, 1.6, 0.2))])
def test_uv_round_trip_and_radius(s):
    u, v = np.meshgrid(np.linspace(0.0, 1.0, 17), np.linspace(0.0, 1.0, 13))
    p = surface_points(s, u, v)
    uu, vv = surface_uv(s, p)
    keep = v < 1.0 if isinstance(s, SphereSurface) and s.elevation_range_deg[1] == 90.0 else np.ones_like(v, bool)
    assert np.abs(uu - u)[keep].max() < 1e-12 and np.abs(vv - v).max() < 1e-12
    if isinstance(s, SphereSurface):
        assert np.allclose(np.linalg.norm(p - np.asarray(s.centre), axis=-1), s.radius)


def test_cylinder_convention():
    """Angle 0 is the front (-z), +90 the right (+x); u runs along the angle, v up the axis."""
    s = CylinderSurface(2.0, (-90.0, 90.0), (0.5, 2.5))
    assert np.allclose(surface_points(s, np.array(0.5), np.array(0.0)), [0.0, 0.5, -2.0])
    assert np.allclose(surface_points(s, np.array(1.0), np.array(1.0)), [2.0, 2.5, 0.0])
    assert np.allclose(surface_points(s, np.array(0.0), np.array(0.5)), [-2.0, 1.5, 0.0])
    d = SphereSurface(1.0, (-90.0, 90.0), (0.0, 90.0), (0.0, 1.0, 0.0))
    assert np.allclose(surface_points(d, np.array(0.5), np.array(0.0)), [0.0, 1.0, -1.0])
    assert np.allclose(surface_points(d, np.array(0.3), np.array(1.0)), [0.0, 2.0, 0.0])


def test_pixel_centres():
    """Pixel (column i, row j from the top) has its centre at (i + 0.5, j + 0.5) in pixel_of."""
    size = (40, 24)
    u, v = pixel_uv(size)  # row 0: the bottom
    p = surface_points(CYL, u, v)
    px = pixel_of(CYL, p, size)
    cols, rows = np.meshgrid(np.arange(40) + 0.5, np.arange(24) + 0.5)
    assert np.allclose(px[..., 0], cols) and np.allclose(px[..., 1], rows[::-1])
    region = (0.25, 0.1, 0.75, 0.9)
    u, v = pixel_uv(size, region)
    assert np.allclose(pixel_of(CYL, surface_points(CYL, u, v), size, region)[..., 0], cols)


def _covered(fs, eye, points):
    """Per point: whether the direction eye -> point crosses some facet's rectangle in front of the eye."""
    ok = np.zeros(len(points), bool)
    for f in fs:
        right, up = f.pb - f.pa, f.pc - f.pa
        n = np.cross(right, up)
        d = points - eye
        denom = d @ n
        t = ((f.pa - eye) @ n) / np.where(np.abs(denom) > 1e-12, denom, np.nan)
        hit = eye + t[:, None] * d - f.pa
        a, b = hit @ right / (right @ right), hit @ up / (up @ up)
        ok |= (t > 0) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
    return ok


@pytest.mark.parametrize("s, eyes", [
    (CylinderSurface(3.0, (-135.0, 135.0), (0.0, 2.5)),
     [np.array([x, y, z]) for x, y, z in itertools.product((-1.5, 0.0, 1.5), (1.1, 1.7, 2.3), (-1.5, 0.0, 1.5))]),
    (DOME, [np.array([x, y, z]) for x, y, z in itertools.product((-1.2, 0.0, 1.2), (0.3, 1.6), (-1.0, 0.0, 1.0))]),
])  # fmt: skip
def test_facets_cover_every_direction(s, eyes):
    """Every surface point is seen through some facet from eyes across the room (the chords' polygon)."""
    fs = facets(s, (960, 480))
    u, v = np.meshgrid(np.linspace(0.0, 1.0, 61), np.linspace(0.0, 1.0, 31))
    pts = surface_points(s, u, v).reshape(-1, 3)
    for eye in eyes:
        assert _covered(fs, eye, pts).all(), eye
    for f in fs:  # each facet faces the room: its normal toward the axis or centre
        n = np.cross(f.pb - f.pa, f.pc - f.pa)
        assert (np.array([0.0, 1.2, 0.0]) - f.pa) @ n > 0


def test_facet_sizes_follow_the_output():
    fs = facets(CYL, (1280, 906))
    assert len(fs) == 2
    assert 600 <= sum(f.size[0] for f in fs) <= 1.15 * 1280
    assert all(906 <= f.size[1] <= 1.2 * 906 for f in fs)  # the margins for eyes above or below the range


def test_describe_and_proxy():
    kind, extent, (mu, mv) = describe(CYL, (1280, 906))
    assert kind == "cylinder" and "67.5 deg" in extent
    assert mu == pytest.approx(1e3 * math.radians(67.5) * 3.0 / 1280, rel=1e-3)
    assert mv == pytest.approx(2500 / 906, rel=1e-3)
    pa, pb, pc = proxy_corners(CYL)
    n = np.cross(pb - pa, pc - pa)
    assert n @ (np.array([0.0, 1.2, 0.0]) - pa) > 0  # faces the room
    pts = surface_points(CYL, *np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 9))).reshape(-1, 3)
    assert ((pts - pa) @ n >= -1e-9).all()  # the whole surface on the inner side


def _write_obj(path: Path, s: CylinderSurface, with_uv: bool, n: int = 24) -> None:
    lines = []
    for j in range(2):
        for i in range(n + 1):
            p = surface_points(s, np.array(i / n), np.array(float(j)))
            lines.append(f"v {p[0]:.9f} {p[1]:.9f} {p[2]:.9f}")
            if with_uv:
                lines.append(f"vt {i / n:.9f} {float(j):.9f}")
    for i in range(n):
        a, b, c, d = i + 1, i + 2, n + 1 + i + 1, n + 1 + i + 2
        if with_uv:
            lines += [f"f {a}/{a} {b}/{b} {d}/{d}", f"f {a}/{a} {d}/{d} {c}/{c}"]
        else:
            lines += [f"f {a} {b} {d}", f"f {a} {d} {c}"]
    path.write_text("\n".join(lines) + "\n")


def test_mesh_surface_with_and_without_uv(tmp_path):
    obj = tmp_path / "screen.obj"
    _write_obj(obj, CYL, with_uv=True)
    mesh = read_screen_mesh(obj)
    assert not mesh.computed_uv
    size = (48, 20)
    got = mesh_point_map(mesh, size)
    want = point_map(CYL, size)
    assert np.isfinite(got).all()
    # the chords of 24 segments lie within r (1 - cos(half segment)) of the arc
    assert np.abs(np.linalg.norm(got[..., [0, 2]], axis=-1) - 3.0).max() < 3.0 * (1 - math.cos(math.radians(67.5 / 48))) + 1e-9
    assert np.abs(got[..., 1] - want[..., 1]).max() < 1e-9
    _write_obj(obj, CYL, with_uv=False)
    plain = read_screen_mesh(obj)
    assert plain.computed_uv and plain.uv.min() >= 0 and plain.uv.max() <= 1
    assert np.isfinite(mesh_point_map(plain, size)).mean() > 0.9
    fs = facets(MeshSurface(str(obj)), size, mesh=plain)
    pts = plain.vertices
    assert _covered(fs, np.array([0.0, 1.6, 0.0]), pts).all()


# --------------------------------------------------------------------------------------------
# The schema
# --------------------------------------------------------------------------------------------


def _doc(surface, corners=False):
    d = yaml.safe_load((ROOT / "config" / "cylinder_270.yaml").read_text())
    d["walls"] = [d["walls"][0]]
    d["walls"][0]["surface"] = surface
    if corners:
        d["walls"][0]["corners"] = {"lower_left": [-1, 0, -2], "lower_right": [1, 0, -2], "upper_left": [-1, 2, -2]}
    return d


def test_example_configs_load_and_round_trip():
    for name in ("cylinder_270.yaml", "dome_half.yaml"):
        c = load_config(ROOT / "config" / name)
        assert all(w.surface is not None for w in c.walls)
        again = parse_config(yaml.safe_load(dump_config(c)), base="/", path=c.path)
        assert again.walls == c.walls
    c = load_config(ROOT / "config" / "cylinder_270.yaml")
    assert [w.surface.angle_range_deg for w in c.walls] == [(-135.0, -67.5), (-67.5, 0.0), (0.0, 67.5), (67.5, 135.0)]


def test_planar_walls_untouched():
    c = load_config(ROOT / "config" / "walls.yaml")
    assert all(w.surface is None for w in c.walls)
    assert "surface" not in yaml.safe_load(dump_config(c))["walls"][0] or \
        yaml.safe_load(dump_config(c))["walls"][0]["surface"] is None


def test_corners_given_with_a_surface_are_kept():
    c = parse_config(_doc({"cylinder": {"radius": 3, "angle_range_deg": [-20, 20], "height_range": [0, 2]}}, True))
    assert c.walls[0].corners.lower_left == (-1.0, 0.0, -2.0)


@pytest.mark.parametrize("surface, where", [
    ({"cylinder": {"radius": -1, "angle_range_deg": [0, 10], "height_range": [0, 1]}}, "surface.cylinder.radius"),
    ({"cylinder": {"radius": 1, "angle_range_deg": [10, 0], "height_range": [0, 1]}}, "surface.cylinder.angle_range_deg"),
    ({"cylinder": {"radius": 1, "angle_range_deg": [0, 400], "height_range": [0, 1]}}, "surface.cylinder.angle_range_deg"),
    ({"cylinder": {"radius": 1, "angle_range_deg": [0, 10]}}, "surface.cylinder.height_range"),
    ({"cylinder": {"radius": 1, "angle_range_deg": [0, 10], "height_range": [0, 1], "axis_dir": [0, 0, 0]}},
     "surface.cylinder.axis_dir"),
    ({"cylinder": {"radius": 1, "angle_range_deg": [0, 10], "height_range": [0, 1], "axs_dir": [0, 1, 0]}},
     "surface.cylinder.axs_dir"),
    ({"sphere": {"radius": 2, "azimuth_range_deg": [0, 10], "elevation_range_deg": [0, 100]}},
     "surface.sphere.elevation_range_deg"),
    ({"cone": {}}, "surface.cone"),
    ({"cylinder": {}, "sphere": {}}, "surface"),
    ({"mesh": "nothere.obj"}, "surface.mesh"),
    ("cylinder", "surface"),
])  # fmt: skip
def test_surface_errors_are_one_line_naming_the_key(surface, where):
    with pytest.raises(ConfigError) as info:
        parse_config(_doc(surface), base=ROOT / "config")
    assert len(info.value.errors) == 1, info.value.errors
    assert info.value.errors[0].startswith(f"<memory>: walls[0].{where}:"), info.value.errors


def test_facet_corners_do_not_depend_on_the_pixels():
    a, b = facets(CYL, (1280, 906)), facets(CYL, (320, 100))
    assert all(np.allclose(x.pa, y.pa) and np.allclose(x.pb, y.pb) and np.allclose(x.pc, y.pc) for x, y in zip(a, b))
    assert len(facets(SphereSurface(3.0, (-180.0, 180.0), (-90.0, 90.0)), (512, 256))) <= 15


def test_the_grid_is_continuous_across_overlapping_outputs_and_walls():
    """Lines in surface coordinates: two overlapping outputs draw the same pixels in their overlap,
    and two walls meeting on one cylinder continue each other's lines."""
    from cave.geometry.curved import surface_grid

    s = CylinderSurface(3.0, (-30.0, 30.0), (0.0, 2.5))
    p, q = surface_grid(s, (120, 160), (0.0, 0.0, 0.6, 1.0)), surface_grid(s, (120, 160), (0.4, 0.0, 1.0, 1.0))
    assert (p[:, 80:] == q[:, :40]).all() and p.max() == 255
    a = surface_grid(CylinderSurface(3.0, (-67.5, 0.0), (0.0, 2.5)), (200, 140))
    b = surface_grid(CylinderSurface(3.0, (0.0, 67.5), (0.0, 2.5)), (200, 140))
    rows_a, rows_b = np.nonzero(a[:, -4, 0] == 110)[0], np.nonzero(b[:, 3, 0] == 110)[0]  # beside the seam's major line
    assert len(rows_a) and (rows_a == rows_b).all()  # the horizontal lines meet at the seam
    assert a[:, -1, 0].max() == 255 and b[:, 0, 0].max() == 255  # the major line of arc 0 on both sides


def test_seams_of_walls_on_one_cylinder():
    from cave.geometry.curved import surface_seams

    c = load_config(ROOT / "config" / "cylinder_270.yaml")
    assert surface_seams([(w.name, w.surface) for w in c.walls]) == [
        "cyl_left.right = cyl_front_left.left at -67.5 deg",
        "cyl_front_left.right = cyl_front_right.left at 0 deg",
        "cyl_front_right.right = cyl_right.left at 67.5 deg",
    ]
    ring = [(f"w{k}", CylinderSurface(3.0, (90.0 * k - 180.0, 90.0 * k - 90.0), (0.0, 2.5))) for k in range(4)]
    assert len(surface_seams(ring)) == 4  # closed: the last meets the first across +-180
    a, b = CylinderSurface(3.0, (-60.0, 2.0), (0.0, 2.5)), CylinderSurface(3.0, (0.0, 60.0), (0.0, 2.5))
    assert surface_seams([("a", a), ("b", b)]) == ["a.right overlaps b.left by 2 deg (from 0 to 2 deg)"]
    g = CylinderSurface(3.0, (1.0, 60.0), (0.0, 2.5))
    assert surface_seams([("a", CylinderSurface(3.0, (-60.0, 0.0), (0.0, 2.5))), ("g", g)]) == [
        "a.right and g.left leave a gap of 1 deg (from 0 to 1 deg)"]
    other = CylinderSurface(2.0, (0.0, 60.0), (0.0, 2.5))  # another radius: not on the same cylinder
    assert surface_seams([("a", a), ("o", other)]) == []


def test_distance_to_the_surface_and_the_protector():
    from cave.frame import protector
    from cave.geometry.curved import distance_to_surface
    from cave.wire.protocol import Frame

    assert distance_to_surface(CYL, [0.0, 1.0, 0.0]) == pytest.approx(3.0)
    p = surface_points(CYL, np.array(0.5), np.array(0.4))
    assert distance_to_surface(CYL, 0.9 * p) == pytest.approx(0.1 * np.linalg.norm(p[[0, 2]]), rel=1e-6)
    top = surface_points(CYL, np.array(0.5), np.array(1.0))
    assert distance_to_surface(CYL, top + [0.0, 0.5, 0.0]) == pytest.approx(0.5)  # above: to the top edge
    assert distance_to_surface(DOME, [0.0, 0.0, 0.0]) == pytest.approx(3.0)
    c = load_config(ROOT / "config" / "cylinder_270.yaml")
    from dataclasses import replace

    c = replace(c, viewer=replace(c.viewer, protect_distance=0.3))
    near = surface_points(c.walls[1].surface, np.array(0.5), np.array(0.6)) * 0.95  # 15 cm inside the screen
    fr = Frame(0.0, tuple(near), (0.0, 0.0, 0.0, 1.0), tuple(near), tuple(near))
    assert protector.protecting(c, c.walls[1], fr) and not protector.protecting(c, c.walls[3], fr)
    name, d = protector.closest(c, c.walls[1], fr)
    assert d == pytest.approx(0.15, rel=1e-6)
