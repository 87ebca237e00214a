"""Another host's clock as seen from this one: offset and drift from four-timestamp exchanges (pure).

Two hosts' ``time.monotonic()`` clocks have unrelated origins (each counts from its own boot)
and run at slightly different rates, so a time one host measured cannot be subtracted from a
time the other measured. The master estimates each wall's clock the way NTP does, over the
messages it already exchanges: the FRAME it sends at ``t0`` (its clock) reaches the wall at
``t1`` (the wall's clock), the wall sends its READY at ``t2`` (the wall's clock) and the master
receives it at ``t3`` (its clock). Then::

    offset = ((t1 - t0) + (t2 - t3)) / 2        remote - local, exact when both legs take as long
    delay  = (t3 - t0) - (t2 - t1)              the round trip without the wall's work

and the error of ``offset`` is at most ``delay / 2`` (the legs' asymmetry). A FRAME that waited
in the wall's queue (the wall was busy) or a READY that waited in the master's inflates one leg,
and its delay with it, so the filter keeps, of each ``window`` consecutive exchanges, the one of
least delay (NTP's clock filter), and fits a line through the kept points of the last
``history`` exchanges (least squares; a window whose best delay is still far above the least of
all, :data:`CONGESTED_S`, is left out): its slope is the drift (remote seconds gained per local
second), its value the offset at any time. Until the kept points span :data:`MIN_DRIFT_SPAN_S` the drift
is 0 and the offset is the least-delay sample's.

A clock that steps (the remote host rebooted, a wall restarted on another host under the same
name) shows as exchanges the estimate cannot explain within their delay bounds; after
:data:`STEP_RUN` of them in a row the estimate starts over (``steps`` counts it).

:class:`ClockEstimate` is what a report shows; :meth:`RemoteClock.to_local` maps a remote time
onto the local clock, :meth:`RemoteClock.to_remote` the other way. Work per exchange is O(1);
the fit runs once per completed window.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

#: exchanges in a row off the estimate by more than their delay bounds (+ STEP_SLACK_S) that mean
#: the remote clock stepped; the estimate then starts over from the next exchange
STEP_RUN, STEP_SLACK_S = 3, 2e-3
#: the least span (s of local time) of kept points a drift is fitted over: over a shorter one the
#: points' noise (a fraction of a ms) would make a drift of hundreds of ppm; until then the drift is 0
MIN_DRIFT_SPAN_S = 10.0
#: a filter window whose least delay exceeds twice the least of all by more than this (s) is not fitted
CONGESTED_S = 0.5e-3


@dataclass(frozen=True)
class Exchange:
    """One round trip: ``t0`` local send, ``t1`` remote receive, ``t2`` remote send, ``t3`` local receive."""

    t0: float
    t1: float
    t2: float
    t3: float

    @property
    def offset(self) -> float:
        """remote - local (s), if both legs took as long."""
        return ((self.t1 - self.t0) + (self.t2 - self.t3)) / 2.0

    @property
    def delay(self) -> float:
        """The round trip without the remote's own work (s); the offset's error is at most half of it."""
        return (self.t3 - self.t0) - (self.t2 - self.t1)

    @property
    def local_mid(self) -> float:
        """The local time the exchange stands for: midway between send and receive."""
        return (self.t0 + self.t3) / 2.0


@dataclass(frozen=True)
class ClockEstimate:
    """The remote clock relative to this one: ``remote = local + offset_s + drift * (local - at_t)``."""

    offset_s: float  # remote - local at ``at_t``
    drift: float  # remote seconds gained per local second (1e-6 = 1 ppm)
    at_t: float  # local time the offset is given for
    delay_s: float  # the least round-trip delay among the kept samples: the offset's error bound x 2
    exchanges: int  # exchanges seen in all

    def as_dict(self) -> dict:
        """Rounded for a summary file (ms, ppm)."""
        return {
            "offset_ms": round(self.offset_s * 1e3, 4),
            "drift_ppm": round(self.drift * 1e6, 3),
            "delay_ms": round(self.delay_s * 1e3, 4),
            "exchanges": self.exchanges,
        }


def fit_line(points: list[tuple[float, float]]) -> tuple[float, float, float]:
    """Least squares ``y = a + b (x - xm)`` through ``points``: (a, b, xm); b = 0 for one point."""
    n = len(points)
    xm = sum(p[0] for p in points) / n
    ym = sum(p[1] for p in points) / n
    sxx = sum((p[0] - xm) ** 2 for p in points)
    if n < 2 or sxx <= 0.0:
        return ym, 0.0, xm
    sxy = sum((p[0] - xm) * (p[1] - ym) for p in points)
    return ym, sxy / sxx, xm


class RemoteClock:
    """One remote host's clock, estimated from :class:`Exchange` samples (module docstring).

    ``window``: exchanges per filter window (the least-delay one is kept); ``history``: the
    exchanges the drift line is fitted over (older ones are forgotten, so a changed drift shows).
    """

    def __init__(self, window: int = 16, history: int = 512):
        if window < 1 or history < window:
            raise ValueError(f"window {window} must be >= 1 and history {history} >= window")
        self.window, self.history = window, history
        self.count = 0
        self._best: Exchange | None = None  # the least-delay exchange of the window being filled
        self._in_window = 0
        # (local mid, offset, delay) of each window's least-delay exchange
        self._points: deque[tuple[float, float, float]] = deque(maxlen=max(2, history // window))
        self._estimate: ClockEstimate | None = None
        self._odd: list[Exchange] = []  # the latest exchanges in a row that the estimate cannot explain
        self.steps = 0  # times the remote clock was found to have stepped (the estimate started over)

    def _stepped(self, e: Exchange) -> bool:
        """Whether ``e`` and the :data:`STEP_RUN` - 1 before it all lie off the estimate by more
        than their own delay bound allows (the remote clock stepped: its host rebooted, or was set)."""
        est = self.estimate()
        if est is None:
            return False
        off = abs(e.offset - self.offset_at(e.local_mid))
        if off <= e.delay / 2 + est.delay_s / 2 + STEP_SLACK_S:
            self._odd.clear()
            return False
        self._odd.append(e)
        return len(self._odd) >= STEP_RUN

    def add(self, t0: float, t1: float, t2: float, t3: float) -> None:
        """One exchange; ignored when its times are not finite or its delay is negative beyond rounding."""
        e = Exchange(t0, t1, t2, t3)
        if not all(map(math.isfinite, (t0, t1, t2, t3))) or e.delay < -1e-3:
            return
        if self._stepped(e):
            self.steps += 1
            self._best, self._in_window, self._estimate = None, 0, None
            self._points.clear()
            self._odd.clear()
        self.count += 1
        if self._best is None or e.delay < self._best.delay:
            self._best = e
        self._in_window += 1
        if self._in_window >= self.window:
            self._points.append((self._best.local_mid, self._best.offset, self._best.delay))
            self._best, self._in_window = None, 0
            self._estimate = None
        elif not self._points:
            self._estimate = None  # no full window yet: the best so far

    @property
    def known(self) -> bool:
        return self.count > 0

    def estimate(self) -> ClockEstimate | None:
        """The offset and drift now; None before the first exchange."""
        if self._estimate is not None:
            if self._estimate.exchanges != self.count:  # the fit is redone per window; the count is now
                self._estimate = replace(self._estimate, exchanges=self.count)
            return self._estimate
        if not self._points:
            b = self._best
            if b is None:
                return None
            self._estimate = ClockEstimate(b.offset, 0.0, b.local_mid, max(0.0, b.delay), self.count)
            return self._estimate
        least = min(p[2] for p in self._points)
        # windows whose best exchange still waited long (the whole window was congested) are left out
        points = [p for p in self._points if p[2] <= 2.0 * least + CONGESTED_S]
        if points[-1][0] - points[0][0] < MIN_DRIFT_SPAN_S:
            best = min(points, key=lambda p: p[2])
            a, slope, xm = best[1], 0.0, best[0]
        else:
            a, slope, xm = fit_line([(p[0], p[1]) for p in points])
        self._estimate = ClockEstimate(a, slope, xm, max(0.0, least), self.count)
        return self._estimate

    def offset_at(self, local_t: float) -> float:
        """remote - local (s) at local time ``local_t``; 0 before any exchange."""
        e = self.estimate()
        if e is None:
            return 0.0
        return e.offset_s + e.drift * (local_t - e.at_t)

    def to_local(self, remote_t: float) -> float:
        """A remote clock's time on the local clock (the drift's own error is second order)."""
        approx = remote_t - self.offset_at(remote_t)
        return remote_t - self.offset_at(approx)

    def to_remote(self, local_t: float) -> float:
        return local_t + self.offset_at(local_t)
