"""One eye of one wall frame, drawn into the framebuffer in use.

Per object and eye: an object outside the eye's frustum is not drawn; a specular object uses
the emphasis shader with its per-face classes (uploaded as an integer texture, one byte per
face); a matte object uses the plain shader and was never classified. Matrices go to GL
column-major as float32, composed eye-relative in float64 first (see ``wall_node.shaders``).
"""

from __future__ import annotations

import moderngl
import numpy as np

from cave.config import MAX_LIGHTS, Config, ConfigError
from cave.projection import eye_relative_mvp
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl.scene import CLASS_WIDTH, GLScene


def _mat4(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float64).T, dtype="f4").tobytes()


class EyeRenderer:
    """Draws one eye of one wall frame into the framebuffer in use."""

    def __init__(self, config: Config, scene: GLScene, items: list[SceneItem], per_vertex: bool = False,
                 emphasis: bool = True):  # fmt: skip
        self.config, self.scene, self.items = config, scene, items
        self.per_vertex, self.emphasis = per_vertex, emphasis
        lights = config.scene.lights
        if len(lights) > MAX_LIGHTS:  # a config from parse_config never has more
            raise ConfigError([f"scene.lights: {len(lights)} lights; the renderer draws at most {MAX_LIGHTS}"])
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
