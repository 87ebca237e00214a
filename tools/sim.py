"""``cave sim``: the whole CAVE in one desktop window, driven by the mouse and the keyboard.

In the style of Vrui's and VR Juggler's simulators: one window shows the unfolded walls (or one
wall, ``--wall``) of the configured CAVE as the tracked user would see them (one eye,
``--eye``); the keyboard and the mouse move the head and the wand, press the wand's buttons and
push its joystick (``tracking.simulator``: the key map is printed at start and by ``--keys``).

Nothing is faked past the input: the master (:class:`master.master.Master`, with the
application's master side, the navigation, the eye switch) runs in a thread of this process and
publishes every FRAME over ZeroMQ on loopback; every wall is a real :class:`wall_node.node.WallNode`
with the GL renderer and the application's wall side, in the main thread (glfw's), drawing into
offscreen targets of the window's GL context; after each SWAP their images are composed into the
window. So an application runs here exactly as it runs in ``cave run`` and on the cluster.

``--record FILE`` writes what the simulator produced as a tracking log (replay it with ``cave run
--log FILE``); ``--record-session FILE`` records everything the master published (``cave
replay``). ``--frames`` / ``--duration`` stop on their own (tests); closing the window or Ctrl+C
stops too. ``--screenshot FILE`` writes the last composed image as PNG at the end.
"""

from __future__ import annotations

import argparse
import logging
import queue
import sys
import threading
import time
from dataclasses import replace
from functools import partial
from typing import Any

import numpy as np

from cave.app import AppError, load_application, with_app
from cave.config import Config, default_config_path, load_config_or_report
from cave.errors import CaveError
from cave.geometry.samples import TrackerSample
from tools import options as opt

log = logging.getLogger("cave.sim")
SIM_BARRIER_MS = 2000.0  # one process draws every wall in turn: a generous barrier


def parse_args(argv):
    p = opt.parser("cave sim", __doc__.split("\n\n")[0])
    p.add_argument("--config", type=opt.input_file, default=str(default_config_path()), help="walls.yaml")
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=opt.app_option, help=opt.APP_OPTION_HELP)  # fmt: skip
    p.add_argument("--wall", help="show this wall only (default: every wall, unfolded)")
    p.add_argument("--eye", choices=("left", "right", "centre"), default="left",
                   help="the eye shown (a mono wall shows its centre eye)")
    p.add_argument("--size", type=opt.size, default=(1200, 420), help="window size WxH, pixels")
    p.add_argument("--wall-resolution", type=opt.size, default=(400, 320),
                   help="resolution each wall renders at, WxH (walls.yaml's is for the projectors)")
    p.add_argument("--rate", type=opt.positive_float, default=60.0, help="simulated tracker rate, Hz")
    p.add_argument("--record", type=opt.output_file, help="write the simulated tracking to this log")
    p.add_argument("--record-session", type=opt.output_file, help="record everything the master publishes")
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--frames", type=opt.positive_int, help="stop after this many frames")
    stop.add_argument("--duration", type=opt.positive_float, help="stop after this many seconds")
    p.add_argument("--screenshot", type=opt.output_file, help="write the last image of the walls the window showed here (PNG, at the walls' size)")
    p.add_argument("--keys", action="store_true", help="print the key map and exit")
    return p.parse_args(argv)


class QueueSource:
    """The master's tracker source: the samples the window's thread produced (a queue)."""

    status = "running"

    def __init__(self) -> None:
        self.queue: queue.Queue[list[TrackerSample]] = queue.Queue(maxsize=1000)
        self.finished = False
        self.problems: list[str] = []

    def put(self, samples: list[TrackerSample]) -> None:
        try:
            self.queue.put_nowait(samples)
        except queue.Full:  # the master stalled: the newest poses matter, not a backlog
            self.problems.append("simulator: the master fell behind; samples dropped")
            del self.problems[:-20]

    def read(self, timeout: float) -> list[TrackerSample]:
        try:
            batch = self.queue.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return []
        out = list(batch)
        while True:
            try:
                out += self.queue.get_nowait()
            except queue.Empty:
                return out

    def restart_clock(self) -> None:
        pass

    def close(self) -> None:
        self.finished = True


def sim_config(config: Config, a: argparse.Namespace) -> Config:
    """The configuration the simulator runs: loopback ports the system picks, every wall offscreen
    at ``--wall-resolution`` (or ``--wall`` alone), a barrier one process can meet."""
    cluster = replace(config.cluster, master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*",
                      barrier_timeout_ms=max(config.cluster.barrier_timeout_ms, SIM_BARRIER_MS),
                      swap_group=0, swap_barrier=0)  # fmt: skip
    walls = tuple(replace(w, resolution=a.wall_resolution, display="headless", outputs=()) for w in config.walls)
    return replace(config, cluster=cluster, walls=walls, tracking=replace(config.tracking, source="simulator"))


class Composer:
    """Draws the walls' images into the window: one texture, one quad, letterboxed."""

    def __init__(self, ctx: Any):
        self.ctx = ctx
        self.prog = ctx.program(
            vertex_shader="""#version 330
            in vec2 pos; out vec2 uv; uniform vec2 scale;
            void main() { uv = vec2(pos.x * 0.5 + 0.5, 0.5 - pos.y * 0.5); gl_Position = vec4(pos * scale, 0.0, 1.0); }""",
            fragment_shader="""#version 330
            in vec2 uv; uniform sampler2D image; out vec4 colour;
            void main() { colour = vec4(texture(image, uv).rgb, 1.0); }""",
        )  # fmt: skip
        quad = np.array([-1, -1, 1, -1, 1, 1, -1, -1, 1, 1, -1, 1], dtype="f4")
        self.vbo = ctx.buffer(quad.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "2f", "pos")])
        self.texture: Any = None
        self.last: np.ndarray | None = None

    def show(self, image: np.ndarray, window_size: tuple[int, int]) -> None:
        h, w = image.shape[:2]
        if self.texture is None or self.texture.size != (w, h):
            if self.texture is not None:
                self.texture.release()
            self.texture = self.ctx.texture((w, h), 3)
            self.texture.filter = (0x2601, 0x2601)  # GL_LINEAR
        self.texture.write(np.ascontiguousarray(image).tobytes())
        ww, wh = max(1, window_size[0]), max(1, window_size[1])
        fit = min(ww / w, wh / h)
        self.ctx.screen.use()
        self.ctx.viewport = (0, 0, ww, wh)
        self.ctx.clear(0.08, 0.08, 0.1)
        self.texture.use(0)
        self.prog["scale"].value = (w * fit / ww, h * fit / wh)
        self.ctx.disable(0x0B71)  # GL_DEPTH_TEST
        self.vao.render()
        self.last = image

    def release(self) -> None:
        if self.texture is not None:
            self.texture.release()
        self.vao.release()
        self.vbo.release()
        self.prog.release()


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    from tracking.simulator import HELP

    if a.keys:
        print(HELP)
        return 0
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    try:
        config = with_app(config, a.app, a.app_option)
        names = [w.name for w in config.walls]
        if a.wall and a.wall not in names:
            raise CaveError(f"--wall {a.wall!r}: no such wall (configured: {', '.join(names)})")
        master_app = load_application(config.app.name, config.app.options)
        wall_apps = {w.name: load_application(config.app.name, config.app.options) for w in config.walls}
    except (AppError, CaveError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    run = sim_config(config, a)
    try:
        return _simulate(a, run, master_app, wall_apps)
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _master_link(a: argparse.Namespace, run: Config, zctx):
    """(the master's sockets on loopback ports the system picks, the config naming them, the
    session writer of ``--record-session`` or None)."""
    from cluster.sockets import master_link

    link = master_link(zctx, run.cluster)
    run = replace(run, cluster=replace(run.cluster, master=link.endpoints[0], ready=link.endpoints[1]))
    writer = None
    if a.record_session:
        from cave.config import dump_config
        from cave.wire.session import SessionWriter
        from cluster.recording import record_link

        writer = SessionWriter(a.record_session, a.config, config_yaml=dump_config(run))
        if writer.path != writer.asked:
            log.warning("%s already holds a session; recording into %s", writer.asked, writer.path)
        record_link(link, writer)
    return link, run, writer


def _wall_nodes(a: argparse.Namespace, run: Config, ctx, zctx, wall_apps: dict) -> dict:
    """A wall node per wall, in this process: each drawing only the eye the window shows."""
    from cluster.sockets import wall_link
    from wall_node.compute import load_scene
    from wall_node.local import LocalWall
    from wall_node.node import WallNode

    items = load_scene(run)
    nodes = {}
    for w in run.walls:  # each wall its own list of items: it may change its own darkening
        local = LocalWall.build(run, w, items=items, ctx=ctx, size=w.resolution, only_eye=_eye(run, w.name, a.eye),
                                app=wall_apps[w.name])  # fmt: skip
        nodes[w.name] = WallNode(run, w.name, partial(wall_link, zctx, run.cluster, w.name), local.renderer,
                                 master_timeout_s=5.0, exit_on_bye=True, local=local)  # fmt: skip
    return nodes


def _show(a: argparse.Namespace, run: Config, glfw, window, sim, source, nodes: dict, composer, stop) -> int:
    """Until the window closes or the master stops: tracker samples in, walls polled, each set
    of newly presented images composed into the window; the number of frames shown."""
    from tools.preview import unfolded

    shown = [w.name for w in run.walls if not a.wall or w.name == a.wall]
    last_presented = {n: 0 for n in nodes}
    started, frames_shown = time.monotonic(), 0
    try:
        while not stop.is_set():
            glfw.poll_events()
            if glfw.window_should_close(window):
                break
            batch = sim.read(0.0)
            if batch:
                source.put(batch)
            for node in nodes.values():
                node.poll(0.002)
            if all(nodes[n].presented > last_presented[n] for n in shown):
                for n in shown:
                    last_presented[n] = nodes[n].presented
                images = {n: nodes[n].local.image(_eye(run, n, a.eye)) for n in shown}
                composed = unfolded(run, images) if len(images) > 1 else images[shown[0]]
                glfw.make_context_current(window)
                composer.show(composed, glfw.get_framebuffer_size(window))
                glfw.swap_buffers(window)
                frames_shown += 1
                if frames_shown % 300 == 0:
                    fps = frames_shown / max(1e-9, time.monotonic() - started)
                    log.info("cave sim: %d frames shown, %.1f fps", frames_shown, fps)
    except KeyboardInterrupt:
        pass
    return frames_shown


def _simulate(a: argparse.Namespace, run: Config, master_app, wall_apps: dict) -> int:
    import moderngl

    from cluster.sockets import new_context
    from master.master import Master
    from tracking.simulator import HELP, SimulatorSource
    from wall_node.gl.context import desktop_window

    glfw, window = desktop_window("cave sim", a.size, "cave sim")
    ctx = moderngl.create_context(require=330)
    zctx = new_context()
    link, run, writer = _master_link(a, run, zctx)
    source = QueueSource()

    def on_key(win, key, scancode, action, mods) -> None:  # the simulator's own keys: Esc closes
        if key == glfw.KEY_ESCAPE and action == glfw.PRESS:
            glfw.set_window_should_close(win, True)

    glfw.set_key_callback(window, on_key)  # the simulator's handlers chain to it
    sim = SimulatorSource(run, rate=a.rate, window=window, poll=False, record=a.record)
    print(HELP, file=sys.stderr)
    nodes = _wall_nodes(a, run, ctx, zctx, wall_apps)
    master = Master(run, source, link, app=master_app)
    stop = threading.Event()
    failure: list[BaseException] = []

    def master_thread() -> None:
        try:
            master.wait_for_walls(30.0)
            master.run(frames=a.frames, duration=a.duration, should_stop=stop.is_set)
        except BaseException as exc:  # reported by the main thread
            failure.append(exc)
        finally:
            master.close()
            stop.set()

    for node in nodes.values():
        node.warm_up()
        node.hello()
    thread = threading.Thread(target=master_thread, name="cave-sim-master", daemon=True)
    thread.start()
    composer = Composer(ctx)
    try:
        frames_shown = _show(a, run, glfw, window, sim, source, nodes, composer, stop)
    finally:
        stop.set()
        thread.join(timeout=10.0)
        if a.screenshot and composer.last is not None:
            from PIL import Image

            Image.fromarray(composer.last).save(a.screenshot)
        for node in nodes.values():
            node.local.close()
            node.link.close()
        composer.release()
        sim.close()
        link.close()
        if writer is not None:
            writer.close()
        zctx.term()
        glfw.destroy_window(window)
        glfw.terminate()
    if failure:
        print(f"error: the master stopped: {failure[0]}", file=sys.stderr)
        return 1
    print(f"cave sim: {master.stats.frames} frames, {frames_shown} shown, application {master.app.app.name}",
          file=sys.stderr)  # fmt: skip
    return 0


def _eye(config: Config, wall: str, eye: str) -> str:
    return "centre" if config.wall(wall).stereo == "mono" else ("left" if eye == "centre" else eye)


if __name__ == "__main__":
    raise SystemExit(main())
