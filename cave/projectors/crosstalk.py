"""Subtractive stereo-crosstalk compensation: the pure numpy reference of the wall's GL pass.

Stereo glasses leak: through the right shutter (or polariser) the right eye also sees a
fraction ``left_into_right`` of the left image's *luminance*, and the left eye a fraction
``right_into_left`` of the right image's. The suppressed eye of the paper's model (the eye
shown without the highlight) therefore still sees a ghost of the other eye's highlight. With
``a = left_into_right``, ``c = right_into_left`` and linear-light images ``L``, ``R`` what each
eye perceives of the displayed images ``DL``, ``DR`` is::

    PL = DL + c * DR          PR = DR + a * DL

Compensation solves this 2x2 system per pixel and channel for the displayed images that make
the eyes perceive ``TL = black + gain * L`` and ``TR = black + gain * R``::

    DL = (TL - c * TR) / (1 - a c)      DR = (TR - a * TL) / (1 - a c)

A dark pixel of one eye under a bright pixel of the other would need a negative ``D``: the
black level ``black`` is raised just enough that none does, and ``gain`` (<= 1) is lowered
just enough that no ``D`` exceeds 1. ``levels`` computes both, either for the worst pair of
images (``"worst"``: what the walls use, fixed by the coefficients, so the brightness never
changes from frame to frame; for ``a = c`` it is ``black = a``, ``gain = 1 - a``) or for the
given images (``"image"``: the least raise these two images need).

Pixel values are display values in [0, 1] (or uint8 0..255); they are turned into luminance
with the display gamma (``DISPLAY_GAMMA``, 2.2; 1.0 treats the values as linear), compensated,
and turned back. Channels are compensated independently with the same coefficients; the black
level is the same grey for all of them. Leakage coefficients are fractions 0..0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.errors import CaveError

#: Gamma of the display: luminance = value ** DISPLAY_GAMMA (value in 0..1).
DISPLAY_GAMMA = 2.2
#: The largest leakage coefficient accepted (beyond it the glasses are broken, not leaky).
MAX_LEAKAGE = 0.5


class CrosstalkError(CaveError, ValueError):
    """A leakage coefficient, gamma or image pair that compensation cannot use."""


@dataclass(frozen=True)
class Levels:
    """What the eyes perceive after compensation: ``black + gain * X`` (linear light, 0..1)."""

    black: float
    gain: float


def _check(left_into_right: float, right_into_left: float, gamma: float) -> tuple[float, float, float]:
    values = []
    for name, v in (("left_into_right", left_into_right), ("right_into_left", right_into_left)):
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise CrosstalkError(f"crosstalk {name} must be a number, got {v!r}") from None
        if not 0.0 <= v <= MAX_LEAKAGE:  # also refuses NaN
            raise CrosstalkError(f"crosstalk {name} must be 0..{MAX_LEAKAGE}, got {v!r}")
        values.append(v)
    if not (isinstance(gamma, (int, float)) and 0.1 <= gamma <= 10.0):
        raise CrosstalkError(f"display gamma must be 0.1..10, got {gamma!r}")
    return values[0], values[1], float(gamma)


def to_linear(image: np.ndarray, gamma: float = DISPLAY_GAMMA) -> np.ndarray:
    """Display values (uint8, or floats 0..1) -> linear light 0..1, float64."""
    a = np.asarray(image)
    x = a.astype(np.float64) / 255.0 if a.dtype == np.uint8 else np.clip(a.astype(np.float64), 0.0, 1.0)
    return x if gamma == 1.0 else x**gamma


def to_display(linear: np.ndarray, gamma: float = DISPLAY_GAMMA) -> np.ndarray:
    """Linear light -> display values 0..1 (float64; clipped to 0..1 first)."""
    x = np.clip(linear, 0.0, 1.0)
    return x if gamma == 1.0 else x ** (1.0 / gamma)


def levels(left_into_right: float, right_into_left: float, left: np.ndarray | None = None,
           right: np.ndarray | None = None) -> Levels:  # fmt: skip
    """The least black level and the largest gain for which every displayed value is in 0..1.

    Without images: for the worst pair (any images); with the two linear-light images: for
    them. Zero leakage gives ``Levels(0, 1)`` (no change).
    """
    a, c, _ = _check(left_into_right, right_into_left, 1.0)
    if left is None or right is None:
        corners = np.array([0.0, 0.0, 1.0, 1.0]), np.array([0.0, 1.0, 0.0, 1.0])
        lin_l, lin_r = corners
    else:
        lin_l, lin_r = np.asarray(left, np.float64), np.asarray(right, np.float64)
    # D >= 0 needs black >= gain * k with k the larger of these, over every pixel
    need = max(0.0, float(np.max((c * lin_r - lin_l) / (1.0 - c))), float(np.max((a * lin_l - lin_r) / (1.0 - a))))
    det = 1.0 - a * c
    # D <= 1 needs gain * (k (1 - x) + (X - x Y)) <= det for both eyes
    peak = max(float(np.max(need * (1.0 - c) + lin_l - c * lin_r)), float(np.max(need * (1.0 - a) + lin_r - a * lin_l)))
    gain = 1.0 if peak <= det else det / peak
    return Levels(gain * need, gain)


def compensate(left: np.ndarray, right: np.ndarray, left_into_right: float, right_into_left: float,
               gamma: float = DISPLAY_GAMMA, black: str = "worst") -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The displayed left and right images (display values 0..1, float64) that cancel the leak.

    ``left``, ``right``: the eyes' images, same shape (uint8 or floats 0..1, display values).
    ``black``: ``"worst"`` (levels for any images; what the walls do) or ``"image"``.
    """
    a, c, gamma = _check(left_into_right, right_into_left, gamma)
    if np.shape(left) != np.shape(right):
        raise CrosstalkError(f"the two eyes' images differ in shape: {np.shape(left)} and {np.shape(right)}")
    if black not in ("worst", "image"):
        raise CrosstalkError(f"black must be 'worst' or 'image', got {black!r}")
    lin_l, lin_r = to_linear(left, gamma), to_linear(right, gamma)
    lv = levels(a, c) if black == "worst" else levels(a, c, lin_l, lin_r)
    tl, tr = lv.black + lv.gain * lin_l, lv.black + lv.gain * lin_r
    det = 1.0 - a * c
    return to_display((tl - c * tr) / det, gamma), to_display((tr - a * tl) / det, gamma)


def perceived(shown_left: np.ndarray, shown_right: np.ndarray, left_into_right: float,
              right_into_left: float, gamma: float = DISPLAY_GAMMA) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """What each eye sees (linear light) of two displayed images through leaky glasses."""
    a, c, gamma = _check(left_into_right, right_into_left, gamma)
    lin_l, lin_r = to_linear(shown_left, gamma), to_linear(shown_right, gamma)
    return lin_l + c * lin_r, lin_r + a * lin_l


def ghost(rendered_suppressed: np.ndarray, rendered_other: np.ndarray, shown_suppressed: np.ndarray,
          shown_other: np.ndarray, leak_into_suppressed: float, leak_into_other: float, mask: np.ndarray,
          gamma: float = DISPLAY_GAMMA, black: Levels | None = None) -> float:  # fmt: skip
    """How much of the other eye's highlight the suppressed eye still sees, as a fraction.

    ``rendered_*``: the eyes' images as rendered; ``shown_*``: as displayed (compensated, or the
    same images); ``mask``: the highlight's pixels (H x W bool). The suppressed eye should see
    ``black + gain * rendered``; what it sees beyond that, summed over the highlight, divided by
    the highlight's contrast the other eye sees there (``gain * (other - suppressed)``): 0 is no
    ghost, ``leak`` is the whole leak of an uncompensated display. ``black``: the levels the
    display aimed at (default ``Levels(0, 1)``: no compensation).
    """
    lv = black or Levels(0.0, 1.0)
    seen, _ = perceived(shown_suppressed, shown_other, leak_into_other, leak_into_suppressed, gamma)
    want_s = lv.black + lv.gain * to_linear(rendered_suppressed, gamma)
    want_o = lv.black + lv.gain * to_linear(rendered_other, gamma)
    m = np.asarray(mask, bool)
    contrast = float((want_o - want_s)[m].sum())
    if contrast <= 0.0:
        raise CrosstalkError("the mask holds no highlight: the other eye is not brighter there")
    return float((seen - want_s)[m].sum()) / contrast
