"""The glfw window of a wall: an output that shows the eye targets by the wall's stereo table.

Full screen on a monitor, or a desktop window at a position and size. The renderer draws the
eyes into offscreen targets (with the MSAA); :meth:`WindowOutput.show` then runs the passes of
:func:`wall_node.gl.stereo.passes` for the frame's parity, drawing each eye's image into its
draw buffer and viewport of the back buffer through the output's final pass
(:mod:`wall_node.gl.present`: warp, blend, colour; with none of them, a copy pixel for pixel),
and :meth:`WindowOutput.present` swaps (vsync on: frame-sequential stereo depends on it) in one
method, :meth:`WindowOutput.swap`.

A wall with projector outputs (``walls[].outputs``): an output that names its own ``monitor`` or
``window`` gets a glfw window of its own (full screen on that monitor, or a desktop window at
``window`` [x, y, w, h]) that it fills; the others are viewports of the wall's window (each its
region's part of it). The first window opened (the wall's, else the first output's own) owns the
context the renderer draws the eyes in; each other window is created sharing its objects
(glfw's ``share``) and has a moderngl context of its own, which draws the eye textures (shared;
framebuffers and vertex arrays are not, so each window makes its own) through the output's final
pass after a ``glFinish`` in the first context. Each output gets its own eye images (its own
region's frustum) and the wall's stereo passes in its viewport or window. :meth:`WindowOutput.swap`
swaps every window of the wall on the one thread, the first window with vsync (interval 1), the
others right after it with interval 0: with vsync on each, N windows could wait for N vertical
blanks a frame (frame-sequential stereo would lose its eye order); without it on all, nothing
would pace the frame.

The O key in any of the wall's windows flips the statistics overlay (``overlay_flips`` counts the
presses; the renderer shows it when that count's parity differs from ``render.overlay``).

Quad-buffer stereo selects ``GL_BACK_LEFT``/``GL_BACK_RIGHT`` with a raw ``glDrawBuffer`` call
(moderngl has no call for the default framebuffer's draw buffer); that raw GL stays in this
module.
"""

from __future__ import annotations

import ctypes
from collections.abc import Mapping
from typing import Any

import moderngl
import numpy as np

from cave.config import Eye, Wall
from cave.projectors import WHOLE_WALL, OutputPlan, plan_outputs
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


def own_window(output: Any) -> bool:
    """Whether a projector output has a window of its own: it names a ``monitor`` or a ``window``."""
    return output.window is not None or output.monitor >= 0


class Surface:
    """One glfw window of a wall with its moderngl context and the outputs it shows (viewports)."""

    def __init__(self, window: Any, ctx: moderngl.Context, size: tuple[int, int], plans: tuple[OutputPlan, ...],
                 whole: bool, gl: ctypes.CDLL | None):  # fmt: skip
        self.window, self.ctx, self.size, self.plans, self.gl = window, ctx, size, plans, gl
        # ``whole``: the window is one output's own, which fills it; else each output its region's part
        self.viewports = {p.name: ((0, 0, *size) if whole else output_viewport(p, size)) for p in plans}
        self.passes: dict[str, OutputPass] = {}  # per view key, made on first show
        self.images: dict[str, tuple[moderngl.Texture, moderngl.Framebuffer]] = {}  # shared eye textures


class WindowOutput:
    """The glfw window(s) of one wall, with the wall's stereo mode; the first owns the GL context."""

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
        self._gl = None
        if quad:  # raw GL: select GL_BACK_LEFT / GL_BACK_RIGHT
            self._gl = ctypes.CDLL("libGL.so.1")
            self._gl.glDrawBuffer.argtypes = [ctypes.c_uint]
        self.plans = plan_outputs(wall)
        self.overlay_flips = 0  # presses of O: each flips the statistics overlay (render.overlay)
        owns = [bool(wall.outputs) and own_window(o) for o in wall.outputs] or [False]
        shared = tuple(p for p, own in zip(self.plans, owns, strict=True) if not own)
        self.surfaces: list[Surface] = []
        try:
            if shared:  # the wall's own window: a wall without outputs, or outputs without their own window
                if fullscreen if fullscreen is not None else wall.window is None:
                    rect, monitor = None, wall.monitor
                else:
                    rect, monitor = (wall.window if wall.window is not None else (0, 0, *(size or wall.resolution))), -1
                self._open(f"cave: {wall.name}", rect, monitor, size or wall.resolution, shared, False, quad)
            for plan, o, own in zip(self.plans, wall.outputs, owns, strict=False):
                if own:
                    self._open(f"cave: {wall.name}.{o.name}", o.window, o.monitor if o.window is None else -1,
                               plan.size, (plan,), True, quad)  # fmt: skip
        except BaseException:
            self.close()
            raise
        main = self.surfaces[0]
        glfw.make_context_current(main.window)
        self.window, self.ctx, self.size = main.window, main.ctx, main.size
        self.viewports = {name: vp for s in self.surfaces for name, vp in s.viewports.items()}
        self.shown: list[str] = []  # the eye(s) shown per frame, for tests

    def _open(self, title: str, rect: tuple[int, int, int, int] | None, monitor_index: int,
              size: tuple[int, int], plans: tuple[OutputPlan, ...], whole: bool, quad: bool) -> None:  # fmt: skip
        """Open one window (full screen on ``monitor_index`` when ``rect`` is None and it exists,
        else a desktop window at ``rect``), sharing the GL objects with the first one."""
        glfw = self.glfw
        monitor = None
        if rect is None and monitor_index >= 0:
            monitors = glfw.get_monitors() or []
            monitor = monitors[monitor_index] if monitor_index < len(monitors) else None
        x, y, w, h = rect if rect is not None else (0, 0, *size)
        share = self.surfaces[0].window if self.surfaces else None
        window = glfw.create_window(w, h, title, monitor, share)
        if not window:
            if quad:
                raise DisplayError(QUAD_BUFFER_UNAVAILABLE)
            raise DisplayError(f"{title}: the display refused an OpenGL 3.3 window of {w}x{h}")
        if monitor is None:
            glfw.set_window_pos(window, x, y)
        glfw.set_key_callback(window, self.key)
        glfw.make_context_current(window)
        # vsync on the first window only: the others swap right after it, in the same vertical blank
        # (each with vsync would wait for a blank of its own: N windows, N blanks a frame)
        glfw.swap_interval(1 if not self.surfaces else 0)
        try:
            ctx = moderngl.create_context(require=330)
        except BaseException:
            glfw.destroy_window(window)
            raise
        fb: tuple[int, int] = tuple(glfw.get_framebuffer_size(window))
        self.surfaces.append(Surface(window, ctx, fb, plans, whole, self._gl))

    # ------------------------------------------------------------------ the output seam
    def views(self, eyes: tuple[str, ...]) -> dict[str, View]:
        """Each output's eye images, at the size of the eye's viewport in the output's viewport."""
        if not self.wall.outputs:
            sizes = stereo.eye_sizes(self.stereo, self.size)
            return {eye: View(eye, sizes[Eye(eye)]) for eye in eyes}
        wanted = {}
        for p in self.plans:
            sizes = stereo.eye_sizes(self.stereo, self.viewports[p.name][2:])
            wanted.update({(p.name, eye): sizes[Eye(eye)] for eye in eyes})
        return output_views(self.plans, wanted)

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        """Each image's size, by view key (the eye itself for a wall without outputs)."""
        return {key: v.size for key, v in self.views(eyes).items()}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        """The eyes this frame's passes show (frame-sequential: only the parity's eye)."""
        return tuple(dict.fromkeys(p.eye for p in stereo.passes(self.stereo, self.size, parity, self.wall.swap_eyes)))

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        """Draw each output's eye images into their draw buffers and viewports of its window's back buffer.

        The eyes were drawn in the first window's context; a window of its own reads them as
        shared textures, after a ``glFinish`` there (GL makes another context's changes visible
        only once they are complete). The first window's context is current again on return.
        """
        several = len(self.surfaces) > 1
        if several:
            self.ctx.finish()
        shown = []
        for k, surface in enumerate(self.surfaces):
            if several:
                self.glfw.make_context_current(surface.window)
            shown.extend(self._show(surface, k == 0, targets, parity))
        if several:
            self.glfw.make_context_current(self.window)
        self.shown.append(shown[0] if len(shown) == 1 else ",".join(shown))

    def _show(self, surface: Surface, main: bool, targets: Mapping[str, OffscreenTarget], parity: int) -> list[str]:
        ctx = surface.ctx
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.screen.use()
        selected = False
        shown = []
        for plan in surface.plans:
            x0, y0, w, h = surface.viewports[plan.name]
            passes = stereo.passes(self.stereo, (w, h), parity, self.wall.swap_eyes)
            for p in passes:
                key = p.eye if not self.wall.outputs else view_key(plan.name, p.eye)
                target = targets[key]
                texture, source = (target.texture, target.resolved) if main else self._shared(surface, key, target)
                final = surface.passes.get(key)
                if final is None:
                    folded = bool(self.wall.outputs) and self.views((p.eye,))[key].folded
                    final = surface.passes[key] = OutputPass(ctx, plan, target.size, folded)
                    ctx.screen.use()
                vx, vy, vw, vh = p.viewport
                if p.draw_buffer != stereo.BACK:
                    # no moderngl framebuffer call between glDrawBuffer and the draw: it could rebind
                    # the default framebuffer's draw buffers behind our back
                    self._raw_gl().glDrawBuffer(DRAW_BUFFERS[p.draw_buffer])
                    selected = True
                final.draw(texture, (x0 + vx, y0 + vy, vw, vh), source)
            shown.append("+".join(p.eye for p in passes))
        if selected:
            self._raw_gl().glDrawBuffer(GL_BACK)
        return shown

    def _shared(self, surface: Surface, key: str,
                target: OffscreenTarget) -> tuple[moderngl.Texture, moderngl.Framebuffer]:  # fmt: skip
        """An eye target's texture as seen from another window's context (shared objects), with a
        framebuffer of that context around it (framebuffers are not shared) for the plain blit."""
        tex = target.texture
        held = surface.images.get(key)
        if held is None or held[0].glo != tex.glo:
            if held is not None:
                held[1].release()  # the framebuffer only: the texture is the first context's
            shared = surface.ctx.external_texture(tex.glo, tex.size, tex.components, tex.samples, tex.dtype)
            held = surface.images[key] = (shared, surface.ctx.framebuffer(color_attachments=[shared]))
            surface.ctx.screen.use()
        return held

    def present(self, number: int) -> None:
        self.swap()

    def waiting(self, text: str) -> None:
        for surface in self.surfaces:
            self.glfw.make_context_current(surface.window)
            surface.ctx.screen.use()
            surface.ctx.screen.clear(*WAITING_COLOUR, 1.0)
        self.glfw.make_context_current(self.window)
        self.swap()

    def close(self) -> None:
        glfw = self.glfw
        for surface in reversed(self.surfaces):  # the first window (the shared objects' owner) last
            glfw.make_context_current(surface.window)
            for final in surface.passes.values():
                final.release()
            for _, fbo in surface.images.values():
                fbo.release()
            surface.passes, surface.images = {}, {}
            glfw.make_context_current(None)
            glfw.destroy_window(surface.window)
        self.surfaces = []
        glfw.terminate()

    def key(self, window: Any, key: int, scancode: int, action: int, mods: int) -> None:
        """A key in one of the wall's windows: O flips the statistics overlay."""
        if action == self.glfw.PRESS and key == self.glfw.KEY_O:
            self.overlay_flips += 1

    # ------------------------------------------------------------------ helpers
    def _raw_gl(self) -> ctypes.CDLL:
        if self._gl is None:
            raise DisplayError(f"wall {self.wall.name}: a {self.stereo} pass needs a quad-buffer window")
        return self._gl

    def read(self, index: int = 0) -> np.ndarray:
        """The back buffer of window ``index`` (0: the first) about to be shown, rows top to bottom,
        RGB uint8 (tests)."""
        surface = self.surfaces[index]
        if index:
            self.glfw.make_context_current(surface.window)
        w, h = surface.size
        data = surface.ctx.screen.read(viewport=(0, 0, w, h), components=3)
        if index:
            self.glfw.make_context_current(self.window)
        return np.frombuffer(data, np.uint8).reshape(h, w, 3)[::-1].copy()

    def swap(self) -> None:
        """Swap every window of the wall, the first (vsync) first, then the others (no vsync) at once."""
        for surface in self.surfaces:
            self.glfw.swap_buffers(surface.window)
        self.glfw.poll_events()


def output_viewport(plan: OutputPlan, window_size: tuple[int, int]) -> tuple[int, int, int, int]:
    """An output's viewport (x, y, w, h; GL pixels, lower-left origin) in the wall's window of ``window_size``:
    its region's part of the window (the whole window for a wall without outputs). An output with a
    window of its own fills that window instead (:class:`Surface`)."""
    ww, wh = window_size
    if plan.name == WHOLE_WALL and plan.region == (0.0, 0.0, 1.0, 1.0):
        return (0, 0, ww, wh)
    x0, y0, x1, y1 = plan.region
    left, bottom = round(x0 * ww), round(y0 * wh)
    return (left, bottom, max(1, round(x1 * ww) - left), max(1, round(y1 * wh) - bottom))
