"""Screen rectangles and the seams between them.

Conventions (shared by every part of cave):

* CAVE frame: metres, right-handed, +y up, origin on the floor at the centre of the CAVE; the
  user faces the front wall, which lies toward -z.
* A screen is given by three corners (Kooima, "Generalized Perspective Projection"):
  lower-left ``pa``, lower-right ``pb`` and upper-left ``pc``. The fourth corner is
  ``pd = pb + pc - pa``. The screen's right axis is ``vr = (pb - pa)/|pb - pa|``, its up axis
  ``vu`` is ``pc - pa`` made orthogonal to ``vr`` and normalised, and its normal
  ``vn = vr x vu`` points out of the screen toward the viewer.

Everything here is float64 numpy and pure: no GL, no sockets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError

#: Corners that are not a rectangle by more than this (metres) are rejected.
RECTANGLE_TOLERANCE_M = 1e-3
#: Corners farther than this (metres) from the CAVE origin along any axis are rejected: a
#: screen there is a typo, and the products of its coordinates would lose the millimetres.
MAX_CORNER_M = 1e6
#: Edges of two walls closer than this (metres, at both ends) form a seam.
SEAM_TOLERANCE_M = 1e-3
#: Edges closer than this (relative to their length) but not a seam are a gap or an overlap.
SEAM_SEARCH_FRACTION = 0.05

EDGE_NAMES = ("bottom", "right", "top", "left")


@dataclass(frozen=True)
class ScreenBasis:
    """An orthonormal screen basis derived from three corners (float64, metres)."""

    pa: np.ndarray
    pb: np.ndarray
    pc: np.ndarray
    right: np.ndarray
    up: np.ndarray
    normal: np.ndarray
    width: float
    height: float
    skew_m: float  # how far pc is from the perpendicular through pa, before orthogonalising

    @property
    def pd(self) -> np.ndarray:
        """The upper-right corner of the orthogonalised rectangle."""
        return self.pa + self.right * self.width + self.up * self.height

    @property
    def centre(self) -> np.ndarray:
        return self.pa + 0.5 * self.right * self.width + 0.5 * self.up * self.height

    def edges(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The four edges as (start, end) pairs, counter-clockwise seen from the viewer."""
        pa, pd = self.pa, self.pd
        pb = self.pa + self.right * self.width
        pc = self.pa + self.up * self.height
        return {"bottom": (pa, pb), "right": (pb, pd), "top": (pd, pc), "left": (pc, pa)}


class ScreenGeometryError(CaveError, ValueError):
    """The three corners do not describe a usable rectangle."""


def screen_basis(pa, pb, pc, tolerance: float = RECTANGLE_TOLERANCE_M) -> ScreenBasis:
    """Build the screen basis of corners ``pa`` (lower-left), ``pb`` (lower-right), ``pc``.

    Corners whose up edge is out of square by at most ``tolerance`` metres are orthogonalised
    (``pc`` is moved onto the perpendicular through ``pa``); beyond that, or for degenerate,
    non-finite or far-away (``MAX_CORNER_M``) corners, :class:`ScreenGeometryError` is raised.
    """
    pa = np.asarray(pa, dtype=np.float64).reshape(3)
    pb = np.asarray(pb, dtype=np.float64).reshape(3)
    pc = np.asarray(pc, dtype=np.float64).reshape(3)
    if not (np.isfinite(pa).all() and np.isfinite(pb).all() and np.isfinite(pc).all()):
        raise ScreenGeometryError("corners are not finite")
    far = max(float(np.abs(c).max()) for c in (pa, pb, pc))
    if far > MAX_CORNER_M:
        raise ScreenGeometryError(f"a corner is {far:.3g} m from the CAVE origin (at most {MAX_CORNER_M:g} m)")
    across = pb - pa
    upward = pc - pa
    width = float(np.linalg.norm(across))
    raw_height = float(np.linalg.norm(upward))
    if width < tolerance or raw_height < tolerance:
        raise ScreenGeometryError(f"degenerate corners: width {width:.6g} m, height {raw_height:.6g} m")
    right = across / width
    along = float(upward @ right)
    up_vec = upward - along * right
    height = float(np.linalg.norm(up_vec))
    if height < tolerance:
        raise ScreenGeometryError("degenerate corners: the three corners are collinear")
    if abs(along) > tolerance:
        raise ScreenGeometryError(
            f"corners are not a rectangle: upper_left is {abs(along) * 1000:.3g} mm off the "
            f"perpendicular through lower_left (tolerance {tolerance * 1000:.3g} mm)"
        )
    up = up_vec / height
    normal = np.cross(right, up)
    return ScreenBasis(pa, pb, pc, right, up, normal, width, height, abs(along))


@dataclass(frozen=True)
class Seam:
    """Two walls meeting along an edge (``angle_deg`` is the angle between their normals)."""

    wall_a: str
    edge_a: str
    wall_b: str
    edge_b: str
    length: float
    angle_deg: float


@dataclass(frozen=True)
class SeamProblem:
    """Two wall edges that nearly meet but leave a gap or overlap beyond the tolerance."""

    wall_a: str
    edge_a: str
    wall_b: str
    edge_b: str
    kind: str  # "gap" or "overlap"
    distance: float  # metres, the larger endpoint mismatch
    index_a: int = 0  # positions of the two walls in the list given to find_seams
    index_b: int = 0

    def message(self) -> str:
        return (
            f"walls '{self.wall_a}' ({self.edge_a} edge) and '{self.wall_b}' ({self.edge_b} edge)"
            f" leave {'an' if self.kind == 'overlap' else 'a'} {self.kind} of {self.distance * 1000:.1f} mm at their shared edge"
            f" (tolerance {SEAM_TOLERANCE_M * 1000:.0f} mm)"
        )


def _edge_mismatch(a0, a1, b0, b1) -> tuple[float, float]:
    """Endpoint mismatch of two segments and the cosine of the angle between them."""
    direct = max(np.linalg.norm(a0 - b0), np.linalg.norm(a1 - b1))
    flipped = max(np.linalg.norm(a0 - b1), np.linalg.norm(a1 - b0))
    da = (a1 - a0) / np.linalg.norm(a1 - a0)
    db = (b1 - b0) / np.linalg.norm(b1 - b0)
    return float(min(direct, flipped)), float(abs(da @ db))


def find_seams(named: list[tuple[str, ScreenBasis]]) -> tuple[list[Seam], list[SeamProblem]]:
    """Seams between every pair of screens, and the edge pairs that nearly meet but do not.

    A nearly-meeting pair (parallel edges whose ends are within ``SEAM_SEARCH_FRACTION`` of the
    edge length) is an *overlap* when one wall's edge lies behind the other wall's plane (or,
    for coplanar walls, inside the other rectangle) and a *gap* otherwise.
    """
    seams: list[Seam] = []
    problems: list[SeamProblem] = []
    for i, (name_a, a) in enumerate(named):
        for j, (name_b, b) in enumerate(named[i + 1 :], start=i + 1):
            for edge_a, (a0, a1) in a.edges().items():
                for edge_b, (b0, b1) in b.edges().items():
                    mismatch, cosine = _edge_mismatch(a0, a1, b0, b1)
                    length = min(np.linalg.norm(a1 - a0), np.linalg.norm(b1 - b0))
                    if cosine < np.cos(np.radians(2.0)):
                        continue
                    if mismatch <= SEAM_TOLERANCE_M:
                        angle = float(np.degrees(np.arccos(np.clip(a.normal @ b.normal, -1, 1))))
                        seams.append(Seam(name_a, edge_a, name_b, edge_b, float(length), angle))
                    elif mismatch <= SEAM_SEARCH_FRACTION * length:
                        kind = _gap_or_overlap(a, b, 0.5 * (b0 + b1))
                        problems.append(SeamProblem(name_a, edge_a, name_b, edge_b, kind, mismatch, i, j))
    return seams, problems


def _gap_or_overlap(a: ScreenBasis, b: ScreenBasis, b_edge_mid: np.ndarray) -> str:
    offset = b_edge_mid - a.pa
    if abs(a.normal @ b.normal) > np.cos(np.radians(2.0)):  # coplanar walls
        x, y = offset @ a.right, offset @ a.up
        inside = -SEAM_TOLERANCE_M < x < a.width + SEAM_TOLERANCE_M and (
            -SEAM_TOLERANCE_M < y < a.height + SEAM_TOLERANCE_M
        )
        return "overlap" if inside else "gap"
    return "overlap" if offset @ a.normal < 0 else "gap"
