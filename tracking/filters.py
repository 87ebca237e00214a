"""Smoothing and prediction of poses: the one-euro filter per sensor and constant-velocity lead.

Times are seconds (the samples' own ``t``), positions metres, quaternions (x, y, z, w). Filters
keep one state per sensor name; a source that invents sensor names (garbage station ids) cannot
grow that state without bound: beyond :data:`MAX_SENSORS` names, samples pass through unfiltered.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from cave.config import Tracking
from cave.geometry.poses import quat_align, quat_angle, quat_multiply, quat_normalize, slerp
from cave.geometry.samples import TrackerSample

#: the most sensors one :class:`PoseFilters` keeps a filter state for
MAX_SENSORS = 64


def _alpha(cutoff: float, dt: float) -> float:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


class OneEuro:
    """One-euro filter (Casiez, Roussel & Vogel 2012) on a pose's position and orientation.

    Position: ``alpha = 1 / (1 + tau / dt)``, ``tau = 1 / (2 pi f_c)``, ``f_c = min_cutoff +
    beta |dx/dt|`` with the derivative itself low-passed at ``d_cutoff``. Orientation: the same
    on the rotation angle, as a slerp toward the new quaternion after hemisphere alignment.
    ``dt`` is the samples' own time difference; ``dt <= 0`` or non-finite input returns the
    previous output unchanged.
    """

    def __init__(self, min_cutoff: float = 1.0, beta: float = 0.5, d_cutoff: float = 1.0):
        if min_cutoff <= 0 or beta < 0 or d_cutoff <= 0:
            raise ValueError("one-euro filter needs min_cutoff > 0, beta >= 0, d_cutoff > 0")
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff, beta, d_cutoff
        self.reset()

    def reset(self) -> None:
        """Forget the history: the next sample passes through and starts the filter again."""
        self.last: TrackerSample | None = None
        self.velocity = np.zeros(3)
        self.spin = 0.0  # rad/s, filtered
        self.spin_axis = np.array([0.0, 0.0, 1.0])

    def __call__(self, s: TrackerSample) -> TrackerSample:
        if self.last is None:
            self.last = s
            return s
        dt = s.t - self.last.t
        if not (dt > 0 and math.isfinite(dt)):
            # same time stamp (one read's batch): keep the pose, but never lose buttons and axes
            if (s.buttons, s.axes) != (self.last.buttons, self.last.axes):
                self.last = replace(self.last, buttons=s.buttons, axes=s.axes)
            return self.last
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is caught below
            out = self._step(s, dt)
        if not all(math.isfinite(v) for v in (*out.pos, *out.quat, *self.velocity, self.spin)):
            self.reset()  # an absurd jump overflowed the filter: start again from this sample
            self.last = s
            return s
        self.last = out
        return self.last

    def _step(self, s: TrackerSample, dt: float) -> TrackerSample:
        assert self.last is not None
        x_prev, x = np.asarray(self.last.pos), np.asarray(s.pos)
        a_d = _alpha(self.d_cutoff, dt)
        self.velocity = self.velocity + a_d * ((x - x_prev) / dt - self.velocity)
        a = _alpha(self.min_cutoff + self.beta * float(np.linalg.norm(self.velocity)), dt)
        pos = x_prev + a * (x - x_prev)
        q_prev = np.asarray(self.last.quat)
        q = quat_align(np.asarray(s.quat), q_prev)
        rate = quat_angle(q_prev, q) / dt
        self.spin += a_d * (rate - self.spin)
        a_q = _alpha(self.min_cutoff + self.beta * self.spin, dt)
        quat = slerp(q_prev, q, a_q)
        delta = quat_multiply(q, np.concatenate([-q_prev[:3], q_prev[3:]]))
        if np.linalg.norm(delta[:3]) > 1e-12:
            self.spin_axis = delta[:3] / np.linalg.norm(delta[:3]) * (1 if delta[3] >= 0 else -1)
        px, py, pz = (float(v) for v in pos)
        qx, qy, qz, qw = (float(v) for v in quat)
        return replace(s, pos=(px, py, pz), quat=(qx, qy, qz, qw))

    def predict(self, horizon: float) -> TrackerSample | None:
        """Constant-velocity extrapolation of the last output by ``horizon`` seconds."""
        if self.last is None or horizon <= 0:
            return self.last
        pos = np.asarray(self.last.pos) + self.velocity * horizon
        half = 0.5 * self.spin * horizon
        turn = np.concatenate([self.spin_axis * math.sin(half), [math.cos(half)]])
        quat = quat_normalize(quat_multiply(turn, self.last.quat))
        return replace(self.last, t=self.last.t + horizon, pos=tuple(pos.tolist()), quat=tuple(quat.tolist()))


class PoseFilters:
    """One filter per sensor, built from ``tracking.filter`` (``kind: none`` passes through).

    With ``predict_s > 0`` (``tracking.predict_s``) each output is the filter's constant-velocity
    extrapolation that far ahead, stamped with the sample's own time (so ages stay honest).
    """

    def __init__(self, kind: str = "none", min_cutoff: float = 1.0, beta: float = 0.5, d_cutoff: float = 1.0,
                 predict_s: float = 0.0):  # fmt: skip
        self.kind = kind
        self.params = (min_cutoff, beta, d_cutoff)
        self.predict_s = predict_s
        self.filters: dict[str, OneEuro] = {}

    @classmethod
    def from_config(cls, tracking: Tracking) -> PoseFilters:
        f = tracking.filter
        return cls(f.kind, f.min_cutoff, f.beta, f.d_cutoff, tracking.predict_s)

    def __call__(self, s: TrackerSample) -> TrackerSample:
        if self.kind == "none" and self.predict_s <= 0:
            return s
        if s.sensor not in self.filters:
            if len(self.filters) >= MAX_SENSORS:
                return s
            # prediction without smoothing: a filter that passes position through (huge cutoff)
            params = self.params if self.kind != "none" else (1e6, 0.0, 30.0)
            self.filters[s.sensor] = OneEuro(*params)
        f = self.filters[s.sensor]
        out = f(s)
        if self.predict_s > 0:
            ahead = f.predict(self.predict_s)
            out = replace(ahead, t=out.t) if ahead is not None else out
        return out
