"""A projector output's transfer curve from photometer readings (``cave calibrate photometric``).

Readings: the luminance (cd/m²) a photometer measures on an output showing each grey level of
``cave pattern --kind ramps`` (16 steps, signal ``k * 17 / 255``). The model is the display's
power law with a black floor::

    L(v) = black + (peak - black) * v ** gamma,   v = signal in [0, 1]

:func:`fit_transfer` finds ``gamma`` minimising the *relative* squared residuals (a
photometer's error is a fraction of the reading, and the dark steps carry the information
about gamma), with ``black`` and ``peak`` solved in closed form for each gamma (the model is
linear in them): a scan of gamma over [1, 4] in steps of 0.01, then a golden-section search
to 1e-6 around the best step. The result feeds ``outputs[].gamma`` (the projector's own gamma,
which the present pass re-encodes for: :mod:`wall_node.gl.present`), so blending and the
colour maths work in the display's real linear light.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cave.projectors.regions import WarpError

#: the grey levels of ``cave pattern --kind ramps`` (signal, 0..1)
RAMP_LEVELS = tuple(k * 17 / 255 for k in range(16))
GAMMA_RANGE = (1.0, 4.0)


@dataclass(frozen=True)
class Transfer:
    """A fitted transfer curve: gamma, peak white and black (cd/m²), the rms relative residual."""

    gamma: float
    peak: float
    black: float
    rms_relative: float

    @property
    def contrast(self) -> float:
        """Sequential contrast, peak / black (inf with a black of 0)."""
        return self.peak / self.black if self.black > 0 else math.inf


def _solve(v: np.ndarray, lum: np.ndarray, gamma: float) -> tuple[float, float, float]:
    """(black, peak, relative sum of squares) for one gamma: weighted linear least squares."""
    w = 1.0 / lum  # relative residuals: (L - model) / L
    a = np.stack([np.ones_like(v), v**gamma], axis=1) * w[:, None]
    (black, span), *_ = np.linalg.lstsq(a, lum * w, rcond=None)
    black, span = float(black), float(span)
    if black < 0.0:  # no negative light: the best curve through the origin
        black = 0.0
        span = float((lum * v**gamma * w**2).sum() / (v ** (2 * gamma) * w**2).sum())
    model = black + span * v**gamma
    return black, black + span, float((((lum - model) / lum) ** 2).sum())


def fit_transfer(levels: Sequence[float], cd_m2: Sequence[float], where: str = "readings") -> Transfer:
    """The transfer curve through ``(levels, cd_m2)``; :class:`WarpError` naming ``where`` for
    readings that cannot make one (fewer than 4, non-finite, not positive, not increasing)."""
    v = np.asarray(levels, dtype=np.float64)
    lum = np.asarray(cd_m2, dtype=np.float64)
    if v.shape != lum.shape or v.ndim != 1:
        raise WarpError(f"{where}: as many readings as levels, got {v.size} levels and {lum.size} readings")
    if len(v) < 4:
        raise WarpError(f"{where}: at least 4 readings (the ramp has 16), got {len(v)}")
    if not (np.isfinite(v).all() and np.isfinite(lum).all()):
        raise WarpError(f"{where}: a level or reading is not a finite number")
    if (v < 0).any() or (v > 1).any():
        raise WarpError(f"{where}: levels are signals in [0, 1] (k * 17 / 255 for the ramp's steps), got {v.min():g}..{v.max():g}")
    if (lum <= 0).any():
        raise WarpError(f"{where}: readings must be positive cd/m² (a photometer reads black as a small positive value)")
    order = np.argsort(v)
    if (np.diff(lum[order]) < -0.05 * lum.max()).any():
        raise WarpError(f"{where}: the readings fall by more than 5 % of peak between two rising levels: "
                        "are levels and readings in the same order?")  # fmt: skip
    lo, hi = GAMMA_RANGE
    grid = np.arange(lo, hi + 1e-9, 0.01)
    costs = [_solve(v, lum, g)[2] for g in grid]
    k = int(np.argmin(costs))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - phi * (b - a), a + phi * (b - a)
    while b - a > 1e-6:
        if _solve(v, lum, c)[2] < _solve(v, lum, d)[2]:
            b, d = d, c
            c = b - phi * (b - a)
        else:
            a, c = c, d
            d = a + phi * (b - a)
    gamma = float(a + b) / 2.0
    black, peak, ss = _solve(v, lum, gamma)
    return Transfer(round(gamma, 6), float(peak), float(black), math.sqrt(ss / len(v)))
