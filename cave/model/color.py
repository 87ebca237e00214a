"""RGB <-> HLS, vectorised, and the paper's darkening of neighbour faces.

Arrays have shape ``(..., 3)``; HLS triples are in :mod:`colorsys`'s ``(h, l, s)`` order with
every component in [0, 1]. :func:`rgb_to_hls` and :func:`hls_to_rgb` follow colorsys step by
step (the same branches and the same floating-point operations), so they agree with it to the
last bit or so in float64, on edge cases included.

:func:`darken` is the emphasis of Watanabe & Makino §2.2: lower the lightness L to
``L * (1 - fraction)`` with hue and saturation held. It works on displayable colours, so its
input is clipped to [0, 1] first (the paper truncates brightness at 1 before this step).
Near-grey colours (``max - min < GREY_EPS``) are darkened as greys: colorsys reports a full
saturation for ``(1, 1, 1 - 1e-16)`` (rounding makes ``range / (2 - max - min)`` equal 1),
which darkening would turn into a visibly yellow colour; a grey darkened stays grey.

Clipped coloured colours (docs/model.md): once a channel is clipped at 1 the HLS saturation is
exactly 1, and darkening with S = 1 held leaves that channel at exactly 1 while L stays above
0.5; only the other channels drop, so a coloured metal's neighbours get more chromatic (copper
(0.95, 0.64, 0.54) + 0.2 white: chroma 0.26 -> 0.46 at 11.33 %). This is the paper's rule, kept.
"""

from __future__ import annotations

import numpy as np

GREY_EPS = 1e-6
ONE_THIRD = 1.0 / 3.0
ONE_SIXTH = 1.0 / 6.0
TWO_THIRD = 2.0 / 3.0


def rgb_to_hls(rgb) -> np.ndarray:
    """colorsys.rgb_to_hls on every colour of an array of shape (..., 3)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    maxc = np.maximum(np.maximum(r, g), b)
    minc = np.minimum(np.minimum(r, g), b)
    sumc = maxc + minc
    rangec = maxc - minc
    l = sumc / 2.0
    grey = minc == maxc
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(l <= 0.5, rangec / sumc, rangec / (2.0 - maxc - minc))
        rc = (maxc - r) / rangec
        gc = (maxc - g) / rangec
        bc = (maxc - b) / rangec
    h = np.where(r == maxc, bc - gc, np.where(g == maxc, 2.0 + rc - bc, 4.0 + gc - rc))
    h = (h / 6.0) % 1.0
    h = np.where(grey, 0.0, h)
    s = np.where(grey, 0.0, s)
    return np.stack([h, l, s], axis=-1)


def _v(m1, m2, hue):
    hue = hue % 1.0
    return np.where(
        hue < ONE_SIXTH,
        m1 + (m2 - m1) * hue * 6.0,
        np.where(hue < 0.5, m2, np.where(hue < TWO_THIRD, m1 + (m2 - m1) * (TWO_THIRD - hue) * 6.0, m1)),
    )


def hls_to_rgb(hls) -> np.ndarray:
    """colorsys.hls_to_rgb on every colour of an array of shape (..., 3)."""
    hls = np.asarray(hls, dtype=np.float64)
    h, l, s = hls[..., 0], hls[..., 1], hls[..., 2]
    m2 = np.where(l <= 0.5, l * (1.0 + s), l + s - (l * s))
    m1 = 2.0 * l - m2
    rgb = np.stack([_v(m1, m2, h + ONE_THIRD), _v(m1, m2, h), _v(m1, m2, h - ONE_THIRD)], axis=-1)
    grey = (s == 0.0)[..., None]
    return np.where(grey, l[..., None], rgb)


def darken(rgb, fraction) -> np.ndarray:
    """Lower HLS lightness to ``L * (1 - fraction)``, hue and saturation held.

    ``fraction`` in [0, 1] (a scalar or broadcastable array); input clipped to [0, 1];
    near-grey colours stay grey. Raises ``ValueError`` for a fraction outside [0, 1].
    """
    fraction = np.asarray(fraction, dtype=np.float64)
    if not np.isfinite(fraction).all() or (fraction < 0).any() or (fraction > 1).any():
        raise ValueError(f"darkening fraction must be within [0, 1], got {fraction.tolist()}")
    rgb = np.clip(np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0), 0.0, 1.0)
    hls = rgb_to_hls(rgb)
    keep = 1.0 - fraction
    near_grey = (rgb.max(axis=-1) - rgb.min(axis=-1)) < GREY_EPS
    hls = np.stack([hls[..., 0], hls[..., 1] * keep, np.where(near_grey, 0.0, hls[..., 2])], axis=-1)
    return np.clip(hls_to_rgb(hls), 0.0, 1.0)
