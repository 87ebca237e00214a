"""Where a point is relative to the CAVE's walls: inside, on a wall's plane, behind it, or out.

Pure geometry in the CAVE frame (metres; conventions of :mod:`cave.screens`). The CAVE's
inside is bounded by two kinds of constraint, each a signed distance that is positive inside:

* ``plane``: for every wall, the distance along its normal, which points into the CAVE (toward
  the viewer). On the plane or behind it (below ``MIN_EYE_DISTANCE``) that wall has no
  frustum for the point: :func:`cave.projection.off_axis` refuses it.
* ``extent``: for every wall's right and up axes, how far the point lies within the span of
  *all* the walls' corners along that axis. For a box CAVE this closes the open side and the
  top; a single wall gets the prism in front of it. The spans contain the convex hull of the
  corners, so a point inside the walls is never called out.

:func:`locate` gives every constraint's distance and the worst one; :func:`is_outside` says
whether that is reportable: some point on or behind a wall's plane (always: that wall freezes),
or beyond an extent by more than ``margin`` (``config.viewer.outside_margin``, default 0.3 m,
for a head leaning out of the open side). Distances are finite for every finite point (they
are computed without squaring coordinates and clipped to the float64 range).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from cave.projection import MIN_EYE_DISTANCE
from cave.screens import ScreenBasis

_BIG = sys.float_info.max


@dataclass(frozen=True)
class Constraint:
    """One side of the CAVE's inside: ``distance(p) = (p - origin) . axis + offset`` >= 0."""

    wall: str
    kind: str  # "plane" or "extent"
    side: str  # "plane", or which edge of the wall this extent limit lies beyond
    origin: np.ndarray
    axis: np.ndarray  # unit vector, pointing inside

    def distance(self, point: np.ndarray) -> float:
        with np.errstate(over="ignore", invalid="ignore"):
            v = np.clip(point - self.origin, -_BIG, _BIG)  # a difference that overflows saturates
        return _signed(v, self.axis)


def _signed(v: np.ndarray, axis: np.ndarray) -> float:
    """``v . axis`` for a finite ``v`` and a unit axis: scaled first, so it cannot overflow."""
    biggest = float(np.abs(v).max())
    if biggest == 0.0:
        return 0.0
    return float(np.clip(biggest * float((v / biggest) @ axis), -_BIG, _BIG))


@dataclass(frozen=True)
class Location:
    """Where a point is: its distance to every constraint, and the worst (smallest) one."""

    point: tuple[float, float, float]
    distances: tuple[tuple[Constraint, float], ...]

    @property
    def worst(self) -> tuple[Constraint, float]:
        return min(self.distances, key=lambda cd: cd[1])

    def plane_distances(self) -> dict[str, float]:
        """Distance (m, positive in front) of the point from every wall's plane."""
        return {c.wall: d for c, d in self.distances if c.kind == "plane"}

    def nearest_plane(self) -> tuple[str, float]:
        """The wall whose plane the point is closest to (or farthest behind), and the distance."""
        return min(self.plane_distances().items(), key=lambda wd: wd[1])


def constraints(walls: list[tuple[str, ScreenBasis]]) -> list[Constraint]:
    """The planes and extents of the walls ``[(name, basis), ...]`` (see the module docstring)."""
    corners = np.array([c for _, b in walls for c in (b.pa, b.pa + b.right * b.width, b.pa + b.up * b.height, b.pd)])
    out = []
    for name, b in walls:
        out.append(Constraint(name, "plane", "plane", b.pa, b.normal))
        for axis, low, high in ((b.right, "left", "right"), (b.up, "bottom", "top")):
            span = (corners - b.pa) @ axis
            out.append(Constraint(name, "extent", low, b.pa + axis * span.min(), axis))
            out.append(Constraint(name, "extent", high, b.pa + axis * span.max(), -axis))
    return out


def locate(point, cave: list[Constraint]) -> Location:
    """Every constraint's signed distance (m, positive inside) for a finite point."""
    p = np.asarray(point, dtype=np.float64).reshape(3)
    if not np.isfinite(p).all():
        raise ValueError(f"cannot locate the non-finite point {p.tolist()}")
    return Location(tuple(float(x) for x in p), tuple((c, c.distance(p)) for c in cave))


def is_outside(location: Location, margin: float, min_distance: float = MIN_EYE_DISTANCE) -> bool:
    """On or behind some wall's plane, or beyond the walls' extent by more than ``margin``."""
    for c, d in location.distances:
        if (c.kind == "plane" and d < min_distance) or (c.kind == "extent" and d < -margin):
            return True
    return False


def describe(location: Location, what: str = "head") -> tuple[str, str, float]:
    """(wall, one line saying where the point is, how far out in metres) for a report."""
    plane_wall, plane_d = location.nearest_plane()
    pos = "(" + ", ".join(f"{x:.3g}" for x in location.point) + ")"
    if plane_d < MIN_EYE_DISTANCE:
        if plane_d <= -MIN_EYE_DISTANCE:
            return plane_wall, f"{what} at {pos} m is {-plane_d:.3g} m behind wall '{plane_wall}'", -plane_d
        return plane_wall, f"{what} at {pos} m is on the plane of wall '{plane_wall}'", -plane_d
    c, d = min(((c, d) for c, d in location.distances if c.kind == "extent"), key=lambda cd: cd[1])
    edge = {"left": "left edge", "right": "right edge", "bottom": "bottom edge", "top": "top edge"}[c.side]
    return c.wall, f"{what} at {pos} m is {-d:.3g} m outside the CAVE, past the {edge} of wall '{c.wall}'", -d
