"""Benchmark of the output's final pass (issue 11): warp and blend per output against the wall's render.

    python benchmarks/bench_warp.py [--quick]

For an output of 1280x1024 and of 1920x1200: the time of one eye's render of the bundled scene
(``walls.yaml``'s ten metal beads, emphasis on, MSAA 4, the front wall at the output's size:
``render``), and of the final pass of that eye image into the output's framebuffer as
(``copy``) the plain copy (identity config), (``keystone``) a homography with auto blend, gain,
gamma and black level, (``mesh``) a 33x33 MPCDI warp map with the same blend and colour. Each
``ratio`` is that pass's time over ``render``: the issue's target is <= 0.1; ``keystone-copy``
is what the warp, blend and colour add over the plain copy a window output always made. Measured round by
round interleaved (render, copy, keystone, mesh, render, ...), each timing ``--repeat`` draws
closed by ``ctx.finish()``; medians in ms, in one process, headless EGL (Mesa llvmpipe here).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cave import warp  # noqa: E402
from cave.compose import FrameComposer  # noqa: E402
from cave.config import parse_config  # noqa: E402
from cave.samples import make_sample  # noqa: E402
from wall_node.compute import WallComputer, load_scene  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402
from wall_node.gl.present import OutputPass  # noqa: E402

CORNERS = [[0.02, 0.01], [0.99, 0.03], [0.97, 0.99], [0.0, 0.96]]


def config(size, msaa):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, resolution=list(size), stereo="mono") for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = msaa
    return parse_config(data, base=ROOT / "config")


def plans(cfg, size, tmp: Path):
    """The three final passes' plans for an output of ``size`` (the left of two overlapping)."""
    wall = cfg.wall("front")
    regions = ((0.0, 0.0, 0.6, 1.0), (0.4, 0.0, 1.0, 1.0))
    base = dict(name="a", index=0, region=regions[0], size=size, window=None, mirror=(False, False),
                regions=regions, wall_size_m=(wall.basis.width, wall.basis.height))  # fmt: skip
    colour = dict(blend="auto", gain=(0.95, 0.95, 0.9), gamma=2.3, black=0.004)
    h = warp.keystone(CORNERS)
    path = tmp / "bench_warp.pfm"
    warp.write_warp_map(path, warp.mesh_from_homography(h, (33, 33)))
    return {
        "copy": warp.OutputPlan(**base, to_image=None, mesh=None, blend="none"),
        "keystone": warp.OutputPlan(**base, to_image=warp.output_to_image(h), mesh=None, **colour),
        "mesh": warp.OutputPlan(**base, to_image=None, mesh=warp.read_warp_map(path), **colour),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="3 rounds of 3 draws (default 9 rounds of 10)")
    p.add_argument("--repeat", type=int, default=0, help="draws per timing (default 10, --quick 3)")
    p.add_argument("--msaa", type=int, default=4, help="samples of the eye render (default 4)")
    a = p.parse_args(argv)
    rounds, repeat = (3, a.repeat or 3) if a.quick else (9, a.repeat or 10)
    ctx = standalone_context()
    print(f"GL renderer: {ctx.info['GL_RENDERER']}; {rounds} rounds x {repeat} draws, medians in ms")
    head = f"{'output':>10} {'render':>8} {'copy':>7} {'keystone':>9} {'mesh':>7} {'ratio copy':>11} {'ratio keystone':>15} {'ratio mesh':>11} {'keystone-copy':>14}"
    print(head)
    print("-" * len(head))
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for size in ((1280, 1024), (1920, 1200)):
            cfg = config(size, a.msaa)
            items = load_scene(cfg)
            composer = FrameComposer(cfg)
            composer.update(make_sample(0.0, "head", (0.0, 1.65, 0.3)))
            frame = composer.compose(0)
            wf = WallComputer(cfg, cfg.wall("front"), items).compute(0, frame)
            r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx)
            passes = {k: OutputPass(ctx, plan, size) for k, plan in plans(cfg, size, Path(tmp)).items()}
            fbo = ctx.framebuffer(color_attachments=[ctx.texture(size, 4)])
            image = r.targets["centre"].texture
            times: dict[str, list[float]] = {k: [] for k in ("render", *passes)}

            def timed(fn) -> float:
                ctx.finish()
                t0 = time.perf_counter()
                for _ in range(repeat):
                    fn()
                ctx.finish()
                return (time.perf_counter() - t0) / repeat * 1000

            def present(k):
                fbo.use()
                passes[k].draw(image, (0, 0, *size))

            r.render(wf)  # warm up every path once
            for k in passes:
                present(k)
            for _ in range(rounds):
                times["render"].append(timed(lambda: r.render(wf)))
                for k in passes:
                    times[k].append(timed(lambda k=k: present(k)))
            med = {k: statistics.median(v) for k, v in times.items()}
            ratios = [statistics.median(np.array(times[k]) / np.array(times["render"])) for k in passes]
            print(f"{f'{size[0]}x{size[1]}':>10} {med['render']:>8.2f} {med['copy']:>7.2f} {med['keystone']:>9.2f} "
                  f"{med['mesh']:>7.2f} {ratios[0]:>11.3f} {ratios[1]:>15.3f} {ratios[2]:>11.3f} {ratios[1] - ratios[0]:>14.3f}")  # fmt: skip
            for pp in passes.values():
                pp.release()
            fbo.release()
            r.close()
    print("ratio: the pass's time over the eye render's, per round (median); target <= 0.1")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
