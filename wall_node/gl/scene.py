"""GPU copies of the scene: meshes, shader programs, vertex arrays and per-face class textures.

``CLASS_WIDTH`` is the width (texels) of a class texture: face ``k``'s class sits at texel
``(k % CLASS_WIDTH, k // CLASS_WIDTH)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from wall_node.compute import SceneItem
from wall_node.shaders import FACE_ID, FLAT, FRAGMENT, VERTEX, source

CLASS_WIDTH = 4096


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
