"""How much of a highlight the paper's suppressed eye still sees through leaky glasses.

A metal ball with its highlight suppressed in the left eye is rendered headless (GLRenderer,
EGL) for a leak of 2, 5 and 10 % each way; the displayed images are either the rendered ones
or the wall's crosstalk-compensated ones (the GL pass, ``walls[].crosstalk``). The leak is then
simulated (``cave.projectors.crosstalk.perceived``, display gamma 2.2) and the ghost measured over the
highlight's pixels (saturated in the right eye): the light the left eye sees there beyond its
own image, as a fraction of the highlight's contrast (``cave.projectors.crosstalk.ghost``). Also printed:
the black level the compensation raises (display value 0..255) and the times, interleaved
A/B/C per repeat: the two eyes' render without the pass (the wall's pass switched off), the
former per-eye ``pow`` shader on both eyes (kept here only to compare), and the pass as it is
(a 256x256 lookup table, both eyes in one pass); each pass's time also as a ratio to the render.

    python benchmarks/bench_crosstalk.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import moderngl
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cave.geometry.meshes import sphere  # noqa: E402
from cave.projectors.crosstalk import DISPLAY_GAMMA, ghost, levels  # noqa: E402
from tests.integration import glscene as gs  # noqa: E402

METAL = {"diffuse": [0.5, 0.5, 0.5], "specular": [1, 1, 1], "shininess": 30}
POW_FRAGMENT = """
#version 330
uniform sampler2D own_eye;
uniform sampler2D other_eye;
uniform float own_leak;
uniform float other_leak;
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


class PowPass:
    """The pass as it was before the lookup table: the maths per pixel with pow, one eye at a time."""

    def __init__(self, ctx, leak, size):
        from wall_node.gl.crosstalk import VERTEX
        from wall_node.gl.targets import OffscreenTarget

        self.ctx, lv = ctx, levels(leak, leak)
        self.prog = ctx.program(vertex_shader=VERTEX, fragment_shader=POW_FRAGMENT)
        self.prog["black"].value, self.prog["gain"].value, self.prog["gamma"].value = lv.black, lv.gain, DISPLAY_GAMMA  # fmt: skip
        self.prog["own_leak"].value = self.prog["other_leak"].value = leak
        self.prog["own_eye"].value, self.prog["other_eye"].value = 0, 1
        self.buf = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.buf, "2f", "in_pos")])
        self.out = {e: OffscreenTarget(ctx, size, 0) for e in ("left", "right")}

    def apply(self, targets):
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)  # (left on, its second run draws nothing)
        for eye, other in (("left", "right"), ("right", "left")):
            self.out[eye].resolved.use()
            self.ctx.viewport = (0, 0, *targets[eye].size)
            targets[eye].texture.use(0)
            targets[other].texture.use(1)
            self.vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self):
        for obj in (self.vao, self.buf, self.prog, *self.out.values()):
            obj.release()


def setup(size, leak, ctx):
    from wall_node.gl import GLRenderer, OffscreenOutput

    cfg = gs.config(resolution=size, lights=[{"position": [0.3, 2.6, 0.6]}],
                    objects=[{"name": "ball", "mesh": "builtin:sphere", "material": METAL}])  # fmt: skip
    cfg = replace(cfg, walls=tuple(replace(w, crosstalk=(leak, leak)) for w in cfg.walls))
    items = gs.items_for(cfg, [sphere(4)])
    fr = gs.frame(cfg, (-0.032, 1.5, 0.3), (0.032, 1.5, 0.3), [gs.translate(0.0, 1.3, -0.7, 0.35)], ["left"])
    wf = gs.compute(cfg, "front", items, fr)
    output = OffscreenOutput(size)
    return GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, output=output), output, wf


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a small image and few repeats (checks it runs)")
    a = p.parse_args(argv)
    from wall_node.gl import standalone_context

    size, repeats = ((320, 256), 5) if a.quick else ((1280, 1024), 20)
    ctx = standalone_context()
    print(f"suppressed-eye ghost through stereo crosstalk: {size[0]}x{size[1]}, display gamma {DISPLAY_GAMMA}, "
          f"{ctx.info['GL_RENDERER']}")  # fmt: skip
    print()
    print("| leak each way | ghost, uncompensated | ghost, compensated | black raised to | eye render ms (both eyes, "
          "no pass) | former pow pass ms (both eyes) | table pass ms (both eyes) | pow pass / render | "
          "table pass / render |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for leak in (0.02, 0.05, 0.10):
        r, output, wf = setup(size, leak, ctx)
        r.render(wf)
        raw = {e: r.image(e) for e in ("left", "right")}
        shown = {e: t.read() for e, t in output.shown.items()}
        mask = raw["right"].min(axis=2) >= 250
        lv = levels(leak, leak)
        before = ghost(raw["left"], raw["right"], raw["left"], raw["right"], leak, leak, mask)
        after = ghost(raw["left"], raw["right"], shown["left"], shown["right"], leak, leak, mask, black=lv)
        # time, interleaved A/B/C: the render without the pass, the former pass, the pass
        old = PowPass(ctx, leak, size)
        eyes = {e: r.targets[e] for e in ("left", "right")}
        xp, ms = r.post.crosstalk, {"render": [], "pow": [], "table": []}
        for _ in range(repeats):
            r.post.crosstalk = None  # the wall without its pass: render and show the eyes
            t0 = time.perf_counter()
            r.render(wf)
            ctx.finish()
            ms["render"].append((time.perf_counter() - t0) * 1e3)
            r.post.crosstalk = xp
            t0 = time.perf_counter()
            old.apply(eyes)
            ctx.finish()
            ms["pow"].append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            xp.apply(eyes, r.targets)
            ctx.finish()
            ms["table"].append((time.perf_counter() - t0) * 1e3)
        old.release()
        med = {k: float(np.median(v)) for k, v in ms.items()}
        black = round(255 * lv.black ** (1 / DISPLAY_GAMMA))
        print(f"| {leak:.0%} | {before:.2%} | {after:+.3%} | {black}/255 | {med['render']:.2f} | {med['pow']:.2f} | "
              f"{med['table']:.2f} | {med['pow'] / med['render']:.2f} | {med['table'] / med['render']:.2f} |")  # fmt: skip
        r.close()
    print()
    print(f"highlight pixels: {int(mask.sum())}; ghost = light beyond the eye's own image over the highlight, "
          "as a fraction of the highlight's contrast")
    return 0


if __name__ == "__main__":
    sys.exit(main())
