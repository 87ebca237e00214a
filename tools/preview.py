"""The unfolded preview: every wall's image in one picture (left | front | right, floor below).

Vertical walls are placed in a row in the order the user sees them turning from left to right
(by the azimuth of the wall's centre around the CAVE's vertical axis, 0 = front, -z); a floor
(normal up) goes under the wall nearest the front, a ceiling above it. Every image is scaled to
one common pixels-per-metre, so the walls keep their true proportions.
"""

from __future__ import annotations

import math

import numpy as np

from cave.config import Config
from cave.errors import CaveError


class PreviewError(CaveError, ValueError):
    """Nothing to compose into the unfolded preview."""

def unfolded(
    config: Config, images: dict[str, np.ndarray], gap: int = 4, background=(40, 40, 48)
) -> np.ndarray:
    from PIL import Image

    walls = [w for w in config.walls if w.name in images]
    if not walls:
        raise PreviewError("no wall images to compose")
    bases = {w.name: w.basis for w in walls}
    ppm = min(images[w.name].shape[1] / bases[w.name].width for w in walls)
    vertical = [w for w in walls if abs(bases[w.name].normal[1]) < 0.5]
    horizontal = [w for w in walls if abs(bases[w.name].normal[1]) >= 0.5]

    def azimuth(w):
        c = bases[w.name].centre
        return math.atan2(c[0], -c[2])

    vertical.sort(key=azimuth)
    scaled = {}
    for w in walls:
        b = bases[w.name]
        size = (max(1, round(b.width * ppm)), max(1, round(b.height * ppm)))
        scaled[w.name] = np.asarray(Image.fromarray(images[w.name]).resize(size, Image.Resampling.BILINEAR))
    top = max((bases[w.name].pa[1] + bases[w.name].height for w in vertical), default=0.0)
    row_h = max((round((top - bases[w.name].pa[1]) * ppm) for w in vertical), default=0)
    row_w = sum(scaled[w.name].shape[1] for w in vertical) + gap * max(0, len(vertical) - 1)
    lanes = {"floor": [w for w in horizontal if bases[w.name].normal[1] > 0],
             "ceiling": [w for w in horizontal if bases[w.name].normal[1] < 0]}  # fmt: skip
    extra_h = {k: max((scaled[w.name].shape[0] for w in v), default=0) for k, v in lanes.items()}
    height = row_h + sum(h + gap for h in extra_h.values() if h)
    width = max([row_w] + [scaled[w.name].shape[1] for w in horizontal])
    canvas = np.empty((height, width, 3), np.uint8)
    canvas[:] = background
    y0 = extra_h["ceiling"] + gap if extra_h["ceiling"] else 0
    x = 0
    anchor = 0
    for w in vertical:
        img = scaled[w.name]
        y = y0 + round((top - bases[w.name].pa[1] - bases[w.name].height) * ppm)
        canvas[y : y + img.shape[0], x : x + img.shape[1]] = img
        if abs(azimuth(w)) <= min(abs(azimuth(v)) for v in vertical):
            anchor = x
        x += img.shape[1] + gap
    for lane, ws in lanes.items():
        for w in ws:
            img = scaled[w.name]
            y = y0 + row_h + gap if lane == "floor" else 0
            xx = min(anchor, width - img.shape[1])
            canvas[y : y + img.shape[0], xx : xx + img.shape[1]] = img
    return canvas
