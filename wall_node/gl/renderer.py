"""The moderngl wall renderer: off-axis stereo with the emphasised highlight, to any output.

Where the images go is separate from how the eyes reach the viewer:

* **headless** (EGL, no display): each eye renders into its own offscreen framebuffer
  (multisampled, then resolved) and can be read back or written as PNG;
* **window** (glfw; full screen on a monitor, or a window at a position and size), by ``stereo``:
  ``quad_buffer`` (left eye to GL_BACK_LEFT, right to GL_BACK_RIGHT of a stereo visual),
  ``frame_sequential`` (one eye per swap, with vsync; the eye is the master's frame parity, so
  every wall shows the same eye at the same moment), ``side_by_side`` (left eye in the left half)
  and ``mono`` (the centre eye).

Per object and eye: an object outside the eye's frustum is not drawn; a specular object uses
the emphasis shader with its per-face classes (uploaded as an integer texture, one byte per
face); a matte object uses the plain shader and was never classified.
"""

from __future__ import annotations

import ctypes
import logging
from dataclasses import dataclass, replace
from pathlib import Path

import moderngl
import numpy as np

from cave.config import Config, Wall
from cave.projection import eye_relative_mvp
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.shaders import FACE_ID, FLAT, FRAGMENT, VERTEX, source

log = logging.getLogger("cave.wall.gl")
MAX_LIGHTS = 8
CLASS_WIDTH = 4096
QUAD_BUFFER_UNAVAILABLE = (
    "quad-buffer stereo needs an OpenGL visual with stereo (GL_BACK_LEFT/GL_BACK_RIGHT) and this display "
    "offers none; set the wall's stereo to frame_sequential, side_by_side or mono"
)
GL_BACK_LEFT, GL_BACK_RIGHT, GL_BACK = 0x0402, 0x0403, 0x0405
GL_COLOR_BUFFER_BIT, GL_DEPTH_BUFFER_BIT = 0x4000, 0x0100


def standalone_context() -> moderngl.Context:
    """A headless OpenGL 3.3+ context through EGL (Mesa llvmpipe is enough)."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl raises plain Exception when EGL is missing
        raise RuntimeError(f"cannot create a headless OpenGL context through EGL: {exc}") from None


_PARKING: dict[int, moderngl.Framebuffer] = {}


def park(ctx: moderngl.Context) -> None:
    """Bind a tiny framebuffer kept for this purpose before releasing the one in use.

    A standalone context has no default framebuffer, and moderngl restores the binding it found
    when it creates the next framebuffer: had that one been released, GL reports an error.
    """
    fbo = _PARKING.get(id(ctx))
    if fbo is None:
        fbo = _PARKING[id(ctx)] = ctx.framebuffer(color_attachments=[ctx.renderbuffer((1, 1))])
    fbo.use()


@dataclass
class GLObject:
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    vaos: dict
    classes: moderngl.Texture
    n_faces: int
    emph_ibo: moderngl.Buffer  # this eye's emphasised faces (rewritten per eye)
    emph_vaos: dict


class GLScene:
    """GPU copies of the scene's meshes, one set of vertex arrays per shader variant."""

    VARIANTS = {
        "plain": (),
        "suppress": ("SUPPRESS",),
        "emphasis": ("EMPHASIS",),
        "plain_vertex": ("PER_VERTEX",),
        "suppress_vertex": ("SUPPRESS", "PER_VERTEX"),
        "emphasis_vertex": ("EMPHASIS", "PER_VERTEX"),
    }

    def __init__(self, ctx: moderngl.Context, items: list[SceneItem]):
        self.ctx = ctx
        self.programs = {
            name: ctx.program(vertex_shader=source(VERTEX, d), fragment_shader=source(FRAGMENT, d))
            for name, d in self.VARIANTS.items()
        }
        self.programs["face_id"] = ctx.program(vertex_shader=FLAT, fragment_shader=FACE_ID)
        self.objects = []
        for item in items:
            normals = item.prepared.vertex_normals
            data = np.hstack([item.mesh.vertices, normals]).astype("f4")
            vbo = ctx.buffer(data.tobytes())
            ibo = ctx.buffer(item.mesh.faces.astype("u4").tobytes())
            vaos = {}
            for name, prog in self.programs.items():
                layout = (
                    [(vbo, "3f 3f", "in_pos", "in_normal")]
                    if name != "face_id"
                    else [(vbo, "3f 12x", "in_pos")]
                )
                vaos[name] = ctx.vertex_array(prog, layout, index_buffer=ibo, index_element_size=4)
            n = len(item.mesh.faces)
            height = (n + CLASS_WIDTH - 1) // CLASS_WIDTH
            tex = ctx.texture((CLASS_WIDTH, height), 1, dtype="u1")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            emph = ctx.buffer(reserve=max(12, n * 12), dynamic=True)
            emph_vaos = {
                name: ctx.vertex_array(self.programs[name], [(vbo, "3f 3f", "in_pos", "in_normal")],
                                       index_buffer=emph, index_element_size=4)
                for name in ("emphasis", "emphasis_vertex")
            }  # fmt: skip
            self.objects.append(GLObject(vbo, ibo, vaos, tex, n, emph, emph_vaos))

    def release(self) -> None:
        for o in self.objects:
            for vao in (*o.vaos.values(), *o.emph_vaos.values()):
                vao.release()
            o.emph_ibo.release()
            o.vbo.release()
            o.ibo.release()
            o.classes.release()
        for p in self.programs.values():
            p.release()


def _mat4(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float64).T, dtype="f4").tobytes()


class EyeRenderer:
    """Draws one eye of one wall frame into the framebuffer in use."""

    def __init__(self, config: Config, scene: GLScene, items: list[SceneItem], per_vertex: bool = False,
                 emphasis: bool = True):  # fmt: skip
        self.config, self.scene, self.items = config, scene, items
        self.per_vertex, self.emphasis = per_vertex, emphasis
        lights = config.scene.lights[:MAX_LIGHTS]
        self._light_pos = np.zeros((MAX_LIGHTS, 3))
        self._light_int = np.zeros((MAX_LIGHTS, 3), dtype="f4")
        self._light_pos[: len(lights)] = [lt.position for lt in lights]
        self._light_int[: len(lights)] = [lt.intensity for lt in lights]
        self.n_lights = len(lights)
        self.draws: dict[tuple[str, int], int] = {}

    def draw(self, wf: WallFrame, ev: EyeView, face_ids: bool = False) -> int:
        """Draw every visible object for eye ``ev``; returns how many were drawn."""
        ctx = self.scene.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        drawn = 0
        eye = np.asarray(ev.position, dtype=np.float64)
        for i, (item, state, gobj) in enumerate(zip(self.items, wf.frame.objects, self.scene.objects)):
            if not ev.visible[i]:
                continue
            model = state.matrix
            mvp = eye_relative_mvp(ev.projection, ev.view, model)
            if face_ids:
                prog = self.scene.programs["face_id"]
                prog["mvp"].write(_mat4(mvp))
                prog["object_id"].value = i
                gobj.vaos["face_id"].render()
                drawn += 1
                continue
            classification = ev.classes[i]
            suppressed = state.suppressed == ev.eye
            suffix = "_vertex" if self.per_vertex else ""
            values = self._object_uniforms(item, model, mvp, eye)
            name = ("suppress" if suppressed else "plain") + suffix
            self._apply(self.scene.programs[name], values)
            ctx.depth_func = "<"
            gobj.vaos[name].render()
            if self.emphasis and classification is not None:
                self._emphasis_pass(gobj, item, classification, values, suppressed, suffix)
            self.draws[(ev.eye, i)] = self.draws.get((ev.eye, i), 0) + 1
            drawn += 1
        ctx.depth_func = "<"
        return drawn

    def _object_uniforms(self, item, model, mvp, eye) -> dict:
        """The uniforms both passes share, computed once per object and eye."""
        rel = model.copy()
        rel[:3, 3] -= eye
        normal = np.linalg.inv(model[:3, :3]).T
        m = item.spec.material
        return {
            "mvp": _mat4(mvp),
            "model_rel": _mat4(rel),
            "normal_matrix": np.ascontiguousarray(normal.T, dtype="f4").tobytes(),
            "light_pos": (self._light_pos - eye).astype("f4").tobytes(),
            "light_int": self._light_int.tobytes(),
            "n_lights": self.n_lights,
            "kd": m.diffuse,
            "ks": m.specular,
            "ka": m.ambient,
            "shininess": m.shininess,
        }

    @staticmethod
    def _apply(prog, values: dict) -> None:
        for key, value in values.items():
            if isinstance(value, bytes):
                prog[key].write(value)
            else:
                prog[key].value = value

    def _emphasis_pass(self, gobj, item, classification, values, suppressed, suffix) -> None:
        """Redraw only the highlighted and neighbour faces, at equal depth, with the emphasis."""
        faces = np.flatnonzero(classification.highlighted | classification.neighbour)
        if len(faces) == 0:
            return
        gobj.emph_ibo.write(item.mesh.faces[faces].astype("u4").tobytes())
        classes = np.where(classification.highlighted[faces], 1, 2).astype(np.uint8)
        rows = (len(classes) + CLASS_WIDTH - 1) // CLASS_WIDTH  # upload only the rows this pass reads
        padded = np.zeros(rows * CLASS_WIDTH, dtype=np.uint8)
        padded[: len(classes)] = classes
        gobj.classes.write(padded.tobytes(), viewport=(0, 0, CLASS_WIDTH, rows))
        prog = self.scene.programs["emphasis" + suffix]
        self._apply(prog, values)
        gobj.classes.use(0)
        prog["face_class"].value = 0
        prog["class_width"].value = CLASS_WIDTH
        prog["darkening"].value = item.darkening
        prog["suppressed"].value = int(suppressed)
        self.scene.ctx.depth_func = "<="
        gobj.emph_vaos["emphasis" + suffix].render(vertices=3 * len(faces))


class OffscreenTarget:
    """A multisampled framebuffer resolved into a single-sample one for reading back."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int):
        self.ctx, self.size = ctx, size
        samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.resolved = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)],
                                        depth_attachment=ctx.depth_renderbuffer(size))  # fmt: skip
        self.multi = None
        if samples:
            self.multi = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, samples=samples)],
                                         depth_attachment=ctx.depth_renderbuffer(size, samples=samples))  # fmt: skip

    def begin(self, background) -> None:
        fbo = self.multi or self.resolved
        fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        fbo.clear(*background, 1.0, depth=1.0)

    def finish(self) -> None:
        if self.multi is not None:
            self.ctx.copy_framebuffer(self.resolved, self.multi)

    def read(self, components: int = 3) -> np.ndarray:
        data = self.resolved.read(components=components)
        img = np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], components)
        return img[::-1].copy()  # GL rows go bottom-up

    def release(self) -> None:
        park(self.ctx)
        for fbo in (self.resolved, self.multi):
            if fbo is not None:
                for a in (*fbo.color_attachments, fbo.depth_attachment):
                    a.release()
                fbo.release()


class GLRenderer:
    """The wall renderer behind :class:`wall_node.renderer.Renderer` (headless or window)."""

    def __init__(
        self,
        config: Config,
        wall: Wall,
        items: list[SceneItem],
        ctx: moderngl.Context | None = None,
        size: tuple[int, int] | None = None,
        msaa: int | None = None,
        out_dir: str | None = None,
        every: int = 1,
        window=None,
        per_vertex: bool = False,
        emphasis: bool = True,
    ):
        self.config, self.wall, self.items = config, wall, items
        self.window = window
        self.ctx = ctx or (window.ctx if window is not None else standalone_context())
        self.size = size or wall.resolution
        self.msaa = config.render.msaa if msaa is None else msaa
        self.scene = GLScene(self.ctx, items)
        self.eye_renderer = EyeRenderer(config, self.scene, items, per_vertex, emphasis)
        self.out_dir = Path(out_dir) if out_dir else None
        self.every = max(1, every)
        self.targets: dict[str, OffscreenTarget] = {}
        if window is None:
            self.targets = {eye: OffscreenTarget(self.ctx, self.size, self.msaa) for eye in wall.eyes}
        self.last: WallFrame | None = None
        self.eye_passes = 0

    # ------------------------------------------------------------------ drawing
    def render(self, wf: WallFrame) -> None:
        bg = self.config.scene.background
        if self.window is None:
            for ev in wf.eyes:
                target = self.targets[ev.eye]
                target.begin(bg)
                self.eye_renderer.draw(wf, ev)
                target.finish()
                self.eye_passes += 1
        else:
            self.window.draw(self, wf, bg)
        self.last = wf

    def draw_eye_into_viewport(self, wf: WallFrame, ev: EyeView, viewport) -> None:
        self.ctx.viewport = viewport
        self.eye_renderer.draw(wf, ev)
        self.eye_passes += 1

    def image(self, eye: str) -> np.ndarray:
        """The last rendered image of an eye (headless), rows top to bottom, RGB uint8."""
        return self.targets[eye].read()

    def face_ids(self, wf: WallFrame, eye: str) -> np.ndarray:
        """(object, face) index image of an eye: -1 where no object (for tests and analysis)."""
        ev = next(e for e in wf.eyes if e.eye == eye)
        target = OffscreenTarget(self.ctx, self.size, 0)
        target.begin((0.0, 0.0, 0.0))
        self.eye_renderer.draw(wf, ev, face_ids=True)
        rgba = target.read(4).astype(np.int64)
        target.release()
        face = rgba[..., 0] | (rgba[..., 1] << 8) | (rgba[..., 2] << 16)
        obj = rgba[..., 3] - 1
        return np.where(face > 0, obj, -1), face - 1

    def present(self, number: int) -> None:
        if self.window is not None:
            self.window.swap()
            return
        if self.out_dir is not None and self.last is not None and number % self.every == 0:
            self.write_images(number)

    def write_images(self, number: int) -> list[Path]:
        from PIL import Image

        folder = self.out_dir / self.wall.name
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for eye in self.targets:
            path = folder / f"frame{number:06d}_{eye}.png"
            Image.fromarray(self.image(eye)).save(path, compress_level=1)
            paths.append(path)
        return paths

    def waiting(self, text: str) -> None:
        if self.window is not None:
            self.window.show_waiting()

    def close(self) -> None:
        for t in self.targets.values():
            t.release()
        self.scene.release()
        if self.window is not None:
            self.window.close()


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

    def draw(self, r: GLRenderer, wf: WallFrame, bg) -> None:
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


def make_gl_renderer(args, config: Config, wall: Wall, items: list[SceneItem]) -> GLRenderer:
    """The renderer a ``cave wall`` command line asks for."""
    size = None
    if getattr(args, "resolution", None):
        try:
            w, h = (int(v) for v in args.resolution.lower().split("x"))
            size = (w, h)
        except ValueError:
            raise ValueError(f"--resolution must look like 640x512, got {args.resolution!r}") from None
    window_mode = args.window or (wall.display == "window" and not args.headless)
    if window_mode:
        at = getattr(args, "window_at", None)
        if at:
            try:
                x, y = (int(v) for v in at.split(","))
            except ValueError:
                raise ValueError(f"--window-at must look like 40,60, got {at!r}") from None
            w, h = size or wall.resolution
            wall = replace(wall, window=(x, y, w, h))
        return GLRenderer(config, wall, items, window=WindowOutput(wall, size, msaa=config.render.msaa))
    return GLRenderer(config, wall, items, size=size, out_dir=args.out, every=args.every)
