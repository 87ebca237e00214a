"""Quaternions, rotations, rigid transforms and the viewer's eyes.

Conventions:

* Quaternions are stored ``(x, y, z, w)`` (VRPN's wire order), as float64 arrays of shape
  ``(..., 4)``. They are unit quaternions; ``q`` and ``-q`` are the same rotation.
* Matrices act on column vectors: ``p' = M @ p`` (OpenGL convention). A 4x4 pose matrix
  maps points of the sensor's (or object's) frame into the parent frame.
* Euler angles "az, el, roll" (FASTRAK, IS-900, Flock of Birds) mean
  ``R = Rz(az) @ Ry(el) @ Rx(roll)``: about Z first, then the new Y, then the new X.
  :func:`quat_from_euler` takes the axis order as a string, left to right as the matrix
  product is written: ``"zyx"`` for the trackers, ``"xyz"`` for A.R.T.'s
  ``R = Rx(eta) @ Ry(theta) @ Rz(phi)``.
* Angles in radians unless a name ends in ``_deg``; positions in metres.
"""

from __future__ import annotations

import math

import numpy as np

from cave.errors import CaveError

Vec3 = tuple[float, float, float]
IDENTITY_QUAT = np.array([0.0, 0.0, 0.0, 1.0])
#: A quaternion whose norm differs from 1 by more than this is not a valid tracker reading.
UNIT_TOLERANCE = 1e-3


class PoseError(CaveError, ValueError):
    """A pose or quaternion that has no defined meaning (zero or not finite)."""


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion(s) of the same direction; raises :class:`PoseError` for zero or non-finite.

    Defined for every finite non-zero quaternion, however tiny (5e-324) or huge (1e308): each
    is divided by its largest component before its length is taken, so nothing under- or
    overflows.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,) or not np.isfinite(q).all():
        raise PoseError(f"cannot normalise quaternion {q.tolist()}: not four finite numbers")
    biggest = np.abs(q).max(axis=-1, keepdims=True)
    if (biggest == 0).any():
        raise PoseError(f"cannot normalise quaternion {q.tolist()}: zero")
    q = q / biggest
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_to_matrix(q) -> np.ndarray:
    """3x3 rotation matrix (or ``(..., 3, 3)``) of unit quaternion(s) ``(x, y, z, w)``."""
    x, y, z, w = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_from_matrix(m) -> np.ndarray:
    """Unit quaternion of a 3x3 rotation matrix (Shepperd's method, stable for all angles)."""
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (3, 3) or not np.isfinite(m).all():
        raise PoseError(f"expected a finite 3x3 rotation matrix, got shape {m.shape}")
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    diag = (trace, m[0, 0], m[1, 1], m[2, 2])
    k = int(np.argmax(diag))
    if k == 0:
        s = 2.0 * np.sqrt(max(1.0 + trace, 0.0))
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    unit = quat_normalize(np.array(q))
    return unit if unit[3] >= 0 else -unit


def quat_from_axis_angle(axis, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64)
    if not np.isfinite(angle) or not np.isfinite(axis).all() or np.abs(axis).max() == 0:
        raise PoseError(f"cannot rotate by {angle} about axis {axis.tolist()}")
    axis = axis / np.abs(axis).max()  # scale first: any finite non-zero axis has a direction
    half = 0.5 * angle
    return np.concatenate([axis / np.linalg.norm(axis) * np.sin(half), [np.cos(half)]])


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


def quat_from_euler(angles, order: str = "zyx", degrees: bool = False) -> np.ndarray:
    """Quaternion of ``R = R_order[0](a0) @ R_order[1](a1) @ R_order[2](a2)``.

    ``quat_from_euler((az, el, roll), "zyx")`` is the FASTRAK / IS-900 / Flock convention
    ``Rz(az) Ry(el) Rx(roll)``; ``quat_from_euler((eta, theta, phi), "xyz")`` is DTrack's.
    """
    angles = np.asarray(angles, dtype=np.float64).reshape(3)
    if len(order) != 3 or any(c not in _AXES for c in order):
        raise PoseError(f"Euler order must be three of x, y, z, got {order!r}")
    if degrees:
        angles = np.radians(angles)
    q = IDENTITY_QUAT
    for axis, angle in zip(order, angles, strict=True):
        q = quat_multiply(q, quat_from_axis_angle(_AXES[axis], float(angle)))
    return q


def quat_align(q, reference) -> np.ndarray:
    """``q`` or ``-q``, whichever lies in the hemisphere of ``reference`` (dot >= 0)."""
    q = np.asarray(q, dtype=np.float64)
    return -q if float(np.dot(q, reference)) < 0.0 else q


def slerp(q0, q1, t: float) -> np.ndarray:
    """Spherical interpolation from ``q0`` (t=0) to ``q1`` (t=1) along the short arc."""
    q0 = quat_normalize(q0)
    q1 = quat_align(quat_normalize(q1), q0)
    dot = float(np.clip(np.dot(q0, q1), -1.0, 1.0))
    if dot > 0.9995:  # nearly parallel: normalised lerp is exact to rounding here
        return quat_normalize(q0 + t * (q1 - q0))
    theta = np.arccos(dot)
    s = np.sin(theta)
    return (np.sin((1 - t) * theta) * q0 + np.sin(t * theta) * q1) / s


def quat_angle(q0, q1) -> float:
    """Rotation angle (rad, in [0, pi]) between two orientations, sign-independent."""
    d = abs(float(np.dot(quat_normalize(q0), quat_normalize(q1))))
    v = np.linalg.norm(quat_multiply(quat_conjugate(quat_normalize(q0)), quat_normalize(q1))[:3])
    return float(2.0 * np.arctan2(v, d))


def rotate(q, v) -> np.ndarray:
    """Rotate vector(s) ``v`` by unit quaternion ``q``."""
    return np.asarray(v, dtype=np.float64) @ quat_to_matrix(q).T


def pose_matrix(position, quat, scale: float = 1.0) -> np.ndarray:
    """4x4 matrix ``T(position) @ R(quat) @ S(scale)`` for column vectors."""
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(quat) * scale
    m[:3, 3] = np.asarray(position, dtype=np.float64)
    return m


def rotation_deg_xyz(rotate_deg) -> np.ndarray:
    """Quaternion of ``Rz(z) @ Ry(y) @ Rx(x)`` for ``rotate_deg = [x, y, z]`` (x applied first)."""
    x, y, z = (float(a) for a in rotate_deg)
    return quat_from_euler((z, y, x), "zyx", degrees=True)


def tool_position(pos, quat, offset) -> np.ndarray:
    """Position (m) of a tool point fixed at ``offset`` (m) in the frame of a sensor at ``pos, quat``."""
    return np.asarray(pos, dtype=np.float64) + quat_to_matrix(quat) @ np.asarray(offset, dtype=np.float64)


def eye_positions(head_pos, head_quat, eye_separation: float, head_to_eyes) -> dict[str, np.ndarray]:
    """Left, right and centre eye positions (CAVE frame) of a head sensor pose.

    The eye midpoint sits at ``head_to_eyes`` in the head sensor's frame; the eyes lie
    ``eye_separation / 2`` to either side along the sensor's +x (the viewer's right).
    """
    head_pos = np.asarray(head_pos, dtype=np.float64)
    r = quat_to_matrix(head_quat)
    centre = head_pos + r @ np.asarray(head_to_eyes, dtype=np.float64)
    half = r[:, 0] * (0.5 * eye_separation)
    return {"left": centre - half, "right": centre + half, "centre": centre}


def head_frame(head_pos, head_quat, eye_separation: float, head_to_eyes) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """(left eye, right eye, eye midpoint, line of sight) of a head pose, in plain floats.

    The same maths as :func:`eye_positions` and :func:`gaze_direction` for a unit quaternion,
    without numpy: the master runs it for every head sample (up to kHz), where small-array
    numpy calls would cost ten times as much.
    """
    x, y, z, w = (float(v) for v in head_quat)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not (math.isfinite(n) and abs(n - 1.0) <= 1e-12):  # tiny, huge, zero or not finite
        x, y, z, w = (float(v) for v in quat_normalize((x, y, z, w)))  # PoseError for zero / non-finite
    r0 = (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w))
    r1 = (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w))
    r2 = (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y))
    px, py, pz = (float(v) for v in head_pos)
    ex, ey, ez = (float(v) for v in head_to_eyes)
    centre = (px + r0[0] * ex + r0[1] * ey + r0[2] * ez, py + r1[0] * ex + r1[1] * ey + r1[2] * ez,
              pz + r2[0] * ex + r2[1] * ey + r2[2] * ez)  # fmt: skip
    h = 0.5 * eye_separation
    half = (r0[0] * h, r1[0] * h, r2[0] * h)
    left = (centre[0] - half[0], centre[1] - half[1], centre[2] - half[2])
    right = (centre[0] + half[0], centre[1] + half[1], centre[2] + half[2])
    return left, right, centre, (-r0[2], -r1[2], -r2[2])


def gaze_direction(head_quat) -> np.ndarray:
    """The head's line of sight: the sensor's -z axis in the CAVE frame (unit vector)."""
    return -quat_to_matrix(head_quat)[:, 2]
