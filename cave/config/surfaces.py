"""``walls[].surface``: a curved screen (:mod:`cave.geometry.curved`, docs/curved-screens.md).

A wall may name a surface, exactly one of::

    surface: {cylinder: {radius: 3, angle_range_deg: [-45, 45], height_range: [0, 2.5]}}   # axis_point, axis_dir optional
    surface: {sphere: {radius: 3, azimuth_range_deg: [-90, 90], elevation_range_deg: [0, 90]}}  # centre optional
    surface: {mesh: screen.obj}                                                             # CAVE metres

and then may leave ``corners`` out: they become the plane touching the surface at its centre
(:func:`cave.geometry.curved.proxy_corners`), which stands for the wall where a plane is asked
for (the preview, the head-outside check). A curved wall takes no part in the planar walls'
rules (facing the centre, seams). An output of a curved wall may name ``surface_points``: a
calibration's grid of the CAVE point each node over its pixels shows (a 3-channel PFM,
:func:`cave.projectors.surface_points.read_point_nodes`), used instead of the surface and region. Every
problem is one line naming its key. Registers its field readers and rules when imported
(:mod:`cave.config.load` imports it).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cave.config.model import Corners, CylinderSurface, MeshSurface, SphereSurface, Wall
from cave.config.reader import Reader, show
from cave.config.sections import _FIELD_WRITERS, _checks, _field, _read_value, _reads, _resolve, read_section
from cave.geometry.curved import (
    SurfaceError,
    check_surface,
    proxy_corners,
    read_screen_mesh,
)
from cave.projectors.surface_points import read_point_nodes

KINDS = {"cylinder": CylinderSurface, "sphere": SphereSurface, "mesh": MeshSurface}
Surface = CylinderSurface | SphereSurface | MeshSurface


def read_surface(r: Reader, w: dict, p: str, base: Path) -> Surface | None:
    """Exactly one of cylinder, sphere or mesh; a mesh file resolves against the config file's
    folder and is read at load (its problems one line each, like every key's)."""
    raw = w.get("surface")
    if raw is None:
        return None
    where = f"{p}.surface"
    m = r.mapping(raw, where, tuple(KINDS))
    given = [k for k in KINDS if k in m]
    if len(given) != 1:
        if isinstance(raw, dict) and (given or all(k in KINDS for k in raw)):
            r.error(where, f"expected exactly one of cylinder, sphere or mesh, got {show(raw)}")
        return None
    kind = given[0]
    if kind == "mesh":
        text = r.string(m, "mesh", where)
        if not text:
            r.error(f"{where}.mesh", "expected a mesh file (CAVE metres)")
            return None
        path = _resolve(base, text)
        try:
            read_screen_mesh(path)
        except SurfaceError as exc:
            r.error(f"{where}.mesh", str(exc))
        return MeshSurface(path)
    before = len(r.errors)
    surface = read_section(r, m, kind, f"{where}.{kind}", KINDS[kind], base)
    if len(r.errors) == before:
        try:
            check_surface(surface)
        except SurfaceError as exc:
            key, _, text = str(exc).partition(": ")
            r.error(f"{where}.{kind}.{key}", text)
    return surface


_reads(Wall, "surface")(read_surface)


@_reads(Wall, "corners")
def _read_corners(r: Reader, w: dict, p: str, base: Path) -> Corners:
    """May be left out on a curved wall (``surface``): then the plane touching the surface at its
    centre, facing inward and spanning it, which stands for the wall where a plane is asked for."""
    if "corners" not in w and w.get("surface") is not None:
        quiet = Reader()  # the surface's own problems are reported by its reader
        surface = read_surface(quiet, w, p, base)
        if surface is not None and not quiet.errors:
            pa, pb, pc = (tuple(float(x) for x in c) for c in proxy_corners(surface))
            return Corners(pa, pb, pc)  # type: ignore[arg-type]
        return Corners((0.0, 0.0, -1.0), (1.0, 0.0, -1.0), (0.0, 1.0, -1.0))  # unusable: reported by surface
    return _read_value(r, w, p, _field(Wall, "corners"), Corners, base)


def write_surface(value: Surface | None) -> Any:
    """The YAML form of a surface: ``{cylinder: {...}}``, ``{sphere: {...}}``, ``{mesh: PATH}``, or None."""
    if value is None:
        return None
    if isinstance(value, MeshSurface):
        return {"mesh": value.path}
    fields = {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(value).items()}
    return {value.kind: fields}


_FIELD_WRITERS[(Wall, "surface")] = write_surface


@_checks(Wall)
def _check_surface_points(r: Reader, wall: Wall, p: str) -> None:
    """``outputs[].surface_points``: on a curved wall only, a grid of points (a 3-channel PFM)."""
    for i, out in enumerate(wall.outputs):
        if not out.surface_points:
            continue
        where = f"{p}.outputs[{i}].surface_points"
        if wall.surface is None:
            r.error(where, "a grid of surface points is for a curved wall: give the wall a surface "
                    "(docs/curved-screens.md), or leave it out")  # fmt: skip
            continue
        try:
            read_point_nodes(out.surface_points)
        except SurfaceError as exc:
            r.error(where, str(exc))
