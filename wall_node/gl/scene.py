"""GPU copies of the scene: meshes, shader programs, vertex arrays and per-face class textures.

Programs are compiled once per distinct ``#define`` set (:func:`wall_node.shaders.defines`) and
only when a draw first needs them (:meth:`GLScene.program`); vertex arrays likewise, per object
and program. ``GLScene.programs`` keeps the generic variants by name (any light count up to
``MAX_LIGHTS``, material tests at run time) for passes that share the shading code.

Back-face culling: :func:`closed_orientation` decides once per mesh, at load, whether its faces
can be culled: a mesh whose every edge is shared by exactly two faces that traverse it in
opposite directions (closed, consistently wound) and whose every connected part encloses a
positive volume with counter-clockwise faces seen from outside (+1), or a negative one in every
part (-1: the winding is inward, so the clockwise faces are the front). Anything else (open,
non-manifold, mixed, degenerate faces) is 0 and is drawn as before, both sides.

Emphasis buffers are per object *and eye* (each eye has its own classification): the faces to
redraw (an index buffer) and their classes (``CLASS_WIDTH`` texels a row: face ``k`` of that pass
at texel ``(k % CLASS_WIDTH, k // CLASS_WIDTH)``), both grown on demand and rewritten only when
that eye's classification changed.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

import moderngl
import numpy as np

from cave.geometry.meshes import vertex_components
from wall_node.compute import SceneItem
from wall_node.shaders import FACE_ID, FLAT, FRAGMENT, VERTEX, source

CLASS_WIDTH = 4096

#: Generic variants by name (``GLScene.programs``): the light loop bounded by the ``n_lights`` uniform.
VARIANTS = {
    "plain": (),
    "suppress": ("SUPPRESS",),
    "emphasis": ("EMPHASIS",),
    "plain_vertex": ("PER_VERTEX",),
    "suppress_vertex": ("SUPPRESS", "PER_VERTEX"),
    "emphasis_vertex": ("EMPHASIS", "PER_VERTEX"),
}


def closed_orientation(vertices: np.ndarray, faces: np.ndarray) -> int:
    """+1: closed, consistent, outward (cull clockwise faces); -1: the same wound inward; 0: do not cull.

    Memory: one int64 key per directed edge (sorted in place), the component search on two
    edges per face, the volumes in blocks of faces (1M faces: ~60 MiB at most beyond the mesh).
    """
    f = np.asarray(faces)
    if f.dtype.kind not in "iu":
        f = f.astype(np.int64)
    n_v = len(vertices)
    if len(f) == 0 or (f[:, 0] == f[:, 1]).any() or (f[:, 1] == f[:, 2]).any() or (f[:, 0] == f[:, 2]).any():
        return 0
    if len(f) % 2 or n_v >= 2**31:  # an odd count of edges cannot pair up; keys below need n_v**2 < 2**62
        return 0
    # key of directed edge a -> b: 2 (lo n + hi) + [a > b]. Sorted, the mesh is closed and consistently
    # wound iff the keys pair up as (2u, 2u + 1): every edge once each way (a repeated direction, an
    # edge of one face or of three or more breaks a pair).
    keys = np.empty(3 * len(f), dtype=np.int64)
    n = len(f)
    for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        part = keys[k * n : (k + 1) * n]
        lo, hi = np.minimum(f[:, i], f[:, j]), np.maximum(f[:, i], f[:, j])
        np.multiply(lo, np.int64(n_v), out=part, dtype=np.int64)
        part += hi
        part *= 2
        part += f[:, i] > f[:, j]
    del lo, hi, part
    keys.sort()
    first, second = keys[0::2], keys[1::2]
    paired = bool(((first & 1) == 0).all()) and bool(((second - first) == 1).all())
    del keys, first, second
    if not paired:
        return 0
    # two edges per face join its three vertices: the same components as all three
    label = vertex_components(n_v, np.concatenate([f[:, 0], f[:, 1]]), np.concatenate([f[:, 1], f[:, 2]]))
    _, comp = np.unique(label, return_inverse=True)  # numpy only: a wall imports no scipy
    del label
    count = int(comp.max()) + 1
    v = np.asarray(vertices)
    centre = v.mean(axis=0, dtype=np.float64)  # volumes about a nearby point: less cancellation
    part_volume: np.ndarray = np.zeros(count)
    faces_in = np.zeros(count, dtype=np.int64)
    scale = 0.0
    block = 1 << 16
    for s in range(0, len(f), block):
        g = f[s : s + block]
        p0, p1, p2 = (v[g[:, c]].astype(np.float64) - centre for c in range(3))
        vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2))
        owner = comp[g[:, 0]]
        part_volume += np.bincount(owner, weights=vol, minlength=count)
        faces_in += np.bincount(owner, minlength=count)
        scale += float(np.abs(vol).sum())
    part_volume = part_volume[faces_in > 0]
    if scale <= 0 or not np.isfinite(scale):
        return 0
    if (part_volume > 1e-9 * scale).all():
        return 1
    if (part_volume < -1e-9 * scale).all():
        return -1
    return 0


@dataclass
class EmphasisBuffers:
    """One object's emphasis pass for one eye: the faces to redraw and their classes."""

    ibo: moderngl.Buffer
    classes: moderngl.Texture
    capacity: int  # faces the index buffer holds
    count: int = 0  # faces the last classification emphasised
    highlighted: np.ndarray | None = None  # the classification these buffers hold (copies)
    neighbour: np.ndarray | None = None
    vaos: dict = field(default_factory=dict)  # by define set

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        self.vaos.clear()
        self.ibo.release()
        self.classes.release()


@dataclass
class GLObject:
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    n_faces: int
    orientation: int  # closed_orientation: +1 / -1 cullable, 0 drawn two-sided
    centre: np.ndarray  # bounding sphere of the mesh, object frame
    radius: float
    vaos: dict = field(default_factory=dict)  # by define set
    emphasis: dict = field(default_factory=dict)  # EmphasisBuffers by eye


class _Programs(Mapping):
    """The generic variants by name, compiled on first use."""

    def __init__(self, scene: GLScene):
        self._scene = scene

    def __getitem__(self, name: str) -> moderngl.Program:
        if name == "face_id":
            return self._scene.face_id_program()
        return self._scene.program(VARIANTS[name])

    def __iter__(self) -> Iterator[str]:
        return iter((*VARIANTS, "face_id"))

    def __len__(self) -> int:
        return len(VARIANTS) + 1


class GLScene:
    """GPU copies of the scene's meshes; programs and vertex arrays made when first needed."""

    def __init__(self, ctx: moderngl.Context, items: list[SceneItem]):
        self.ctx = ctx
        self._programs: dict[tuple[str, ...], moderngl.Program] = {}
        self._face_id: moderngl.Program | None = None
        self.programs = _Programs(self)
        self.objects: list[GLObject] = []
        for item in items:
            data = np.empty((len(item.mesh.vertices), 6), dtype="f4")  # interleaved, freed after the upload
            data[:, :3], data[:, 3:] = item.mesh.vertices, item.prepared.vertex_normals
            faces = item.mesh.faces
            faces = faces.view("u4") if faces.dtype == np.int32 else np.ascontiguousarray(faces, dtype="u4")
            vbo = ctx.buffer(data)
            ibo = ctx.buffer(faces)
            del data
            orientation = closed_orientation(item.mesh.vertices, item.mesh.faces)
            centre, radius = item.mesh.bounding_sphere
            self.objects.append(GLObject(vbo, ibo, len(faces), orientation, centre, radius))

    def program(self, defines: tuple[str, ...]) -> moderngl.Program:
        """The program of one ``#define`` set, compiled once."""
        prog = self._programs.get(defines)
        if prog is None:
            prog = self.ctx.program(vertex_shader=source(VERTEX, defines), fragment_shader=source(FRAGMENT, defines))
            self._programs[defines] = prog
        return prog

    def face_id_program(self) -> moderngl.Program:
        if self._face_id is None:
            self._face_id = self.ctx.program(vertex_shader=FLAT, fragment_shader=FACE_ID)
        return self._face_id

    @property
    def compiled(self) -> tuple[tuple[str, ...], ...]:
        """The define sets compiled so far (for tests and the benchmark)."""
        return tuple(self._programs)

    def vao(self, obj: GLObject, defines: tuple[str, ...]) -> moderngl.VertexArray:
        """The whole object's vertex array for a variant."""
        vao = obj.vaos.get(defines)
        if vao is None:
            vao = self.ctx.vertex_array(self.program(defines), [(obj.vbo, "3f 3f", "in_pos", "in_normal")],
                                        index_buffer=obj.ibo, index_element_size=4)  # fmt: skip
            obj.vaos[defines] = vao
        return vao

    def face_id_vao(self, obj: GLObject) -> moderngl.VertexArray:
        vao = obj.vaos.get("face_id")
        if vao is None:
            vao = self.ctx.vertex_array(self.face_id_program(), [(obj.vbo, "3f 12x", "in_pos")],
                                        index_buffer=obj.ibo, index_element_size=4)  # fmt: skip
            obj.vaos["face_id"] = vao
        return vao

    def emphasis_buffers(self, obj: GLObject, eye: str, faces: int) -> EmphasisBuffers:
        """``obj``'s emphasis buffers for ``eye``, holding at least ``faces`` faces."""
        buf = obj.emphasis.get(eye)
        if buf is not None and buf.capacity >= faces:
            return buf
        capacity = min(obj.n_faces, max(256, 1 << int(faces - 1).bit_length()))  # doubling: few regrowths
        if buf is not None:
            buf.release()
        rows = (capacity + CLASS_WIDTH - 1) // CLASS_WIDTH
        tex = self.ctx.texture((CLASS_WIDTH, rows), 1, dtype="u1")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        buf = EmphasisBuffers(self.ctx.buffer(reserve=capacity * 12, dynamic=True), tex, capacity)
        obj.emphasis[eye] = buf
        return buf

    def emphasis_vao(self, obj: GLObject, buf: EmphasisBuffers, defines: tuple[str, ...]) -> moderngl.VertexArray:
        vao = buf.vaos.get(defines)
        if vao is None:
            vao = self.ctx.vertex_array(self.program(defines), [(obj.vbo, "3f 3f", "in_pos", "in_normal")],
                                        index_buffer=buf.ibo, index_element_size=4)  # fmt: skip
            buf.vaos[defines] = vao
        return vao

    def release(self) -> None:
        for o in self.objects:
            for vao in o.vaos.values():
                vao.release()
            for buf in o.emphasis.values():
                buf.release()
            o.vbo.release()
            o.ibo.release()
        for p in (*self._programs.values(), *([self._face_id] if self._face_id else [])):
            p.release()
        self._programs.clear()
