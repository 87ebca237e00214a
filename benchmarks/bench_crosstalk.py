"""How much of a highlight the paper's suppressed eye still sees through leaky glasses.

A metal ball with its highlight suppressed in the left eye is rendered headless (GLRenderer,
EGL) for a leak of 2, 5 and 10 % each way; the displayed images are either the rendered ones
or the wall's crosstalk-compensated ones (the GL pass, ``walls[].crosstalk``). The leak is then
simulated (``cave.crosstalk.perceived``, display gamma 2.2) and the ghost measured over the
highlight's pixels (saturated in the right eye): the light the left eye sees there beyond its
own image, as a fraction of the highlight's contrast (``cave.crosstalk.ghost``). Also printed:
the black level the compensation raises (display value 0..255) and the pass's time per frame
beside the frame's render time, measured interleaved.

    python benchmarks/bench_crosstalk.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cave.crosstalk import DISPLAY_GAMMA, ghost, levels  # noqa: E402
from cave.meshes import sphere  # noqa: E402
from tests.integration import glscene as gs  # noqa: E402

METAL = {"diffuse": [0.5, 0.5, 0.5], "specular": [1, 1, 1], "shininess": 30}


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
    print("| leak each way | ghost, uncompensated | ghost, compensated | black raised to | pass ms | frame ms (render + pass) |")
    print("|---|---|---|---|---|---|")
    for leak in (0.02, 0.05, 0.10):
        r, output, wf = setup(size, leak, ctx)
        r.render(wf)
        raw = {e: r.image(e) for e in ("left", "right")}
        shown = {e: t.read() for e, t in output.shown.items()}
        mask = raw["right"].min(axis=2) >= 250
        lv = levels(leak, leak)
        before = ghost(raw["left"], raw["right"], raw["left"], raw["right"], leak, leak, mask)
        after = ghost(raw["left"], raw["right"], shown["left"], shown["right"], leak, leak, mask, black=lv)
        # time: the whole frame (render + pass) and the pass alone, interleaved A/B
        frame_ms, pass_ms = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            r.render(wf)
            ctx.finish()
            frame_ms.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            r.post.apply(wf, {e: r.targets[e] for e in ("left", "right")}, r.targets)
            ctx.finish()
            pass_ms.append((time.perf_counter() - t0) * 1e3)
        black = round(255 * lv.black ** (1 / DISPLAY_GAMMA))
        print(f"| {leak:.0%} | {before:.2%} | {after:+.3%} | {black}/255 | {np.median(pass_ms):.2f} | "
              f"{np.median(frame_ms):.2f} |")  # fmt: skip
        r.close()
    print()
    print(f"highlight pixels: {int(mask.sum())}; ghost = light beyond the eye's own image over the highlight, "
          "as a fraction of the highlight's contrast")
    return 0


if __name__ == "__main__":
    sys.exit(main())
