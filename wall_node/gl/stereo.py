"""How a wall's eyes reach the viewer: a pure table from stereo mode, size and parity to passes.

A *pass* copies one eye's image into one draw buffer of the window at one viewport. Viewports
are ``(x, y, width, height)`` in window pixels with the origin at the lower left (GL's
convention); sizes are ``(width, height)`` in pixels. ``parity`` is the master's frame parity
(0 or 1), the same on every wall, so every frame-sequential wall shows the same eye at the same
moment.

* ``quad_buffer``: left eye to ``back_left``, right eye to ``back_right``, whole window;
* ``frame_sequential``: one eye per swap to ``back``, whole window; parity 0 left, 1 right;
* ``side_by_side``: left eye in the left half (``w // 2`` wide), right eye in the rest, of ``back``;
* ``mono``: the centre eye to ``back``, whole window.

``swap_eyes`` (the wall's ``swap_eyes``: glasses or an emitter that see the eyes the other way
round) puts the right eye's image in every pass the table gives the left eye and vice versa;
the layout itself does not change, and a mono wall has nothing to swap.

A new mode is one more ``StereoMode`` (in ``cave.config``) and one more entry in ``TABLE``; the
window runs any table. This module imports no GL: it is tested without a display.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from dataclasses import dataclass

from cave.config import Eye, StereoMode
from cave.errors import CaveError

BACK, BACK_LEFT, BACK_RIGHT = "back", "back_left", "back_right"
Viewport = tuple[int, int, int, int]


class StereoError(CaveError, ValueError):
    """A stereo mode, window size or parity the table cannot lay out."""


@dataclass(frozen=True)
class Pass:
    """One eye's image into one draw buffer at one viewport (x, y, width, height; GL pixels)."""

    eye: Eye
    draw_buffer: str
    viewport: Viewport


def _quad_buffer(w: int, h: int, parity: int) -> tuple[Pass, ...]:
    return (Pass(Eye.LEFT, BACK_LEFT, (0, 0, w, h)), Pass(Eye.RIGHT, BACK_RIGHT, (0, 0, w, h)))


def _frame_sequential(w: int, h: int, parity: int) -> tuple[Pass, ...]:
    return (Pass((Eye.LEFT, Eye.RIGHT)[parity], BACK, (0, 0, w, h)),)


def _side_by_side(w: int, h: int, parity: int) -> tuple[Pass, ...]:
    if w < 2:
        raise StereoError(f"side_by_side needs a window at least 2 pixels wide, got {w}x{h}")
    return (Pass(Eye.LEFT, BACK, (0, 0, w // 2, h)), Pass(Eye.RIGHT, BACK, (w // 2, 0, w - w // 2, h)))


def _mono(w: int, h: int, parity: int) -> tuple[Pass, ...]:
    return (Pass(Eye.CENTRE, BACK, (0, 0, w, h)),)


TABLE: dict[StereoMode, Callable[[int, int, int], tuple[Pass, ...]]] = {
    StereoMode.QUAD_BUFFER: _quad_buffer,
    StereoMode.FRAME_SEQUENTIAL: _frame_sequential,
    StereoMode.SIDE_BY_SIDE: _side_by_side,
    StereoMode.MONO: _mono,
}
MODES = tuple(TABLE)


def _mode(mode: object) -> StereoMode:
    name = str(getattr(mode, "value", mode))  # a StereoMode or its YAML string
    try:
        found = StereoMode(name)
    except ValueError:
        found = None
    if found not in TABLE:
        raise StereoError(f"stereo mode {name!r} is not one of {', '.join(m.value for m in MODES)}")
    return found


SWAPPED = {Eye.LEFT: Eye.RIGHT, Eye.RIGHT: Eye.LEFT, Eye.CENTRE: Eye.CENTRE}


def passes(mode: object, size: tuple[int, int], parity: int, swap_eyes: bool = False) -> tuple[Pass, ...]:
    """The passes that show one frame of a wall in stereo ``mode`` on a window of ``size``.

    ``swap_eyes``: each pass shows the other eye's image (left <-> right) where it would go.
    """
    layout = TABLE[_mode(mode)]
    try:
        if isinstance(size, (str, bytes)):
            raise TypeError
        w, h = (operator.index(v) for v in size)
    except (TypeError, ValueError):
        raise StereoError(f"window size must be (width, height) in pixels, got {size!r}") from None
    if w < 1 or h < 1:
        raise StereoError(f"window size must be at least 1x1 pixels, got {w}x{h}")
    if parity not in (0, 1) or isinstance(parity, bool):
        raise StereoError(f"frame parity must be 0 or 1, got {parity!r}")
    if not isinstance(swap_eyes, bool):
        raise StereoError(f"swap_eyes must be true or false, got {swap_eyes!r}")
    out = layout(w, h, int(parity))
    if swap_eyes:
        out = tuple(Pass(SWAPPED[Eye(p.eye)], p.draw_buffer, p.viewport) for p in out)
    return out


def eyes(mode: object) -> tuple[Eye, ...]:
    """Every eye a wall in ``mode`` shows, over both parities, in pass order."""
    out: list[Eye] = []
    for parity in (0, 1):
        for p in passes(mode, (2, 1), parity):
            if p.eye not in out:
                out.append(p.eye)
    return tuple(out)


def eye_sizes(mode: object, size: tuple[int, int]) -> dict[Eye, tuple[int, int]]:
    """The image size each eye needs (its viewport's size) on a window of ``size``."""
    out: dict[Eye, tuple[int, int]] = {}
    for parity in (0, 1):
        for p in passes(mode, size, parity):
            dims = (p.viewport[2], p.viewport[3])
            if out.setdefault(p.eye, dims) != dims:  # not in this table; a guard for new modes
                raise StereoError(f"stereo mode {_mode(mode).value}: eye {p.eye.value} has two sizes")
    return out


def needs_stereo_visual(mode: object) -> bool:
    """Whether the mode draws into ``back_left``/``back_right`` (a quad-buffer visual)."""
    return any(p.draw_buffer != BACK for parity in (0, 1) for p in passes(mode, (2, 1), parity))
