"""``cave render``: one frame of every wall and eye as PNG, plus the unfolded preview.

The quickest way to see what the CAVE shows: no cluster, no window, one headless GL context.
The head pose comes from ``--head x,y,z[,qx,qy,qz,qw]`` (default: standing at the centre,
looking at the front wall) or from a tracking log at ``--time T`` seconds (the eye-switch and
grab state then evolve over the log up to T, as in a run).
"""

from __future__ import annotations

import sys
from pathlib import Path

from cave.config import default_config_path, load_config_or_report
from cave.errors import CaveError
from cave.geometry.samples import SampleError, make_sample
from cave.wire.tracklog import iter_log
from tools import options


def parse_args(argv):
    p = options.parser("cave render", "Render one frame of every wall to PNG files.")
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml")
    p.add_argument("--head", help="head pose x,y,z[,qx,qy,qz,qw] in the CAVE frame (m; quaternion x y z w)")
    p.add_argument("--log", type=options.input_file, help="tracking log to take the head and wand from")
    p.add_argument("--time", type=options.nonnegative_float, default=0.0, help="seconds into --log")
    p.add_argument("--out", type=options.output_folder, required=True, help="folder for the images")
    p.add_argument("--resolution", type=options.size, help="override every wall's resolution, WxH")
    p.add_argument("--msaa", type=int, choices=(0, 1, 2, 4, 8, 16), help="override render.msaa")
    return p.parse_args(argv)


class UsageError(CaveError, ValueError):
    """A command-line value that cannot be used."""


def head_sample(text: str | None):
    if not text:
        return make_sample(0.0, "head", (0.0, 1.65, 0.3))
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"--head must be numbers x,y,z[,qx,qy,qz,qw], got {text!r}") from None
    if len(values) not in (3, 7):
        raise UsageError(f"--head needs 3 or 7 numbers, got {len(values)}")
    quat = values[3:] if len(values) == 7 else (0.0, 0.0, 0.0, 1.0)
    try:
        return make_sample(0.0, "head", values[:3], quat)
    except SampleError as exc:
        raise UsageError(f"--head: {exc}") from None


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    from cave.frame.compose import FrameComposer
    from wall_node.compute import load_scene
    from wall_node.gl import standalone_context
    from wall_node.local import too_large

    composer = FrameComposer(config)
    try:
        if a.log:
            first = None
            for s in iter_log(a.log):
                first = s.t if first is None else first
                if s.t - first > a.time:
                    break
                composer.update(s)  # grab and eye-switch state evolve as in a run
        else:
            composer.update(head_sample(a.head))
        items = load_scene(config)
        ctx = standalone_context()
        problem = too_large(ctx, list(config.walls), a.resolution)
        if problem:
            print(f"error: {problem}", file=sys.stderr)
            return 2
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    write_images(config, composer.compose(0), items, ctx, a.resolution, a.msaa, Path(a.out))
    return 0


def write_images(config, frame, items, ctx, size, msaa, out: Path) -> None:
    """Every wall's eyes of ``frame`` as ``out/<wall>_<eye>.png``, then the unfolded previews
    (``preview.png``: left eyes, ``preview_right.png``); each path printed as it is written."""
    from PIL import Image

    from tools.preview import unfolded
    from wall_node.local import LocalWall

    out.mkdir(parents=True, exist_ok=True)
    by_eye: dict[str, dict] = {}
    for wall in config.walls:
        local = LocalWall.build(config, wall, items=items, ctx=ctx, size=size, msaa=msaa, with_app=False)
        wf = local.compute(0, frame)
        local.renderer.render(wf)
        for ev in wf.eyes:
            img = local.image(ev.eye)
            path = out / f"{wall.name}_{ev.eye}.png"
            Image.fromarray(img).save(path)
            print(path)
            by_eye.setdefault("left" if ev.eye == "centre" else ev.eye, {})[wall.name] = img
            if ev.eye == "centre":
                by_eye.setdefault("right", {})[wall.name] = img
        local.close()
    for eye, images in by_eye.items():
        path = out / ("preview.png" if eye == "left" else f"preview_{eye}.png")
        Image.fromarray(unfolded(config, images)).save(path)
        print(path)
