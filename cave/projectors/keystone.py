"""Keystone: a homography from four measured corners, and the framebuffer's mirroring.

A **keystone** warp is a 3x3 homography ``H`` (column vectors, homogeneous) with
``[u, v, 1] ~ H @ [s, t, 1]``: where each point of the image is drawn in the framebuffer. It is
made from four measured corners (:func:`homography`, the normalised DLT): the output positions
of the image's lower-left, lower-right, upper-right and upper-left corners. **Mirroring** (rear
projection) flips the framebuffer before the warp: mirror-x maps ``u`` to ``1 - u``, mirror-y
``v`` to ``1 - v``. Output and image coordinates: :mod:`cave.projectors`.
"""


import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from cave.projectors.regions import WarpError


@dataclass(frozen=True)
class Keystone:
    """``outputs[].warp: [[u, v], [u, v], [u, v], [u, v]]``: a keystone warp, the four measured
    corners :func:`keystone` turns into a homography (a variant of the schema's ``Warp``)."""

    #: how the walls.yaml reference (docs/config-reference.md) names this variant's YAML form
    YAML_FORM: ClassVar[str] = "keystone: list of 4 [u, v]"
    corners: tuple[tuple[float, float], ...]  # output positions (fractions, lower-left origin) of the image's lower-left, lower-right, upper-right, upper-left corners

#: The image corners the four measured output corners belong to, in order.
UNIT_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _normaliser(points: np.ndarray) -> np.ndarray:
    """Hartley's similarity: centroid to the origin, mean distance sqrt(2)."""
    centre = points.mean(axis=0)
    spread = np.sqrt(((points - centre) ** 2).sum(axis=1)).mean()
    s = math.sqrt(2.0) / spread
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def homography(src: Sequence[Sequence[float]] | np.ndarray, dst: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """The 3x3 ``H`` with ``dst ~ H @ src`` for four point pairs (normalised DLT, ``H[2, 2] = 1``).

    Raises :class:`WarpError` for non-finite points, or three of either four on one line.
    """
    src_a = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst_a = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    if src_a.shape != (4, 2) or dst_a.shape != (4, 2):
        raise WarpError(f"a homography needs four point pairs, got {len(src_a)} and {len(dst_a)}")
    if not (np.isfinite(src_a).all() and np.isfinite(dst_a).all()):
        raise WarpError("the corners of a homography are not finite")
    for name, pts in (("source", src_a), ("warp", dst_a)):
        _check_quad(pts, name)
    ts, td = _normaliser(src_a), _normaliser(dst_a)
    hs = np.c_[src_a, np.ones(4)] @ ts.T
    hd = np.c_[dst_a, np.ones(4)] @ td.T
    rows = []
    for (x, y, _), (u, v, _) in zip(hs, hd):
        rows.append([-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u])
        rows.append([0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v])
    _, _, vt = np.linalg.svd(np.array(rows))
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(td) @ hn @ ts
    if abs(h[2, 2]) < 1e-12:
        raise WarpError("the corners give a homography that sends the image's origin to infinity")
    return h / h[2, 2]


def _check_quad(pts: np.ndarray, name: str) -> None:
    scale = max(float(np.abs(pts).max()), 1e-12)
    for k in range(4):
        a, b, c = pts[k], pts[(k + 1) % 4], pts[(k + 2) % 4]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(cross) < 1e-9 * scale * scale:
            raise WarpError(f"three of the four {name} corners lie on one line: {pts.tolist()}")


def apply_homography(h: np.ndarray, points) -> np.ndarray:
    """``points`` (..., 2) mapped through ``h``; points sent to infinity become NaN."""
    p = np.asarray(points, dtype=np.float64)
    q = p @ h[:, :2].T + h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = q[..., :2] / q[..., 2:3]
    out[~np.isfinite(out).all(axis=-1)] = np.nan
    return out


#: Keystone corners and warp-map nodes may lie at most this far (fractions) outside [0, 1].
WARP_REACH = 1.0


def keystone(corners: Sequence[Sequence[float]]) -> np.ndarray:
    """The homography image -> output from the measured output corners (LL, LR, UR, UL).

    Raises :class:`WarpError` unless the corners are finite, within :data:`WARP_REACH` of the
    framebuffer, and make a convex quadrilateral in that order (either winding: a mirrored
    image is convex too). A crossed or concave quad has no projective warp that keeps the
    image in one piece: the image's line at infinity would cross it.
    """
    pts = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if pts.shape == (4, 2) and np.isfinite(pts).all():
        if (pts < -WARP_REACH).any() or (pts > 1.0 + WARP_REACH).any():
            raise WarpError(f"keystone corners {pts.tolist()} reach more than {WARP_REACH:g} framebuffer outside "
                            f"[0, 1]; they are fractions of the output's framebuffer")  # fmt: skip
        _check_quad(pts, "warp")
        d = np.roll(pts, -1, axis=0) - pts  # edge k: corner k -> corner k + 1
        turns = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
        if not (all(t > 0 for t in turns) or all(t < 0 for t in turns)):
            raise WarpError(f"keystone corners {pts.tolist()} do not make a convex quadrilateral in the order "
                            "lower-left, lower-right, upper-right, upper-left (crossed or concave)")  # fmt: skip
    return homography(UNIT_CORNERS, corners)


def mirror_matrix(mirror_x: bool, mirror_y: bool) -> np.ndarray:
    """The 3x3 flip of output coordinates applied before the warp."""
    m = np.eye(3)
    if mirror_x:
        m[0, 0], m[0, 2] = -1.0, 1.0
    if mirror_y:
        m[1, 1], m[1, 2] = -1.0, 1.0
    return m


def output_to_image(h: np.ndarray | None, mirror_x: bool = False, mirror_y: bool = False) -> np.ndarray:
    """The 3x3 that maps output coordinates to image coordinates: ``H^-1 @ mirror``."""
    inv = np.eye(3) if h is None else np.linalg.inv(h)
    m = inv @ mirror_matrix(mirror_x, mirror_y)
    return m / m[2, 2] if abs(m[2, 2]) > 1e-12 else m
