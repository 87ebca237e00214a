"""The eye-switch model of Watanabe & Makino, §2.3: blink the highlight when the object moves.

``theta_t`` is the angle between ``O_t`` (viewpoint -> object centre) and ``D_t`` (the head's
line of sight). The paper writes it as ``acos(O.D / |O||D|)``; we compute
``atan2(|O x D|, O.D)``, which is the same angle but keeps full precision near 0 and pi,
where acos's slope is infinite (a float64 cosine rounds 1e-8 rad to 0; see the benchmark).
``omega = |theta_{t+dt} - theta_t| / dt`` in rad/s, with ``dt`` in seconds of *sample* time.

:class:`EyeSwitch` is a deterministic state machine per object. While ``omega`` exceeds the
threshold (2 pi rad/s in the paper), one eye's image loses the highlight; which eye alternates
left, right, left ... every ``step`` (0.2 s) of sample time counted from the moment switching
began. Otherwise no eye is suppressed.

Robustness:

* ``dt <= 0`` (duplicate or out-of-order time stamps), non-finite input and zero-length
  ``O`` or ``D`` leave the state unchanged and are counted; nothing divides by them.
* A clock that jumps back by more than :data:`CLOCK_RESTART_S` (a log that starts again at 0 s
  after 1000 s, a tracker restarted) is not out of order: the switch restarts its clock from that
  sample, as a new switch would (no eye suppressed), logs one warning and counts it in
  ``restarts``; otherwise every later sample would be rejected and one eye could stay without
  its highlight for good. :meth:`EyeSwitch.restart` does the same silently (the composer restarts
  all of its switches at once, with one warning of its own).
* Tracker noise: omega differences two noisy angles, so noise of ``sigma`` RMS in theta gives
  ``RMS(omega) = sqrt(2) sigma / dt``: 0.15 deg (a FASTRAK) at 120 Hz gives 0.44 rad/s (mean
  0.35), far below 2 pi. The demo log's noise (0.15 deg about a random axis, about a third of
  it on theta, plus the eye midpoint's lever arm) measures 0.30 rad/s RMS. The noise term grows
  as 1/dt, so samples closer than ``min_dt`` are not differenced: the reference sample is kept
  until ``min_dt`` has passed (a 1e-9 s interval cannot fake a 10^6 rad/s turn).
* theta is unsigned (in [0, pi]), so formula (2) measures how fast the *angle* changes, not how
  fast the object moves across the line of sight. When the object crosses the line of sight
  (theta through 0) or passes behind the head (through pi) between two samples, the sample
  after the crossing gets ``| |a| - |b| | / dt`` instead of ``(|a| + |b|) / dt``, down to 0;
  passing at a small angle m beside the line of sight, d(theta)/dt = v^2 t / theta falls to 0
  at closest approach for a time of about m / v. What switching does then: with
  ``whole_steps`` (the default) a dip shorter than the rest of the current step changes
  nothing (switching runs on, the eyes keep alternating); a longer one ends switching at the
  next step boundary. With ``whole_steps`` off the dip ends switching on that sample and the
  next sample above the threshold starts a new episode, from the left eye again. A dip while
  not switching only delays the start. We keep the paper's formula (tests/unit/test_findings.py
  pins this behaviour); docs/model.md discusses it.
* ``hysteresis`` (a fraction of the threshold) keeps switching on until ``omega`` falls below
  ``threshold * (1 - hysteresis)``; 0 reproduces the paper.
* ``whole_steps`` (default on): switching, once started, lasts whole steps. It stops at the
  first step boundary after the last sample whose ``omega`` was above the stop threshold, so
  each eye loses the highlight for a full step, never for one noisy sample. This is how we
  read the paper's "this switching ... is executed every step"; with it off, switching follows
  every threshold crossing of the noisy ``omega``.
* ``omega_tau`` (s, default 0 = off) low-passes ``omega`` exponentially with that time constant.
* Extremes: every finite input is defined. Positions up to the largest float64 (their
  difference is taken without overflow, or the update is rejected and counted when even that
  overflows), times up to +-1e308 (a time span that overflows ends switching, as a clock
  reset would), and ``omega`` is capped at ``MAX_OMEGA`` so it always fits a FRAME.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError

NO_EYE, LEFT, RIGHT = "none", "left", "right"
#: A sample this much (s) older than the last accepted one means the clock restarted; a smaller
#: step back is an out-of-order sample and is rejected.
CLOCK_RESTART_S = 1.0
log = logging.getLogger("cave.switching")
#: Angular velocities (rad/s) are capped here: a 1e-300 s interval cannot make omega infinite.
MAX_OMEGA = 1e12


class AngleError(CaveError, ValueError):
    """The angle between two vectors is undefined (a zero-length or non-finite vector)."""


def line_of_sight_angle(o, d) -> np.ndarray:
    """Angle(s) in [0, pi] between vectors ``o`` and ``d`` (shape (..., 3)).

    Raises :class:`AngleError` (a ``ValueError``) when a vector has zero length or is not
    finite: the angle is then undefined and callers must keep their previous state.
    """
    o = np.asarray(o, dtype=np.float64)
    d = np.asarray(d, dtype=np.float64)
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        raise AngleError("line_of_sight_angle: vectors must be finite")
    o_max = np.max(np.abs(o), axis=-1, keepdims=True)
    d_max = np.max(np.abs(d), axis=-1, keepdims=True)
    if (o_max == 0).any() or (d_max == 0).any():
        raise AngleError("line_of_sight_angle: a zero-length vector has no direction")
    # Scale each vector by its largest component first so |O x D| cannot overflow.
    o = o / o_max
    d = d / d_max
    return np.arctan2(np.linalg.norm(np.cross(o, d), axis=-1), np.sum(o * d, axis=-1))


def angle3(o, d) -> float:
    """:func:`line_of_sight_angle` of two 3-vectors, in plain floats (the per-sample hot path)."""
    ox, oy, oz = (float(v) for v in o)
    dx, dy, dz = (float(v) for v in d)
    if not all(math.isfinite(v) for v in (ox, oy, oz, dx, dy, dz)):
        raise AngleError("line_of_sight_angle: vectors must be finite")
    om, dm = max(abs(ox), abs(oy), abs(oz)), max(abs(dx), abs(dy), abs(dz))
    if om == 0 or dm == 0:
        raise AngleError("line_of_sight_angle: a zero-length vector has no direction")
    ox, oy, oz, dx, dy, dz = ox / om, oy / om, oz / om, dx / dm, dy / dm, dz / dm
    cx, cy, cz = oy * dz - oz * dy, oz * dx - ox * dz, ox * dy - oy * dx
    return math.atan2(math.sqrt(cx * cx + cy * cy + cz * cz), ox * dx + oy * dy + oz * dz)


def angle_acos(o, d) -> np.ndarray:
    """The paper's formula (3), ``acos(O.D / |O||D|)``, kept for the precision benchmark."""
    o = np.asarray(o)
    d = np.asarray(d)
    c = np.sum(o * d, axis=-1) / (np.linalg.norm(o, axis=-1) * np.linalg.norm(d, axis=-1))
    return np.arccos(np.clip(c, -1.0, 1.0))


@dataclass(frozen=True)
class SwitchState:
    """The eye-switch state of one object at one sample time."""

    t: float = math.nan  # sample time of the last accepted update, s
    omega: float = 0.0  # last measured angular velocity, rad/s
    theta: float = math.nan  # last angle between line of sight and object direction, rad
    switching: bool = False
    suppressed: str = NO_EYE  # "none", "left" or "right"
    since: float = math.nan  # sample time switching began, s


class EyeSwitch:
    """Deterministic eye-switch state machine for one object (see the module docstring)."""

    def __init__(
        self,
        threshold: float = 2.0 * math.pi,
        step: float = 0.2,
        min_dt: float = 0.005,
        hysteresis: float = 0.0,
        whole_steps: bool = True,
        omega_tau: float = 0.0,
        suppress: bool = True,
    ):
        if not (threshold > 0 and step > 0 and min_dt >= 0 and 0 <= hysteresis < 1 and omega_tau >= 0):
            raise ValueError(
                f"need threshold > 0, step > 0, min_dt >= 0, 0 <= hysteresis < 1, omega_tau >= 0; got "
                f"{threshold}, {step}, {min_dt}, {hysteresis}, {omega_tau}"
            )
        self.threshold, self.step, self.min_dt, self.hysteresis = threshold, step, min_dt, hysteresis
        self.whole_steps, self.omega_tau = whole_steps, omega_tau
        self.suppress = suppress  # False: omega and switching are followed, no eye is ever drawn without (highlight.mode)
        self._last_above = math.nan
        self.state = SwitchState()
        self._ref: tuple[float, float] | None = None  # (t, theta) of the differencing reference
        self.rejected = 0  # updates ignored: bad input or dt <= 0
        self.restarts = 0  # clocks that jumped back by more than CLOCK_RESTART_S

    def restart(self) -> None:
        """Forget the clock and the switching (the next update starts afresh), without a warning."""
        self.state = SwitchState()
        self._ref = None
        self._last_above = math.nan

    def _steps(self, t: float, since: float) -> int | None:
        """Whole steps from ``since`` to ``t``; None when the span overflows (a clock reset)."""
        phase = (t - since) / self.step + 1e-9
        return math.floor(phase) if math.isfinite(phase) else None

    def _suppressed(self, t: float, since: float) -> str:
        k = self._steps(t, since)
        return LEFT if k is None or k % 2 == 0 else RIGHT

    def update(self, t: float, viewpoint, gaze, target) -> SwitchState:
        """Advance to sample time ``t`` (s) with the eye midpoint, line of sight and object centre."""
        try:
            if not math.isfinite(t):
                raise AngleError("time is not finite")
            (tx, ty, tz), (vx, vy, vz) = target, viewpoint
            o = (float(tx) - float(vx), float(ty) - float(vy), float(tz) - float(vz))  # inf on overflow: refused
            theta = angle3(o, gaze)
        except (ValueError, TypeError):
            self.rejected += 1
            return self.state
        s = self.state
        if self._ref is not None and t < max(s.t, self._ref[0]) - CLOCK_RESTART_S:
            log.warning("eye switch: sample time jumped back from %.6g s to %.6g s; its clock restarts",
                        max(s.t, self._ref[0]), t)  # fmt: skip
            self.restarts += 1
            self.restart()
        if self._ref is None:
            self._ref = (t, theta)
            self.state = SwitchState(t, 0.0, theta, False, NO_EYE, math.nan)
            return self.state
        dt = t - self._ref[0]
        if dt <= 0.0 or (math.isfinite(s.t) and t <= s.t):
            self.rejected += 1
            return s
        omega = s.omega
        if dt >= self.min_dt:
            raw = min(abs(theta - self._ref[1]) / dt, MAX_OMEGA)
            if self.omega_tau > 0:
                omega = s.omega + (1.0 - math.exp(-dt / self.omega_tau)) * (raw - s.omega)
            else:
                omega = raw
            self._ref = (t, theta)
        switching, since = s.switching, s.since
        low = self.threshold * (1.0 - self.hysteresis)
        omega = min(omega, MAX_OMEGA)
        if not switching and omega > self.threshold:
            switching, since = True, t
        if switching and omega > low:
            self._last_above = t
        elif switching:
            stop_at = t
            if self.whole_steps:
                k = self._steps(self._last_above, since)
                stop_at = t if k is None else since + (k + 1) * self.step
            if t >= stop_at - 1e-9 or not math.isfinite(t - since):
                switching, since = False, math.nan
        suppressed = self._suppressed(t, since) if switching and self.suppress else NO_EYE
        self.state = SwitchState(t, omega, theta, switching, suppressed, since)
        return self.state
