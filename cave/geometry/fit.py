"""Calibration maths: tracker frame -> CAVE frame, wand tip (pivot), head sensor -> eyes.

Pure numpy, no I/O (``cave calibrate``, :mod:`tools.calibrate`, reads the files and the
tracker). Units: metres in the CAVE frame, tracker units in the tracker frame (metres unless a
``scale`` says otherwise), angles in degrees where a name ends in ``_deg``.

The transform is the one of ``tracking.tracker_to_cave`` (:mod:`tracking.calibration`)::

    p_cave = R (s p_tracker) + t,     R = Rz(z) Ry(y) Rx(x) for rotate_deg = [x, y, z]

:func:`fit_similarity` finds ``R``, ``t`` (and ``s`` when asked) minimising the sum of squared
distances between the mapped sensor readings and the known CAVE points: the closed form of
Umeyama (IEEE PAMI 13(4), 1991), which is Kabsch's with the reflection excluded and, for the
scale, ``s = trace(D S) / sigma_x^2``. With the scale fixed, the readings are scaled first and
the rigid part is fitted alone.

:func:`fit_pivot` is the usual pivot calibration: poses ``(R_i, p_i)`` of a sensor rotated
about a fixed tip satisfy ``R_i tip + p_i = pivot``; the linear least-squares solution of the
stacked ``[R_i  -I] [tip; pivot] = -p_i`` gives the tip in the sensor's frame and the pivot in
the poses' frame. :func:`eyes_offset` is ``R^T (eye - p)``.

Every refusal (fewer than 4 points, non-finite values, collinear points, readings mirrored
relative to the points, poses that do not rotate about two axes) raises :class:`FitError` with one line saying what and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError

#: The fewest points a tracker calibration takes (3 fix a rigid transform; one more checks it).
MIN_POINTS = 4
#: Points closer to a line than this (m, RMS distance from their best line) are refused.
MIN_SPREAD_M = 0.05
#: A point is an outlier when its residual under the fit of the other points is above
#: ``OUTLIER_FACTOR`` x that fit's RMS (and above the floor).
OUTLIER_FACTOR = 6.0
OUTLIER_FLOOR_M = 0.003
#: When the best orthogonal fit is a reflection and the smallest singular value of the
#: cross-covariance is above this fraction of the middle one, the set is refused as mirrored
#: (below it the points are nearly coplanar and the nearest rotation is as good).
MIRROR_RATIO = 0.1


class FitError(CaveError, ValueError):
    """Readings or points from which no calibration can be computed."""


@dataclass(frozen=True)
class SimilarityFit:
    """``dst ~ rotation @ (scale * src) + translate``, with the residual of every point (m)."""

    rotation: np.ndarray  # 3x3, proper (det +1)
    translate: np.ndarray  # (3,), m
    scale: float
    residuals: np.ndarray  # (n,), m: |mapped src_i - dst_i|
    outliers: tuple[int, ...]  # indices of the flagged points
    left_out: np.ndarray  # (n,), m: each point's residual under the fit of the others (NaN: none)

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2)))

    @property
    def rotate_deg(self) -> tuple[float, float, float]:
        return rotate_deg_from_matrix(self.rotation)

    def apply(self, points) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64)
        return (self.scale * p) @ self.rotation.T + self.translate


def _points(values, name: str) -> np.ndarray:
    p = np.asarray(values, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise FitError(f"{name}: expected a list of 3-D points, got shape {p.shape}")
    bad = np.flatnonzero(~np.isfinite(p).all(axis=1))
    if len(bad):
        raise FitError(f"{name}: point {int(bad[0]) + 1} is not finite: {p[bad[0]].tolist()}")
    return p


def line_spread(points: np.ndarray) -> float:
    """RMS distance (same units as the points) of the points from their best-fitting line."""
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return float(math.hypot(sv[1], sv[2]) / math.sqrt(len(points)))


def flag_outliers(left_out: np.ndarray, others_rms: np.ndarray) -> tuple[int, ...]:
    """Indices of the points whose left-out residual is above :data:`OUTLIER_FACTOR` x the RMS
    residual of the fit of the others, and above :data:`OUTLIER_FLOOR_M` (so that a fit good to
    a millimetre flags nothing)."""
    limit = np.maximum(OUTLIER_FACTOR * others_rms, OUTLIER_FLOOR_M)
    return tuple(int(i) for i in np.flatnonzero(np.nan_to_num(left_out, nan=0.0) > limit))


def fit_similarity(src, dst, fit_scale: bool = False, scale: float = 1.0,
                   outlier_m: float | None = None, min_spread: float = MIN_SPREAD_M) -> SimilarityFit:  # fmt: skip
    """The transform taking the readings ``src`` (tracker frame) onto the points ``dst`` (CAVE).

    ``fit_scale``: estimate ``s`` too (Umeyama); otherwise ``s = scale`` is kept. Refuses fewer
    than :data:`MIN_POINTS` pairs, non-finite values and point sets within ``min_spread`` m
    (RMS) of a line, for which a rotation about that line is undetermined."""
    x = _points(src, "sensor readings")
    y = _points(dst, "CAVE points")
    if len(x) != len(y):
        raise FitError(f"{len(x)} sensor readings for {len(y)} CAVE points: need one reading per point")
    if len(x) < MIN_POINTS:
        raise FitError(
            f"{len(x)} points: a calibration needs at least {MIN_POINTS} (3 fix it, one more checks it)"
        )
    if not (math.isfinite(scale) and scale > 0):
        raise FitError(f"scale {scale} must be a positive number")
    spread = line_spread(y)
    if spread < min_spread:
        raise FitError(f"the CAVE points lie within {spread:.3g} m of one line (need {min_spread:g} m): "
                       "rotation about it is undetermined; mark points off that line")  # fmt: skip
    if not fit_scale:
        x = x * scale
    ratio = math.sqrt(np.mean(np.sum((x - x.mean(0)) ** 2, 1)) / np.mean(np.sum((y - y.mean(0)) ** 2, 1)))
    if not ratio > 0 or line_spread(x) < 0.5 * min_spread * (ratio if fit_scale else 1.0):
        raise FitError(
            "the sensor readings lie on one line (or one spot): was the sensor moved between points?"
        )
    rotation, translate, c = _umeyama(x, y, fit_scale)
    residuals = np.linalg.norm((c * x) @ rotation.T + translate - y, axis=1)
    left_out, others_rms = _left_out(x, y, fit_scale, min_spread)
    if outlier_m is not None:
        outliers = tuple(int(i) for i in np.flatnonzero(residuals > outlier_m))
    else:
        outliers = flag_outliers(left_out, others_rms)
    return SimilarityFit(rotation, translate, float(c if fit_scale else scale), residuals, outliers, left_out)


def _umeyama(x: np.ndarray, y: np.ndarray, fit_scale: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, c) minimising sum |c R x_i + t - y_i|^2 (c = 1 unless ``fit_scale``)."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    sigma = yc.T @ xc / len(x)  # cross-covariance, Umeyama's Sigma_xy
    u, d, vt = np.linalg.svd(sigma)
    s_diag = np.ones(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        if d[2] > MIRROR_RATIO * d[1]:  # not (nearly) coplanar: the best fit is a reflection
            raise FitError("the readings are mirrored relative to the points: one axis is flipped "
                           "(check the points' axes or the tracker hemisphere)")  # fmt: skip
        s_diag[2] = -1.0  # the nearest rotation, never a reflection
    rotation = (u * s_diag) @ vt
    c = 1.0
    if fit_scale:
        var_x = float(np.mean(np.sum(xc * xc, axis=1)))
        c = float(np.dot(d, s_diag) / var_x)
        if not (math.isfinite(c) and c > 0):
            raise FitError(f"no positive scale fits these points (got {c})")
    return rotation, my - c * rotation @ mx, c


def _left_out(x: np.ndarray, y: np.ndarray, fit_scale: bool, min_spread: float) -> tuple[np.ndarray, np.ndarray]:
    """Each point's residual under the fit of all the *other* points, and that fit's RMS over
    them (NaN where the others lie on a line): a misplaced point cannot pull that fit toward
    itself, so it stands out, while the others' fit shows how good a fit can be."""
    out, rms = np.full(len(x), np.nan), np.full(len(x), np.nan)
    for i in range(len(x)):
        keep = np.arange(len(x)) != i
        if line_spread(y[keep]) < min_spread:
            continue
        r, t, c = _umeyama(x[keep], y[keep], fit_scale)
        out[i] = float(np.linalg.norm(c * r @ x[i] + t - y[i]))
        rms[i] = float(np.sqrt(np.mean(np.sum(((c * x[keep]) @ r.T + t - y[keep]) ** 2, axis=1))))
    return out, rms


def rotate_deg_from_matrix(r) -> tuple[float, float, float]:
    """``[x, y, z]`` (degrees) with ``Rz(z) Ry(y) Rx(x) = r``; at gimbal lock (y = +-90) x is 0."""
    m = np.asarray(r, dtype=np.float64)
    cy = math.hypot(m[0, 0], m[1, 0])
    y = math.atan2(-m[2, 0], cy)
    if cy > 1e-9:
        x = math.atan2(m[2, 1], m[2, 2])
        z = math.atan2(m[1, 0], m[0, 0])
    else:
        x = 0.0
        z = math.atan2(-m[0, 1], m[1, 1])
    return (math.degrees(x), math.degrees(y), math.degrees(z))


def matrix_from_rotate_deg(rotate_deg) -> np.ndarray:
    """``Rz(z) Ry(y) Rx(x)`` for ``rotate_deg = [x, y, z]`` (degrees)."""
    x, y, z = (math.radians(float(a)) for a in rotate_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(x), -math.sin(x)], [0, math.sin(x), math.cos(x)]])
    ry = np.array([[math.cos(y), 0, math.sin(y)], [0, 1, 0], [-math.sin(y), 0, math.cos(y)]])
    rz = np.array([[math.cos(z), -math.sin(z), 0], [math.sin(z), math.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def compose(outer: SimilarityFit, rotation, translate, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """``outer`` after ``p -> rotation (scale p) + translate``, as (rotation, translate, scale).

    For readings taken through an existing calibration: the new ``tracker_to_cave`` is the fit
    on those readings composed with the calibration they went through."""
    r0, t0 = np.asarray(rotation, dtype=np.float64), np.asarray(translate, dtype=np.float64)
    r = outer.rotation @ r0
    t = outer.scale * outer.rotation @ t0 + outer.translate
    return r, t, float(outer.scale * scale)


@dataclass(frozen=True)
class PivotFit:
    tip: np.ndarray  # (3,), in the sensor's frame (units of the poses)
    pivot: np.ndarray  # (3,), the fixed point, in the poses' frame
    residuals: np.ndarray  # (n,): |R_i tip + p_i - pivot|
    spread_deg: float  # the largest rotation of any pose from the first

    @property
    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.residuals**2)))


#: Pivot poses must rotate at least this much (deg) away from each other.
MIN_PIVOT_SPREAD_DEG = 15.0


def fit_pivot(rotations, positions) -> PivotFit:
    """The tip offset (sensor frame) and pivot point of poses rotated about a fixed tip."""
    r = np.asarray(rotations, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    if r.ndim != 3 or r.shape[1:] != (3, 3) or p.shape != (len(r), 3):
        raise FitError(
            f"pivot: expected n rotations (n, 3, 3) and n positions (n, 3), got {r.shape} and {p.shape}"
        )
    if len(r) < MIN_POINTS:
        raise FitError(f"pivot: {len(r)} poses; need at least {MIN_POINTS} (better a few hundred)")
    if not (np.isfinite(r).all() and np.isfinite(p).all()):
        raise FitError("pivot: a pose is not finite")
    rel = np.einsum("ij,nik->njk", r[0], r)  # R_0^T R_i
    cos = np.clip((np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    spread = float(np.degrees(np.arccos(cos)).max())
    a = np.concatenate([r, np.broadcast_to(-np.eye(3), r.shape)], axis=2).reshape(-1, 6)
    b = -p.reshape(-1)
    sv = np.linalg.svd(a, compute_uv=False)
    if spread < MIN_PIVOT_SPREAD_DEG or sv[-1] < 1e-3 * sv[0]:
        raise FitError(f"pivot: the poses rotate by at most {spread:.1f} deg and not about two different axes: "
                       f"tilt the wand at least {MIN_PIVOT_SPREAD_DEG:g} deg both ways about its tip")  # fmt: skip
    solution, *_ = np.linalg.lstsq(a, b, rcond=None)
    tip, pivot = solution[:3], solution[3:]
    residuals = np.linalg.norm(r @ tip + p - pivot, axis=1)
    return PivotFit(tip, pivot, residuals, spread)


def eyes_offset(head_pos, head_rotation, eye_midpoint) -> np.ndarray:
    """``viewer.head_to_eyes``: the eye midpoint (CAVE frame) in the frame of a head sensor pose."""
    p = _points([head_pos, eye_midpoint], "head pose and eye midpoint")
    r = np.asarray(head_rotation, dtype=np.float64)
    if r.shape != (3, 3) or not np.isfinite(r).all():
        raise FitError("head_to_eyes: the head orientation is not a finite rotation")
    return r.T @ (p[1] - p[0])


def still_stretches(times, positions, radius: float, min_duration: float) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` index ranges where the sensor stays within ``radius`` of the
    stretch's mean for at least ``min_duration`` (in the units of ``times``), in time order."""
    t = np.asarray(times, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    out: list[tuple[int, int]] = []
    start, total = 0, np.zeros(3)
    for i in range(len(t)):
        if i > start and np.linalg.norm(p[i] - total / (i - start)) > radius:
            if t[i - 1] - t[start] >= min_duration:
                out.append((start, i))
            start, total = i, np.zeros(3)
        total = total + p[i]
    if len(t) and t[-1] - t[start] >= min_duration:
        out.append((start, len(t)))
    return out


def mean_quaternion(quats) -> np.ndarray:
    """The normalised mean of nearby unit quaternions ``(x, y, z, w)``, signs aligned to the first."""
    q = np.asarray(quats, dtype=np.float64).reshape(-1, 4)
    signs = np.where(q @ q[0] < 0, -1.0, 1.0)
    m = (q * signs[:, None]).mean(axis=0)
    return m / np.linalg.norm(m)
