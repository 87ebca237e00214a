"""Test patterns for aligning and checking a CAVE's walls, as images (pure numpy).

Every pattern is drawn per wall and eye at the wall's resolution; images are RGB uint8, rows
top to bottom, pixel ``(row j, column i)`` showing the screen point at its centre::

    P = origin + (i + 0.5) / W * du + (1 - (j + 0.5) / H) * dv

with ``origin``, ``du``, ``dv`` the image's lower-left corner and edges on the screen (CAVE
frame, metres; by default the wall's ``pa`` and its width and height edges, or one output's
region of it).

* ``grid``: an alignment grid in CAVE metres: a line wherever a CAVE coordinate that varies
  along the screen is a multiple of the spacing (minor every 0.25 m, major every 1 m). It is
  computed in the CAVE frame, so a line continues across a seam onto the next wall and across
  overlapping outputs; the renderer's screen protector draws the same grid (``grid_mask``).
* ``regions``: each output's region of the wall in its own colour, overlaps brighter, outlines.
* ``eyes``: a different symbol per eye: a red ``L`` in the left eye, a cyan ``R`` in the right.
* ``phase``: a frame-sequential phase test: the left eye's image has a white block in its upper
  left quarter, the right eye's in its upper right; with one eye shut only one block is seen on
  every wall at once.
* ``crosstalk``: white left half in the left eye, white right half in the right eye (black
  elsewhere); what leaks shows as a ghost on the black half. Compensated by the wall's
  ``crosstalk`` coefficients, so the ghost vanishes when they are right.
* ``ramps``: a 16-step grey ramp and red, green and blue ramps, the same in both eyes, for
  matching the brightness of the projectors.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cave.errors import CaveError
from cave.geometry.screens import ScreenBasis
from cave.projectors.crosstalk import compensate

KINDS = ("grid", "regions", "eyes", "phase", "crosstalk", "ramps")
MINOR_M, MAJOR_M = 0.25, 1.0
MINOR_PX, MAJOR_PX = 1.5, 2.5  # line widths, pixels (not whole numbers: no ties between two pixels)
EYE_COLOURS = {"left": (255, 60, 60), "right": (60, 220, 255), "centre": (255, 255, 255)}
REGION_COLOURS = ((200, 60, 60), (60, 200, 60), (60, 60, 220), (200, 200, 40), (200, 40, 200), (40, 200, 200))
#: 5 x 7 glyphs, rows top to bottom.
GLYPHS = {
    "L": ("10000", "10000", "10000", "10000", "10000", "10000", "11111"),
    "R": ("11110", "10001", "10001", "11110", "10100", "10010", "10001"),
    "C": ("01111", "10000", "10000", "10000", "10000", "10000", "01111"),
}


class PatternError(CaveError, ValueError):
    """A pattern kind, size or region that cannot be drawn."""


def frame_of(basis: ScreenBasis) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(origin, du, dv)`` of a whole wall: its lower-left corner and width and height edges."""
    return basis.pa, basis.right * basis.width, basis.up * basis.height


def screen_points(origin, du, dv, size: tuple[int, int]) -> np.ndarray:
    """The CAVE point (metres) at the centre of every pixel, shape (H, W, 3), rows top down."""
    w, h = _size(size)
    u = (np.arange(w) + 0.5) / w
    v = 1.0 - (np.arange(h) + 0.5) / h
    o, du, dv = (np.asarray(x, np.float64) for x in (origin, du, dv))
    return o + u[None, :, None] * du + v[:, None, None] * dv


def grid_mask(origin, du, dv, size: tuple[int, int], spacing: float, width_px: float) -> np.ndarray:
    """Pixels within ``width_px / 2`` pixels of a grid line every ``spacing`` metres (bool, H x W).

    A pixel's distance to a line of CAVE axis k is ``|c/s - round(c/s)| * s / fw`` with ``fw``
    the metres of axis k per pixel (``|du_k| / W + |dv_k| / H``, like GLSL's ``fwidth``); axes
    constant on the screen (``fw`` ~ 0) draw nothing.
    """
    w, h = _size(size)
    if not spacing > 0 or not width_px > 0:
        raise PatternError(f"grid spacing and line width must be > 0, got {spacing!r} m and {width_px!r} px")
    p = screen_points(origin, du, dv, (w, h))
    du, dv = np.asarray(du, np.float64), np.asarray(dv, np.float64)
    mask = np.zeros((h, w), bool)
    for k in range(3):
        fw = abs(du[k]) / w + abs(dv[k]) / h
        if fw < 1e-9:
            continue
        c = p[..., k] / spacing
        dist = np.abs(c - np.round(c)) * spacing / fw
        mask |= dist < width_px / 2
    return mask


def grid(origin, du, dv, size) -> np.ndarray:
    """The alignment grid: grey minor lines every 0.25 m, white major lines every 1 m."""
    w, h = _size(size)
    img = np.zeros((h, w, 3), np.uint8)
    img[grid_mask(origin, du, dv, size, MINOR_M, MINOR_PX)] = 110
    img[grid_mask(origin, du, dv, size, MAJOR_M, MAJOR_PX)] = 255
    return img


def regions(size: tuple[int, int], rects: Sequence[tuple[int, int, int, int]]) -> np.ndarray:
    """Each ``(x, y, w, h)`` rectangle (pixels, origin top left) in its colour, overlaps summed."""
    w, h = _size(size)
    acc = np.zeros((h, w, 3), np.int32)
    for k, (x, y, rw, rh) in enumerate(rects):
        colour = np.array(REGION_COLOURS[k % len(REGION_COLOURS)], np.int32)
        acc[y : y + rh, x : x + rw] += colour // 2
        edge = np.zeros((h, w), bool)
        edge[y : y + rh, x : x + rw] = True
        inner = np.zeros((h, w), bool)
        inner[y + 2 : y + rh - 2, x + 2 : x + rw - 2] = True
        acc[edge & ~inner] = colour
    return np.clip(acc, 0, 255).astype(np.uint8)


def glyph(img: np.ndarray, letter: str, centre: tuple[int, int], height: int, colour) -> tuple[int, int, int, int]:
    """Draw a 5 x 7 glyph of ``height`` pixels centred at (column, row); returns its box x, y, w, h."""
    rows = GLYPHS[letter]
    cell = max(1, height // 7)
    gw, gh = 5 * cell, 7 * cell
    x0, y0 = centre[0] - gw // 2, centre[1] - gh // 2
    for r, line in enumerate(rows):
        for c, bit in enumerate(line):
            if bit == "1":
                ys, xs = slice(max(0, y0 + r * cell), max(0, y0 + (r + 1) * cell)), slice(max(0, x0 + c * cell), max(0, x0 + (c + 1) * cell))
                img[ys, xs] = colour
    return x0, y0, gw, gh


def eye_symbol(size: tuple[int, int], eye: str) -> np.ndarray:
    """The eye-order test: the eye's letter (L, R; C for a mono wall's centre eye), in its colour."""
    w, h = _size(size)
    img = np.zeros((h, w, 3), np.uint8)
    glyph(img, {"left": "L", "right": "R"}.get(str(eye), "C"), (w // 2, h // 2), max(7, int(h * 0.5)),
          EYE_COLOURS.get(str(eye), (255, 255, 255)))  # fmt: skip
    return img


def phase(size: tuple[int, int], eye: str) -> np.ndarray:
    """The phase test: a white block in the upper left (left eye) or upper right (right eye) quarter."""
    w, h = _size(size)
    img = eye_symbol(size, eye) // 3
    if str(eye) == "left":
        img[: h // 2, : w // 2] = 255
    elif str(eye) == "right":
        img[: h // 2, w - w // 2 :] = 255
    else:
        img[: h // 2] = 255
    return img


def crosstalk(size: tuple[int, int], leak: tuple[float, float] = (0.0, 0.0)) -> dict[str, np.ndarray]:
    """The crosstalk test for both eyes, compensated for ``leak`` (left into right, right into left)."""
    w, h = _size(size)
    left, right = np.zeros((h, w, 3)), np.zeros((h, w, 3))
    left[:, : w // 2], right[:, w // 2 :] = 1.0, 1.0
    band = slice(h - max(1, h // 8), h)
    left[band], right[band] = 0.5, 0.5
    dl, dr = compensate(left, right, *leak)
    return {"left": _u8(dl), "right": _u8(dr)}


def ramps(size: tuple[int, int]) -> np.ndarray:
    """16 grey steps (upper half), then red, green and blue ramps (the lower half, one each)."""
    w, h = _size(size)
    img = np.zeros((h, w, 3), np.uint8)
    steps = np.minimum((np.arange(w) * 16) // w, 15)
    img[: h // 2] = (steps * 17).astype(np.uint8)[None, :, None]
    ramp = np.round(np.arange(w) / max(1, w - 1) * 255).astype(np.uint8)
    thirds = np.linspace(h // 2, h, 4).astype(int)
    for k in range(3):
        img[thirds[k] : thirds[k + 1], :, k] = ramp[None, :]
    return img


def _u8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x * 255.0), 0, 255).astype(np.uint8)


def _size(size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise PatternError(f"image size must be (width, height) in pixels, got {size!r}") from None
    if w < 1 or h < 1:
        raise PatternError(f"image size must be at least 1x1 pixels, got {w}x{h}")
    return w, h
