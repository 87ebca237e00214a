"""Blend masks and colour: how much light each output adds where outputs overlap.

* **Colour** (per output, per pixel; :func:`present_colour`): values are 0..1 as rendered, made
  for a reference display of gamma :data:`REFERENCE_GAMMA` (2.2). The light meant is
  ``L = c ** 2.2``; the output emits ``L' = b + (1 - b) * gain * w * L``, where ``w`` is the
  blend weight (in light, so the weights of overlapping outputs sum to 1) and ``b`` the black
  level, raised only where the output does not overlap another (``w == 1``); the value sent is
  ``L' ** (1 / gamma)`` with ``gamma`` the projector's own. With gain 1, black 0, no blend and
  gamma 2.2 the value is ``c`` unchanged (the GL pass then is a plain copy, bit for bit).
* **Blend masks** are images over the eye image (one weight per image pixel, in light, 0..1).
  Made from the overlap geometry (:func:`blend_weights`): each output's weight at a point is its
  distance to the nearest edge of its region that is not on the wall's border, divided by the
  sum of those distances of every output covering the point, raised to ``exponent`` and
  renormalised (1 = a linear ramp in light). Read from a grey PNG (8 or 16 bit; by
  :func:`wall_node.gl.present.read_blend_image`, the core reads no images), the values are
  weights in light.
"""


import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cave.projectors.regions import EDGE_TOLERANCE, WarpError, check_region

#: The display gamma rendered values are meant for.
REFERENCE_GAMMA = 2.2
#: Weights this close to 1 count as "not overlapping" for the black level.
NO_OVERLAP = 1.0 - 1e-4
#: Distance (m) standing in for "no blend edge" (a region edge on the wall's border).
_FAR_M = 1e3


def _edge_distance(region: Sequence[float], x: np.ndarray, y: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    """Distance (m) from (x, y) (wall fractions) to the nearest blend edge of ``region``; 0 outside."""
    x0, y0, x1, y1 = region
    w, h = size_m
    d = np.full(np.broadcast(x, y).shape, _FAR_M)
    for edge, dist in ((x0, (x - x0) * w), (1.0 - x1, (x1 - x) * w), (y0, (y - y0) * h), (1.0 - y1, (y1 - y) * h)):
        if edge > EDGE_TOLERANCE:  # an edge on the wall's border blends with nothing
            d = np.minimum(d, dist)
    inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return np.where(inside, np.maximum(d, 0.0), 0.0)


def blend_weights(regions: Sequence[Sequence[float]], index: int, size: tuple[int, int],
                  wall_size_m: tuple[float, float] = (1.0, 1.0), exponent: float = 1.0) -> np.ndarray:  # fmt: skip
    """Output ``index``'s blend weights (in light) over its eye image of ``size`` (w, h) pixels.

    float64 (h, w), rows bottom to top (GL's texture rows), sampled at pixel centres. Where
    outputs overlap, the weights of all of them sum to 1 (see the module docstring).
    """
    regions = [check_region(r) for r in regions]
    if not 0 <= index < len(regions):
        raise WarpError(f"no output {index} among {len(regions)}")
    if not (math.isfinite(exponent) and exponent > 0):
        raise WarpError(f"the blend exponent must be positive, got {exponent}")
    x0, y0, x1, y1 = regions[index]
    w, h = size
    s = (np.arange(w) + 0.5) / w
    t = (np.arange(h) + 0.5) / h
    x, y = np.meshgrid(x0 + s * (x1 - x0), y0 + t * (y1 - y0))
    raw = np.array([_edge_distance(r, x, y, wall_size_m) for r in regions])
    top = raw.max(axis=0)  # per point: the ratios, hence the weights, do not change; no overflow
    with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
        dists = np.where(top > 0, raw / np.where(top > 0, top, 1.0), 0.0) ** exponent
        total = dists.sum(axis=0)
        out = np.where(total > 0, dists[index] / np.where(total > 0, total, 1.0), 1.0)
    return out


#: The PNG file signature.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG colour types by number (the IHDR chunk's byte 9).
PNG_COLOUR_TYPES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey with alpha", 6: "RGBA"}


def png_header(path: str | Path) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` from a PNG's IHDR chunk (no pixels decoded).

    Raises :class:`WarpError` naming the file when it cannot be read or is not a PNG.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except OSError as exc:
        raise WarpError(f"{path}: cannot read the blend mask: {exc.strerror}") from None
    if not head.startswith(PNG_SIGNATURE):
        what = "an empty file" if not head else f"starts {head[:8]!r}"
        raise WarpError(f"{path}: the blend mask is not a PNG image ({what})")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise WarpError(f"{path}: the blend mask is a broken PNG (no IHDR header chunk)")
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    return width, height, head[24], head[25]


def check_blend_mask(path: str | Path, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """A blend mask's pixels ``(w, h)``; :class:`WarpError` unless it is an 8- or 16-bit grey PNG
    of the shape (aspect ratio within 1 %) of an output of ``size`` pixels.

    Only the header is read (the core decodes no images); the wall decodes the pixels.
    """
    width, height, depth, colour = png_header(path)
    if width < 1 or height < 1:
        raise WarpError(f"{path}: the blend mask is {width}x{height} pixels")
    if colour != 0 or depth not in (8, 16):
        kind = PNG_COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise WarpError(f"{path}: a blend mask is a grey PNG of 8 or 16 bits, this one is {kind}, {depth} bit")
    if size is not None:
        w, h = size
        if abs((width / height) / (w / h) - 1.0) > 0.01:
            raise WarpError(f"{path}: the blend mask is {width}x{height} pixels, not the shape of its output "
                            f"({w}x{h}); it is stretched over the output's image, so make it {w}x{h}")  # fmt: skip
    return width, height


def present_colour(c, weight=1.0, gain=(1.0, 1.0, 1.0), gamma: float = REFERENCE_GAMMA,
                   black: float = 0.0) -> np.ndarray:  # fmt: skip
    """The value an output sends for rendered value(s) ``c`` (..., 3) at blend ``weight``."""
    c = np.asarray(c, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)[..., None] if np.ndim(weight) else float(weight)
    b_arr = np.where(np.asarray(weight) >= NO_OVERLAP, black, 0.0)
    b = b_arr[..., None] if np.ndim(b_arr) else float(b_arr)
    light = np.clip(c, 0.0, 1.0) ** REFERENCE_GAMMA
    out = b + (1.0 - b) * np.asarray(gain, dtype=np.float64) * w * light
    return np.clip(out, 0.0, 1.0) ** (1.0 / gamma)


def to_light(value, gamma: float = REFERENCE_GAMMA) -> np.ndarray:
    """The light a projector of ``gamma`` emits for ``value`` (0..1)."""
    return np.clip(np.asarray(value, dtype=np.float64), 0.0, 1.0) ** gamma


def from_light(light, gamma: float = REFERENCE_GAMMA) -> np.ndarray:
    """The value that makes a projector of ``gamma`` emit ``light`` (0..1)."""
    return np.clip(np.asarray(light, dtype=np.float64), 0.0, 1.0) ** (1.0 / gamma)
