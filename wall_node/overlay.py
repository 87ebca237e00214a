"""The wall's statistics overlay in numbers and pixels (pure numpy: no GL).

What an operator reads on every wall at a glance, as Equalizer, SGCT and nDisplay show it: the
frame number in large digits, then the wall's name and its frame rate, the master's barrier wait
and READY spread, the tracker sample's age when the FRAME was published, the swap spread of the
last frame whose swaps the master knows, and which wall's READY came last (that line in amber on
the lagging wall itself). The figures come from the FRAME (the sample age: both times the
master's) and from the SWAP's stats block (:class:`cave.wire.protocol.SwapStats`, the master's
figures, across hosts mapped through each wall's clock estimate), so every wall shows the same
numbers but its own frame rate, one frame behind (the barrier of a frame closes after it was drawn).

:func:`overlay_image` lays the lines out in a tiny 5 x 7 bitmap font (:data:`FONT`: digits,
capitals, a few signs) scaled by whole pixels, white on a translucent black box, as an RGBA
image that the GL pass (:class:`wall_node.gl.stats_overlay.StatsOverlay`) draws over each eye
image before the output shows it, so PNG files and windows show it alike;
:func:`text_mask` is the same text as a boolean mask (what a test compares pixels against).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass

import numpy as np

GLYPH_W, GLYPH_H = 5, 7
#: 5 x 7 glyphs: 7 rows of 5 columns ("#" on) per character
_GLYPHS = {
    "0": [".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."],
    "1": ["..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."],
    "2": [".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"],
    "3": ["#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###."],
    "4": ["...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."],
    "5": ["#####", "#....", "####.", "....#", "....#", "#...#", ".###."],
    "6": ["..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."],
    "7": ["#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."],
    "8": [".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."],
    "9": [".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."],
    "A": [".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"],
    "B": ["####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."],
    "C": [".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."],
    "D": ["###..", "#..#.", "#...#", "#...#", "#...#", "#..#.", "###.."],
    "E": ["#####", "#....", "#....", "####.", "#....", "#....", "#####"],
    "F": ["#####", "#....", "#....", "####.", "#....", "#....", "#...."],
    "G": [".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####"],
    "H": ["#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"],
    "I": [".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."],
    "J": ["..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."],
    "K": ["#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"],
    "L": ["#....", "#....", "#....", "#....", "#....", "#....", "#####"],
    "M": ["#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"],
    "N": ["#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#"],
    "O": [".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."],
    "P": ["####.", "#...#", "#...#", "####.", "#....", "#....", "#...."],
    "Q": [".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"],
    "R": ["####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"],
    "S": [".####", "#....", "#....", ".###.", "....#", "....#", "####."],
    "T": ["#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."],
    "U": ["#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."],
    "V": ["#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."],
    "W": ["#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."],
    "X": ["#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"],
    "Y": ["#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."],
    "Z": ["#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"],
    ".": [".....", ".....", ".....", ".....", ".....", ".##..", ".##.."],
    ":": [".....", ".##..", ".##..", ".....", ".##..", ".##..", "....."],
    "-": [".....", ".....", ".....", ".###.", ".....", ".....", "....."],
    "/": ["....#", "....#", "...#.", "..#..", ".#...", "#....", "#...."],
    "%": ["##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##"],
    " ": [".....", ".....", ".....", ".....", ".....", ".....", "....."],
}  # fmt: skip


def _glyph(rows: list[str]) -> np.ndarray:
    return np.array([[c == "#" for c in row] for row in rows], dtype=bool).reshape(GLYPH_H, GLYPH_W)


#: character -> 7 x 5 boolean glyph (lower case is drawn as upper case; unknown characters as blanks)
FONT = {c: _glyph(g) for c, g in _GLYPHS.items()}
TEXT = (255, 255, 255, 255)
AMBER = (255, 176, 0, 255)
BOX = (0, 0, 0, 170)
MARGIN = 8  # px from the image's top-left corner to the box


@dataclass(frozen=True)
class OverlayStats:
    """One frame's figures as a wall shows them (ms; None: not known yet)."""

    wall: str
    frame: int
    fps: float | None = None
    barrier_wait_ms: float | None = None
    ready_spread_ms: float | None = None
    sample_age_ms: float | None = None
    swap_spread_ms: float | None = None
    last_wall: str = ""

    def lines(self) -> list[tuple[str, bool]]:
        """The small lines under the frame number, each with whether it is highlighted (amber)."""

        def ms(v: float | None) -> str:
            return "-" if v is None else f"{v:.2f} MS" if abs(v) < 10 else f"{v:.1f} MS"

        fps = "-" if self.fps is None else f"{self.fps:.1f}"
        return [
            (f"{self.wall} {fps} FPS", False),
            (f"BARRIER {ms(self.barrier_wait_ms)}", False),
            (f"READY SPREAD {ms(self.ready_spread_ms)}", False),
            (f"SAMPLE AGE {ms(self.sample_age_ms)}", False),
            (f"SWAP SPREAD {ms(self.swap_spread_ms)}", False),
            (f"LAST READY {self.last_wall or '-'}", bool(self.last_wall) and self.last_wall == self.wall),
        ]


def scales(height: int) -> tuple[int, int]:
    """(large, small) pixels per font pixel for an image ``height`` pixels high."""
    small = max(1, round(height / 250))
    return max(3 * small, height // 48), small


def text_mask(text: str, scale: int) -> np.ndarray:
    """``text`` in the font, ``scale`` pixels per font pixel, one blank column between characters."""
    cells = [FONT.get(c.upper(), FONT[" "]) for c in text] or [FONT[" "]]
    spaced = [np.pad(g, ((0, 0), (0, 1))) for g in cells]
    mask = np.concatenate(spaced, axis=1)[:, :-1]
    return np.kron(mask, np.ones((scale, scale), dtype=bool)).astype(bool)


def layout(stats: OverlayStats, height: int) -> list[tuple[int, int, np.ndarray, bool]]:
    """Each line as (x, y, mask, highlighted), in pixels from the overlay box's top-left corner."""
    big, small = scales(height)
    pad = 2 * small + 2
    out = [(pad, pad, text_mask(str(stats.frame), big), False)]
    y = pad + GLYPH_H * big + 2 * small + 2
    for text, hot in stats.lines():
        out.append((pad, y, text_mask(text, small), hot))
        y += (GLYPH_H + 3) * small
    return out


def overlay_image(stats: OverlayStats, height: int) -> np.ndarray:
    """The overlay as an RGBA uint8 image (rows top to bottom) for an eye image ``height`` px high."""
    lines = layout(stats, height)
    _, small = scales(height)
    pad = 2 * small + 2
    w = max(x + m.shape[1] for x, _, m, _ in lines) + pad
    h = max(y + m.shape[0] for _, y, m, _ in lines) + pad
    img = np.empty((h, w, 4), np.uint8)
    img[:] = BOX
    for x, y, m, hot in lines:
        region = img[y : y + m.shape[0], x : x + m.shape[1]]
        region[m] = AMBER if hot else TEXT
    return img


class OverlayFeed:
    """The wall's side of the overlay: its frame rate from its own swaps, the master's figures
    from the last SWAP; :meth:`stats` gives what the frame being drawn shows."""

    def __init__(self, wall: str, frames: int = 30):
        self.wall = wall
        self._swaps: collections.deque[float] = collections.deque(maxlen=frames)
        self._swap = None  # the last SWAP's stats block (cave.wire.protocol.SwapStats)

    def swapped(self, t: float, stats=None) -> None:
        """A frame was presented at ``t`` (the wall's clock), released by a SWAP with ``stats``."""
        self._swaps.append(t)
        if stats is not None:
            self._swap = stats

    @property
    def fps(self) -> float | None:
        s = self._swaps
        return (len(s) - 1) / (s[-1] - s[0]) if len(s) > 1 and s[-1] > s[0] else None

    def stats(self, frame: int, sample_age_ms: float | None) -> OverlayStats:
        s = self._swap
        if s is None:
            return OverlayStats(self.wall, frame, self.fps, sample_age_ms=sample_age_ms)
        return OverlayStats(self.wall, frame, self.fps, s.barrier_wait_ms, s.ready_spread_ms, sample_age_ms,
                            None if s.swap_spread_ms < 0 else s.swap_spread_ms, s.last_wall)  # fmt: skip
