"""One eye of one wall frame, drawn into the framebuffer in use.

Per object and eye: an object outside the eye's frustum is not drawn; a specular object uses
the emphasis shader with its per-face classes (uploaded as an integer texture, one byte per
face); a matte object uses the plain shader and was never classified. Matrices go to GL
column-major as float32, composed eye-relative in float64 first (see ``wall_node.shaders``).
An eye whose projection has reversed-Z depth (:func:`cave.geometry.projection.is_reversed`, what
:class:`wall_node.gl.renderer.GLRenderer` gives where the GL allows: :mod:`wall_node.gl.depth`)
is drawn with GREATER / GEQUAL and depth on [0, 1]; any other with LESS / LEQUAL as GL's default.

Each object draws with a program specialised for it (:func:`wall_node.shaders.defines`: the
scene's light count, the material's ``shininess == 0`` or not, emphasis, the suppressed eye),
all compiled when the renderer is made. What does not change between frames is encoded once
(light intensities, material); the emphasis buffers are rewritten only when the eye's
classification changed (compared with the copy they hold).

Back faces are culled for meshes :func:`wall_node.gl.scene.closed_orientation` found closed and
consistently wound, in both passes, unless the eye may see the inside: its bounding sphere
(scaled by the model's largest stretch bound) reaches the eye or the near plane. A mirroring
model or view (negative determinant) swaps which winding is the front.

Order and overlap with the rasteriser (measured on llvmpipe, 2 cores, interleaved A/B, loaded machine):
objects are drawn nearest bounding-sphere centre first (two overlapping meshes: 0.87-0.88x the
frame time of back to front, the same pixels); a main pass of more than ``CHUNK_FACES`` faces is
drawn in parts, each flushed (:mod:`wall_node.gl.flush`), so llvmpipe rasterises one part while
this thread bins the next (bunny, 69k faces: 0.93-0.97x); a classification that compute deferred
(``compute(defer=True)``, ``EyeView.pending``) runs right after the object's main pass is flushed,
while it rasterises (on the loaded 2-core machine within the noise of the frame with the
classification made before drawing: 0.93-1.09x in 3 benchmark runs and 4 A/B runs; bench_render's "eager" column). An
early depth pre-pass was measured and not kept: 1.3-1.9x (llvmpipe bins every triangle twice),
nor was the emphasis merged into the main pass (a per-face class texel read for every fragment:
1.18x on the cow, 1.30x on the bunny, against a second pass over the emphasised faces only).
"""

from __future__ import annotations

import moderngl
import numpy as np

from cave.config import MAX_LIGHTS, Config, ConfigError
from cave.geometry.projection import eye_relative_mvp, is_reversed
from cave.model.disparity import MOVED
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl.context import uniform
from wall_node.gl.depth import depth_funcs, depth_mode
from wall_node.gl.flush import flush
from wall_node.gl.scene import CLASS_WIDTH, GLScene
from wall_node.host import SOFTWARE_PART_FACES, draw_part_faces, gl_renderer_name
from wall_node.shaders import defines

#: Faces per flushed part of a main pass on a software rasteriser (:meth:`EyeRenderer._main_pass`).
CHUNK_FACES = SOFTWARE_PART_FACES


def _mat4(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float64).T, dtype="f4").tobytes()


def near_reach(projection: np.ndarray) -> float:
    """Distance (m) from the eye to the farthest corner of a glFrustum's near rectangle."""
    p = np.asarray(projection, dtype=np.float64)
    near = p[2, 3] if is_reversed(p) else p[2, 3] / (p[2, 2] - 1.0)  # reversed-Z: clip z is the near distance
    half_w, half_h = near / p[0, 0], near / p[1, 1]  # (r - l) / 2, (t - b) / 2
    x = abs(p[0, 2]) * half_w + half_w  # max(|l|, |r|)
    y = abs(p[1, 2]) * half_h + half_h
    return float(np.sqrt(x * x + y * y + near * near))


class EyeRenderer:
    """Draws one eye of one wall frame into the framebuffer in use."""

    def __init__(self, config: Config, scene: GLScene, items: list[SceneItem], per_vertex: bool = False,
                 emphasis: bool = True, cull: bool = True):  # fmt: skip
        self.config, self.scene, self.items = config, scene, items
        self.per_vertex, self.emphasis, self.cull = per_vertex, emphasis, cull
        lights = config.scene.lights
        if len(lights) > MAX_LIGHTS:  # a config from parse_config never has more
            raise ConfigError([f"scene.lights: {len(lights)} lights; the renderer draws at most {MAX_LIGHTS}"])
        self.n_lights = len(lights)
        self._light_pos = np.array([lt.position for lt in lights], dtype=np.float64).reshape(-1, 3)
        light_int = np.array([lt.intensity for lt in lights], dtype="f4").reshape(-1, 3).tobytes()
        self.draws: dict[tuple[str, int], int] = {}
        # per object: the define sets (plain, suppressed; emphasis, emphasis suppressed) and the fixed uniforms
        self._keys: list[dict[str, tuple[str, ...]]] = []
        self._fixed: list[dict] = []
        for item in items:
            m = item.spec.material
            base = dict(per_vertex=per_vertex, specular_eye=config.highlight.mode in MOVED)
            k = {
                "plain": defines(self.n_lights, m.shininess, **base),
                "suppress": defines(self.n_lights, m.shininess, suppress=True, **base),
            }
            if emphasis and item.specular:  # only a specular object is ever classified
                k["emphasis"] = defines(self.n_lights, m.shininess, emphasis=True, **base)
                k["emphasis_suppress"] = defines(self.n_lights, m.shininess, emphasis=True, suppress=True, **base)
            self._keys.append(k)
            fixed = {"kd": tuple(m.diffuse), "ks": tuple(m.specular), "ka": tuple(m.ambient),
                     "shininess": float(m.shininess)}  # fmt: skip
            if self.n_lights:
                fixed["light_int"] = light_int
            self._fixed.append(fixed)
            for key in k.values():  # compile now, not in the first frame
                scene.program(key)
        self.front_to_back = True  # draw the nearest object first (fewer hidden fragments shaded)
        # main pass in flushed parts of at most this many faces (0: one draw): parts on a software
        # rasteriser, one draw on a GPU (wall_node.host.draw_part_faces)
        self.chunk_faces = draw_part_faces(gl_renderer_name(scene.ctx))
        self.uploads = 0  # emphasis buffer rewrites (a changed classification), for tests
        self._less, self._equal = "<", "<="  # the depth tests of the eye being drawn (reversed: ">", ">=")

    def draw(self, wf: WallFrame, ev: EyeView, face_ids: bool = False) -> int:
        """Draw every visible object for eye ``ev``; returns how many were drawn."""
        scene = self.scene
        ctx = scene.ctx
        ctx.enable(moderngl.DEPTH_TEST)
        reversed_z = is_reversed(ev.projection)  # GLRenderer gave it reversed-Z depth (wall_node.gl.depth)
        self._less, self._equal = depth_funcs(reversed_z)
        mode = depth_mode(ctx) if reversed_z else None
        if mode is not None:
            mode.begin()
        try:
            return self._draw(wf, ev, face_ids)
        finally:
            if mode is not None:
                mode.end()
            ctx.depth_func = "<"

    def _draw(self, wf: WallFrame, ev: EyeView, face_ids: bool) -> int:
        scene = self.scene
        ctx = scene.ctx
        ctx.depth_func = self._less
        drawn = 0
        eye = np.asarray(ev.position, dtype=np.float64)
        light_pos = (self._light_pos - eye).astype("f4").tobytes() if self.n_lights else b""
        view_sign = np.sign(np.linalg.det(np.asarray(ev.view, dtype=np.float64)[:3, :3]))
        reach = near_reach(ev.projection) if self.cull else 0.0
        for i in self._order(wf, ev, eye):
            item, state, gobj = self.items[i], wf.frame.objects[i], scene.objects[i]
            model = state.matrix
            mvp = eye_relative_mvp(ev.projection, ev.view, model)
            self._set_culling(ctx, gobj, model, ev.view, view_sign, reach)
            if face_ids:
                prog = scene.face_id_program()
                uniform(prog, "mvp").write(_mat4(mvp))
                uniform(prog, "object_id").value = i
                scene.face_id_vao(gobj).render()
                drawn += 1
                continue
            suppressed = state.suppressed == ev.eye
            values = self._object_uniforms(i, model, mvp, eye, light_pos)
            if ev.specular is not None:  # highlight.mode: the specular term seen from elsewhere
                values["spec_eye"] = tuple(float(v) for v in np.asarray(ev.specular, dtype=np.float64) - eye)
            key = self._keys[i]["suppress" if suppressed else "plain"]
            self._apply(scene.program(key), values)
            ctx.depth_func = self._less
            self._main_pass(scene.vao(gobj, key), gobj.n_faces)
            if i in ev.pending:  # a deferred classification (compute(defer=True)) runs while this pass rasterises
                flush()
                ev.resolve(i)
            classification = ev.classes[i]
            if classification is not None and "emphasis" in self._keys[i]:
                self._emphasis_pass(i, gobj, item, ev.eye, classification, values, suppressed)
            self.draws[(ev.eye, i)] = self.draws.get((ev.eye, i), 0) + 1
            drawn += 1
        ctx.disable(moderngl.CULL_FACE)
        ctx.front_face = "ccw"
        return drawn

    def _order(self, wf: WallFrame, ev: EyeView, eye: np.ndarray) -> list[int]:
        """The visible objects, nearest bounding-sphere centre first when ``front_to_back``."""
        shown = [i for i in range(len(self.items)) if ev.visible[i]]
        if not self.front_to_back or len(shown) < 2:
            return shown
        objs, states = self.scene.objects, wf.frame.objects

        def distance(i: int) -> float:
            m = states[i].matrix
            return float(np.linalg.norm(m[:3, :3] @ objs[i].centre + m[:3, 3] - eye))

        return sorted(shown, key=distance)

    def _main_pass(self, vao: moderngl.VertexArray, n_faces: int) -> None:
        """Draw all faces; a mesh of more than ``chunk_faces`` in parts, each flushed to the rasteriser."""
        chunk = self.chunk_faces
        if not chunk or n_faces <= chunk:
            vao.render()
            return
        parts = -(-n_faces // chunk)
        for k in range(parts):
            first = n_faces * k // parts
            vao.render(first=3 * first, vertices=3 * (n_faces * (k + 1) // parts - first))
            flush()  # llvmpipe rasterises this part while the next one is binned

    def _set_culling(self, ctx, gobj, model, view, view_sign, reach) -> None:
        """Cull back faces of a closed mesh the eye sees from outside; otherwise draw both sides."""
        if not (self.cull and gobj.orientation):
            ctx.disable(moderngl.CULL_FACE)
            return
        block = model[:3, :3]
        centre = view[:3, :3] @ (block @ gobj.centre + model[:3, 3]) + view[:3, 3]
        stretch = float(np.sqrt((block * block).sum()))  # Frobenius norm >= the largest stretch
        if float(np.sqrt(centre @ centre)) <= gobj.radius * stretch + reach:
            ctx.disable(moderngl.CULL_FACE)  # the eye or the near plane may be inside: show the inside
            return
        sign = gobj.orientation * view_sign * np.sign(np.linalg.det(block))
        ctx.front_face = "ccw" if sign > 0 else "cw"
        ctx.cull_face = "back"
        ctx.enable(moderngl.CULL_FACE)

    def _object_uniforms(self, i, model, mvp, eye, light_pos) -> dict:
        """The uniforms both passes share, computed once per object and eye."""
        rel = model.copy()
        rel[:3, 3] -= eye
        normal = np.linalg.inv(model[:3, :3]).T
        values = {
            "mvp": _mat4(mvp),
            "model_rel": _mat4(rel),
            "normal_matrix": np.ascontiguousarray(normal.T, dtype="f4").tobytes(),
            **self._fixed[i],
        }
        if self.n_lights:
            values["light_pos"] = light_pos
        return values

    @staticmethod
    def _apply(prog, values: dict) -> None:
        """Write the values the program uses (a variant may have compiled some uniforms out)."""
        for key, value in values.items():
            member = prog.get(key, None)
            if member is None:
                continue
            if isinstance(value, bytes):
                member.write(value)
            else:
                member.value = value

    def _emphasis_pass(self, i, gobj, item, eye, classification, values, suppressed) -> None:
        """Redraw only the highlighted and neighbour faces, at equal depth, with the emphasis."""
        scene = self.scene
        buf = gobj.emphasis.get(eye)
        same = (
            buf is not None
            and np.array_equal(buf.highlighted, classification.highlighted)
            and np.array_equal(buf.neighbour, classification.neighbour)
        )
        if not same:
            faces = np.flatnonzero(classification.highlighted | classification.neighbour)
            buf = scene.emphasis_buffers(gobj, eye, len(faces))
            buf.highlighted = classification.highlighted.copy()
            buf.neighbour = classification.neighbour.copy()
            buf.count = len(faces)
            if len(faces):
                buf.ibo.write(item.mesh.faces[faces].astype("u4").tobytes())
                rows = (len(faces) + CLASS_WIDTH - 1) // CLASS_WIDTH  # upload only the rows this pass reads
                padded = np.zeros(rows * CLASS_WIDTH, dtype=np.uint8)
                padded[: len(faces)] = np.where(classification.highlighted[faces], 1, 2)
                buf.classes.write(padded.tobytes(), viewport=(0, 0, CLASS_WIDTH, rows))
            self.uploads += 1
        if buf.count == 0:
            return
        key = self._keys[i]["emphasis_suppress" if suppressed else "emphasis"]
        prog = scene.program(key)
        self._apply(prog, values)
        buf.classes.use(0)
        self._apply(prog, {"face_class": 0, "class_width": CLASS_WIDTH, "darkening": float(item.darkening)})
        scene.ctx.depth_func = self._equal
        scene.emphasis_vao(gobj, buf, key).render(vertices=3 * buf.count)
