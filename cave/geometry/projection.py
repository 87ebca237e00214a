"""Off-axis (generalized perspective) projection for a tracked eye and a fixed screen.

After Robert Kooima, "Generalized Perspective Projection" (2008). Conventions are those of
:mod:`cave.geometry.screens` (CAVE frame, metres, corners ``pa``, ``pb``, ``pc``) and OpenGL's column
vectors: a point ``p`` in the CAVE frame reaches clip space as ``projection @ view @ p``.

* ``view = M^T @ T(-eye)``: translate the eye to the origin, then rotate the screen basis
  (right, up, normal) onto the axes. Its translation column carries the eye position, so for
  large coordinates compose ``view @ model`` in float64 and cast the product (see
  :func:`eye_relative_mvp`); that keeps sub-pixel precision after the cast to float32.
* ``projection`` is the asymmetric ``glFrustum(l, r, b, t, near, far)`` with the extents
  scaled from the screen to the near plane.
* Depth: the renderer swaps the depth row for reversed-Z with no far plane
  (:func:`reversed_infinite`, depth = near / distance, for a float32 buffer and
  ``GL_ZERO_TO_ONE``) or, on a GL without clip control, for a range fitted to the visible
  objects (:func:`with_depth_range`); :func:`fit_depth_range` fits near (and far) to an eye's
  visible bounding spheres, the near plane never nearer than ``MIN_NEAR_M`` (1 mm).

The eye must be in front of the screen (on the side its normal points to) by at least
``min_distance`` (default 1 mm). On the plane, behind it, or closer than that, the frustum is
undefined or degenerate (the extents grow as 1/d): :func:`off_axis` raises
:class:`EyeOnScreenError` or :class:`EyeBehindScreenError` instead of returning huge or
non-finite numbers. An eye farther than ``MAX_EYE_DISTANCE`` (1e7 m) from the CAVE origin along
any axis is no head but a tracker glitch (and far enough out, the products of its coordinates
leave float32's range, then float64's): :class:`EyeTooFarError`. Every finite eye thus gives either a finite frustum or one of these
errors, all :class:`FrustumError`; nothing divides by zero or overflows (the extents are
built from the screen's width and height, never from differences of far-away corners). A wall
handles the errors with :class:`FrustumTracker`, which keeps the last good frustum (and the eye
it was built for) and says it did so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError
from cave.geometry.screens import ScreenBasis, screen_basis

#: Eyes closer to the screen plane than this (metres) get no new frustum.
MIN_EYE_DISTANCE = 1e-3
#: Eyes farther than this (metres) from the CAVE origin along any axis get no new frustum.
MAX_EYE_DISTANCE = 1e7


class FrustumError(CaveError, ValueError):
    """No frustum can be built for this eye and screen."""


class EyeOnScreenError(FrustumError):
    """The eye is on the screen plane or within ``min_distance`` of it."""


class EyeBehindScreenError(FrustumError):
    """The eye is behind the screen (the side away from its normal)."""


class EyeTooFarError(FrustumError):
    """The eye is farther than ``MAX_EYE_DISTANCE`` from the CAVE origin (a tracker glitch)."""


def frustum_matrix(left, right, bottom, top, near, far) -> np.ndarray:
    """OpenGL's ``glFrustum`` matrix (float64) for column vectors.

    Raises :class:`FrustumError` unless all six are finite, ``left < right``, ``bottom < top``
    and ``0 < near < far`` (and the matrix comes out finite).
    """
    values = (left, right, bottom, top, near, far)
    if not all(math.isfinite(v) for v in values) or not (left < right and bottom < top and 0 < near < far):
        raise FrustumError(f"no frustum for left/right/bottom/top/near/far {values}")
    with np.errstate(over="ignore"):
        m = _frustum(left, right, bottom, top, near, far)
    if not np.isfinite(m).all():
        raise FrustumError(f"frustum for {values} overflows")
    return m


def _frustum(left, right, bottom, top, near, far) -> np.ndarray:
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
    try:
        eye = np.asarray(eye, dtype=np.float64).reshape(3)
    except (TypeError, ValueError):
        raise FrustumError(f"eye position is not three numbers: {eye!r}") from None
    if not np.isfinite(eye).all():
        raise FrustumError(f"eye position is not finite: {eye.tolist()}")
    if not (np.isfinite(near) and np.isfinite(far) and 0.0 < near < far):
        raise FrustumError(f"need 0 < near < far, got near={near}, far={far}")
    far_off = float(np.abs(eye).max())
    if far_off > MAX_EYE_DISTANCE:
        raise EyeTooFarError(
            f"eye at {_fmt(eye)} m is {far_off:.3g} m from the CAVE origin (at most {MAX_EYE_DISTANCE:g} m)"
        )
    vr, vu, vn = basis.right, basis.up, basis.normal
    # The lower-left corner relative to the eye; the other corners are width / height along
    # the orthogonalised rectangle's axes (added after projecting, so nothing cancels).
    va = basis.pa - eye
    d = -float(va @ vn)
    if d < min_distance:
        if d <= -min_distance:
            raise EyeBehindScreenError(f"eye at {_fmt(eye)} m is {-d:.6g} m behind the screen")
        raise EyeOnScreenError(
            f"eye at {_fmt(eye)} m is {d:.3g} m from the screen plane (minimum {min_distance:g} m)"
        )
    scale = near / d
    x_a, y_a = float(vr @ va), float(vu @ va)
    left, right = x_a * scale, (x_a + basis.width) * scale
    bottom, top = y_a * scale, (y_a + basis.height) * scale
    projection = frustum_matrix(left, right, bottom, top, near, far)
    rotation = np.eye(4)
    rotation[0, :3], rotation[1, :3], rotation[2, :3] = vr, vu, vn
    translation = np.eye(4)
    translation[:3, 3] = -eye
    return projection, rotation @ translation


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):.3g}" for x in v) + ")"


#: The nearest the near plane comes to the eye (m): an object nearer than this to the eye is clipped.
MIN_NEAR_M = 1e-3
#: A fixed-point depth buffer (a GL without glClipControl) keeps far / near at most this where the
#: visible objects allow (24 bits then resolve about 1e-4 of the distance at the far plane).
FIXED_POINT_RATIO = 1000.0


def reversed_infinite(projection, near: float) -> np.ndarray:
    """``projection`` (a :func:`frustum_matrix`, float64) with reversed-Z depth and no far plane.

    Its depth row becomes ``(0, 0, 0, near)``: clip ``z = near`` and ``w = -z_eye``, so with
    ``glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)`` a fragment's depth is ``near / distance``
    along the view axis: 1 on the near plane, falling toward 0 at infinity (clear depth 0, depth
    test GREATER). In a float32 depth buffer that keeps about 2^-24 of the distance at every
    distance (floats are dense near 0); nothing beyond the near plane is clipped. The x, y and
    w rows are kept as they are (bit for bit), so the same pixels are covered.
    """
    if not (math.isfinite(near) and near > 0.0):
        raise FrustumError(f"need a finite near > 0, got {near}")
    p = np.array(projection, dtype=np.float64).reshape(4, 4)
    p[2] = (0.0, 0.0, 0.0, near)
    return p


def is_reversed(projection) -> bool:
    """Whether ``projection`` (possibly cropped or folded) has :func:`reversed_infinite`'s depth row."""
    p = np.asarray(projection, dtype=np.float64)
    return bool(p[2, 0] == 0.0 and p[2, 1] == 0.0 and p[2, 2] == 0.0 and p[2, 3] > 0.0)


def with_depth_range(projection, near: float, far: float) -> np.ndarray:
    """``projection`` (a :func:`frustum_matrix`) with the depth row of ``glFrustum(..., near, far)``."""
    if not (math.isfinite(near) and math.isfinite(far) and 0.0 < near < far):
        raise FrustumError(f"need 0 < near < far, got near={near}, far={far}")
    p = np.array(projection, dtype=np.float64).reshape(4, 4)
    p[2] = (0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near))
    return p


@dataclass(frozen=True)
class DepthRange:
    """The near and far distances (m, along the screen normal from the eye) fitted to an eye's objects.

    ``clipped``: indices (into the spheres given) of the objects whose bounding sphere reaches
    nearer to the eye than ``MIN_NEAR_M`` (their nearest part may be clipped). ``fixed_near``: the
    near plane for a fixed-point depth buffer: ``near``, raised toward the farthest visible
    sphere's back over ``FIXED_POINT_RATIO`` but never beyond the nearest visible sphere's front (what is drawn beside the scene, nearer
    than all of it, may be clipped there: the price of 24 bits over a wide range).
    """

    near: float
    far: float
    clipped: tuple[int, ...] = ()
    fixed_near: float = 0.0


def fit_depth_range(view, eye, spheres, near: float, far: float, min_near: float = MIN_NEAR_M) -> DepthRange:
    """The depth range for what ``eye`` sees: per object, bounding spheres ``(centre, radius)``
    (CAVE frame, m): one sphere, or a group (``(K, 3)`` centres, ``(K,)`` radii) that together
    bound it more tightly (its patches: :meth:`wall_node.compute.WallComputer` gives those for an
    object whose one sphere reaches nearer than the near plane, e.g. beads around the viewer).

    ``near``: the configured near distance, the most the near plane may be (so what is drawn
    beside the scene, an application's own meshes, is clipped no nearer than before); it comes
    nearer, down to ``min_near``, where a sphere reaches nearer. ``far``: the configured far
    distance, the least the far plane may be; it goes out to the farthest sphere's back (times
    1 + 1e-3, so that a fixed-point buffer does not round the back onto the far plane). None
    entries are skipped; spheres wholly behind the eye do not count. Distances are along the
    view axis (the screen normal), computed from ``centre - eye`` in float64, so they hold for
    any finite eye and object.
    """
    axis = np.asarray(view, dtype=np.float64)[2, :3]
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    fronts, backs, seen_index = [], [], []
    for i, sphere in enumerate(spheres):
        if sphere is None:
            continue
        centres = np.asarray(sphere[0], dtype=np.float64).reshape(-1, 3)
        radii = np.asarray(sphere[1], dtype=np.float64).reshape(-1)
        with np.errstate(over="ignore", invalid="ignore"):
            ahead = -((centres - eye) @ axis)
            front, back = ahead - radii, ahead + radii
            seen = np.isfinite(front) & np.isfinite(back) & (back > 0.0)  # not behind the eye, not undefined
        if seen.any():
            fronts.append(float(front[seen].min()))
            backs.append(float(back[seen].max()))
            seen_index.append(i)
    if not seen_index:
        return DepthRange(near, far, (), near)
    clipped = tuple(i for i, f in zip(seen_index, fronts) if f < min_near)
    nearest, farthest = max(min(fronts), min_near), max(backs)
    lo, hi = min(near, nearest), max(far, farthest * (1.0 + 1e-3))
    return DepthRange(lo, hi, clipped, max(lo, min(nearest, farthest / FIXED_POINT_RATIO)))


def eye_relative_mvp(projection, view, model) -> np.ndarray:
    """``projection @ view @ model`` composed in float64, then cast to float32 for GL."""
    return (np.asarray(projection) @ (np.asarray(view) @ np.asarray(model))).astype(np.float32)


@dataclass(frozen=True)
class FrustumResult:
    projection: np.ndarray
    view: np.ndarray
    fresh: bool  # False: the eye was unusable and this is the last good frustum
    reason: str = ""
    eye: np.ndarray | None = None  # the eye the frustum was built for (the last good one if kept)
    error: FrustumError | None = None  # why the eye was unusable (None when fresh)


class FrustumTracker:
    """Per wall and eye: the newest usable frustum, kept when the eye becomes unusable.

    Before any good frustum exists the fallback is the frustum from a default eye 1.2 m in
    front of the screen centre, so a wall always has something finite to draw with.
    ``rejected`` counts the unusable eyes.
    """

    def __init__(self, pa, pb, pc, near: float, far: float):
        self.basis = screen_basis(pa, pb, pc)
        self.near, self.far = near, far
        default_eye = self.basis.centre + self.basis.normal * 1.2
        self._last = off_axis_basis(self.basis, default_eye, near, far)
        self._last_eye = default_eye
        self.rejected = 0
        b = self.basis
        # for update_frusta: the basis as plain floats, the rotation (view without the eye), and
        # the clip planes of the last good frustum once computed (None: not yet)
        self._floats = (tuple(b.pa.tolist()), tuple(b.right.tolist()), tuple(b.up.tolist()),
                        tuple(b.normal.tolist()), b.width, b.height)  # fmt: skip
        self._rotation = np.eye(4)
        self._rotation[0, :3], self._rotation[1, :3], self._rotation[2, :3] = b.right, b.up, b.normal
        self._planes: list[list[float]] | None = None

    @property
    def last_eye(self) -> np.ndarray:
        """The eye of the last good frustum (the default eye before the first)."""
        return self._last_eye.copy()

    def update(self, eye) -> FrustumResult:
        """The frustum for ``eye``, or the last good one (``fresh`` False) when the eye is unusable.

        The reference (numpy) path; a wall's frames go through :func:`update_frusta`, which gives
        the same results and also the clip planes."""
        try:
            self._last = off_axis_basis(self.basis, eye, self.near, self.far)
        except FrustumError as exc:
            self.rejected += 1
            return FrustumResult(self._last[0], self._last[1], False, str(exc), self.last_eye, exc)
        self._planes = None
        self._last_eye = np.asarray(eye, dtype=np.float64).reshape(3).copy()
        return FrustumResult(self._last[0], self._last[1], True, "", self.last_eye)

    def _extents(self, eye) -> tuple[np.ndarray, tuple[float, ...]]:
        """(eye as float64 (3,), (left, right, bottom, top)) as :func:`off_axis_basis` computes them, in
        plain floats; raises the FrustumError it raises, with the same text."""
        try:
            eye = np.asarray(eye, dtype=np.float64).reshape(3)
        except (TypeError, ValueError):
            raise FrustumError(f"eye position is not three numbers: {eye!r}") from None
        e0, e1, e2 = e = eye.tolist()
        if not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(e2)):
            raise FrustumError(f"eye position is not finite: {e}")
        near, far = self.near, self.far
        if not (math.isfinite(near) and math.isfinite(far) and 0.0 < near < far):
            raise FrustumError(f"need 0 < near < far, got near={near}, far={far}")
        far_off = max(abs(e0), abs(e1), abs(e2))
        if far_off > MAX_EYE_DISTANCE:
            raise EyeTooFarError(
                f"eye at {_fmt(eye)} m is {far_off:.3g} m from the CAVE origin (at most {MAX_EYE_DISTANCE:g} m)"
            )
        (a0, a1, a2), (r0, r1, r2), (u0, u1, u2), (n0, n1, n2), width, height = self._floats
        v0, v1, v2 = a0 - e0, a1 - e1, a2 - e2  # the lower-left corner relative to the eye
        d = -(v0 * n0 + v1 * n1 + v2 * n2)  # numpy's 3-vector dot sums left to right, as here
        if d < MIN_EYE_DISTANCE:
            if d <= -MIN_EYE_DISTANCE:
                raise EyeBehindScreenError(f"eye at {_fmt(eye)} m is {-d:.6g} m behind the screen")
            raise EyeOnScreenError(
                f"eye at {_fmt(eye)} m is {d:.3g} m from the screen plane (minimum {MIN_EYE_DISTANCE:g} m)"
            )
        scale = near / d
        x_a, y_a = v0 * r0 + v1 * r1 + v2 * r2, v0 * u0 + v1 * u1 + v2 * u2
        left, right = x_a * scale, (x_a + width) * scale
        bottom, top = y_a * scale, (y_a + height) * scale
        values = (left, right, bottom, top, near, far)
        if not all(map(math.isfinite, values)) or not (left < right and bottom < top):
            raise FrustumError(f"no frustum for left/right/bottom/top/near/far {values}")
        return eye, (left, right, bottom, top)


def update_frusta(trackers: list[FrustumTracker], eyes: list) -> tuple[list[FrustumResult], np.ndarray]:
    """``trackers[k].update(eyes[k])`` for every k, and each result's clip planes: the same
    results, bit for bit, as :meth:`FrustumTracker.update` and ``frustum_planes(reversed_infinite(
    result.projection, MIN_NEAR_M), result.view)`` (the sides and the nearest near plane, no far
    plane), as a ``(len(trackers), 6, 4)`` array.

    One pass for all the eyes of a wall: the checks and the extents in plain floats (the same
    operations in the same order as :func:`off_axis_basis`), the two 4x4 products of every eye
    (view = rotation @ translation, clip = projection @ view) as one stacked numpy product each
    (numpy gives each slice of a stacked product the bits of the 2-D product: BLAS rounds a
    4x4 product with fused multiply-adds, which plain floats cannot reproduce), and the planes
    of a kept frustum from the tracker's cache.
    """
    n = len(trackers)
    results: list[FrustumResult | None] = [None] * n
    fresh: list[tuple[int, np.ndarray, list[float]]] = []  # (k, eye, projection row-major)
    for k, (t, eye) in enumerate(zip(trackers, eyes)):
        try:
            e, (left, right, bottom, top) = t._extents(eye)
        except FrustumError as exc:
            t.rejected += 1
            results[k] = FrustumResult(t._last[0], t._last[1], False, str(exc), t.last_eye, exc)
            continue
        near, far = t.near, t.far
        p = [0.0] * 16  # _frustum's matrix, row-major
        p[0] = 2.0 * near / (right - left)
        p[5] = 2.0 * near / (top - bottom)
        p[2] = (right + left) / (right - left)
        p[6] = (top + bottom) / (top - bottom)
        p[10] = -(far + near) / (far - near)
        p[11] = -2.0 * far * near / (far - near)
        p[14] = -1.0
        if not all(map(math.isfinite, p)):
            t.rejected += 1
            error = FrustumError(f"frustum for {(left, right, bottom, top, near, far)} overflows")
            results[k] = FrustumResult(t._last[0], t._last[1], False, str(error), t.last_eye, error)
            continue
        fresh.append((k, e, p))
    if fresh:
        translation: list[float] = []
        for _, e, _ in fresh:
            e0, e1, e2 = e.tolist()
            translation += (1.0, 0.0, 0.0, -e0, 0.0, 1.0, 0.0, -e1, 0.0, 0.0, 1.0, -e2, 0.0, 0.0, 0.0, 1.0)
        rotation = np.array([trackers[k]._rotation for k, _, _ in fresh])
        views = rotation @ np.array(translation).reshape(-1, 4, 4)
        for (k, e, p), view in zip(fresh, views):
            t = trackers[k]
            t._last, t._planes, t._last_eye = (np.array(p).reshape(4, 4), view), None, e.copy()
            results[k] = FrustumResult(t._last[0], view, True, "", t.last_eye)
    need = [t for t in trackers if t._planes is None]
    if need:
        clip = np.array([t._last[0] for t in need])
        clip[:, 2] = (0.0, 0.0, 0.0, MIN_NEAR_M)  # reversed_infinite(projection, MIN_NEAR_M)
        for t, m in zip(need, (clip @ np.array([t._last[1] for t in need])).tolist()):
            t._planes = _planes(m)
    out = np.array([t._planes for t in trackers])
    done = [r for r in results if r is not None]
    assert len(done) == n
    return done, out


def _planes(m: list[list[float]]) -> list[list[float]]:
    """:func:`frustum_planes` of the clip matrix ``m`` (rows as lists), in plain floats: the same
    sums, norms (numpy's sum of the three squares runs left to right) and quotients."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (w0, w1, w2, w3) = m
    raw = ((w0 + a0, w1 + a1, w2 + a2, w3 + a3), (w0 - a0, w1 - a1, w2 - a2, w3 - a3),
           (w0 + b0, w1 + b1, w2 + b2, w3 + b3), (w0 - b0, w1 - b1, w2 - b2, w3 - b3),
           (w0 + c0, w1 + c1, w2 + c2, w3 + c3), (w0 - c0, w1 - c1, w2 - c2, w3 - c3))  # fmt: skip
    if not all(map(math.isfinite, (*raw[0], *raw[1], *raw[2], *raw[3], *raw[4], *raw[5]))):
        raise FrustumError("the frustum has degenerate clip planes")
    out = []
    for x, y, z, d in raw:
        norm = math.sqrt(x * x + y * y + z * z)  # may be inf (then the plane is 0), as numpy's
        if not norm > 0.0:
            raise FrustumError("the frustum has degenerate clip planes")
        out.append([x / norm, y / norm, z / norm, d / norm])
    return out




def frustum_planes(projection, view) -> np.ndarray:
    """The six clip planes (a, b, c, d), normalised, of ``projection @ view`` in world space.

    A point p is inside when ``planes[:, :3] @ p + planes[:, 3] >= 0`` for all six
    (Gribb & Hartmann's plane extraction).
    """
    m = np.asarray(projection) @ np.asarray(view)
    planes = np.stack([m[3] + m[0], m[3] - m[0], m[3] + m[1], m[3] - m[1], m[3] + m[2], m[3] - m[2]])
    norms = np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    if not (np.isfinite(planes).all() and (norms > 0).all()):
        raise FrustumError("the frustum has degenerate clip planes")
    return planes / norms


def sphere_visible(planes: np.ndarray, centre, radius: float) -> bool:
    """Whether a bounding sphere touches the frustum given by :func:`frustum_planes`.

    Defined for every finite centre and radius (a plane distance that overflows keeps its
    sign; one that is undefined, inf - inf, counts as outside); a non-finite centre or radius
    is never visible.
    """
    centre = np.asarray(centre, dtype=np.float64).reshape(3)
    if not (np.isfinite(centre).all() and math.isfinite(radius)):
        return False
    with np.errstate(over="ignore", invalid="ignore"):
        distances = planes[:, :3] @ centre + planes[:, 3]
    return bool(not np.isnan(distances).any() and (distances >= -radius).all())
