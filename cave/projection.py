"""Off-axis (generalized perspective) projection for a tracked eye and a fixed screen.

After Robert Kooima, "Generalized Perspective Projection" (2008). Conventions are those of
:mod:`cave.screens` (CAVE frame, metres, corners ``pa``, ``pb``, ``pc``) and OpenGL's column
vectors: a point ``p`` in the CAVE frame reaches clip space as ``projection @ view @ p``.

* ``view = M^T @ T(-eye)``: translate the eye to the origin, then rotate the screen basis
  (right, up, normal) onto the axes. Its translation column carries the eye position, so for
  large coordinates compose ``view @ model`` in float64 and cast the product (see
  :func:`eye_relative_mvp`); that keeps sub-pixel precision after the cast to float32.
* ``projection`` is the asymmetric ``glFrustum(l, r, b, t, near, far)`` with the extents
  scaled from the screen to the near plane.

The eye must be in front of the screen (on the side its normal points to) by at least
``min_distance`` (default 1 mm). On the plane, behind it, or closer than that, the frustum is
undefined or degenerate (the extents grow as 1/d): :func:`off_axis` raises
:class:`EyeOnScreenError` or :class:`EyeBehindScreenError` instead of returning huge or
non-finite numbers. A wall handles that with :class:`FrustumTracker`, which keeps the last
good frustum and says it did so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError
from cave.screens import ScreenBasis, screen_basis

#: Eyes closer to the screen plane than this (metres) get no new frustum.
MIN_EYE_DISTANCE = 1e-3


class FrustumError(CaveError, ValueError):
    """No frustum can be built for this eye and screen."""


class EyeOnScreenError(FrustumError):
    """The eye is on the screen plane or within ``min_distance`` of it."""


class EyeBehindScreenError(FrustumError):
    """The eye is behind the screen (the side away from its normal)."""


def frustum_matrix(left, right, bottom, top, near, far) -> np.ndarray:
    """OpenGL's ``glFrustum`` matrix (float64) for column vectors."""
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * near / (right - left)
    m[1, 1] = 2.0 * near / (top - bottom)
    m[0, 2] = (right + left) / (right - left)
    m[1, 2] = (top + bottom) / (top - bottom)
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def eye_distance(pa, pb, pc, eye) -> float:
    """Signed distance (m) of the eye from the screen plane, positive in front."""
    basis = screen_basis(pa, pb, pc)
    return float((np.asarray(eye, dtype=np.float64) - basis.pa) @ basis.normal)


def off_axis(pa, pb, pc, eye, near: float, far: float, min_distance: float = MIN_EYE_DISTANCE):
    """Projection and view matrices (4x4 float64, column vectors) for ``eye`` and a screen.

    ``near`` and ``far`` are distances along the screen normal from the eye (metres).
    Raises :class:`EyeOnScreenError` / :class:`EyeBehindScreenError` for an eye that is not at
    least ``min_distance`` in front of the screen, and :class:`FrustumError` for non-finite
    input or a bad near/far pair. Corners out of square within 1 mm are orthogonalised.
    """
    return off_axis_basis(screen_basis(pa, pb, pc), eye, near, far, min_distance)


def off_axis_basis(basis: ScreenBasis, eye, near: float, far: float, min_distance: float = MIN_EYE_DISTANCE):
    """:func:`off_axis` for a screen basis computed once (a wall's screen does not move)."""
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    if not np.isfinite(eye).all():
        raise FrustumError(f"eye position is not finite: {eye.tolist()}")
    if not (np.isfinite(near) and np.isfinite(far) and 0.0 < near < far):
        raise FrustumError(f"need 0 < near < far, got near={near}, far={far}")
    vr, vu, vn = basis.right, basis.up, basis.normal
    # Screen corners relative to the eye, on the orthogonalised rectangle.
    va = basis.pa - eye
    vb = va + vr * basis.width
    vc = va + vu * basis.height
    d = -float(va @ vn)
    if d < min_distance:
        if d <= -min_distance:
            raise EyeBehindScreenError(f"eye is {-d:.6g} m behind the screen")
        raise EyeOnScreenError(f"eye is {d:.3g} m from the screen plane (minimum {min_distance:g} m)")
    scale = near / d
    left = float(vr @ va) * scale
    right = float(vr @ vb) * scale
    bottom = float(vu @ va) * scale
    top = float(vu @ vc) * scale
    projection = frustum_matrix(left, right, bottom, top, near, far)
    rotation = np.eye(4)
    rotation[0, :3], rotation[1, :3], rotation[2, :3] = vr, vu, vn
    translation = np.eye(4)
    translation[:3, 3] = -eye
    return projection, rotation @ translation


def eye_relative_mvp(projection, view, model) -> np.ndarray:
    """``projection @ view @ model`` composed in float64, then cast to float32 for GL."""
    return (np.asarray(projection) @ (np.asarray(view) @ np.asarray(model))).astype(np.float32)


@dataclass(frozen=True)
class FrustumResult:
    projection: np.ndarray
    view: np.ndarray
    fresh: bool  # False: the eye was unusable and this is the last good frustum
    reason: str = ""


class FrustumTracker:
    """Per wall and eye: the newest usable frustum, kept when the eye becomes unusable.

    Before any good frustum exists the fallback is the frustum from a default eye 1.2 m in
    front of the screen centre, so a wall always has something finite to draw with.
    """

    def __init__(self, pa, pb, pc, near: float, far: float):
        self.basis = screen_basis(pa, pb, pc)
        self.near, self.far = near, far
        default_eye = self.basis.centre + self.basis.normal * 1.2
        self._last = off_axis_basis(self.basis, default_eye, near, far)
        self.rejected = 0

    def update(self, eye) -> FrustumResult:
        try:
            self._last = off_axis_basis(self.basis, eye, self.near, self.far)
        except FrustumError as exc:
            self.rejected += 1
            return FrustumResult(self._last[0], self._last[1], False, str(exc))
        return FrustumResult(self._last[0], self._last[1], True)


def frustum_planes(projection, view) -> np.ndarray:
    """The six clip planes (a, b, c, d), normalised, of ``projection @ view`` in world space.

    A point p is inside when ``planes[:, :3] @ p + planes[:, 3] >= 0`` for all six
    (Gribb & Hartmann's plane extraction).
    """
    m = np.asarray(projection) @ np.asarray(view)
    planes = np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def sphere_visible(planes: np.ndarray, centre, radius: float) -> bool:
    """Whether a bounding sphere touches the frustum given by :func:`frustum_planes`."""
    distances = planes[:, :3] @ np.asarray(centre, dtype=np.float64) + planes[:, 3]
    return bool((distances >= -radius).all())
