"""Benchmark of the output's final pass (issue 11): each path of the pass against the eye's render.

    python benchmarks/bench_warp.py [--quick] [--msaa N]

For an output of 1280x1024 and of 1920x1200 (the left of two outputs over the front wall,
regions x 0..0.6 and 0.4..1, so a third of its width overlaps the other): ``render`` is one
eye's render of the bundled scene at the output's size (``walls.yaml``'s ten metal beads,
emphasis on, MSAA ``--msaa``, default 4, resolved: what every output pays before its pass).
The passes, each the draw of that eye image into the output's framebuffer, as
:class:`wall_node.gl.present.OutputPass` does it:

* ``blit``: a plain output (no warp, no blend, plain colour): ``glBlitFramebuffer``;
* ``blend``: auto blend, no warp, plain colour: the blit, then the masked pass over the overlap only;
* ``colour``: auto blend with gain, gamma 2.3 and black level 0.004, no warp: one pass (the full formula);
* ``key pass``: a keystone with auto blend, resampled by the pass (homography per pixel, bilinear);
* ``key fold``: the same keystone folded into the projection: the blit, the masked pass over
  the overlap, black outside the quad (its render, ``render fold``, is timed too: the fold moves
  the keystone's cost into the render, where it is nothing: ``fold/render``);
* ``mesh``: a 33x33 MPCDI warp map with auto blend (mesh texture + image, bilinear).

Each timing is ``--repeat`` draws closed by ``ctx.finish()``; the columns are measured round by
round interleaved (render, blit, blend, ..., render, ...). Each ratio is the pass's time over
the render's time *of the same round*; the table gives its median over the rounds and its
spread (the smallest and largest round). Target (issue 11): <= 0.1. Headless EGL, one process.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cave import projectors as warp  # noqa: E402
from cave.config import parse_config  # noqa: E402
from cave.frame.compose import FrameComposer  # noqa: E402
from cave.geometry.samples import make_sample  # noqa: E402
from wall_node.compute import WallComputer, load_scene  # noqa: E402
from wall_node.gl import GLRenderer, standalone_context  # noqa: E402
from wall_node.gl.outputs import OffscreenOutput, View  # noqa: E402
from wall_node.gl.present import OutputPass, fold_matrix, foldable_keystone  # noqa: E402

CORNERS = [[0.02, 0.01], [0.99, 0.03], [0.97, 0.99], [0.0, 0.96]]
PASSES = ("blit", "blend", "colour", "key pass", "key fold", "mesh")


def config(size, msaa):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, resolution=list(size), stereo="mono") for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = msaa
    return parse_config(data, base=ROOT / "config")


def plans(cfg, size, tmp: Path) -> dict[str, warp.OutputPlan]:
    """The plans of each column's pass for an output of ``size`` (the left of two overlapping)."""
    wall = cfg.wall("front")
    regions = ((0.0, 0.0, 0.6, 1.0), (0.4, 0.0, 1.0, 1.0))
    base = dict(name="a", index=0, region=regions[0], size=size, window=None, mirror=(False, False),
                regions=regions, wall_size_m=(wall.basis.width, wall.basis.height), to_image=None, mesh=None)  # fmt: skip
    h = warp.keystone(CORNERS)
    path = tmp / "bench_warp.pfm"
    warp.write_warp_map(path, warp.mesh_from_homography(h, (33, 33)))
    key = {**base, "to_image": warp.output_to_image(h)}
    return {
        "blit": warp.OutputPlan(**base, blend="none"),
        "blend": warp.OutputPlan(**base, blend="auto"),
        "colour": warp.OutputPlan(**base, blend="auto", gain=(0.95, 0.95, 0.9), gamma=2.3, black=0.004),
        "key pass": warp.OutputPlan(**key, blend="auto"),
        "key fold": warp.OutputPlan(**key, blend="auto"),
        "mesh": warp.OutputPlan(**{**base, "mesh": warp.read_warp_map(path)}, blend="auto"),
    }


class FoldedOutput(OffscreenOutput):
    """One eye at ``size`` rendered with a keystone folded into its projection."""

    def __init__(self, size, h):
        super().__init__(size)
        self.crop = fold_matrix(h)

    def views(self, eyes):
        return {eye: View(eye, self.size, self.crop, "a", True) for eye in eyes}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="5 rounds of 3 draws (default 11 rounds of 10)")
    p.add_argument("--repeat", type=int, default=0, help="draws per timing (default 10, --quick 3)")
    p.add_argument("--msaa", type=int, default=4, help="samples of the eye render (default 4)")
    a = p.parse_args(argv)
    rounds, repeat = (5, a.repeat or 3) if a.quick else (11, a.repeat or 10)
    if repeat < 1 or a.msaa < 0:
        p.error("--repeat must be at least 1 and --msaa at least 0")
    ctx = standalone_context()
    print(f"GL renderer: {ctx.info['GL_RENDERER']}; eye render MSAA {a.msaa}; {rounds} rounds x {repeat} draws; ms")
    cols = ("render", "render fold", *PASSES)
    head = f"{'output':>10} " + " ".join(f"{c:>11}" for c in cols)
    print("median time per draw (ms)")
    print(head)
    print("-" * len(head))
    ratio_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in ((1280, 1024), (1920, 1200)):
            cfg = config(size, a.msaa)
            items = load_scene(cfg)
            composer = FrameComposer(cfg)
            composer.update(make_sample(0.0, "head", (0.0, 1.65, 0.3)))
            frame = composer.compose(0)
            wf = WallComputer(cfg, cfg.wall("front"), items).compute(0, frame)
            the_plans = plans(cfg, size, Path(tmp))
            h = foldable_keystone(the_plans["key fold"])
            assert h is not None
            r = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, output=OffscreenOutput(size))
            rf = GLRenderer(cfg, cfg.wall("front"), items, ctx=ctx, output=FoldedOutput(size, h))
            passes = {k: OutputPass(ctx, plan, size, folded=(k == "key fold")) for k, plan in the_plans.items()}
            assert passes["blit"].steps == ["blit"] and passes["blend"].steps == ["blit", "mask rects"]
            assert passes["key fold"].steps == ["blit", "mask rects", "black outside"]
            fbo = ctx.framebuffer(color_attachments=[ctx.texture(size, 4)])
            target = r.targets["centre"]
            times: dict[str, list[float]] = {k: [] for k in cols}

            def timed(fn) -> float:
                ctx.finish()
                t0 = time.perf_counter()
                for _ in range(repeat):
                    fn()
                ctx.finish()
                return (time.perf_counter() - t0) / repeat * 1000

            def present(k):
                fbo.use()
                passes[k].draw(target.texture, (0, 0, *size), target.resolved)

            jobs = {"render": lambda: r.render(wf), "render fold": lambda: rf.render(wf)}
            jobs.update({k: (lambda k=k: present(k)) for k in PASSES})
            for fn in jobs.values():  # warm up every path once
                fn()
            r.render(wf)
            for _ in range(rounds):
                for k, fn in jobs.items():
                    if k == "key pass":
                        r.render(wf)  # (render fold does not touch r's target; keep it the plain image)
                    times[k].append(timed(fn))
            med = {k: statistics.median(v) for k, v in times.items()}
            print(f"{f'{size[0]}x{size[1]}':>10} " + " ".join(f"{med[c]:>11.2f}" for c in cols))
            render = np.array(times["render"])
            ratios = {k: np.array(times[k]) / render for k in ("render fold", *PASSES)}
            ratio_rows.append((size, ratios))
            for pp in passes.values():
                pp.release()
            fbo.release()
            r.close()
            rf.close()
    print()
    print("ratio to the render of the same round: median [smallest, largest round]; target <= 0.1")
    names = ("fold/render", *PASSES)
    head = f"{'output':>10} " + " ".join(f"{c:>19}" for c in names)
    print(head)
    print("-" * len(head))
    for size, ratios in ratio_rows:
        cells = []
        for k in ("render fold", *PASSES):
            v = ratios[k]
            cells.append(f"{np.median(v):.3f} [{v.min():.2f},{v.max():.2f}]")
        print(f"{f'{size[0]}x{size[1]}':>10} " + " ".join(f"{c:>19}" for c in cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
