"""The glfw window of a wall, with the wall's stereo mode."""

from __future__ import annotations

import ctypes

import moderngl
import numpy as np

from cave.config import Wall
from wall_node.compute import WallFrame

QUAD_BUFFER_UNAVAILABLE = (
    "quad-buffer stereo needs an OpenGL visual with stereo (GL_BACK_LEFT/GL_BACK_RIGHT) and this display "
    "offers none; set the wall's stereo to frame_sequential, side_by_side or mono"
)
GL_BACK_LEFT, GL_BACK_RIGHT, GL_BACK = 0x0402, 0x0403, 0x0405
GL_COLOR_BUFFER_BIT, GL_DEPTH_BUFFER_BIT = 0x4000, 0x0100


class WindowOutput:
    """A glfw window for one wall, with the wall's stereo mode."""

    def __init__(self, wall: Wall, size: tuple[int, int] | None = None, fullscreen: bool | None = None,
                 msaa: int = 0):  # fmt: skip
        import glfw

        self.glfw, self.wall, self.stereo = glfw, wall, wall.stereo
        if not glfw.init():
            raise RuntimeError(
                "cannot initialise GLFW: no display (set DISPLAY, or run the wall with --headless)"
            )
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.STEREO, self.stereo == "quad_buffer")
        glfw.window_hint(glfw.SAMPLES, msaa if msaa > 1 else 0)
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
            if self.stereo == "quad_buffer":
                raise RuntimeError(QUAD_BUFFER_UNAVAILABLE)
            raise RuntimeError(f"the display refused an OpenGL 3.3 window of {w}x{h}")
        if monitor is None:
            glfw.set_window_pos(self.window, x, y)
        glfw.make_context_current(self.window)
        glfw.swap_interval(1)  # vsync: frame-sequential stereo depends on it
        self.ctx = moderngl.create_context(require=330)
        self.size = glfw.get_framebuffer_size(self.window)
        self._gl = None
        if self.stereo == "quad_buffer":  # raw GL: select GL_BACK_LEFT / GL_BACK_RIGHT and clear it
            self._gl = ctypes.CDLL("libGL.so.1")
            self._gl.glDrawBuffer.argtypes = [ctypes.c_uint]
            self._gl.glClear.argtypes = [ctypes.c_uint]
            self._gl.glClearColor.argtypes = [ctypes.c_float] * 4
        self.shown: list[str] = []  # the eye(s) drawn per swap, for tests

    def draw(self, r, wf: WallFrame, bg) -> None:
        w, h = self.size
        eyes = {ev.eye: ev for ev in wf.eyes}
        screen = self.ctx.screen
        screen.use()
        if self.stereo == "quad_buffer":
            # no moderngl framebuffer call between glDrawBuffer and the draw: it could rebind
            # the default framebuffer's draw buffers behind our back
            gl = self._gl
            for eye, buffer in (("left", GL_BACK_LEFT), ("right", GL_BACK_RIGHT)):
                gl.glDrawBuffer(buffer)
                gl.glClearColor(*bg, 1.0)
                gl.glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT)
                r.draw_eye_into_viewport(wf, eyes[eye], (0, 0, w, h))
            gl.glDrawBuffer(GL_BACK)
            self.shown.append("left+right")
        elif self.stereo == "side_by_side":
            screen.clear(*bg, 1.0, depth=1.0)
            r.draw_eye_into_viewport(wf, eyes["left"], (0, 0, w // 2, h))
            r.draw_eye_into_viewport(wf, eyes["right"], (w // 2, 0, w - w // 2, h))
            self.shown.append("left|right")
        elif self.stereo == "frame_sequential":
            eye = ("left", "right")[wf.frame.parity]
            screen.clear(*bg, 1.0, depth=1.0)
            r.draw_eye_into_viewport(wf, eyes[eye], (0, 0, w, h))
            self.shown.append(eye)
        else:
            screen.clear(*bg, 1.0, depth=1.0)
            r.draw_eye_into_viewport(wf, eyes["centre"], (0, 0, w, h))
            self.shown.append("centre")

    def read(self) -> np.ndarray:
        w, h = self.size
        img = np.frombuffer(self.ctx.screen.read(viewport=(0, 0, w, h), components=3), np.uint8).reshape(
            h, w, 3
        )
        return img[::-1].copy()

    def swap(self) -> None:
        self.glfw.swap_buffers(self.window)
        self.glfw.poll_events()

    def show_waiting(self) -> None:
        self.ctx.screen.use()
        self.ctx.screen.clear(0.1, 0.1, 0.12, 1.0)
        self.swap()

    def close(self) -> None:
        self.glfw.destroy_window(self.window)
        self.glfw.terminate()
