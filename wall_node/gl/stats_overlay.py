"""The statistics overlay's GL pass, and the GL timestamp of each frame's completion.

:class:`StatsOverlay` draws :func:`wall_node.overlay.overlay_image` over every image the output
is about to show (after the post passes, before the output's final pass, so PNG files, offscreen
reads and windows show it alike, and a projector's warp and blend apply to it as to the scene)
with the application overlay's textured quad (:class:`wall_node.gl.app_draw.Overlay`).

:class:`FrameTimer` puts a ``glQueryCounter(GL_TIMESTAMP)`` after each frame's last command (just
before the swap) and reads it back a frame later (when it is long available), mapped onto the
wall's ``time.monotonic()`` by a calibration of ``glGetInteger64v(GL_TIMESTAMP)`` against it
(redone every :data:`CALIBRATE_EVERY` frames: a GPU's clock is its own). On Mesa's llvmpipe
the GL clock is CLOCK_MONOTONIC itself; where the GL has no timer query (before GL 3.3 /
``ARB_timer_query``) or the functions cannot be found, there is no timer and READY carries no
GL time. The timestamp is when the GL finished drawing the frame, not when the display showed
it: the swap's return (the wall's ``swap_t``) is the closer figure with vsync on, and
``GLX_OML_sync_control``'s counters would give the vertical blank itself (not read here).
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Iterable

import moderngl

from wall_node.gl.app_draw import Overlay
from wall_node.gl.targets import OffscreenTarget
from wall_node.overlay import MARGIN, OverlayStats, overlay_image

GL_TIMESTAMP, GL_QUERY_RESULT, GL_QUERY_RESULT_AVAILABLE = 0x8E28, 0x8866, 0x8867
CALIBRATE_EVERY = 120
RING = 4  # queries in flight at most


class StatsOverlay:
    """Draws the overlay over eye images (``OffscreenTarget``s) in the renderer's context."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.quad = Overlay(ctx)

    def draw(self, targets: Iterable[OffscreenTarget], stats: OverlayStats) -> None:
        for target in targets:
            w, h = target.size
            image = overlay_image(stats, h)
            target.resolved.use()
            self.ctx.viewport = (0, 0, w, h)
            self.quad.size = (w, h)
            self.quad.image(image, MARGIN, MARGIN)

    def release(self) -> None:
        self.quad.release()


def _gl_functions():
    """glGenQueries, glDeleteQueries, glQueryCounter, glGetQueryObjectui64v, glGetInteger64v, glFlush from
    the GL library the current context dispatches through (libglvnd's libGL or libOpenGL)."""
    for name in ("libGL.so.1", "libOpenGL.so.0"):
        try:
            lib = ctypes.CDLL(name)
        except OSError:
            continue
        try:
            gen, delete, counter = lib.glGenQueries, lib.glDeleteQueries, lib.glQueryCounter
            result, integer, flush = lib.glGetQueryObjectui64v, lib.glGetInteger64v, lib.glFlush
        except AttributeError:
            continue
        u, p_u, p64 = ctypes.c_uint, ctypes.POINTER(ctypes.c_uint), ctypes.POINTER(ctypes.c_uint64)
        gen.argtypes, delete.argtypes = [ctypes.c_int, p_u], [ctypes.c_int, p_u]
        counter.argtypes, result.argtypes = [u, u], [u, u, p64]
        integer.argtypes = [u, ctypes.POINTER(ctypes.c_int64)]
        flush.argtypes = []
        return gen, delete, counter, result, integer, flush
    return None


class FrameTimer:
    """GL_TIMESTAMP of each marked frame's completion, on ``time.monotonic()`` seconds."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.available = ctx.version_code >= 330 or "GL_ARB_timer_query" in ctx.extensions
        self._gl = _gl_functions() if self.available else None
        self.available = self._gl is not None
        self._ids = (ctypes.c_uint * RING)()
        self._slots: dict[int, int] = {}  # frame -> ring slot of its query
        self._next = 0
        self._marks = 0
        self._offset_ns = 0
        if self._gl is not None:
            self._gl[0](RING, self._ids)
            self.calibrate()

    def calibrate(self) -> None:
        """monotonic - GL clock (ns): the GL's "now" read between two monotonic readings."""
        if self._gl is None:
            return
        now = ctypes.c_int64()
        before = time.monotonic_ns()
        self._gl[4](GL_TIMESTAMP, ctypes.byref(now))
        after = time.monotonic_ns()
        self._offset_ns = (before + after) // 2 - now.value

    def mark(self, frame: int) -> None:
        """The GL time at which every command issued so far for ``frame`` has completed."""
        if self._gl is None:
            return
        slot = self._next
        self._next = (self._next + 1) % RING
        for f in [f for f, s in self._slots.items() if s == slot]:
            del self._slots[f]
        self._gl[2](self._ids[slot], GL_TIMESTAMP)
        self._gl[5]()  # glFlush: submitted now: a GL that runs commands lazily (llvmpipe) would time it later
        self._slots[frame] = slot
        self._marks += 1
        if self._marks % CALIBRATE_EVERY == 0:
            self.calibrate()

    def completed_at(self, frame: int) -> float | None:
        """When the GL finished ``frame`` (monotonic s); None if it was not marked (or is gone)."""
        slot = self._slots.pop(frame, None)
        if slot is None or self._gl is None:
            return None
        value = ctypes.c_uint64()
        self._gl[3](self._ids[slot], GL_QUERY_RESULT, ctypes.byref(value))  # waits if not yet done
        return (value.value + self._offset_ns) / 1e9

    def release(self) -> None:
        if self._gl is not None:
            self._gl[1](RING, self._ids)
            self._gl = None
