"""The glfw window of a wall: an output that shows the eye targets by the wall's stereo table.

Full screen on a monitor, or a desktop window at a position and size. The renderer draws the
eyes into offscreen targets (with the MSAA); :meth:`WindowOutput.show` then runs the passes of
:func:`wall_node.gl.stereo.passes` for the frame's parity, copying each eye's image pixel for
pixel into its draw buffer and viewport of the back buffer, and :meth:`WindowOutput.present`
swaps (vsync on: frame-sequential stereo depends on it).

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
from wall_node.gl import stereo
from wall_node.gl.context import DisplayError
from wall_node.gl.targets import OffscreenTarget
from wall_node.shaders import COPY_FRAGMENT, COPY_VERTEX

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
        self._copy = self.ctx.program(vertex_shader=COPY_VERTEX, fragment_shader=COPY_FRAGMENT)
        self._triangle = self.ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self._vao = self.ctx.vertex_array(self._copy, [(self._triangle, "2f", "in_pos")])
        self._gl = None
        if quad:  # raw GL: select GL_BACK_LEFT / GL_BACK_RIGHT
            self._gl = ctypes.CDLL("libGL.so.1")
            self._gl.glDrawBuffer.argtypes = [ctypes.c_uint]
        self.shown: list[str] = []  # the eye(s) shown per frame, for tests

    # ------------------------------------------------------------------ the output seam
    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        """Each eye's image size: its viewport's size in this window."""
        sizes = stereo.eye_sizes(self.stereo, self.size)
        return {eye: sizes[eye] for eye in eyes}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        """The eyes this frame's passes show (frame-sequential: only the parity's eye)."""
        return tuple(dict.fromkeys(p.eye for p in stereo.passes(self.stereo, self.size, parity)))

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        """Copy each eye's image into its draw buffer and viewport of the back buffer."""
        ctx = self.ctx
        passes = stereo.passes(self.stereo, self.size, parity)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.screen.use()
        selected = False
        for p in passes:
            ctx.viewport = p.viewport
            self._copy["origin"].value = p.viewport[:2]
            self._copy["image"].value = 0
            targets[p.eye].texture.use(0)
            if p.draw_buffer != stereo.BACK:
                # no moderngl framebuffer call between glDrawBuffer and the draw: it could rebind
                # the default framebuffer's draw buffers behind our back
                self._raw_gl().glDrawBuffer(DRAW_BUFFERS[p.draw_buffer])
                selected = True
            self._vao.render(moderngl.TRIANGLES, vertices=3)
        if selected:
            self._raw_gl().glDrawBuffer(GL_BACK)
        self.shown.append("+".join(p.eye for p in passes))

    def present(self, number: int) -> None:
        self.swap()

    def waiting(self, text: str) -> None:
        self.ctx.screen.use()
        self.ctx.screen.clear(*WAITING_COLOUR, 1.0)
        self.swap()

    def close(self) -> None:
        for obj in (self._vao, self._triangle, self._copy):
            obj.release()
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
