"""Regions of a wall's screen and their frusta: the sub-screen an output shows, its crop, coverage.

A **region** is ``(x0, y0, x1, y1)``: a sub-rectangle of a wall's screen as fractions of the
wall's width and height, origin at the wall's lower-left corner (``pa``), x along the wall's
right axis, y along its up axis (as seen from inside the CAVE). ``(0, 0, 1, 1)`` is the whole
wall. Its corners are a sub-screen, so its off-axis frustum is Kooima's frustum of those corners
(:func:`region_frustum`); since it shares the wall's view matrix it is also the wall's projection
followed by a 2D crop of clip space (:func:`crop_matrix`), which the renderer uses. The other
conventions of a wall's outputs are in :mod:`cave.projectors`.
"""


import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError
from cave.geometry.projection import off_axis_basis
from cave.geometry.screens import ScreenBasis, screen_basis

Region = tuple[float, float, float, float]
FULL: Region = (0.0, 0.0, 1.0, 1.0)
#: Region edges closer than this (fraction) to the wall's border are on it.
EDGE_TOLERANCE = 1e-6


class WarpError(CaveError, ValueError):
    """A region, warp, mesh file or blend mask that cannot be used."""


def check_region(region: Sequence[float]) -> Region:
    """``region`` as four floats, or :class:`WarpError` unless 0 <= x0 < x1 <= 1 (and y)."""
    try:
        x0, y0, x1, y1 = (float(v) for v in region)
    except (TypeError, ValueError):
        raise WarpError(f"a region is four numbers x0, y0, x1, y1, got {region!r}") from None
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise WarpError(f"region {[x0, y0, x1, y1]} is not finite")
    if not (x0 < x1 and y0 < y1):
        raise WarpError(f"region {[x0, y0, x1, y1]} is empty: need x0 < x1 and y0 < y1")
    return (x0, y0, x1, y1)


def region_corners(basis: ScreenBasis, region: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sub-screen's corners ``pa``, ``pb``, ``pc`` (m, CAVE frame) of ``region`` of a wall."""
    x0, y0, x1, y1 = check_region(region)
    right, up = basis.right * basis.width, basis.up * basis.height
    pa = basis.pa + x0 * right + y0 * up
    return pa, basis.pa + x1 * right + y0 * up, basis.pa + x0 * right + y1 * up


def region_basis(basis: ScreenBasis, region: Sequence[float]) -> ScreenBasis:
    """The screen basis of a region (same axes as the wall, its own size and corners)."""
    return screen_basis(*region_corners(basis, region))


def region_frustum(basis: ScreenBasis, region: Sequence[float], eye, near: float, far: float):
    """Projection and view (4x4 float64) of the off-axis frustum of ``region`` for ``eye``."""
    return off_axis_basis(region_basis(basis, region), eye, near, far)


def crop_matrix(region: Sequence[float]) -> np.ndarray:
    """The clip-space crop ``C`` with ``C @ P_wall`` the projection of ``region`` (same view).

    x_ndc in the region's [-1, 1] is ``(x_ndc_wall - (x0 + x1 - 1)) / (x1 - x0)``; in clip space
    (before the divide by w) that is ``x' = a x + b w``.
    """
    x0, y0, x1, y1 = check_region(region)
    c = np.eye(4)
    c[0, 0], c[0, 3] = 1.0 / (x1 - x0), -(x0 + x1 - 1.0) / (x1 - x0)
    c[1, 1], c[1, 3] = 1.0 / (y1 - y0), -(y0 + y1 - 1.0) / (y1 - y0)
    return c


def region_size(region: Sequence[float], resolution: tuple[int, int]) -> tuple[int, int]:
    """The pixels of ``region`` at the wall's ``resolution`` (rounded, at least 1x1)."""
    x0, y0, x1, y1 = check_region(region)
    return (max(1, round((x1 - x0) * resolution[0])), max(1, round((y1 - y0) * resolution[1])))


def region_from_metres(basis: ScreenBasis, lower_left_m: Sequence[float], size_m: Sequence[float]) -> Region:
    """A region given in metres along the wall (from its lower-left corner) as fractions."""
    return check_region((lower_left_m[0] / basis.width, lower_left_m[1] / basis.height,
                         (lower_left_m[0] + size_m[0]) / basis.width,
                         (lower_left_m[1] + size_m[1]) / basis.height))  # fmt: skip


@dataclass(frozen=True)
class Coverage:
    """How a wall's output regions cover it: area fractions, the parts outside, the overlaps."""

    uncovered: float  # fraction of the wall no region covers
    outside: tuple[int, ...]  # indices of regions that reach beyond the wall
    overlaps: tuple[tuple[int, int, Region], ...]  # (i, j, the intersection) for i < j


def intersect(a: Sequence[float], b: Sequence[float]) -> Region | None:
    """The intersection of two regions, or None when they share no area."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[2], b[2]), min(a[3], b[3])
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None


def coverage(regions: Sequence[Sequence[float]]) -> Coverage:
    """The wall area left uncovered (exact, by the regions' edge grid), outsiders and overlaps."""
    regions = [check_region(r) for r in regions]
    outside = tuple(i for i, r in enumerate(regions)
                    if r[0] < -EDGE_TOLERANCE or r[1] < -EDGE_TOLERANCE or r[2] > 1 + EDGE_TOLERANCE
                    or r[3] > 1 + EDGE_TOLERANCE)  # fmt: skip
    xs = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[0], r[2]))})
    ys = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[1], r[3]))})
    uncovered = 0.0
    for xa, xb in zip(xs, xs[1:]):
        for ya, yb in zip(ys, ys[1:]):
            cx, cy = 0.5 * (xa + xb), 0.5 * (ya + yb)
            if not any(r[0] <= cx <= r[2] and r[1] <= cy <= r[3] for r in regions):
                uncovered += (xb - xa) * (yb - ya)
    overlaps = []
    for i, a in enumerate(regions):
        for j in range(i + 1, len(regions)):
            both = intersect(a, regions[j])
            if both is not None:
                overlaps.append((i, j, both))
    return Coverage(uncovered, outside, tuple(overlaps))


def uncovered_box(regions: Sequence[Sequence[float]]) -> Region:
    """The bounding box (wall fractions) of the parts of the wall no region covers (FULL if none)."""
    regions = [check_region(r) for r in regions]
    xs = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[0], r[2]))})
    ys = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[1], r[3]))})
    cells = [(xa, ya, xb, yb) for xa, xb in zip(xs, xs[1:]) for ya, yb in zip(ys, ys[1:])
             if not any(r[0] <= 0.5 * (xa + xb) <= r[2] and r[1] <= 0.5 * (ya + yb) <= r[3] for r in regions)]  # fmt: skip
    if not cells:
        return FULL
    return (min(c[0] for c in cells), min(c[1] for c in cells), max(c[2] for c in cells), max(c[3] for c in cells))
