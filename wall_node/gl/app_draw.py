"""The GL half of the application API: the app's own meshes, the eye it draws, its 2-D overlay.

* :class:`AppMeshes` makes an application's meshes (``wall.mesh(...)``) and draws them with the
  same programs and passes as the walls.yaml scene (``wall_node.gl.eye``): the object is culled
  against the eye's frustum, a specular material is classified for the eye (the paper's model:
  :func:`cave.model.highlight.classify`) and its neighbour faces darkened; ``suppressed`` removes the
  highlight from that eye (an application that switches eyes runs :class:`cave.model.switching.EyeSwitch`
  on the master and sends the state).
* :class:`EyeDraw` is what ``Application.draw`` receives: the eye's name, position (CAVE frame,
  m), projection and view (float64, CAVE -> eye), the navigation (world -> CAVE), the image size,
  and ``draw_scene()`` / ``draw_mesh(mesh, model, world=True)``. ``model`` maps the mesh into the
  world (``world=True``: the navigation is applied, the mesh moves with the world) or straight
  into the CAVE frame (``world=False``: it stays with the user, e.g. a menu at the wand).
* :class:`Overlay` is what ``Application.overlay`` receives: ``size``, ``eye`` and ``rect(x, y,
  w, h, rgba)`` / ``image(rgba, x, y)`` in pixels of the eye's image from its top-left corner,
  alpha-blended over the 3-D image.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import moderngl
import numpy as np

from cave.config import Config, Material
from cave.errors import CaveError
from cave.geometry.meshes import Mesh, load_mesh, make_mesh
from cave.geometry.projection import eye_relative_mvp, frustum_planes, sphere_visible
from cave.model.highlight import Classification, classify, object_darkening, prepare
from cave.wire.protocol import ObjectState
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl.context import uniform
from wall_node.gl.eye import EyeRenderer
from wall_node.gl.scene import GLScene


class AppMeshError(CaveError, ValueError):
    """An application mesh or material that cannot be drawn (the text says which and why)."""


def _material(value: Any, name: str) -> Material:
    if value is None:
        return Material()
    if isinstance(value, Material):
        return value
    if not isinstance(value, Mapping):
        raise AppMeshError(f"mesh {name!r}: material must be a cave.config.Material or a mapping, got {value!r:.60}")
    allowed = {"diffuse", "specular", "shininess", "ambient"}
    unknown = set(value) - allowed
    if unknown:
        raise AppMeshError(f"mesh {name!r}: unknown material keys {sorted(unknown)} (allowed: {sorted(allowed)})")
    try:
        kw: dict[str, Any] = {k: tuple(float(x) for x in v) if k != "shininess" else float(v) for k, v in value.items()}
    except (TypeError, ValueError) as exc:
        raise AppMeshError(f"mesh {name!r}: bad material: {exc}") from None
    for k, v in kw.items():
        values = v if isinstance(v, tuple) else (v,)
        if k != "shininess" and (len(values) != 3 or not all(0.0 <= x <= 1.0 for x in values)):
            raise AppMeshError(f"mesh {name!r}: material.{k} must be three values in 0..1, got {list(values)}")
        if not all(np.isfinite(values)) or (k == "shininess" and values[0] < 0):
            raise AppMeshError(f"mesh {name!r}: material.{k} must be finite (and shininess >= 0)")
    return Material(**kw)


@dataclass
class AppMesh:
    """One application mesh on one wall (its GPU copy and its own pass renderer)."""

    name: str
    item: SceneItem
    scene: GLScene
    renderer: EyeRenderer

    def release(self) -> None:
        self.scene.release()


class AppMeshes:
    """Every mesh an application made on this wall."""

    def __init__(self, config: Config, ctx: moderngl.Context, per_vertex: bool = False, emphasis: bool = True,
                 cull: bool = True):  # fmt: skip
        self.config, self.ctx = config, ctx
        self.per_vertex, self.emphasis, self.cull = per_vertex, emphasis, cull
        self.meshes: list[AppMesh] = []

    def make(self, vertices: Any, faces: Any = None, material: Any = None, name: str = "") -> AppMesh:
        if isinstance(vertices, str | Path):
            spec = str(vertices)
            if not spec.startswith("builtin:") and not Path(spec).is_absolute():
                # as walls.yaml's meshes: relative to the configuration file's folder (the same on every host)
                spec = str((Path(self.config.path).parent if self.config.path else Path.cwd()) / spec)
            name = name or str(vertices)
            mesh: Mesh = load_mesh(spec)
        elif isinstance(vertices, Mesh):
            mesh = vertices
        else:
            if faces is None:
                raise AppMeshError(f"mesh {name!r}: give faces with the vertices")
            mesh = make_mesh(vertices, faces, name)
        name = name or "mesh"
        m = _material(material, name)
        spec_obj = replace(_dummy_object(name, vertices if isinstance(vertices, str) else ""), material=m)
        prepared = prepare(mesh)
        if m.has_specular:
            prepared.warm(self.config.highlight.sample_points)
        centre, radius = mesh.bounding_sphere
        dark = object_darkening(self.config.highlight.darkening, m.diffuse)
        cx, cy, cz = (float(c) for c in centre)
        item = SceneItem(0, spec_obj, mesh, prepared, radius, dark, (cx, cy, cz))
        scene = GLScene(self.ctx, [item])
        renderer = EyeRenderer(self.config, scene, [item], self.per_vertex, self.emphasis, self.cull)
        app_mesh = AppMesh(name, item, scene, renderer)
        self.meshes.append(app_mesh)
        return app_mesh

    def draw(self, mesh: AppMesh, wf: WallFrame, ev: EyeView, model_cave: np.ndarray, suppressed: bool) -> bool:
        """Draw one mesh placed by ``model_cave`` (object -> CAVE) for eye ``ev``; False when not visible."""
        model = np.asarray(model_cave, dtype=np.float64)
        if model.shape != (4, 4) or not np.isfinite(model).all():
            raise AppMeshError(f"mesh {mesh.name!r}: model must be a finite 4x4 matrix")
        item = mesh.item
        block = model[:3, :3]
        stretch = float(np.linalg.norm(block, 2))
        centre = block @ np.asarray(item.centre) + model[:3, 3]
        if not sphere_visible(frustum_planes(ev.projection, ev.view), centre, item.radius * stretch):
            return False
        h = self.config.highlight
        pending: dict[int, Callable[[], Classification]] = {}
        if item.specular and self.emphasis:  # classified while the main pass rasterises (as the scene is)
            pending[0] = partial(classify, item.prepared, model, item.spec.material, self.config.scene.lights,
                                 ev.position, h.neighbour_rings, h.sample_points)  # fmt: skip
        state = ObjectState(tuple(model.ravel().tolist()), ev.eye if suppressed else "none")
        frame = replace(wf.frame, objects=(state,))
        view = EyeView(ev.eye, ev.position, ev.projection, ev.view, ev.fresh, [True], [None], pending=pending)
        mesh.renderer.draw(WallFrame(wf.number, frame, [view]), view)
        return True

    def release(self) -> None:
        for m in self.meshes:
            m.release()
        self.meshes.clear()


def _dummy_object(name: str, mesh: str = ""):
    from cave.config import SceneObject

    return SceneObject(name=name, mesh=mesh or "(arrays)")


class EyeDraw:
    """One eye of one frame, as ``Application.draw`` sees it (module docstring)."""

    def __init__(self, wf: WallFrame, ev: EyeView, size: tuple[int, int], draw_scene, meshes: AppMeshes | None,
                 state: Mapping[str, Any] | None = None):  # fmt: skip
        self.eye: str = ev.eye
        self.position = np.asarray(ev.position, dtype=np.float64)
        self.projection = np.asarray(ev.projection, dtype=np.float64)
        self.view = np.asarray(ev.view, dtype=np.float64)
        self.navigation = wf.frame.navigation_matrix
        self.size = size
        self.frame = wf.number
        self._wf, self._ev, self._draw_scene, self._meshes = wf, ev, draw_scene, meshes
        self._state = state or {}
        self.scene_drawn = False

    def suppressed(self, switch: str) -> bool:
        """Whether the master's ``eye_switch(switch, ...)`` takes the highlight from this eye now."""
        table = self._state.get("eye_switch")
        return isinstance(table, Mapping) and table.get(switch) == self.eye

    def draw_scene(self) -> None:
        """The walls.yaml scene, as the built-in viewer draws it (emphasis, eye switch, culling)."""
        self._draw_scene()
        self.scene_drawn = True

    def draw_mesh(self, mesh: AppMesh, model: Any = None, world: bool = True, suppressed: bool = False,
                  switch: str = "") -> bool:  # fmt: skip
        """Draw an application mesh; ``model`` (4x4, default identity) maps it to the world
        (``world=True``) or to the CAVE frame; ``suppressed`` (or ``switch``: the name of the
        master's ``eye_switch`` for it) removes the highlight from this eye; returns False when
        the eye cannot see it."""
        if self._meshes is None:
            raise AppMeshError("this renderer draws no application meshes")
        suppressed = suppressed or (bool(switch) and self.suppressed(switch))
        m = _model(model, getattr(mesh, "name", "mesh"))
        cave_model = self.navigation @ m if world else m
        return self._meshes.draw(mesh, self._wf, self._ev, cave_model, suppressed)

    def mvp(self, model: Any = None, world: bool = True) -> np.ndarray:
        """projection @ view @ (navigation @) model, composed in float64 (relative to the eye),
        returned as a float32 4x4 (row-major: write it to GL with ``prog["mvp"].write(m.T.tobytes())``)."""
        m = _model(model, "mvp")
        return eye_relative_mvp(self.projection, self.view, self.navigation @ m if world else m)


def _model(model: Any, what: str) -> np.ndarray:
    """A 4x4 float64 model matrix (None: identity); :class:`AppMeshError` naming ``what`` otherwise."""
    if model is None:
        return np.eye(4)
    try:
        m = np.asarray(model, dtype=np.float64)
    except (TypeError, ValueError):
        raise AppMeshError(f"{what}: the model must be a 4x4 matrix of numbers") from None
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise AppMeshError(f"{what}: the model must be a finite 4x4 matrix, got shape {m.shape}")
    return m


_OVERLAY_VS = """
#version 330
in vec2 pos; in vec2 uv;
uniform vec2 size;
out vec2 v_uv;
void main() {
    vec2 ndc = vec2(pos.x / size.x * 2.0 - 1.0, 1.0 - pos.y / size.y * 2.0);
    gl_Position = vec4(ndc, 0.0, 1.0);
    v_uv = uv;
}
"""
_OVERLAY_FS = """
#version 330
in vec2 v_uv;
uniform vec4 colour;
uniform sampler2D image;
uniform bool textured;
out vec4 f_colour;
void main() { f_colour = textured ? texture(image, v_uv) : colour; }
"""


class Overlay:
    """2-D drawing over one eye's image, in pixels from its top-left corner (module docstring)."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=_OVERLAY_VS, fragment_shader=_OVERLAY_FS)
        self.vbo = ctx.buffer(reserve=6 * 4 * 4)
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "2f 2f", "pos", "uv")])
        self.size: tuple[int, int] = (1, 1)
        self.eye = ""

    def _quad(self, x: float, y: float, w: float, h: float) -> None:
        q = np.array([[x, y, 0, 0], [x + w, y, 1, 0], [x + w, y + h, 1, 1],
                      [x, y, 0, 0], [x + w, y + h, 1, 1], [x, y + h, 0, 1]], dtype="f4")  # fmt: skip
        self.vbo.write(q.tobytes())
        uniform(self.prog, "size").value = (float(self.size[0]), float(self.size[1]))
        ctx = self.ctx
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.vao.render()
        ctx.disable(moderngl.BLEND)

    def rect(self, x: float, y: float, w: float, h: float, rgba: Any = (1.0, 1.0, 1.0, 1.0)) -> None:
        c = tuple(float(v) for v in rgba)
        if len(c) == 3:
            c = (*c, 1.0)
        uniform(self.prog, "textured").value = False
        uniform(self.prog, "colour").value = c
        self._quad(x, y, w, h)

    def image(self, rgba: Any, x: float, y: float) -> None:
        """An RGBA (or RGB) uint8 image, rows top to bottom, at pixel (x, y)."""
        a = np.ascontiguousarray(rgba, dtype=np.uint8)
        if a.ndim != 3 or a.shape[2] not in (3, 4):
            raise AppMeshError(f"overlay image must be H x W x 3 or 4 uint8, got shape {a.shape}")
        if a.shape[2] == 3:
            a = np.concatenate([a, np.full(a.shape[:2] + (1,), 255, np.uint8)], axis=2)
        tex = self.ctx.texture((a.shape[1], a.shape[0]), 4, a.tobytes())
        try:
            tex.use(0)
            uniform(self.prog, "image").value = 0
            uniform(self.prog, "textured").value = True
            self._quad(x, y, a.shape[1], a.shape[0])
        finally:
            tex.release()

    def release(self) -> None:
        self.vao.release()
        self.vbo.release()
        self.prog.release()


def attach_app_host(renderer: Any, host: Any, per_vertex: bool, emphasis: bool, cull: bool) -> None:
    """Run an application's wall side in ``renderer`` (a planar or a curved wall's): its meshes
    drawn through the renderer's passes, its overlay pass where the application has one, its
    context's GL handles, and its ``gl_setup`` now."""
    from cave.app import Application

    renderer.app_host = host
    renderer.app_meshes = AppMeshes(renderer.config, renderer.ctx, per_vertex, emphasis, cull)
    if type(host.app).overlay is not Application.overlay:  # no overlay pass for an app without one
        renderer.overlay = Overlay(renderer.ctx)
    c = host.context
    c.ctx, c._mesh_factory, c._darkening = renderer.ctx, renderer.app_meshes.make, renderer.set_darkening
    host.call("gl_setup")


def release_app_host(renderer: Any) -> None:
    """The application's ``gl_cleanup`` and what :func:`attach_app_host` made (nothing without one)."""
    if renderer.app_host is None:
        return
    renderer.app_host.call("gl_cleanup")
    renderer.app_meshes.release()
    if renderer.overlay is not None:
        renderer.overlay.release()


def set_item_darkening(items: list, config: Any, wall_name: str, name: str, fraction: float | None,
                       error: type[Exception]) -> None:  # fmt: skip
    """Set walls.yaml object ``name``'s neighbour darkening in ``items`` (None: walls.yaml's own);
    ``error`` (the renderer's setup error) for an unknown name or a fraction outside 0..1."""
    from dataclasses import replace

    from cave.model.highlight import object_darkening

    index = next((k for k, item in enumerate(items) if item.spec.name == name), None)
    if index is None:
        raise error(f"wall {wall_name}: no scene object named {name!r}")
    item = items[index]
    if fraction is None:
        fraction = object_darkening(config.highlight.darkening, item.spec.material.diffuse)
    elif not 0.0 <= float(fraction) <= 1.0:
        raise error(f"wall {wall_name}: darkening of {name!r} must be in 0..1, got {fraction}")
    items[index] = replace(item, darkening=float(fraction))
