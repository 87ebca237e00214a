"""Psychometric functions, a simulated observer, and maximum-likelihood fits with bootstrap intervals.

A psychometric function gives the probability of a "yes" (yes/no task) or of a correct choice
(2AFC) at stimulus level ``x`` (here: the darkening fraction the procedure varies)::

    psi(x) = guess + (1 - guess - lapse) * F(x; threshold, slope)

with ``F`` one of

* ``weibull``: ``F = 1 - exp(-(x / threshold)^slope)`` (``F(threshold) = 1 - 1/e``), for ``x >= 0``;
* ``logistic``: ``F = 1 / (1 + exp(-slope * ln(x / threshold)))`` (``F(threshold) = 1/2``), the
  log-logistic, whose slope is comparable with the Weibull's.

``guess`` is 0 for yes/no (the false-alarm rate, taken as 0) and 0.5 for 2AFC; ``lapse`` is the
rate of answers given without looking (2 % by default). :class:`Observer` answers from a known
``psi`` (seeded), so a design can be checked and powered before anyone sits in the CAVE.

:func:`fit` is the maximum-likelihood fit of ``threshold`` and ``slope`` (guess and lapse held)
on a grid (log-spaced thresholds over the procedure's range, log-spaced slopes), refined by a
parabola through the best grid point and its neighbours in log threshold; :func:`bootstrap`
is the parametric bootstrap: ``n`` simulated answer sets at the same levels from the fitted
function, each refitted on the same grid, and the 2.5 / 97.5 % percentiles of their thresholds
(the 95 % interval). All vectorised in numpy: one fit of 80 trials and 200 resamples takes a
fraction of a second.

The fit is maximum *a posteriori* under a weak log-normal prior on the slope (:data:`SLOPE_PRIOR`:
median 2.5, sd of ln(slope) 1.0, so 95 % of its mass lies between 0.35 and 18); the threshold
has none. A staircase puts most of its trials near one level, where the likelihood hardly
bounds the slope from above: without the prior a 12-reversal staircase fitted slopes up to 20
(true 3) and its intervals held the true threshold for 21 of 30 simulated participants; with it,
25 of 30; with 20 reversals (about 66 trials) 26 of 30 either way (benchmarks/bench_study.py).
Re-running the staircase in each bootstrap resample (so its levels vary too) was measured and not
kept: the same coverage, ten times the time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

FUNCTIONS = ("weibull", "logistic")
#: slopes of the fitting grid (log-spaced)
SLOPES = np.geomspace(0.5, 20.0, 36)
#: thresholds per fitting grid (log-spaced over the procedure's range)
THRESHOLD_STEPS = 161
_EPS = 1e-12


def function_value(x, threshold, slope, function: str = "weibull") -> np.ndarray:
    """``F(x)`` broadcast over the arguments (levels <= 0 give 0)."""
    x = np.asarray(x, dtype=np.float64)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore", under="ignore"):
        ratio = np.where(x > 0, x, 0.0) / np.asarray(threshold, dtype=np.float64)
        if function == "weibull":
            out = -np.expm1(-(ratio ** np.asarray(slope, dtype=np.float64)))
        elif function == "logistic":
            out = 1.0 / (1.0 + ratio ** (-np.asarray(slope, dtype=np.float64)))
        else:
            raise ValueError(f"unknown psychometric function {function!r} (one of {', '.join(FUNCTIONS)})")
    return np.where(x > 0, np.nan_to_num(out, nan=0.0), 0.0)


def psi(x, threshold, slope, guess: float = 0.0, lapse: float = 0.02, function: str = "weibull") -> np.ndarray:
    """The probability of a yes (or a correct choice) at ``x``."""
    return guess + (1.0 - guess - lapse) * function_value(x, threshold, slope, function)


@dataclass(frozen=True)
class Observer:
    """A simulated participant answering from a known psychometric function, seeded.

    ``--observer threshold=0.12,slope=3,lapse=0.02,seed=7`` (:meth:`parse`); the guess rate
    comes from the task (0 yes/no, 0.5 2AFC).
    """

    threshold: float
    slope: float
    lapse: float = 0.02
    seed: int = 0
    function: str = "weibull"

    @classmethod
    def parse(cls, text: str) -> Observer:
        """``KEY=VALUE,...`` with keys threshold, slope, lapse, seed, function; ValueError names the bad part."""
        values: dict[str, float | int | str] = {}
        for part in filter(None, (p.strip() for p in text.split(","))):
            key, eq, value = part.partition("=")
            key = key.strip()
            if not eq or key not in ("threshold", "slope", "lapse", "seed", "function"):
                raise ValueError(f"expected KEY=VALUE with KEY threshold, slope, lapse, seed or function, got {part!r}")
            if key == "function":
                if value not in FUNCTIONS:
                    raise ValueError(f"function: expected one of {', '.join(FUNCTIONS)}, got {value!r}")
                values[key] = value
                continue
            try:
                number = int(value) if key == "seed" else float(value)
            except ValueError:
                raise ValueError(f"{key}: expected a number, got {value!r}") from None
            if key != "seed" and not math.isfinite(float(number)):
                raise ValueError(f"{key}: expected a finite number, got {value!r}")
            values[key] = number
        for key in ("threshold", "slope"):
            if key not in values:
                raise ValueError(f"missing {key}=VALUE (e.g. threshold=0.12,slope=3,lapse=0.02,seed=7)")
        out = cls(**values)  # type: ignore[arg-type]
        if out.threshold <= 0 or out.slope <= 0 or not 0 <= out.lapse < 0.5:
            raise ValueError(f"need threshold > 0, slope > 0 and 0 <= lapse < 0.5, got {text!r}")
        return out

    def answer(self, level: float, guess: float, key: str) -> bool:
        """A yes (or a correct choice) at ``level``; the same ``key`` (participant, track, trial)
        always gives the same answer, whatever came before."""
        import zlib

        u = np.random.default_rng([self.seed, zlib.crc32(key.encode())]).random()
        return bool(u < float(psi(level, self.threshold, self.slope, guess, self.lapse, self.function)))


@dataclass(frozen=True)
class Fit:
    """A maximum-likelihood fit: the threshold and slope, and the log-likelihood at them."""

    threshold: float
    slope: float
    loglik: float


def _grid(lo: float, hi: float) -> np.ndarray:
    lo = max(lo, hi * 1e-3, _EPS)
    return np.geomspace(lo, hi, THRESHOLD_STEPS)


def _loglik(levels: np.ndarray, yes: np.ndarray, thresholds: np.ndarray, guess: float, lapse: float,
            function: str) -> np.ndarray:  # fmt: skip
    """Log-likelihood (..., thresholds, slopes) of answer sets ``yes`` (..., trials) at ``levels`` (trials,)."""
    p = psi(levels[None, None, :], thresholds[:, None, None], SLOPES[None, :, None], guess, lapse, function)
    p = np.clip(p, _EPS, 1.0 - _EPS)
    lp, lq = np.log(p), np.log1p(-p)  # (T, S, n)
    y = yes.astype(np.float64)
    return np.einsum("...n,tsn->...ts", y, lp) + np.einsum("...n,tsn->...ts", 1.0 - y, lq)


#: the fits' weak prior on the slope: log-normal, median and sd of ln(slope) (see the module docstring)
SLOPE_PRIOR = (2.5, 1.0)


def _slope_prior() -> np.ndarray:
    median, sd = SLOPE_PRIOR
    return -0.5 * ((np.log(SLOPES) - np.log(median)) / sd) ** 2


def _best(ll: np.ndarray, thresholds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(threshold, slope, loglik) of the best grid point per answer set, the threshold refined by a
    parabola in log threshold through the best point and its neighbours (profile over slopes)."""
    ll = ll + _slope_prior()
    profile = ll.max(axis=-1)  # (..., T)
    k = profile.argmax(axis=-1)
    s = np.take_along_axis(ll, k[..., None, None], axis=-2)[..., 0, :].argmax(axis=-1)
    logt = np.log(thresholds)
    kk = np.clip(k, 1, len(thresholds) - 2)
    y0 = np.take_along_axis(profile, (kk - 1)[..., None], -1)[..., 0]
    y1 = np.take_along_axis(profile, kk[..., None], -1)[..., 0]
    y2 = np.take_along_axis(profile, (kk + 1)[..., None], -1)[..., 0]
    denom = y0 - 2.0 * y1 + y2
    step = logt[1] - logt[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        shift = np.where(denom < 0, 0.5 * (y0 - y2) / denom, 0.0)
    inner = (k >= 1) & (k <= len(thresholds) - 2)
    refined = np.where(inner, logt[kk] + np.clip(shift, -0.5, 0.5) * step, logt[k])
    return np.exp(refined), SLOPES[s], profile.max(axis=-1)


def fit(levels: Sequence[float], yes: Sequence[bool], lo: float, hi: float, guess: float = 0.0,
        lapse: float = 0.02, function: str = "weibull") -> Fit:  # fmt: skip
    """The maximum-likelihood threshold and slope of answers ``yes`` at ``levels`` (thresholds
    searched over [lo, hi], the procedure's range)."""
    x = np.asarray(levels, dtype=np.float64)
    y = np.asarray(yes, dtype=bool)
    if x.shape != y.shape or x.ndim != 1 or len(x) == 0:
        raise ValueError(f"need as many answers as levels (at least one), got {x.shape} and {y.shape}")
    thresholds = _grid(lo, hi)
    t, s, ll = _best(_loglik(x, y, thresholds, guess, lapse, function), thresholds)
    return Fit(float(t), float(s), float(ll))


def bootstrap(levels: Sequence[float], best: Fit, lo: float, hi: float, guess: float = 0.0,
              lapse: float = 0.02, function: str = "weibull", n: int = 200,
              seed: int = 0) -> tuple[float, float]:  # fmt: skip
    """The parametric bootstrap's 95 % interval of the threshold (2.5 and 97.5 percentiles of ``n``
    refits of answer sets simulated at ``levels`` from ``best``)."""
    x = np.asarray(levels, dtype=np.float64)
    rng = np.random.default_rng(seed)
    p = psi(x, best.threshold, best.slope, guess, lapse, function)
    sims = rng.random((n, len(x))) < p[None, :]
    thresholds = _grid(lo, hi)
    ts = np.empty(n)
    for start in range(0, n, 50):  # blocks: the (n, T, S) log-likelihoods stay a few MB
        block = sims[start : start + 50]
        ts[start : start + len(block)] = _best(_loglik(x, block, thresholds, guess, lapse, function), thresholds)[0]
    lo95, hi95 = np.percentile(ts, [2.5, 97.5])
    return float(lo95), float(hi95)
