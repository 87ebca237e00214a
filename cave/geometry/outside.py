"""Where a point is relative to the CAVE's walls: inside, on a wall's plane, behind it, or out.

Pure geometry in the CAVE frame (metres; conventions of :mod:`cave.geometry.screens`). The CAVE's
inside is bounded by two kinds of constraint, each a signed distance that is positive inside:

* ``plane``: for every wall, the distance along its normal, which points into the CAVE (toward
  the viewer). On the plane or behind it (below ``MIN_EYE_DISTANCE``) that wall has no
  frustum for the point: :func:`cave.geometry.projection.off_axis` refuses it.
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

from cave.geometry.projection import MIN_EYE_DISTANCE
from cave.geometry.screens import ScreenBasis

_BIG = sys.float_info.max


@dataclass(frozen=True)
class Constraint:
    """One side of the CAVE's inside: ``distance(p) = (p - origin) . axis`` >= 0 inside."""

    wall: str
    kind: str  # "plane" or "extent"
    side: str  # "plane", or the edge ("left", "right", "bottom", "top") the limit lies beyond
    origin: np.ndarray
    axis: np.ndarray  # unit vector, pointing inside


class CaveBounds:
    """The constraints of a set of walls, stacked for one vectorised distance per point."""

    def __init__(self, items: list[Constraint]):
        self.items = tuple(items)
        self.origins = np.array([c.origin for c in items], dtype=np.float64).reshape(-1, 3)
        self.axes = np.array([c.axis for c in items], dtype=np.float64).reshape(-1, 3)
        self.planes = np.array([c.kind == "plane" for c in items], dtype=bool)
        self._offsets = np.einsum("ij,ij->i", self.origins, self.axes)

    def distances(self, point: np.ndarray) -> np.ndarray:
        """Signed distance (m, positive inside) of a finite point to every constraint."""
        biggest = float(np.abs(point).max())
        if biggest <= 1e150:  # no product or sum below can overflow
            return self.axes @ point - self._offsets
        # Far out: scale the point first, then clip to the float64 range (the sign is exact).
        scaled = self.axes @ (point / biggest) - self._offsets / biggest
        with np.errstate(over="ignore"):
            return np.clip(scaled * biggest, -_BIG, _BIG)


@dataclass(frozen=True)
class Location:
    """Where a point is: its signed distance (m, positive inside) to every constraint."""

    point: tuple[float, float, float]
    bounds: CaveBounds
    values: np.ndarray  # one per constraint of ``bounds``

    @property
    def distances(self) -> tuple[tuple[Constraint, float], ...]:
        return tuple(zip(self.bounds.items, (float(v) for v in self.values)))

    @property
    def worst(self) -> tuple[Constraint, float]:
        k = int(np.argmin(self.values))
        return self.bounds.items[k], float(self.values[k])

    def plane_distances(self) -> dict[str, float]:
        """Distance (m, positive in front) of the point from every wall's plane."""
        return {c.wall: d for c, d in self.distances if c.kind == "plane"}

    def nearest_plane(self) -> tuple[str, float]:
        """The wall whose plane the point is closest to (or farthest behind), and the distance."""
        k = int(np.flatnonzero(self.bounds.planes)[np.argmin(self.values[self.bounds.planes])])
        return self.bounds.items[k].wall, float(self.values[k])

    def min_plane_distance(self) -> float:
        return float(self.values[self.bounds.planes].min())

    def min_extent_distance(self) -> float:
        extents = self.values[~self.bounds.planes]
        return float(extents.min()) if len(extents) else _BIG


def constraints(walls: list[tuple[str, ScreenBasis]]) -> CaveBounds:
    """The planes and extents of the walls ``[(name, basis), ...]`` (see the module docstring)."""
    corners = np.array([c for _, b in walls for c in (b.pa, b.pa + b.right * b.width, b.pa + b.up * b.height, b.pd)])
    out = []
    for name, b in walls:
        out.append(Constraint(name, "plane", "plane", b.pa, b.normal))
        for axis, low, high in ((b.right, "left", "right"), (b.up, "bottom", "top")):
            span = (corners - b.pa) @ axis
            out.append(Constraint(name, "extent", low, b.pa + axis * span.min(), axis))
            out.append(Constraint(name, "extent", high, b.pa + axis * span.max(), -axis))
    return CaveBounds(out)


def locate(point, cave: CaveBounds) -> Location:
    """Every constraint's signed distance (m, positive inside) for a finite point."""
    p = np.asarray(point, dtype=np.float64).reshape(3)
    if not np.isfinite(p).all():
        raise ValueError(f"cannot locate the non-finite point {p.tolist()}")
    return Location((float(p[0]), float(p[1]), float(p[2])), cave, cave.distances(p))


def is_outside(location: Location, margin: float, min_distance: float = MIN_EYE_DISTANCE) -> bool:
    """On or behind some wall's plane, or beyond the walls' extent by more than ``margin``."""
    return location.min_plane_distance() < min_distance or location.min_extent_distance() < -margin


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
