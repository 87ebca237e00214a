"""Curved screens: a wall's output pixels as points of a cylinder, a sphere (dome) or a mesh.

A planar wall is three corners (:mod:`cave.geometry.screens`); a curved wall is a *surface*
(``walls[].surface``, docs/curved-screens.md), and each of its output pixels shows the point of
the surface it lands on. Conventions (CAVE frame: metres, +y up, the front wall toward -z):

* **Parameters.** Output (u, v) in [0, 1]^2, lower-left origin, the same as a wall's regions
  (``outputs[].region``): u grows to the right and v upward as seen from inside. The centre
  of output pixel (column i, row j counted from the top) of a W x H output is
  ``u = (i + 0.5) / W``, ``v = 1 - (j + 0.5) / H``.
* **Cylinder** (``axis_point`` p0, unit ``axis_dir`` a, ``radius`` r, ``angle_range_deg``
  [t0, t1], ``height_range`` [h0, h1]): ``P(u, v) = p0 + h a + r (cos t f + sin t s)`` with
  ``t = t0 + u (t1 - t0)``, ``h = h0 + v (h1 - h0)``; ``f`` is the CAVE's front direction (-z)
  made perpendicular to the axis (+y when the axis is along z) and ``s = f x a``. With the
  default vertical axis: angle 0 is the front (-z), +90 the right (+x), -90 the left, 180 the
  back, so ``t0 < t1`` runs left to right as seen from inside.
* **Sphere** (``centre`` c, ``radius`` r, ``azimuth_range_deg`` [a0, a1],
  ``elevation_range_deg`` [e0, e1]): ``P = c + r (cos e (cos a f + sin a s) + sin e y)``
  with f = -z, s = +x, y = +y, ``a = a0 + u (a1 - a0)``, ``e = e0 + v (e1 - e0)``: azimuth as the
  cylinder's angle, elevation up from the horizon (90 = the zenith).
* **Mesh** (a triangle mesh file in CAVE metres): (u, v) are the mesh's texture coordinates
  where it has them, else its orthographic projection onto its mean plane (u along the plane's
  horizontal, left to right as seen from its inner side, v up), scaled to fill [0, 1]^2;
  output pixels that fall on no triangle show the background.

**Rendering** (``wall_node.gl.curved``): what the eye sees through the surface is drawn into a
few planar off-axis frusta, the *facets* (:func:`facets`), each a rectangle in the CAVE frame
rendered as a planar wall would be (the same frustum, classification and emphasis); then each
output pixel takes the colour of the direction from the eye to its surface point in a facet that
sees it. The facets of a cylinder are the chords of arcs of at most :data:`MAX_FACET_DEG`; of a
sphere the planes of its latitude-longitude patches (inscribed trapezoids); of a mesh the faces
of a box around it and the room. A facet image shows its direction whatever the facet's
distance, so the facets need only cover every direction from the eye to the surface; for the
chords of a cylinder they do for every eye inside the chords' polygon (``r cos(facet/2)`` from
the axis), and within the height range (their margins cover a little beyond it).

Everything here is float64 numpy and pure: no GL.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from cave.errors import CaveError

Vec3 = tuple[float, float, float]

#: The widest arc (degrees) one facet covers: a cylinder's arc is cut into chords of at most this.
MAX_FACET_DEG = 45.0
#: The most facets a wall has (the resampling pass reads them all at once, one texture unit each).
MAX_FACETS = 15
#: A facet's largest side in pixels.
MAX_FACET_PX = 4096
#: Where the viewer's eyes are expected (m, CAVE frame): a mesh's facets box holds this room.
VIEW_BOX = ((-1.0, 0.8, -1.0), (1.0, 2.2, 1.0))


class SurfaceError(CaveError, ValueError):
    """A surface cannot be used (a zero axis, an empty range, a mesh without triangles)."""


@dataclass(frozen=True)
class CylinderSurface:
    """A section of a cylinder: ``walls[].surface.cylinder``."""

    radius: float = field(metadata={"positive": True})  # m
    angle_range_deg: tuple[float, float]  # degrees [start, end] around the axis (0 = front, -z; +90 = right, +x); u runs from start to end
    height_range: tuple[float, float]  # m [bottom, top] along the axis from axis_point; v runs from bottom to top
    axis_point: Vec3 = (0.0, 0.0, 0.0)  # m; a point of the axis (height 0)
    axis_dir: Vec3 = (0.0, 1.0, 0.0)  # the axis direction (normalised on use), "up" of the section

    kind: ClassVar[str] = "cylinder"
    YAML_FORM: ClassVar[str] = "cylinder: {radius, angle_range_deg, height_range, axis_point, axis_dir}"


@dataclass(frozen=True)
class SphereSurface:
    """A section of a sphere (a dome): ``walls[].surface.sphere``."""

    radius: float = field(metadata={"positive": True})  # m
    azimuth_range_deg: tuple[float, float]  # degrees [start, end] (0 = front, -z; +90 = right, +x); u runs from start to end
    elevation_range_deg: tuple[float, float]  # degrees [bottom, top] above the horizontal (90 = zenith); v runs from bottom to top
    centre: Vec3 = (0.0, 0.0, 0.0)  # m; the sphere's centre

    kind: ClassVar[str] = "sphere"
    YAML_FORM: ClassVar[str] = "sphere: {radius, azimuth_range_deg, elevation_range_deg, centre}"


@dataclass(frozen=True)
class MeshSurface:
    """A triangle mesh of the screen surface in CAVE metres: ``walls[].surface.mesh``."""

    path: str  # the mesh file (OBJ, PLY, STL, ... read by trimesh), not moved or scaled

    kind: ClassVar[str] = "mesh"
    YAML_FORM: ClassVar[str] = "mesh: FILE"


Surface = CylinderSurface | SphereSurface | MeshSurface


@dataclass(frozen=True)
class Facet:
    """One planar view of a curved wall: a rectangle (Kooima's corners, as seen from inside) and its pixels."""

    name: str
    pa: np.ndarray
    pb: np.ndarray
    pc: np.ndarray
    size: tuple[int, int]


# --------------------------------------------------------------------------------------------
# Frames
# --------------------------------------------------------------------------------------------

_FRONT = np.array([0.0, 0.0, -1.0])
_UP = np.array([0.0, 1.0, 0.0])
_RIGHT = np.array([1.0, 0.0, 0.0])


def _unit(v: Any, what: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if not math.isfinite(n) or n < 1e-9:
        raise SurfaceError(f"{what}: must be a non-zero vector, got {list(map(float, a))}")
    return a / n


def cylinder_frame(c: CylinderSurface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a, f, s): the unit axis, angle 0's direction and angle +90's (module docstring)."""
    a = _unit(c.axis_dir, "axis_dir")
    f = _FRONT - (_FRONT @ a) * a
    if np.linalg.norm(f) < 1e-6:  # the axis along z: angle 0 is +y
        f = _UP - (_UP @ a) * a
    f = f / np.linalg.norm(f)
    return a, f, np.cross(f, a)


def check_surface(s: Surface) -> None:
    """Raise :class:`SurfaceError` where a parametric surface is degenerate."""
    if isinstance(s, CylinderSurface):
        cylinder_frame(s)
        spans = [("angle_range_deg", s.angle_range_deg, 360.0), ("height_range", s.height_range, math.inf)]
    elif isinstance(s, SphereSurface):
        spans = [("azimuth_range_deg", s.azimuth_range_deg, 360.0), ("elevation_range_deg", s.elevation_range_deg, 180.0)]
        e0, e1 = s.elevation_range_deg
        if min(e0, e1) < -90.0 or max(e0, e1) > 90.0:
            raise SurfaceError(f"elevation_range_deg: {list(s.elevation_range_deg)} must lie within -90..90")
    else:
        return
    if not s.radius > 0:
        raise SurfaceError(f"radius: must be > 0, got {s.radius:g}")
    for key, (lo, hi), most in spans:
        if not lo < hi:
            raise SurfaceError(f"{key}: [{lo:g}, {hi:g}] is empty: the start must be below the end")
        if hi - lo > most:
            raise SurfaceError(f"{key}: [{lo:g}, {hi:g}] spans more than {most:g}")


# --------------------------------------------------------------------------------------------
# (u, v) <-> points
# --------------------------------------------------------------------------------------------


def surface_points(s: CylinderSurface | SphereSurface, u: Any, v: Any) -> np.ndarray:
    """The points (..., 3) of parameters ``u``, ``v`` (arrays of one shape) on a parametric surface."""
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    if isinstance(s, CylinderSurface):
        a, f, side = cylinder_frame(s)
        t = np.radians(s.angle_range_deg[0] + u * (s.angle_range_deg[1] - s.angle_range_deg[0]))
        h = s.height_range[0] + v * (s.height_range[1] - s.height_range[0])
        radial = np.cos(t)[..., None] * f + np.sin(t)[..., None] * side
        return np.asarray(s.axis_point) + h[..., None] * a + s.radius * radial
    az = np.radians(s.azimuth_range_deg[0] + u * (s.azimuth_range_deg[1] - s.azimuth_range_deg[0]))
    el = np.radians(s.elevation_range_deg[0] + v * (s.elevation_range_deg[1] - s.elevation_range_deg[0]))
    d = (np.cos(el) * np.cos(az))[..., None] * _FRONT + (np.cos(el) * np.sin(az))[..., None] * _RIGHT
    return np.asarray(s.centre) + s.radius * (d + np.sin(el)[..., None] * _UP)


def _wrap(deg: np.ndarray, start: float) -> np.ndarray:
    return start + np.mod(deg - start, 360.0)


def surface_uv(s: CylinderSurface | SphereSurface, points: Any) -> tuple[np.ndarray, np.ndarray]:
    """The parameters (u, v) of points (..., 3) on (or radially off) a parametric surface."""
    p = np.asarray(points, dtype=np.float64)
    if isinstance(s, CylinderSurface):
        a, f, side = cylinder_frame(s)
        d = p - np.asarray(s.axis_point)
        h = d @ a
        t0, t1 = s.angle_range_deg
        t = _wrap(np.degrees(np.arctan2(d @ side, d @ f)), t0 - 0.5 * (360.0 - (t1 - t0)))
        h0, h1 = s.height_range
        return (t - t0) / (t1 - t0), (h - h0) / (h1 - h0)
    d = p - np.asarray(s.centre)
    r = np.linalg.norm(d, axis=-1)
    el = np.degrees(np.arcsin(np.clip((d @ _UP) / r, -1.0, 1.0)))
    a0, a1 = s.azimuth_range_deg
    az = _wrap(np.degrees(np.arctan2(d @ _RIGHT, d @ _FRONT)), a0 - 0.5 * (360.0 - (a1 - a0)))
    e0, e1 = s.elevation_range_deg
    return (az - a0) / (a1 - a0), (el - e0) / (e1 - e0)


def pixel_of(s: CylinderSurface | SphereSurface, points: Any, size: tuple[int, int],
             region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)) -> np.ndarray:  # fmt: skip
    """Where points land in an output of ``size`` showing ``region`` of the wall: (..., 2) float
    (column, row from the top) in pixels, pixel centres at half-integers (module docstring)."""
    u, v = surface_uv(s, points)
    x0, y0, x1, y1 = region
    w, h = size
    return np.stack([(u - x0) / (x1 - x0) * w, (1.0 - (v - y0) / (y1 - y0)) * h], axis=-1)


def pixel_uv(size: tuple[int, int], region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)
             ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The wall parameters (u, v) of every pixel centre of an output of ``size`` showing
    ``region``: arrays (H, W), row 0 the *bottom* row (GL's order)."""
    w, h = size
    x0, y0, x1, y1 = region
    uu = x0 + (np.arange(w) + 0.5) / w * (x1 - x0)
    vv = y0 + (np.arange(h) + 0.5) / h * (y1 - y0)
    return np.meshgrid(uu, vv)


# --------------------------------------------------------------------------------------------
# Meshes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScreenMesh:
    """A mesh surface read: vertices (m), faces, and each vertex's (u, v) in [0, 1]^2."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    computed_uv: bool  # the file had no texture coordinates: the projection onto its mean plane


def read_screen_mesh(path: str | Path) -> ScreenMesh:
    """A screen mesh file (trimesh), positions as stored (CAVE metres); raises SurfaceError."""
    from cave.geometry.meshes import _trimesh

    path = Path(path)
    if not path.is_file():
        raise SurfaceError(f"mesh file {str(path)!r} does not exist")
    try:
        loaded = _trimesh().load(str(path), process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for broken files
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SurfaceError(f"mesh file {str(path)!r} could not be read: {first}") from None
    vertices = np.asarray(getattr(loaded, "vertices", ()), dtype=np.float64).reshape(-1, 3)
    faces = np.asarray(getattr(loaded, "faces", ()), dtype=np.int64).reshape(-1, 3)
    if not len(faces):
        raise SurfaceError(f"mesh file {str(path)!r} holds no triangles")
    if not np.isfinite(vertices).all():
        raise SurfaceError(f"mesh file {str(path)!r} has non-finite vertices")
    uv = getattr(getattr(loaded, "visual", None), "uv", None)
    if uv is not None and len(uv) == len(vertices) and np.isfinite(uv).all():
        return ScreenMesh(vertices, faces, np.asarray(uv, dtype=np.float64)[:, :2], False)
    return ScreenMesh(vertices, faces, projected_uv(vertices, faces), True)


def _mean_plane(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, right, up) of a mesh's mean plane: n the area-weighted normal, toward the room's centre."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
    if np.linalg.norm(n) < 1e-12:
        n = _FRONT * -1.0
    n = n / np.linalg.norm(n)
    room = 0.5 * (np.asarray(VIEW_BOX[0]) + np.asarray(VIEW_BOX[1]))
    if (room - vertices.mean(axis=0)) @ n < 0:
        n = -n
    up = _UP - (_UP @ n) * n
    up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.cross(n, _RIGHT)
    return n, np.cross(up, n), up


def projected_uv(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(u, v) of each vertex: the orthographic projection onto the mesh's mean plane, filling [0, 1]^2."""
    _n, right, up = _mean_plane(vertices, faces)
    q = np.stack([vertices @ right, vertices @ up], axis=1)
    lo, hi = q.min(axis=0), q.max(axis=0)
    return (q - lo) / np.where(hi - lo > 1e-12, hi - lo, 1.0)


def mesh_point_map(mesh: ScreenMesh, size: tuple[int, int],
                   region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0)) -> np.ndarray:  # fmt: skip
    """The surface point (H, W, 3) of each pixel centre (row 0 the bottom row), NaN on no triangle."""
    w, h = size
    x0, y0, x1, y1 = region
    out = np.full((h, w, 3), np.nan)
    px = (mesh.uv[:, 0] - x0) / (x1 - x0) * w - 0.5  # pixel-centre coordinates of each vertex
    py = (mesh.uv[:, 1] - y0) / (y1 - y0) * h - 0.5
    for f in mesh.faces:
        xa, ya = px[f], py[f]
        c0, c1 = max(int(math.ceil(xa.min())), 0), min(int(math.floor(xa.max())), w - 1)
        r0, r1 = max(int(math.ceil(ya.min())), 0), min(int(math.floor(ya.max())), h - 1)
        if c0 > c1 or r0 > r1:
            continue
        det = (xa[1] - xa[0]) * (ya[2] - ya[0]) - (xa[2] - xa[0]) * (ya[1] - ya[0])
        if abs(det) < 1e-12:
            continue
        gx, gy = np.meshgrid(np.arange(c0, c1 + 1, dtype=np.float64), np.arange(r0, r1 + 1, dtype=np.float64))
        b1 = ((gx - xa[0]) * (ya[2] - ya[0]) - (xa[2] - xa[0]) * (gy - ya[0])) / det
        b2 = ((xa[1] - xa[0]) * (gy - ya[0]) - (gx - xa[0]) * (ya[1] - ya[0])) / det
        b0 = 1.0 - b1 - b2
        inside = (b0 >= -1e-9) & (b1 >= -1e-9) & (b2 >= -1e-9)
        if not inside.any():
            continue
        v = mesh.vertices[f]
        pts = b0[..., None] * v[0] + b1[..., None] * v[1] + b2[..., None] * v[2]
        block = out[r0:r1 + 1, c0:c1 + 1]
        block[inside] = pts[inside]
    return out


# --------------------------------------------------------------------------------------------
# What a wall's pixels show
# --------------------------------------------------------------------------------------------


def point_map(s: Surface, size: tuple[int, int], region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0),
              mesh: ScreenMesh | None = None) -> np.ndarray:  # fmt: skip
    """The surface point (H, W, 3) of each pixel centre of an output of ``size`` showing
    ``region`` of the wall (row 0 the bottom row); NaN where a mesh has no triangle."""
    if isinstance(s, MeshSurface):
        return mesh_point_map(mesh or read_screen_mesh(s.path), size, region)
    u, v = pixel_uv(size, region)
    return surface_points(s, u, v)


def proxy_corners(s: Surface, mesh: ScreenMesh | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A planar rectangle (pa, pb, pc, as seen from inside) standing for the surface where a
    wall's plane is asked for (the preview, the head-outside check, `cave check`): the plane
    touching the surface at its centre (u = v = 0.5), facing inward, spanning the surface's extent."""
    if isinstance(s, MeshSurface):
        m = mesh or read_screen_mesh(s.path)
        n, right, up = _mean_plane(m.vertices, m.faces)
        pts = m.vertices
        depth = float((pts @ n).min())
    else:
        u, v = np.meshgrid(np.linspace(0.0, 1.0, 33), np.linspace(0.0, 1.0, 33))
        pts = surface_points(s, u, v).reshape(-1, 3)
        centre = surface_points(s, np.array(0.5), np.array(0.5))
        du = surface_points(s, np.array(0.51), np.array(0.5)) - surface_points(s, np.array(0.49), np.array(0.5))
        dv = surface_points(s, np.array(0.5), np.array(0.51)) - surface_points(s, np.array(0.5), np.array(0.49))
        right = du / np.linalg.norm(du)
        up = dv - (dv @ right) * right
        up = up / np.linalg.norm(up)
        n = np.cross(right, up)
        depth = float(centre @ n)
        depth = min(depth, float((pts @ n).min()))
    x, y = pts @ right, pts @ up
    o = depth * n
    pa = o + x.min() * right + y.min() * up
    return pa, o + x.max() * right + y.min() * up, o + x.min() * right + y.max() * up


def _rect(name: str, corners: np.ndarray, right: np.ndarray, n: np.ndarray, density: float,
          margin: tuple[float, float]) -> Facet:  # fmt: skip
    """The rectangle in the plane (normal n toward the viewer, rows along ``right``) bounding
    ``corners``, widened by the fractions ``margin`` (along right, along up) of its size on each side."""
    up = np.cross(n, right)
    o = corners.mean(axis=0)
    o = o - ((o - corners[0]) @ n) * n
    x, y = (corners - o) @ right, (corners - o) @ up
    mx, my = margin[0] * (x.max() - x.min()), margin[1] * (y.max() - y.min())
    x0, x1, y0, y1 = x.min() - mx, x.max() + mx, y.min() - my, y.max() + my
    size = tuple(int(min(MAX_FACET_PX, max(2, math.ceil(extent * density)))) for extent in (x1 - x0, y1 - y0))
    pa = o + x0 * right + y0 * up
    return Facet(name, pa, o + x1 * right + y0 * up, o + x0 * right + y1 * up, (size[0], size[1]))


def facet_splits(s: CylinderSurface | SphereSurface) -> tuple[int, int]:
    """How many facets a parametric surface has along u and along v: a cylinder's chords of at
    most MAX_FACET_DEG (1 along v); a sphere's patches of at most MAX_FACET_DEG, wider where that
    would be more than MAX_FACETS. Facet (i, j) is the one of u in [i/nu, (i+1)/nu] and v in
    [j/nv, (j+1)/nv], in :func:`facets`' order (row by row, v first)."""
    if isinstance(s, CylinderSurface):
        t0, t1 = s.angle_range_deg
        return max(1, math.ceil((t1 - t0) / MAX_FACET_DEG - 1e-9)), 1
    a0, a1 = s.azimuth_range_deg
    e0, e1 = s.elevation_range_deg
    step = MAX_FACET_DEG
    while True:
        ka = max(1, math.ceil((a1 - a0) / step - 1e-9))
        ke = max(1, math.ceil((e1 - e0) / step - 1e-9))
        if ka * ke <= MAX_FACETS:
            return ka, ke
        step += 5.0


def facets(s: Surface, size: tuple[int, int], mesh: ScreenMesh | None = None, oversample: float = 1.0) -> list[Facet]:
    """The planar views a curved wall of output ``size`` is rendered through (module docstring),
    with about the output's pixel density times ``oversample``; their corners do not depend on
    ``size``, only their pixels do."""
    w, h = size
    if isinstance(s, CylinderSurface):
        t0, t1 = s.angle_range_deg
        k = facet_splits(s)[0]
        half = math.radians(0.5 * (t1 - t0) / k)
        a, _f, _s = cylinder_frame(s)
        # pixels per metre on a chord at its centre, from the axis: the output's angular density
        density = oversample * max(w / math.radians(t1 - t0), h * s.radius / (s.height_range[1] - s.height_range[0])) / (
            s.radius * math.cos(half))
        out = []
        for i in range(k):
            us = np.array([i / k, (i + 1) / k, i / k, (i + 1) / k])
            vs = np.array([0.0, 0.0, 1.0, 1.0])
            c = surface_points(s, us, vs)
            right = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
            n = np.cross(right, a)  # toward the axis
            # along the arc the chords meet exactly (1 % for the sampling); up, the sagitta's share
            margin = (0.01, max(0.02, 1.0 - math.cos(half)) + 0.01)
            out.append(_rect(f"f{i}", c, right, n, density, margin))
        return out
    if isinstance(s, SphereSurface):
        a0, a1 = s.azimuth_range_deg
        e0, e1 = s.elevation_range_deg
        ka, ke = facet_splits(s)
        density = oversample * max(w / math.radians(a1 - a0), h / math.radians(e1 - e0)) / s.radius
        out = []
        centre = np.asarray(s.centre, dtype=np.float64)
        for j in range(ke):
            for i in range(ka):
                us = np.array([i / ka, (i + 1) / ka, i / ka, (i + 1) / ka])
                vs = np.array([j / ke, j / ke, (j + 1) / ke, (j + 1) / ke])
                c = surface_points(s, us, vs)
                lower = c[1] - c[0] if np.linalg.norm(c[1] - c[0]) > 1e-9 else c[3] - c[2]
                right = lower / np.linalg.norm(lower)
                mid = c.mean(axis=0)
                n = np.cross(right, c[2] + c[3] - c[0] - c[1])
                n = n - (n @ right) * right
                n = n / np.linalg.norm(n)
                if (centre - mid) @ n < 0:
                    n = -n
                half = math.radians(0.5 * max((a1 - a0) / ka, (e1 - e0) / ke))
                out.append(_rect(f"f{j}_{i}", c, right, n, density * s.radius / max(abs((mid - centre) @ n), 1e-6),
                                 (max(0.02, 1.0 - math.cos(half)) + 0.01,) * 2))  # fmt: skip
        return out
    m = mesh or read_screen_mesh(s.path)
    lo = np.minimum(m.vertices.min(axis=0), VIEW_BOX[0]) - 0.05
    hi = np.maximum(m.vertices.max(axis=0), VIEW_BOX[1]) + 0.05
    room = 0.5 * (np.asarray(VIEW_BOX[0]) + np.asarray(VIEW_BOX[1]))
    dirs = m.vertices - room
    solid = max(1e-6, _solid_angle(m, room))
    pixel_angle = math.sqrt(solid / max(1, w * h))
    out = []
    for axis in range(3):
        for side, value in ((0, lo[axis]), (1, hi[axis])):
            # the faces some vertex's direction leaves the room through
            if not (np.sign(dirs[:, axis]) == (1 if side else -1)).any():
                continue
            n = np.zeros(3)
            n[axis] = -1.0 if side else 1.0  # inward
            up = _UP if axis != 1 else (_FRONT if side == 0 else -_FRONT)
            right = np.cross(up, n)
            a1, a2 = np.nonzero(np.abs(right) > 0.5)[0][0], np.nonzero(np.abs(up) > 0.5)[0][0]
            corners = []
            for x in (lo[a1], hi[a1]):
                for y in (lo[a2], hi[a2]):
                    p = np.zeros(3)
                    p[axis], p[a1], p[a2] = value, x, y
                    corners.append(p)
            dist = abs(value - room[axis])
            out.append(_rect(f"{'xyz'[axis]}{'-+'[side]}", np.array(corners), right, n,
                             1.0 / (pixel_angle * max(dist, 0.1)), (0.0, 0.0)))  # fmt: skip
    return out


def _solid_angle(m: ScreenMesh, eye: np.ndarray) -> float:
    """The solid angle (sr) a mesh subtends at ``eye`` (Van Oosterom-Strackee, unsigned per face)."""
    a, b, c = (m.vertices[m.faces[:, k]] - eye for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb + np.einsum(
        "ij,ij->i", b, c) * la  # fmt: skip
    return float(np.abs(2.0 * np.arctan2(num, den)).sum())


def describe(s: Surface, size: tuple[int, int], mesh: ScreenMesh | None = None) -> tuple[str, str, tuple[float, float]]:
    """(type, extent, pixel size at the centre in mm (along u, along v)) of a curved wall of ``size``."""
    w, h = size
    if isinstance(s, MeshSurface):
        m = mesh or read_screen_mesh(s.path)
        lo, hi = m.vertices.min(axis=0), m.vertices.max(axis=0)
        extent = (f"{len(m.faces)} triangles, box {np.round(lo, 3).tolist()}..{np.round(hi, 3).tolist()} m, "
                  f"uv {'computed (orthographic)' if m.computed_uv else 'from the file'}")  # fmt: skip
        pts = mesh_point_map(m, (w, h))
        cy, cx = h // 2, w // 2
        pu = pts[cy, min(cx + 1, w - 1)] - pts[cy, cx]
        pv = pts[min(cy + 1, h - 1), cx] - pts[cy, cx]
        return "mesh", extent, (1e3 * float(np.linalg.norm(pu)), 1e3 * float(np.linalg.norm(pv)))
    if isinstance(s, CylinderSurface):
        t0, t1 = s.angle_range_deg
        h0, h1 = s.height_range
        extent = (f"radius {s.radius:g} m, angle {t0:g}..{t1:g} deg ({t1 - t0:g} deg, arc {math.radians(t1 - t0) * s.radius:.3g} m), "
                  f"height {h0:g}..{h1:g} m")  # fmt: skip
    else:
        a0, a1 = s.azimuth_range_deg
        e0, e1 = s.elevation_range_deg
        extent = f"radius {s.radius:g} m, azimuth {a0:g}..{a1:g} deg, elevation {e0:g}..{e1:g} deg"
    c = surface_points(s, np.array(0.5), np.array(0.5))
    pu = surface_points(s, np.array(0.5 + 1.0 / w), np.array(0.5)) - c
    pv = surface_points(s, np.array(0.5), np.array(0.5 + 1.0 / h)) - c
    return s.kind, extent, (1e3 * float(np.linalg.norm(pu)), 1e3 * float(np.linalg.norm(pv)))


# --------------------------------------------------------------------------------------------
# The alignment grid on the surface
# --------------------------------------------------------------------------------------------

#: The grid on a cylinder: lines every MINOR_M / MAJOR_M metres along the arc (from angle 0) and
#: up the axis (from height 0); on a sphere every MINOR_DEG / MAJOR_DEG degrees of azimuth and
#: elevation; on a mesh every MINOR_M / MAJOR_M of each CAVE axis (as on a planar wall).
MINOR_M, MAJOR_M = 0.25, 1.0
MINOR_DEG, MAJOR_DEG = 10.0, 30.0
MINOR_PX, MAJOR_PX = 1.5, 2.5  # line widths, pixels (cave.projectors.patterns' grid)


def _line_mask(coord: np.ndarray, per_px: np.ndarray, spacing: float, width_px: float) -> np.ndarray:
    """Pixels within ``width_px / 2`` of a multiple of ``spacing`` of ``coord`` (``per_px``: its change per pixel)."""
    c = coord / spacing
    with np.errstate(invalid="ignore", divide="ignore"):
        dist = np.abs(c - np.round(c)) * spacing / per_px
    return np.nan_to_num(dist, nan=np.inf) < width_px / 2


def surface_coordinates(s: CylinderSurface | SphereSurface, u: Any, v: Any) -> tuple[np.ndarray, np.ndarray]:
    """The grid's coordinates of parameters (u, v): a cylinder's arc length from angle 0 and
    height (metres), a sphere's azimuth and elevation (degrees)."""
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    if isinstance(s, CylinderSurface):
        (a0, a1), (b0, b1) = s.angle_range_deg, s.height_range
        return np.radians(a0 + u * (a1 - a0)) * s.radius, b0 + v * (b1 - b0)
    (a0, a1), (b0, b1) = s.azimuth_range_deg, s.elevation_range_deg
    return a0 + u * (a1 - a0), b0 + v * (b1 - b0)


def coordinate_lines(coords: list[np.ndarray], spacing: float, width_px: float) -> np.ndarray:
    """Pixels (an image of each coordinate) within ``width_px / 2`` of a multiple of ``spacing``
    of any of the coordinates; a coordinate's change per pixel from its neighbours (GLSL's fwidth)."""
    mask = np.zeros(coords[0].shape, bool)
    for c in coords:
        if min(c.shape) < 2:
            continue
        per_px = np.abs(np.gradient(c, axis=1)) + np.abs(np.gradient(c, axis=0))
        mask |= _line_mask(c, np.where(per_px > 1e-12, per_px, np.nan), spacing, width_px)
    return mask


def surface_line_mask(s: Surface, size: tuple[int, int], region: tuple[float, float, float, float], spacing: float,
                      width_px: float, mesh: ScreenMesh | None = None) -> np.ndarray:  # fmt: skip
    """Pixels (H, W, rows top to bottom) within ``width_px / 2`` of a grid line every ``spacing``
    of the surface's coordinates (:func:`surface_coordinates`; a mesh's CAVE axes, metres)."""
    if isinstance(s, CylinderSurface | SphereSurface):
        coords = list(surface_coordinates(s, *pixel_uv(size, region)))
    else:
        pts = mesh_point_map(mesh or read_screen_mesh(s.path), size, region)
        coords = [pts[..., k] for k in range(3)]
    return coordinate_lines(coords, spacing, width_px)[::-1]


def surface_grid(s: Surface, size: tuple[int, int], region: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 1.0),
                 mesh: ScreenMesh | None = None) -> np.ndarray:  # fmt: skip
    """The alignment grid of a curved wall's ``region`` at ``size``: RGB uint8, rows top to bottom;
    grey minor lines, white major lines, in surface coordinates (see the constants), so the
    grid is continuous across outputs and walls on one surface."""
    sphere = isinstance(s, SphereSurface)
    minor, major = (MINOR_DEG, MAJOR_DEG) if sphere else (MINOR_M, MAJOR_M)
    img = np.zeros((size[1], size[0], 3), np.uint8)
    img[surface_line_mask(s, size, region, minor, MINOR_PX, mesh)] = 110
    img[surface_line_mask(s, size, region, major, MAJOR_PX, mesh)] = 255
    return img


def distance_to_surface(s: Surface, point: Any, mesh: ScreenMesh | None = None) -> float:
    """Metres from ``point`` to the surface section: to the nearest point of a cylinder's or
    sphere's section with the angles and height (elevation) clamped to its ranges (exact inside
    the ranges, the nearest edge point outside them); to the nearest vertex of a mesh."""
    p = np.asarray(point, dtype=np.float64)
    if isinstance(s, MeshSurface):
        m = mesh or read_screen_mesh(s.path)
        return float(np.linalg.norm(m.vertices - p, axis=1).min())
    with np.errstate(invalid="ignore", divide="ignore"):
        u, v = surface_uv(s, p)
    d = float(np.linalg.norm(surface_points(s, np.clip(u, 0.0, 1.0), np.clip(v, 0.0, 1.0)) - p))
    return d if math.isfinite(d) else float(s.radius)  # a sphere's centre: every direction alike


@functools.lru_cache(maxsize=16)
def cached_screen_mesh(path: str) -> ScreenMesh:
    """:func:`read_screen_mesh`, read once per path (the protector asks every frame)."""
    return read_screen_mesh(path)


def viewpoint(s: Surface) -> np.ndarray:
    """Where a curved wall is expected to be seen from (m): a cylinder's axis at mid height, a
    sphere's centre raised to 1.6 m above the floor where it is lower, else the room's centre."""
    if isinstance(s, CylinderSurface):
        a, _f, _s = cylinder_frame(s)
        return np.asarray(s.axis_point, dtype=np.float64) + 0.5 * (s.height_range[0] + s.height_range[1]) * a
    room = 0.5 * (np.asarray(VIEW_BOX[0]) + np.asarray(VIEW_BOX[1]))
    if isinstance(s, SphereSurface):
        c = np.asarray(s.centre, dtype=np.float64)
        return np.array([c[0], max(c[1], 1.6), c[2]]) if np.linalg.norm(c - room) < s.radius else room
    return room


def home_facets(points: np.ndarray, fs: list[Facet], eye: np.ndarray) -> np.ndarray:
    """Per point (..., 3): the index of the facet that sees it nearest its centre from ``eye``
    (-1 for a NaN point): the resampling pass tries it first (``wall_node.gl.curved``)."""
    p = np.asarray(points, dtype=np.float64)
    best = np.full(p.shape[:-1], -1, dtype=np.int64)
    score = np.full(p.shape[:-1], np.inf)
    d = p - eye
    for k, f in enumerate(fs):
        right, up = f.pb - f.pa, f.pc - f.pa
        n = np.cross(right, up)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = ((f.pa - eye) @ n) / (d @ n)
            hit = eye + t[..., None] * d - f.pa
            a = 2.0 * (hit @ right) / (right @ right) - 1.0
            b = 2.0 * (hit @ up) / (up @ up) - 1.0
            s = np.where(t > 0, np.maximum(np.abs(a), np.abs(b)), np.inf)
        s = np.nan_to_num(s, nan=np.inf)
        better = s < score
        best[better], score[better] = k, s[better]
    return best


def surface_seams(walls: list[tuple[str, Surface]], tol_deg: float = 1e-6) -> list[str]:
    """How the curved walls on one cylinder or sphere meet, one line per pair along u: a seam
    (one's end angle is the other's start), an overlap or a gap (degrees of arc), for walls of
    the same axis (or centre), radius and height (or elevation) range."""
    lines = []
    for i, (na, a) in enumerate(walls):
        for nb, b in walls[i + 1:]:
            if type(a) is not type(b) or isinstance(a, MeshSurface) or isinstance(b, MeshSurface):
                continue
            if isinstance(a, CylinderSurface) and isinstance(b, CylinderSurface):
                same = (np.allclose(a.axis_point, b.axis_point) and np.allclose(cylinder_frame(a)[0], cylinder_frame(b)[0])
                        and math.isclose(a.radius, b.radius) and np.allclose(a.height_range, b.height_range))  # fmt: skip
                ra, rb = a.angle_range_deg, b.angle_range_deg
            elif isinstance(a, SphereSurface) and isinstance(b, SphereSurface):
                same = (np.allclose(a.centre, b.centre) and math.isclose(a.radius, b.radius)
                        and np.allclose(a.elevation_range_deg, b.elevation_range_deg))  # fmt: skip
                ra, rb = a.azimuth_range_deg, b.azimuth_range_deg
            else:
                continue
            if not same:
                continue
            for (n0, r0), (n1, r1) in (((na, ra), (nb, rb)), ((nb, rb), (na, ra))):
                d = (r1[0] - r0[1] + 180.0) % 360.0 - 180.0  # the next one's start after this one's end
                if abs(d) <= tol_deg:
                    lines.append(f"{n0}.right = {n1}.left at {r0[1]:g} deg")
                elif -0.5 * (r0[1] - r0[0]) < d < 0:
                    lines.append(f"{n0}.right overlaps {n1}.left by {-d:.3g} deg (from {r1[0]:g} to {r0[1]:g} deg)")
                elif 0 < d < 5.0:
                    lines.append(f"{n0}.right and {n1}.left leave a gap of {d:.3g} deg (from {r0[1]:g} to {r1[0]:g} deg)")
    return lines

