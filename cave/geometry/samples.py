"""One tracker reading: :class:`TrackerSample`, the value every tracking source produces.

Positions in metres, quaternions ``(x, y, z, w)``, time in seconds (``time.monotonic()`` of the
host, or the device clock mapped onto it). Poses are in the frame the source says: drivers
produce the tracker's frame, and calibration (``tracking.calibration``) maps them to the CAVE
frame before they leave the tracking server or enter the master.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cave.errors import CaveError
from cave.geometry.poses import UNIT_TOLERANCE


class SampleError(CaveError, ValueError):
    """A tracker sample that breaks an invariant (non-finite, non-unit quaternion, ...)."""


@dataclass(frozen=True)
class TrackerSample:
    t: float  # s
    sensor: str  # role ("head", "wand") or "station<N>" when no role is configured
    pos: tuple[float, float, float]  # m
    quat: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)  # x, y, z, w
    buttons: int = 0  # bitmask, bit i = button i
    axes: tuple[float, ...] = field(default=())  # joystick axes, -1 .. 1

    def validate(self) -> TrackerSample:
        """Return self, or raise :class:`SampleError` naming the broken invariant."""
        values = (self.t, *self.pos, *self.quat, *self.axes)
        if len(self.pos) != 3 or len(self.quat) != 4:
            raise SampleError(f"sample for {self.sensor!r}: expected 3 position and 4 quaternion values")
        if not all(math.isfinite(v) for v in values):
            raise SampleError(f"sample for {self.sensor!r} at t={self.t}: non-finite values")
        norm = math.sqrt(sum(q * q for q in self.quat))
        if abs(norm - 1.0) > UNIT_TOLERANCE:
            raise SampleError(f"sample for {self.sensor!r} at t={self.t}: |q| = {norm:.6f}, not 1")
        if self.buttons < 0 or self.buttons >= 1 << 32:
            raise SampleError(f"sample for {self.sensor!r}: buttons {self.buttons} outside 32 bits")
        return self

    @property
    def position(self) -> np.ndarray:
        return np.array(self.pos, dtype=np.float64)

    @property
    def orientation(self) -> np.ndarray:
        return np.array(self.quat, dtype=np.float64)


def make_sample(t, sensor, pos, quat=(0.0, 0.0, 0.0, 1.0), buttons=0, axes=()) -> TrackerSample:
    """Build a validated sample from any numeric sequences (quaternion renormalised)."""
    q = np.asarray(quat, dtype=np.float64)
    n = float(np.linalg.norm(q))
    if math.isfinite(n) and 1e-12 < abs(n - 1.0) <= UNIT_TOLERANCE:  # unit already: keep it exactly
        q = q / n
    p = tuple(float(v) for v in pos)
    r = tuple(float(v) for v in q)
    if len(p) != 3 or len(r) != 4:
        raise SampleError(f"sample for {str(sensor)!r}: expected 3 position and 4 quaternion values")
    return TrackerSample(
        float(t), str(sensor), (p[0], p[1], p[2]), (r[0], r[1], r[2], r[3]), int(buttons),
        tuple(float(v) for v in axes),
    ).validate()  # fmt: skip
