"""The crosstalk-compensation pass: the eye images a wall displays, corrected for the leak.

The GL form of :func:`cave.projectors.crosstalk.compensate` with the worst-case levels (fixed by the
wall's coefficients, so the brightness never changes between frames): per pixel and channel,
display values -> luminance (display gamma) -> ``black + gain * X`` -> the 2x2 solve -> clamp ->
display values. It reads the eyes' resolved targets and writes into targets of its own (the
rendered images stay as they were, so a frame-sequential wall compensates the eye it shows
with the last image of the other eye, the one that leaks into it on the display).

Both inputs and outputs are 8-bit display values and each channel's result depends only on
that channel's two input bytes, so the whole mapping is one 256x256 table, computed once with
the numpy reference (``compensate`` on every byte pair, rounded to the nearest byte) and held
in an RG8 texture: texel ``(left byte, right byte)`` = (left shown, right shown). The shader
only fetches: the two eyes' pixels and one table texel per channel, no ``pow`` (llvmpipe's is
slow). The result is the reference rounded to bytes, exactly (tested). When both eyes of a
pair are shown this frame, one pass writes both (two colour attachments).
Measured (1280x1024, both eyes, llvmpipe, interleaved, machine under load): the former per-eye
``pow`` shader 50 ms, this pass 19 ms (``benchmarks/bench_crosstalk.py``; in a more loaded
run 95-100 ms against 34-36 ms, 3.2x and 1.2x the two eyes' render). A shader-storage table
(36 ms vs 31) and a shortcut for background in both eyes (49 ms: the branch costs more than
it skips) were slower.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import moderngl
import numpy as np

from cave.projectors.crosstalk import DISPLAY_GAMMA, compensate, levels
from wall_node.gl.context import uniform
from wall_node.gl.targets import OffscreenTarget

VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""
_FRAGMENT = """
#version 330
uniform sampler2D left_eye;   // RGBA8, display values
uniform sampler2D right_eye;
uniform sampler2D table;      // RG8 256x256: texel (left byte, right byte) = (left shown, right shown)
layout(location = 0) out vec4 out0;
%(second)s
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec3 l = ivec3(texelFetch(left_eye, p, 0).rgb * 255.0 + 0.5);
    ivec3 r = ivec3(texelFetch(right_eye, p, 0).rgb * 255.0 + 0.5);
    vec2 cr = texelFetch(table, ivec2(l.r, r.r), 0).rg;
    vec2 cg = texelFetch(table, ivec2(l.g, r.g), 0).rg;
    vec2 cb = texelFetch(table, ivec2(l.b, r.b), 0).rg;
    %(write)s
}
"""
FRAGMENT = {  # what it writes: both eyes (location 0 left, 1 right), or one
    "both": _FRAGMENT % {"second": "layout(location = 1) out vec4 out1;",
                         "write": "out0 = vec4(cr.x, cg.x, cb.x, 1.0); out1 = vec4(cr.y, cg.y, cb.y, 1.0);"},
    "left": _FRAGMENT % {"second": "", "write": "out0 = vec4(cr.x, cg.x, cb.x, 1.0);"},
    "right": _FRAGMENT % {"second": "", "write": "out0 = vec4(cr.y, cg.y, cb.y, 1.0);"},
}  # fmt: skip
OTHER = {"left": "right", "right": "left"}


def table(left_into_right: float, right_into_left: float, gamma: float = DISPLAY_GAMMA) -> np.ndarray:
    """The pass's lookup table: uint8 (256, 256, 2), ``[right byte, left byte]`` = (left, right) shown.

    Row-major with the left byte fastest, as the texture's x; the numpy reference rounded to bytes.
    """
    byte = np.arange(256, dtype=np.uint8)
    left, right = np.meshgrid(byte, byte)  # [r, l]
    dl, dr = compensate(left, right, left_into_right, right_into_left, gamma=gamma)
    return np.round(np.stack([dl, dr], axis=-1) * 255.0).astype(np.uint8)


class CrosstalkPass:
    """Compensates a wall's left and right eye images for ``(left_into_right, right_into_left)``."""

    def __init__(self, ctx: moderngl.Context, left_into_right: float, right_into_left: float,
                 gamma: float = DISPLAY_GAMMA):  # fmt: skip
        self.ctx = ctx
        self.leak = {"right": float(left_into_right), "left": float(right_into_left)}  # into this eye
        self.levels = levels(left_into_right, right_into_left)
        self.gamma = float(gamma)
        lut = table(left_into_right, right_into_left, self.gamma)
        self.table = ctx.texture((256, 256), 2, lut.tobytes())
        self.table.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._triangle = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self.programs: dict[str, moderngl.Program] = {}
        self._vaos: dict[str, moderngl.VertexArray] = {}
        for what, source in FRAGMENT.items():
            prog = self.programs[what] = ctx.program(vertex_shader=VERTEX, fragment_shader=source)
            uniform(prog, "left_eye").value = 0
            uniform(prog, "right_eye").value = 1
            uniform(prog, "table").value = 2
            self._vaos[what] = ctx.vertex_array(prog, [(self._triangle, "2f", "in_pos")])
        self.out: dict[str, OffscreenTarget] = {}
        self._pairs: dict[tuple[str, str], tuple[moderngl.Framebuffer, OffscreenTarget, OffscreenTarget]] = {}

    def _out(self, key: str, size: tuple[int, int]) -> OffscreenTarget:
        out = self.out.get(key)
        if out is None or out.size != size:
            if out is not None:
                for pair in [p for p, (_, a, b) in self._pairs.items() if out in (a, b)]:
                    self._pairs.pop(pair)[0].release()
                out.release()
            out = self.out[key] = OffscreenTarget(self.ctx, size, 0)
        return out

    def apply(self, shown: Mapping[str, OffscreenTarget], targets: Mapping[str, OffscreenTarget],
              eye_of: Callable[[str], str] = str, partner: Callable[[str], str | None] | None = None,
              ) -> dict[str, OffscreenTarget]:  # fmt: skip
        """The compensated images of the ``shown`` targets.

        Keys are eyes, or anything ``eye_of`` maps to one; ``partner(key)`` is the key of the
        other eye's image of the same region (default: the other eye's name). The other eye's
        image comes from ``targets``: this frame's, or the last one it rendered.
        """
        partner = partner or (lambda k: OTHER.get(eye_of(k)))
        result: dict[str, OffscreenTarget] = {}
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        self.table.use(2)
        for key, target in shown.items():
            if key in result:
                continue  # written with its partner
            eye = eye_of(key)
            other_key = partner(key)
            other = targets.get(other_key) if other_key is not None else None
            if eye not in OTHER or other is None or other.size != target.size:  # a centre eye, or no pair
                result[key] = target
                continue
            assert other_key is not None  # other is None without a partner's key
            left, right = (target, other) if eye == "left" else (other, target)
            left.texture.use(0)
            right.texture.use(1)
            self.ctx.viewport = (0, 0, *target.size)
            both = other_key in shown and other_key not in result and shown[other_key] is other
            if both:
                lk, rk = (key, other_key) if eye == "left" else (other_key, key)
                out_l, out_r = self._out(lk, target.size), self._out(rk, target.size)
                pair = self._pairs.get((lk, rk))
                if pair is None:
                    fbo = self.ctx.framebuffer(color_attachments=[out_l.texture, out_r.texture])
                    pair = self._pairs[(lk, rk)] = (fbo, out_l, out_r)
                pair[0].use()
                self._vaos["both"].render(moderngl.TRIANGLES, vertices=3)
                result[lk], result[rk] = out_l, out_r
            else:
                out = self._out(key, target.size)
                out.resolved.use()
                self._vaos[eye].render(moderngl.TRIANGLES, vertices=3)
                result[key] = out
        return {k: result[k] for k in shown}

    def release(self) -> None:
        for fbo, _, _ in self._pairs.values():
            fbo.release()
        self._pairs = {}
        for t in self.out.values():
            t.release()
        self.out = {}
        owned: tuple[moderngl.VertexArray | moderngl.Program | moderngl.Buffer | moderngl.Texture, ...]
        owned = (*self._vaos.values(), *self.programs.values(), self._triangle, self.table)
        for obj in owned:
            obj.release()
        self._vaos, self.programs = {}, {}
