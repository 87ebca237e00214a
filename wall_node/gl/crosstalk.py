"""The crosstalk-compensation pass: the eye images a wall displays, corrected for the leak.

The GL form of :func:`cave.crosstalk.compensate` with the worst-case levels (fixed by the
wall's coefficients, so the brightness never changes between frames): per pixel and channel,
display values -> luminance (display gamma) -> ``black + gain * X`` -> the 2x2 solve -> clamp ->
display values. It reads the eyes' resolved targets and writes into targets of its own (the
rendered images stay as they were, so a frame-sequential wall compensates the eye it shows
with the last image of the other eye, the one that leaks into it on the display).
Matches the numpy reference within 1/255 (tested).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import moderngl
import numpy as np

from cave.crosstalk import DISPLAY_GAMMA, levels
from wall_node.gl.targets import OffscreenTarget

VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""
FRAGMENT = """
#version 330
uniform sampler2D own_eye;
uniform sampler2D other_eye;
uniform float own_leak;    // the other eye's luminance that reaches this eye
uniform float other_leak;  // this eye's luminance that reaches the other eye
uniform float black;
uniform float gain;
uniform float gamma;
out vec4 colour;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 own = pow(texelFetch(own_eye, p, 0).rgb, vec3(gamma));
    vec3 other = pow(texelFetch(other_eye, p, 0).rgb, vec3(gamma));
    vec3 t_own = black + gain * own;
    vec3 t_other = black + gain * other;
    vec3 shown = (t_own - own_leak * t_other) / (1.0 - own_leak * other_leak);
    colour = vec4(pow(clamp(shown, 0.0, 1.0), vec3(1.0 / gamma)), 1.0);
}
"""
OTHER = {"left": "right", "right": "left"}


class CrosstalkPass:
    """Compensates a wall's left and right eye images for ``(left_into_right, right_into_left)``."""

    def __init__(self, ctx: moderngl.Context, left_into_right: float, right_into_left: float,
                 gamma: float = DISPLAY_GAMMA):  # fmt: skip
        self.ctx = ctx
        self.leak = {"right": float(left_into_right), "left": float(right_into_left)}  # into this eye
        self.levels = levels(left_into_right, right_into_left)
        self.gamma = float(gamma)
        self.program = ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
        self._triangle = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self._vao = ctx.vertex_array(self.program, [(self._triangle, "2f", "in_pos")])
        self.out: dict[str, OffscreenTarget] = {}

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
        prog = self.program
        prog["black"].value, prog["gain"].value = self.levels.black, self.levels.gain
        prog["gamma"].value = self.gamma
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        for key, target in shown.items():
            eye = eye_of(key)
            other_key = partner(key)
            other = targets.get(other_key) if other_key is not None else None
            if eye not in OTHER or other is None or other.size != target.size:  # a centre eye, or no pair
                result[key] = target
                continue
            out = self.out.get(key)
            if out is None or out.size != target.size:
                if out is not None:
                    out.release()
                out = self.out[key] = OffscreenTarget(self.ctx, target.size, 0)
            out.resolved.use()
            self.ctx.viewport = (0, 0, *target.size)
            prog["own_leak"].value = self.leak[eye]
            prog["other_leak"].value = self.leak[OTHER[eye]]
            target.texture.use(0)
            other.texture.use(1)
            prog["own_eye"].value, prog["other_eye"].value = 0, 1
            self._vao.render(moderngl.TRIANGLES, vertices=3)
            result[key] = out
        return result

    def release(self) -> None:
        for t in self.out.values():
            t.release()
        self.out = {}
        for obj in (self._vao, self._triangle, self.program):
            obj.release()
