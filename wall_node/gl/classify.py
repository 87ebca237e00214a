"""Exact highlight classification on the GPU (``highlight.classify: gpu``).

A face is *highlighted* for an eye when any fragment of it that the eye sees saturates in all
three channels: ambient + diffuse + specular >= 1 in r, g and b, unclamped, evaluated by the
display's own Phong code (:data:`wall_node.shaders.SHADING`, the same text, the same uniforms,
per fragment or per vertex as the display draws). Neighbour rings then come from the cpu
(:func:`cave.model.highlight.expand_rings`), and the emphasis pass draws as for the cpu classes.

Per eye, into a depth-only framebuffer of the eye target's size times ``supersample``:

1. a depth pre-pass draws every object the eye can see (matte ones too: they occlude);
2. a classification pass redraws each object :attr:`EyeView.gpu` marks with the depth test
   ``<=`` and ``early_fragment_tests``, so only the frontmost (visible) fragments run the
   shader; a saturated fragment sets its face's bit (``gl_PrimitiveID``) with ``atomicOr`` in a
   shader storage buffer (one bit per face, every object at its own offset);
3. the buffer is read back once for the eye, and the flags become the object's classes.

Coverage (``highlight.coverage``):

* ``visible``: exactly the faces with a saturated fragment on this eye's pixels (at the pixel
  centres of the classification framebuffer; a face thinner than a pixel may be missed, as the
  display misses it). With MSAA (``render.msaa``) the framebuffer has the display's samples: a
  face is seen on every pixel where it covers a sample, and tested at the pixel centre (the
  colour the display puts on the samples it covers) and at each covered sample position
  (``interpolateAtSample``). Where another face hides some of those samples they are tested
  too (``gl_SampleMaskIn`` is the coverage before the depth test): that errs toward flagging. Faces outside the frustum, behind other objects or facing away from a
  closed surface's outside are never highlighted: the viewer cannot see them.
* ``all``: those faces *or* the cpu pass at ``highlight.sample_points`` over every face (made by
  :class:`wall_node.compute.WallComputer`), so faces the GPU did not see (off-screen, occluded,
  back-facing) are classified as the cpu classifies them, and the result approximates the
  paper's "all polygons" (a cpu sample that saturates is a saturated point of that face, so the
  union misses less than either part).

GL 4.3 is needed (shader storage buffers, ``early_fragment_tests``); on an older GL the
classifier says so in one log line and classifies on the cpu at ``highlight.sample_points``.
"""

from __future__ import annotations

import logging

import moderngl
import numpy as np

from cave.config import MAX_LIGHTS, Config
from cave.geometry.projection import eye_relative_mvp, is_reversed
from cave.model.disparity import MOVED
from cave.model.highlight import Classification, classify, expand_rings
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl.context import park, uniform
from wall_node.gl.depth import depth_funcs, depth_mode, depth_renderbuffer
from wall_node.shaders import FLAT, SHADING, VERTEX

log = logging.getLogger(__name__)

#: GL version (``ctx.version_code``) the GPU classifier needs: shader storage buffers, 4.3.
REQUIRED_GL = 430

# the display's vertex shader and depth-only vertex shader, at the version the storage buffer needs
_VERTEX = VERTEX.replace("#version 330", "#version 430", 1)

_FRAGMENT = """
#version 430
layout(early_fragment_tests) in;   // hidden fragments never run: only what the eye sees counts
in vec3 v_pos;
in vec3 v_normal;
#ifdef PER_VERTEX
in vec3 v_diffuse;
in vec3 v_specular;
#endif
layout(std430, binding = 0) buffer Flags { uint flags[]; };
uniform uint flag_base;            // this object's first word in flags
SHADING
bool saturated(vec3 diffuse, vec3 specular) {
    return all(greaterThanEqual(diffuse + specular, vec3(1.0)));
}
void main() {
    vec3 diffuse, specular;
#ifdef PER_VERTEX
    bool hit = saturated(v_diffuse, v_specular);
#else
    phong(v_pos, normalize(v_normal), diffuse, specular);
    bool hit = saturated(diffuse, specular);   // at the pixel centre: what an MSAA display shows
#endif
#ifdef SAMPLES
    // and at each sample of the pixel the face covers (the display's samples)
    for (int s = 0; s < SAMPLES && !hit; ++s) {
        if ((gl_SampleMaskIn[0] & (1 << s)) == 0) continue;
#ifdef PER_VERTEX
        hit = saturated(interpolateAtSample(v_diffuse, s), interpolateAtSample(v_specular, s));
#else
        phong(interpolateAtSample(v_pos, s), normalize(interpolateAtSample(v_normal, s)), diffuse, specular);
        hit = saturated(diffuse, specular);
#endif
    }
#endif
    if (hit) {
        uint id = uint(gl_PrimitiveID);
        atomicOr(flags[flag_base + (id >> 5)], 1u << (id & 31u));
    }
}
"""

_DEPTH_VERTEX = FLAT.replace("#version 330", "#version 430", 1)

_DEPTH_FRAGMENT = """
#version 430
void main() {}
"""


def _source(template: str, per_vertex: bool, samples: int = 0, specular_eye: bool = False) -> str:
    head, rest = template.strip().split("\n", 1)
    defines = f"#define MAX_LIGHTS {MAX_LIGHTS}\n" + ("#define PER_VERTEX\n" if per_vertex else "")
    defines += "#define SPECULAR_EYE\n" if specular_eye else ""
    defines += f"#define SAMPLES {samples}\n" if samples > 1 else ""
    return head + "\n" + defines + rest.replace("SHADING", SHADING)


def _mat4(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(np.asarray(m, dtype=np.float64).T, dtype="f4").tobytes()


def gpu_classify_supported(ctx: moderngl.Context) -> bool:
    """Whether ``ctx`` has what the GPU classifier needs (GL ``REQUIRED_GL``)."""
    return ctx.version_code >= REQUIRED_GL


class GPUClassifier:
    """Classifies a wall's specular objects per eye on the GPU (see the module docstring).

    Holds its own copies of the meshes (face order as in the mesh file, so ``gl_PrimitiveID``
    is the face index). ``supersample`` multiplies the eye target's size for the classification
    framebuffer (1: the display's pixel centres). ``samples``: the display's MSAA samples per
    pixel (``render.msaa``; 0 or 1: none); the classification framebuffer has as many, so a
    face is seen wherever it covers a sample, and a fragment saturates if the colour at the
    pixel centre (what the display shows on the samples it covers) or at any covered sample does.
    """

    def __init__(self, ctx: moderngl.Context, config: Config, items: list[SceneItem], per_vertex: bool = False,
                 supersample: int = 1, samples: int = 0):  # fmt: skip
        self.ctx, self.config, self.items = ctx, config, items
        self.supersample = max(1, int(supersample))
        self.samples = int(samples) if int(samples) > 1 else 0
        moved = config.highlight.mode in MOVED  # the specular term seen from ev.specular (cave.model.disparity)
        self.program = ctx.program(vertex_shader=_source(_VERTEX, per_vertex, specular_eye=moved),
                                   fragment_shader=_source(_FRAGMENT, per_vertex, self.samples, moved))  # fmt: skip
        self.depth_program = ctx.program(vertex_shader=_DEPTH_VERTEX, fragment_shader=_DEPTH_FRAGMENT)
        self._buffers: list[moderngl.Buffer] = []
        self._vaos: list[tuple[moderngl.VertexArray, moderngl.VertexArray]] = []
        self.words: list[int] = []  # flag words per object
        for item in items:
            data = np.hstack([item.mesh.vertices, item.prepared.vertex_normals]).astype("f4")
            vbo = ctx.buffer(data.tobytes())
            ibo = ctx.buffer(np.ascontiguousarray(item.mesh.faces, dtype="u4").tobytes())
            shade = ctx.vertex_array(self.program, [(vbo, "3f 3f", "in_pos", "in_normal")], index_buffer=ibo,
                                     index_element_size=4)  # fmt: skip
            depth = ctx.vertex_array(self.depth_program, [(vbo, "3f 12x", "in_pos")], index_buffer=ibo,
                                     index_element_size=4)  # fmt: skip
            self._buffers += [vbo, ibo]
            self._vaos.append((shade, depth))
            self.words.append((len(item.mesh.faces) + 31) // 32)
        self.offsets = np.concatenate([[0], np.cumsum(self.words)]).astype(int)
        self.flags = ctx.buffer(reserve=max(4, 4 * int(self.offsets[-1])))
        lights = config.scene.lights
        light_pos = np.zeros((MAX_LIGHTS, 3))
        light_int = np.zeros((MAX_LIGHTS, 3), dtype="f4")
        light_pos[: len(lights)] = [lt.position for lt in lights]
        light_int[: len(lights)] = [lt.intensity for lt in lights]
        self._light_pos, self._light_int, self._n_lights = light_pos, light_int, len(lights)
        self._fbos: dict[tuple[int, int], tuple[moderngl.Framebuffer, moderngl.Renderbuffer]] = {}
        self.passes = 0  # eyes classified

    def _fbo(self, size: tuple[int, int]) -> moderngl.Framebuffer:
        key = (int(size[0]) * self.supersample, int(size[1]) * self.supersample)
        if key not in self._fbos:
            depth = depth_renderbuffer(self.ctx, key, self.samples)
            self._fbos[key] = (self.ctx.framebuffer(depth_attachment=depth), depth)
        return self._fbos[key][0]

    def highlighted(self, wf: WallFrame, ev: EyeView, size: tuple[int, int]) -> dict[int, np.ndarray]:
        """Per object that ``ev.gpu`` marks: (F,) bool, the faces with a visible saturated fragment."""
        wanted = [i for i, g in enumerate(ev.gpu) if g]
        if not wanted:
            return {}
        ctx = self.ctx
        fbo = self._fbo(size)
        fbo.use()
        reversed_z = is_reversed(ev.projection)  # as the eye is drawn (wall_node.gl.depth)
        less, equal = depth_funcs(reversed_z)
        fbo.clear(depth=0.0 if reversed_z else 1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        mode = depth_mode(ctx) if reversed_z else None
        if mode is not None:
            mode.begin()
        try:
            return self._classify(wf, ev, wanted, fbo, less, equal)
        finally:
            if mode is not None:
                mode.end()

    def _classify(self, wf: WallFrame, ev: EyeView, wanted: list[int], fbo: moderngl.Framebuffer, less: str,
                  equal: str) -> dict[int, np.ndarray]:  # fmt: skip
        ctx = self.ctx
        eye = np.asarray(ev.position, dtype=np.float64)
        mvps = {}
        ctx.depth_func = less
        for i, state in enumerate(wf.frame.objects):  # 1. depth of everything the eye can see
            if not ev.visible[i]:
                continue
            mvps[i] = eye_relative_mvp(ev.projection, ev.view, state.matrix)
            uniform(self.depth_program, "mvp").write(_mat4(mvps[i]))
            self._vaos[i][1].render()
        self.flags.clear()
        self.flags.bind_to_storage_buffer(0)
        ctx.depth_func = equal  # 2. the frontmost fragments of the marked objects
        fbo.depth_mask = False  # no depth writes (a framebuffer's mask: a moderngl Context has none)
        try:
            prog = self.program
            self._shared_uniforms(eye)
            if ev.specular is not None and "spec_eye" in prog:
                uniform(prog, "spec_eye").value = tuple(float(v) for v in np.asarray(ev.specular, np.float64) - eye)
            for i in wanted:
                model = wf.frame.objects[i].matrix
                rel = model.copy()
                rel[:3, 3] -= eye
                m = self.items[i].spec.material
                uniform(prog, "mvp").write(_mat4(mvps[i]))
                uniform(prog, "model_rel").write(_mat4(rel))
                normal_matrix = np.ascontiguousarray(np.linalg.inv(model[:3, :3]), dtype="f4")
                uniform(prog, "normal_matrix").write(normal_matrix.tobytes())
                uniform(prog, "kd").value = m.diffuse
                uniform(prog, "ks").value = m.specular
                uniform(prog, "ka").value = m.ambient
                uniform(prog, "shininess").value = m.shininess
                uniform(prog, "flag_base").value = int(self.offsets[i])
                self._vaos[i][0].render()
        finally:
            fbo.depth_mask = True
            ctx.depth_func = "<"
        ctx.memory_barrier(0x200)  # GL_BUFFER_UPDATE_BARRIER_BIT: the shader's writes before the read-back
        words = np.frombuffer(self.flags.read(), dtype="<u4")  # 3. one read-back per eye
        self.passes += 1
        out = {}
        for i in wanted:
            bits = words[self.offsets[i] : self.offsets[i + 1]].view(np.uint8)
            out[i] = np.unpackbits(bits, bitorder="little")[: len(self.items[i].mesh.faces)].astype(bool)
        return out

    def _shared_uniforms(self, eye: np.ndarray) -> None:
        prog = self.program
        uniform(prog, "light_pos").write((self._light_pos - eye).astype("f4").tobytes())
        uniform(prog, "light_int").write(self._light_int.tobytes())
        uniform(prog, "n_lights").value = self._n_lights

    def release(self) -> None:
        park(self.ctx)  # a released framebuffer left bound makes the next framebuffer made here an error
        for shade, depth in self._vaos:
            shade.release()
            depth.release()
        for b in self._buffers:
            b.release()
        for fbo, depth_rb in self._fbos.values():
            fbo.release()
            depth_rb.release()
        self.flags.release()
        self.program.release()
        self.depth_program.release()


class EyeClassifier:
    """Fills an eye's GPU-marked classes before it is drawn: on the GPU, or on the cpu where the GL
    lacks what the GPU classifier needs (said once, in one log line)."""

    def __init__(self, ctx: moderngl.Context, config: Config, items: list[SceneItem], wall_name: str = "",
                 per_vertex: bool = False, supersample: int = 1, samples: int = 0):  # fmt: skip
        self.config, self.items = config, items
        self.gpu: GPUClassifier | None = None
        if gpu_classify_supported(ctx):
            self.gpu = GPUClassifier(ctx, config, items, per_vertex, supersample, samples)
        else:
            major, minor = divmod(ctx.version_code // 10, 10)
            log.warning("wall %s: highlight.classify is gpu, but this GL is %d.%d (shader storage buffers need "
                        "%d.%d); classifying on the cpu at %s", wall_name, major, minor, REQUIRED_GL // 100,
                        REQUIRED_GL // 10 % 10, config.highlight.sample_points)  # fmt: skip

    def fill(self, wf: WallFrame, ev: EyeView, size: tuple[int, int]) -> None:
        """Set ``ev.classes[i]`` for every object ``ev.gpu`` marks."""
        if not any(ev.gpu):
            return
        h = self.config.highlight
        if self.gpu is None:
            for i, g in enumerate(ev.gpu):
                if g and ev.classes[i] is None:  # coverage all: compute made the cpu pass already
                    item = self.items[i]
                    ev.classes[i] = classify(item.prepared, wf.frame.objects[i].matrix, item.spec.material,
                                             self.config.scene.lights,
                                             ev.position if ev.specular is None else ev.specular,
                                             h.neighbour_rings, h.sample_points)  # fmt: skip
            return
        for i, flags in self.gpu.highlighted(wf, ev, size).items():
            base = ev.base[i] if ev.base else None
            if base is not None:  # coverage all: the cpu pass's faces too
                flags = flags | base.highlighted
            neighbour = (expand_rings(self.items[i].prepared.adjacency, flags, h.neighbour_rings)
                         if h.neighbour_rings > 0 and flags.any() else np.zeros(len(flags), dtype=bool))  # fmt: skip
            ev.classes[i] = Classification(flags, neighbour)

    def release(self) -> None:
        if self.gpu is not None:
            self.gpu.release()
