"""Tracker frame -> CAVE frame and tool offsets (filtering and prediction: :mod:`tracking.filters`).

Composition, in this one order (each report is the sensor's pose in the tracker frame)::

    T_cave<-tool = T_cave<-tracker  .  T_tracker<-sensor  .  T_sensor<-tool

* ``T_cave<-tracker`` is ``tracking.tracker_to_cave`` in walls.yaml: ``p_cave = R (s p) + t``
  with ``R = Rz Ry Rx`` of ``rotate_deg`` and ``s = scale`` (extra unit factor);
  ``q_cave = q_R * q``. :meth:`Calibration.to_cave` applies it; the tracking server does so
  once, so every pose that leaves it is in the CAVE frame.
* ``T_sensor<-tool`` is a fixed offset in the sensor's own frame: ``viewer.head_to_eyes`` for
  the head (applied by :func:`cave.geometry.poses.eye_positions`) and ``tracking.wand_to_tip`` for the
  wand (:func:`cave.geometry.poses.tool_position`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from cave.config import Tracking
from cave.geometry.poses import quat_to_matrix, rotation_deg_xyz
from cave.geometry.samples import TrackerSample


@dataclass(frozen=True)
class Calibration:
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0

    @classmethod
    def from_config(cls, tracking: Tracking) -> Calibration:
        c = tracking.tracker_to_cave
        qx, qy, qz, qw = (float(v) for v in rotation_deg_xyz(c.rotate_deg))
        tx, ty, tz = c.translate
        return cls((qx, qy, qz, qw), (tx, ty, tz), c.scale)

    def __post_init__(self) -> None:
        m = quat_to_matrix(self.rotation)
        object.__setattr__(self, "_rows", tuple(tuple(float(v) for v in row) for row in m))
        identity = self.rotation == (0.0, 0.0, 0.0, 1.0) and self.translate == (0.0, 0.0, 0.0) and self.scale == 1.0
        object.__setattr__(self, "_identity", identity)

    def to_cave(self, s: TrackerSample) -> TrackerSample:
        """The sample in the CAVE frame (plain float arithmetic: it runs for every sample)."""
        if self._identity:  # type: ignore[attr-defined]
            return s
        (a, b, c), (d, e, f), (g, h, i) = self._rows  # type: ignore[attr-defined]
        k, (tx, ty, tz) = self.scale, self.translate
        x, y, z = s.pos[0] * k, s.pos[1] * k, s.pos[2] * k
        pos = (a * x + b * y + c * z + tx, d * x + e * y + f * z + ty, g * x + h * y + i * z + tz)
        ax, ay, az, aw = self.rotation
        bx, by, bz, bw = s.quat
        q = (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
             aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)  # fmt: skip
        n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        if not n > 1e-12:  # non-finite or zero: the validation downstream refuses it
            return replace(s, pos=pos, quat=q)
        return replace(s, pos=pos, quat=(q[0] / n, q[1] / n, q[2] / n, q[3] / n))
