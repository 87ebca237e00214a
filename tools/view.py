"""``cave view --viewer NAME``: the walls as an extra viewer sees them, drawn on request.

walls.yaml's ``viewers:`` names viewers besides the head-tracked one (docs/viewers.md): a second
tracked person (``sensor: viewer2``) or a fixed audience head. The walls always show the
head-tracked viewer; the master also runs the eye switch of every object for each extra viewer
and sends their eyes and switch states in every FRAME (``Frame.viewers``). This command draws
what such a viewer would see on the walls, e.g. for a side monitor or a recording:

* it subscribes to the master's FRAME stream (``cluster.master``) as a wall does, but it is
  *not* part of the barrier: it sends nothing to the master (no HELLO, no READY), so the master
  neither waits for it nor knows it; a slow view only skips frames (it draws the newest FRAME
  of each batch);
* for each FRAME it draws, the FRAME's eyes and each object's suppressed eye are replaced by the
  viewer's (:func:`viewer_frame`), then each wall's stack (:class:`wall_node.local.LocalWall`:
  computer, renderer and the application's wall side) draws the wall(s) exactly as ``cave wall`` does;
* ``--viewer main`` draws the head-tracked viewer's view (the walls' own), to compare.

Output: ``--out DIR`` writes ``DIR/frames/<wall>/frame<N>_<eye>.png`` (every ``--every``-th
drawn frame), ``DIR/preview/frame<N>.png`` (the walls unfolded, left eye above right, as ``cave
run`` writes them) and ``DIR/view.jsonl`` (per drawn frame: number, sample time, the viewer's
eyes in m, CAVE frame, head_valid, each object's suppressed eye and omega in rad/s);
``--window`` shows one eye (``--eye``) of the wall(s) in a desktop window (glfw) instead
(``--screenshot FILE`` keeps the last picture shown). Each
wall is drawn plain, at its resolution or ``--resolution``, without projector warps or blends
(those belong to the projectors). ``--frames N`` stops after N drawn frames; the master's BYE
at the end of a session, Esc or closing the window, Ctrl+C, or no FRAME for ``--wait`` s stop
too. Under ``cluster.security.curve`` it subscribes with the monitor key pair ``cave keys`` writes
beside the master's (``monitor.key``, ``monitor.key_secret``): the master lets it watch and never
counts it as a wall; with older keys (no monitor pair) it uses the first drawn wall's.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from cave.config import Config, default_config_path, load_config_or_report
from cave.errors import CaveError
from cave.wire.protocol import Frame
from tools import options as opt

log = logging.getLogger("cave.view")
#: names that mean the head-tracked viewer (the FRAME's own eyes)
MAIN_NAMES = ("main", "head")


class ViewError(CaveError, ValueError):
    """A view that cannot be drawn (an unknown viewer or wall, FRAMEs without the viewer)."""


def parse_args(argv):
    p = opt.parser("cave view", "Draw the walls as an extra viewer (walls.yaml viewers:) sees them, "
                   "from the master's FRAMEs, without joining the barrier.")  # fmt: skip
    p.add_argument("--viewer", required=True, help="the viewer's name in walls.yaml viewers: (main = the head-tracked one)")
    p.add_argument("--config", type=opt.input_file, default=str(default_config_path()), help="walls.yaml (the master's)")
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=opt.app_option, help=opt.APP_OPTION_HELP)  # fmt: skip
    which = p.add_mutually_exclusive_group()
    which.add_argument("--wall", help="draw this wall only")
    which.add_argument("--all", action="store_true", help="draw every wall (the default)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=opt.output_folder, help="write PNGs, previews and view.jsonl here")
    where.add_argument("--window", action="store_true", help="show the view in a desktop window (a side monitor)")
    p.add_argument("--frames", type=opt.positive_int, help="stop after drawing this many frames (default: until the session ends)")
    p.add_argument("--every", type=opt.positive_int, default=1, help="--out: write every K-th drawn frame")
    p.add_argument("--resolution", type=opt.size, help="each wall's image size WxH (default: the wall's resolution)")
    p.add_argument("--eye", choices=("left", "right", "centre"), default="left",
                   help="--window: the eye shown (a mono wall shows its centre eye)")  # fmt: skip
    p.add_argument("--size", type=opt.size, default=(1200, 420), help="--window: the window's size WxH")
    p.add_argument("--screenshot", type=opt.output_file, help="--window: write the last picture shown here (PNG)")
    p.add_argument("--msaa", type=int, choices=(0, 1, 2, 4, 8, 16), help="override render.msaa")
    p.add_argument("--wait", type=opt.positive_float, default=30.0, metavar="S",
                   help="give up after S s without a FRAME from the master")  # fmt: skip
    return p.parse_args(argv)


def viewer_frame(frame: Frame, name: str) -> Frame:
    """``frame`` as viewer ``name`` sees it: its eyes, head_valid and per-object eye switch.

    The head position becomes the viewer's eye midpoint (the FRAME carries no head pose of an
    extra viewer); everything else (object poses, wand, navigation, parity, the application's
    payload) is the FRAME's own. ``main`` / ``head``: the frame itself.
    """
    if name in MAIN_NAMES:
        return replace(frame, viewers=())
    v = next((v for v in frame.viewers if v.name == name), None)
    if v is None:
        carried = ", ".join(x.name for x in frame.viewers) or "none"
        raise ViewError(f"the master's FRAMEs carry no viewer {name!r} (they carry: {carried}); start the master "
                        "with the walls.yaml that lists it under viewers:")  # fmt: skip
    if len(v.objects) != len(frame.objects):
        raise ViewError(f"FRAME: viewer {name!r} has {len(v.objects)} object states for {len(frame.objects)} objects")
    objects = tuple(replace(o, suppressed=s.suppressed, switching=s.switching, omega=s.omega)
                    for o, s in zip(frame.objects, v.objects))  # fmt: skip
    (lx, ly, lz), (rx, ry, rz) = v.eye_left, v.eye_right
    mid = (0.5 * (lx + rx), 0.5 * (ly + ry), 0.5 * (lz + rz))
    return replace(frame, eye_left=v.eye_left, eye_right=v.eye_right, head_pos=mid, head_valid=v.head_valid,
                   objects=objects, viewers=())  # fmt: skip


def view_config(config: Config, a: argparse.Namespace) -> tuple[Config, list[str]]:
    """The configuration the view draws with (its walls plain, offscreen) and the walls drawn."""
    known = [v.name for v in config.viewers]
    if a.viewer not in known and a.viewer not in MAIN_NAMES:
        listed = ", ".join(known) or "none: add a viewers: list to walls.yaml"
        raise ViewError(f"--viewer {a.viewer!r}: no such viewer in {config.path} (viewers: {listed}; main = the "
                        "head-tracked one)")  # fmt: skip
    names = [w.name for w in config.walls]
    if a.wall and a.wall not in names:
        raise ViewError(f"--wall {a.wall!r}: no such wall (configured: {', '.join(names)})")
    walls = tuple(replace(w, display="headless", outputs=(), resolution=a.resolution or w.resolution)
                  for w in config.walls)  # fmt: skip
    return replace(config, walls=walls), ([a.wall] if a.wall else names)


class Drawer:
    """One wall stack (:class:`wall_node.local.LocalWall`: computer, renderer, application host)
    per wall drawn, in one GL context."""

    def __init__(self, config: Config, walls: list[str], ctx: Any, msaa: int | None):
        from wall_node.compute import load_scene
        from wall_node.local import LocalWall

        self.config, self.walls = config, walls
        # each wall its own items (an application may change their darkening), offscreen at its resolution
        self.locals = {name: LocalWall.build(config, config.wall(name), items=load_scene(config), ctx=ctx, msaa=msaa)
                       for name in walls}  # fmt: skip

    def skipped(self, number: int, frame: Frame) -> None:
        for local in self.locals.values():
            local.skipped(number, frame)

    def draw(self, number: int, frame: Frame) -> dict[str, dict[str, Any]]:
        """Every wall's eyes of this frame: wall -> eye -> RGB image (rows top to bottom)."""
        out: dict[str, dict[str, Any]] = {}
        for name in self.walls:
            local = self.locals[name]
            wf = local.step(number, frame)
            out[name] = {ev.eye: local.image(ev.eye) for ev in wf.eyes}
        return out

    def close(self) -> None:
        for local in self.locals.values():
            local.close()


class Files:
    """``--out``: PNG per wall and eye, the unfolded preview, one view.jsonl row per drawn frame."""

    def __init__(self, config: Config, folder: str, every: int, viewer: str):
        self.config, self.folder, self.every, self.viewer = config, Path(folder), every, viewer
        (self.folder / "preview").mkdir(parents=True, exist_ok=True)
        self.log = open(self.folder / "view.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self.drawn = self.written = 0

    def add(self, number: int, frame: Frame, images: dict[str, dict[str, Any]]) -> None:
        from PIL import Image

        from tools.report import both_eyes

        self.log.write(json.dumps({
            "frame": number, "sample_time": frame.sample_time, "viewer": self.viewer, "head_valid": frame.head_valid,
            "eye_left": list(frame.eye_left), "eye_right": list(frame.eye_right),
            "suppressed": [o.suppressed for o in frame.objects], "omega": [o.omega for o in frame.objects],
        }) + "\n")  # fmt: skip
        self.log.flush()
        self.drawn += 1
        if (self.drawn - 1) % self.every:
            return
        files: dict[str, dict[str, Path]] = {}
        for wall, eyes in images.items():
            folder = self.folder / "frames" / wall
            folder.mkdir(parents=True, exist_ok=True)
            for eye, img in eyes.items():
                path = folder / f"frame{number:06d}_{eye}.png"
                Image.fromarray(img).save(path, compress_level=1)
                files.setdefault(wall, {})[eye] = path
                self.written += 1
        picture = both_eyes(self.config, files)
        if picture is not None:
            Image.fromarray(picture).save(self.folder / "preview" / f"frame{number:06d}.png")

    def close(self) -> None:
        self.log.close()


class Window:
    """``--window``: one eye of the wall(s) (unfolded when several) in a glfw window; Esc closes."""

    def __init__(self, size: tuple[int, int], title: str):
        import moderngl

        from tools.sim import Composer
        from wall_node.gl.context import desktop_window

        self.glfw, self.window = desktop_window(title, size, "cave view --window")
        glfw = self.glfw

        def on_key(win, key, scancode, action, mods) -> None:
            if key == glfw.KEY_ESCAPE and action == glfw.PRESS:
                glfw.set_window_should_close(win, True)

        glfw.set_key_callback(self.window, on_key)
        self.ctx = moderngl.create_context(require=330)
        self.composer = Composer(self.ctx)
        self.shown = 0

    @property
    def closed(self) -> bool:
        self.glfw.poll_events()
        return bool(self.glfw.window_should_close(self.window))

    def show(self, config: Config, eye: str, images: dict[str, dict[str, Any]]) -> None:
        from tools.preview import unfolded

        one = {wall: eyes.get(eye, eyes.get("centre", next(iter(eyes.values())))) for wall, eyes in images.items()}
        picture = unfolded(config, one) if len(one) > 1 else next(iter(one.values()))
        self.glfw.make_context_current(self.window)
        self.composer.show(picture, self.glfw.get_framebuffer_size(self.window))
        self.glfw.swap_buffers(self.window)
        self.shown += 1

    def close(self) -> None:
        self.composer.release()
        self.glfw.destroy_window(self.window)
        self.glfw.terminate()


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    from cave.app import AppError, with_app

    try:
        config = with_app(config, a.app, a.app_option)
        run, walls = view_config(config, a)
    except (AppError, CaveError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        return _view(a, run, walls)
    except ViewError as exc:
        print(f"error: cave view: {exc}", file=sys.stderr)
        return 1


def _subscribe(zctx, config: Config, walls: list[str]):
    """The master's FRAMEs, subscribed with the monitor key (or, with keys made before `cave
    keys` wrote one, a wall's: it must be on this host); nothing is ever sent."""
    from cluster.curve import monitor_key_path
    from cluster.sockets import monitor_link, wall_link

    if not config.cluster.security.curve or monitor_key_path(config.cluster).is_file():
        link = monitor_link(zctx, config.cluster)  # subscribe only: nothing is ever sent on link.out
    else:
        log.info("cave view: no %s; subscribing with wall %s's key pair", monitor_key_path(config.cluster), walls[0])
        link = wall_link(zctx, config.cluster, walls[0])
    link.out.close()
    return link


def _watch(a: argparse.Namespace, config: Config, link, drawer: Drawer, files: Files | None,
           window: Window | None) -> tuple[int, int, str]:  # fmt: skip
    """Draw the newest FRAME of each batch until ``--frames``, the session's end or ``--wait`` s
    without one; (frames drawn, frames skipped, why it ended or "")."""
    from cave.wire.protocol import BYE, SESSION_OVER

    drawn = skipped = 0
    last_frame_at = time.monotonic()
    try:
        while a.frames is None or drawn < a.frames:
            if window is not None and window.closed:
                return drawn, skipped, "the window was closed"
            batch = [r.message for r in link.inbox.drain(0.05)]
            now = time.monotonic()
            frames = [(m, m.body) for m in batch if isinstance(m.body, Frame)]
            over = any(m.kind == BYE and m.flags & SESSION_OVER for m in batch)
            if not frames:
                if over:
                    return drawn, skipped, "the master ended the session"
                if now - last_frame_at > a.wait:
                    if drawn == 0:
                        raise ViewError(f"no FRAME from the master at {config.cluster.master} in {a.wait:g} s")
                    return drawn, skipped, f"no FRAME for {a.wait:g} s"
                continue
            last_frame_at = now
            for m, body in frames[:-1]:  # only the newest is drawn; the application still gets their events
                drawer.skipped(m.frame, body)
                skipped += 1
            m, body = frames[-1]
            frame = viewer_frame(body, a.viewer)
            images = drawer.draw(m.frame, frame)
            drawn += 1
            if drawn == 1:
                log.info("cave view: drawing from frame %d", m.frame)
            if files is not None:
                files.add(m.frame, frame, images)
            if window is not None:
                window.show(config, a.eye, images)
            if over:
                return drawn, skipped, "the master ended the session"
    except KeyboardInterrupt:
        return drawn, skipped, "interrupted"
    return drawn, skipped, ""


def _view(a: argparse.Namespace, config: Config, walls: list[str]) -> int:
    from cluster.sockets import new_context
    from wall_node.gl import standalone_context
    from wall_node.local import too_large

    window = Window(a.size, f"cave view: {a.viewer}") if a.window else None
    ctx = window.ctx if window is not None else standalone_context()
    problem = too_large(ctx, [config.wall(name) for name in walls], a.resolution)
    if problem:
        raise ViewError(problem)
    drawer = Drawer(config, walls, ctx, a.msaa)
    files = Files(config, a.out, a.every, a.viewer) if a.out else None
    zctx = new_context()
    link = _subscribe(zctx, config, walls)
    log.info("cave view: viewer %s, walls %s, from the master at %s (not in the barrier)", a.viewer,
             ", ".join(walls), config.cluster.master)  # fmt: skip
    try:
        drawn, skipped, ended = _watch(a, config, link, drawer, files, window)
    finally:
        drawer.close()
        link.inbox.close()
        zctx.term()
        if files is not None:
            files.close()
        if window is not None:
            if a.screenshot and window.composer.last is not None:
                from PIL import Image

                Image.fromarray(window.composer.last).save(a.screenshot)
            window.close()
    where = f"; {files.written} PNG in {Path(a.out) / 'frames'}" if files is not None else ""
    print(f"cave view: viewer {a.viewer}: {drawn} frames drawn, {skipped} skipped{where}"
          + (f" ({ended})" if ended else ""), file=sys.stderr)  # fmt: skip
    if a.frames is not None and drawn < a.frames:
        return 1
    return 0
