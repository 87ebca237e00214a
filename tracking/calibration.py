"""Tracker frame -> CAVE frame and tool offsets (filtering and prediction: :mod:`tracking.filters`).

Composition, in this one order (each report is the sensor's pose in the tracker frame)::

    T_cave<-tool = T_cave<-tracker  .  T_tracker<-sensor  .  T_sensor<-tool

* ``T_cave<-tracker`` is ``tracking.tracker_to_cave`` in walls.yaml: ``p_cave = R (s p) + t``
  with ``R = Rz Ry Rx`` of ``rotate_deg`` and ``s = scale`` (extra unit factor);
  ``q_cave = q_R * q``. :meth:`Calibration.to_cave` applies it; the tracking server does so
  once, so every pose that leaves it is in the CAVE frame.
* ``T_sensor<-tool`` is a fixed offset in the sensor's own frame: ``viewer.head_to_eyes`` for
  the head (applied by :func:`cave.poses.eye_positions`) and ``tracking.wand_to_tip`` for the
  wand (:func:`cave.poses.tool_position`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cave.config import Tracking
from cave.poses import quat_multiply, quat_normalize, quat_to_matrix, rotation_deg_xyz
from cave.samples import TrackerSample


@dataclass(frozen=True)
class Calibration:
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0

    @classmethod
    def from_config(cls, tracking: Tracking) -> Calibration:
        c = tracking.tracker_to_cave
        q = rotation_deg_xyz(c.rotate_deg)
        return cls(tuple(float(v) for v in q), tuple(c.translate), c.scale)

    def to_cave(self, s: TrackerSample) -> TrackerSample:
        r = quat_to_matrix(self.rotation)
        pos = r @ (np.asarray(s.pos) * self.scale) + np.asarray(self.translate)
        quat = quat_normalize(quat_multiply(self.rotation, s.quat))
        return replace(s, pos=tuple(float(v) for v in pos), quat=tuple(float(v) for v in quat))
