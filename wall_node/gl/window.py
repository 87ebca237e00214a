"""The glfw window of a wall: an output that shows the eye targets by the wall's stereo table.

Full screen on a monitor, or a desktop window at a position and size. The renderer draws the
eyes into offscreen targets (with the MSAA); :meth:`WindowOutput.show` then runs the passes of
:func:`wall_node.gl.stereo.passes` for the frame's parity, drawing each eye's image into its
draw buffer and viewport of the back buffer through the output's final pass
(:mod:`wall_node.gl.present`: warp, blend, colour; with none of them, a copy pixel for pixel),
and :meth:`WindowOutput.present` swaps (vsync on: frame-sequential stereo depends on it) in one
method, :meth:`WindowOutput.swap`.

A wall with projector outputs (``walls[].outputs``) shows each in its own viewport of the window
(the output's ``window`` [x, y, w, h] from the window's top-left, else its region's part of the
window), each with its own eye images (its own region's frustum) and stereo passes.

Quad-buffer stereo selects ``GL_BACK_LEFT``/``GL_BACK_RIGHT`` with a raw ``glDrawBuffer`` call
(moderngl has no call for the default framebuffer's draw buffer); that raw GL stays in this
module.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping

import moderngl
import numpy as np

from cave.config import Wall
from cave.warp import WHOLE_WALL, OutputPlan, plan_outputs
from wall_node.gl import stereo
from wall_node.gl.context import DisplayError
from wall_node.gl.outputs import View, output_views, view_key
from wall_node.gl.present import OutputPass
from wall_node.gl.targets import OffscreenTarget

QUAD_BUFFER_UNAVAILABLE = (
    "quad-buffer stereo needs an OpenGL visual with stereo (GL_BACK_LEFT/GL_BACK_RIGHT) and this display "
    "offers none; set the wall's stereo to frame_sequential, side_by_side or mono"
)
GL_BACK_LEFT, GL_BACK_RIGHT, GL_BACK = 0x0402, 0x0403, 0x0405
DRAW_BUFFERS = {stereo.BACK_LEFT: GL_BACK_LEFT, stereo.BACK_RIGHT: GL_BACK_RIGHT}
WAITING_COLOUR = (0.1, 0.1, 0.12)


class WindowOutput:
    """A glfw window for one wall, with the wall's stereo mode; it owns its GL context."""

    def __init__(self, wall: Wall, size: tuple[int, int] | None = None, fullscreen: bool | None = None):
        import glfw

        self.glfw, self.wall, self.stereo = glfw, wall, wall.stereo
        quad = stereo.needs_stereo_visual(self.stereo)
        if not glfw.init():
            raise DisplayError("cannot initialise GLFW: no display (set DISPLAY, or run the wall with --headless)")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.STEREO, quad)
        glfw.window_hint(glfw.SAMPLES, 0)  # the eye targets carry the MSAA
        monitor = None
        if fullscreen if fullscreen is not None else wall.window is None:
            monitors = glfw.get_monitors() or []
            monitor = monitors[wall.monitor] if wall.monitor < len(monitors) else None
        if wall.window is not None:
            x, y, w, h = wall.window
        else:
            w, h = size or wall.resolution
            x = y = 0
        self.window = glfw.create_window(w, h, f"cave: {wall.name}", monitor, None)
        if not self.window:
            glfw.terminate()
            if quad:
                raise DisplayError(QUAD_BUFFER_UNAVAILABLE)
            raise DisplayError(f"the display refused an OpenGL 3.3 window of {w}x{h}")
        if monitor is None:
            glfw.set_window_pos(self.window, x, y)
        glfw.make_context_current(self.window)
        glfw.swap_interval(1)  # vsync: frame-sequential stereo depends on it
        self.ctx = moderngl.create_context(require=330)
        self.size: tuple[int, int] = tuple(glfw.get_framebuffer_size(self.window))  # type: ignore[assignment]
        self.plans = plan_outputs(wall)
        self.viewports = {p.name: output_viewport(p, self.size) for p in self.plans}
        self._passes: dict[str, OutputPass] = {}  # per view key, made on first show
        self._gl = None
        if quad:  # raw GL: select GL_BACK_LEFT / GL_BACK_RIGHT
            self._gl = ctypes.CDLL("libGL.so.1")
            self._gl.glDrawBuffer.argtypes = [ctypes.c_uint]
        self.shown: list[str] = []  # the eye(s) shown per frame, for tests

    # ------------------------------------------------------------------ the output seam
    def views(self, eyes: tuple[str, ...]) -> dict[str, View]:
        """Each output's eye images, at the size of the eye's viewport in the output's viewport."""
        if not self.wall.outputs:
            sizes = stereo.eye_sizes(self.stereo, self.size)
            return {eye: View(eye, sizes[eye]) for eye in eyes}
        wanted = {}
        for p in self.plans:
            sizes = stereo.eye_sizes(self.stereo, self.viewports[p.name][2:])
            wanted.update({(p.name, eye): sizes[eye] for eye in eyes})
        return output_views(self.plans, wanted)

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        """Each image's size, by view key (the eye itself for a wall without outputs)."""
        return {key: v.size for key, v in self.views(eyes).items()}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        """The eyes this frame's passes show (frame-sequential: only the parity's eye)."""
        return tuple(dict.fromkeys(p.eye for p in stereo.passes(self.stereo, self.size, parity, self.wall.swap_eyes)))

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        """Draw each output's eye images into their draw buffers and viewports of the back buffer."""
        ctx = self.ctx
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.screen.use()
        selected = False
        shown = []
        for plan in self.plans:
            x0, y0, w, h = self.viewports[plan.name]
            passes = stereo.passes(self.stereo, (w, h), parity, self.wall.swap_eyes)
            for p in passes:
                key = p.eye if not self.wall.outputs else view_key(plan.name, p.eye)
                target = targets[key]
                final = self._passes.get(key)
                if final is None:
                    folded = bool(self.wall.outputs) and self.views((p.eye,))[key].folded
                    final = self._passes[key] = OutputPass(ctx, plan, target.size, folded)
                    ctx.screen.use()
                vx, vy, vw, vh = p.viewport
                if p.draw_buffer != stereo.BACK:
                    # no moderngl framebuffer call between glDrawBuffer and the draw: it could rebind
                    # the default framebuffer's draw buffers behind our back
                    self._raw_gl().glDrawBuffer(DRAW_BUFFERS[p.draw_buffer])
                    selected = True
                final.draw(target.texture, (x0 + vx, y0 + vy, vw, vh), target.resolved)
            shown.append("+".join(p.eye for p in passes))
        if selected:
            self._raw_gl().glDrawBuffer(GL_BACK)
        self.shown.append(shown[0] if len(shown) == 1 else ",".join(shown))

    def present(self, number: int) -> None:
        self.swap()

    def waiting(self, text: str) -> None:
        self.ctx.screen.use()
        self.ctx.screen.clear(*WAITING_COLOUR, 1.0)
        self.swap()

    def close(self) -> None:
        for final in self._passes.values():
            final.release()
        self._passes = {}
        self.glfw.destroy_window(self.window)
        self.glfw.terminate()

    # ------------------------------------------------------------------ helpers
    def _raw_gl(self) -> ctypes.CDLL:
        if self._gl is None:
            raise DisplayError(f"wall {self.wall.name}: a {self.stereo} pass needs a quad-buffer window")
        return self._gl

    def read(self) -> np.ndarray:
        """The back buffer about to be shown, rows top to bottom, RGB uint8 (tests)."""
        w, h = self.size
        data = self.ctx.screen.read(viewport=(0, 0, w, h), components=3)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def swap(self) -> None:
        self.glfw.swap_buffers(self.window)
        self.glfw.poll_events()


def output_viewport(plan: OutputPlan, window_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """An output's viewport (x, y, w, h; GL pixels, lower-left origin) in a window of ``window_size``.

    The output's ``window`` (from the window's top-left) where given, else its region's part of
    the window (the whole window for a wall without outputs).
    """
    ww, wh = window_size
    if plan.name == WHOLE_WALL and plan.region == (0.0, 0.0, 1.0, 1.0) and plan.window is None:
        return (0, 0, ww, wh)
    if plan.window is not None:
        x, y, w, h = plan.window
        return (x, wh - y - h, w, h)
    x0, y0, x1, y1 = plan.region
    left, bottom = round(x0 * ww), round(y0 * wh)
    return (left, bottom, max(1, round(x1 * ww) - left), max(1, round(y1 * wh) - bottom))
