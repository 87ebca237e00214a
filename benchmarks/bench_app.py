"""Benchmark of the application API (issue 14): what the API layer costs the master and a wall.

    python benchmarks/bench_app.py [--quick]

**Master** (per frame, µs; the bundled scene, the demo log's head and wand):

* ``bare``: ``FrameComposer.compose`` + ``encode``, what the master did before applications;
* ``viewer``: the same with the built-in ``HighlightViewer`` through ``MasterAppHost``
  (``update`` + ``payload``: it sends no payload);
* ``state S``: an application whose ``update`` sets a state of about S bytes (numbers in a list)
  and sends one message per frame: update + JSON payload + encode of the bigger FRAME;
  ``decode`` is the wall's decode of that FRAME (strict JSON parse included).

**Wall** (per frame, ms; the front wall of the bundled CAVE, both eyes, 480x384, MSAA 0,
headless EGL; the GL work is closed by ``ctx.finish()``):

* ``bare``: ``GLRenderer.render`` with no application attached (the scene drawn directly);
* ``viewer``: the built-in viewer attached (``EyeDraw`` + ``draw_scene``: the API's path);
* ``own mesh``: an application that draws the same ten beads as its own mesh with
  ``eye.draw_mesh`` instead of ``draw_scene`` (the same work through the app-mesh path);
* ``overlay``: the viewer plus an overlay of two rectangles per eye.

Master columns are measured round by round interleaved (A, B, C, ..., A, B, ...); wall columns
frame by frame (each frame drawn by every column in turn, the order rotated per frame), a
round's time being the median over its frames. Each ratio is over ``bare`` *of the same
round*, median over the rounds with the spread (smallest, largest).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cave.app import Application, HighlightViewer  # noqa: E402
from cave.config import parse_config  # noqa: E402
from cave.frame.compose import FrameComposer  # noqa: E402
from cave.wire.protocol import Message, decode, encode  # noqa: E402
from cave.wire.tracklog import read_log  # noqa: E402
from master.app_host import MasterAppHost  # noqa: E402


class StateApp(Application):
    def __init__(self, options=None):
        super().__init__(options)
        self.values = [round(0.001 * k, 3) for k in range(max(1, int(self.options["bytes"]) // 6))]

    def update(self, master, update):
        master.state["values"] = self.values
        master.state["frame"] = update.frame
        master.send({"frame": update.frame})


def config(size=(480, 384)):
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["walls"] = [dict(w, resolution=list(size)) for w in data["walls"] if w["name"] == "front"]
    data["render"]["msaa"] = 0
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    return parse_config(data, base=ROOT / "config")


def spread(values):
    return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})"


def master_table(rounds: int, frames: int) -> None:
    cfg = config()
    samples, _ = read_log(cfg.tracking.log)
    columns = {"bare": None, "viewer": HighlightViewer(), **{f"state {n}": StateApp({"bytes": n})
                                                              for n in (100, 4096, 60000)}}  # fmt: skip
    hosts = {}
    for name, app in columns.items():
        composer = FrameComposer(cfg)
        for s in samples[:400]:
            composer.update(s)
        hosts[name] = (composer, MasterAppHost(cfg, app, composer) if app is not None else None)
    times: dict[str, list[float]] = {n: [] for n in columns}
    decode_us: dict[str, list[float]] = {n: [] for n in columns}
    sizes: dict[str, int] = {}
    for _ in range(rounds):
        for name in columns:
            composer, host = hosts[name]
            t0 = time.perf_counter()
            for k in range(frames):
                if host is not None:
                    host.update(k, composer.latest)
                frame = composer.compose(k)
                if host is not None:
                    payload = host.payload(k, frame.sample_time)
                    if payload:
                        frame = replace(frame, app=payload)
                raw = encode(Message(frame, frame=k))
            times[name].append((time.perf_counter() - t0) / frames * 1e6)
            sizes[name] = len(raw)
            t0 = time.perf_counter()
            for _ in range(frames):
                decode(raw)
            decode_us[name].append((time.perf_counter() - t0) / frames * 1e6)
    base = times["bare"]
    print(f"\nMaster: per frame, {rounds} rounds x {frames} frames, interleaved")
    print(f"{'column':<12} {'FRAME bytes':>11} {'compose+encode µs':>20} {'ratio to bare':>22} {'decode µs':>18}")
    for name in columns:
        ratio = [t / b for t, b in zip(times[name], base)]
        print(f"{name:<12} {sizes[name]:>11} {spread(times[name]):>20} {spread(ratio):>22} {spread(decode_us[name]):>18}")


class OwnBeads(Application):
    """The scene's ten beads, drawn as the application's own mesh (the same work as draw_scene)."""

    def gl_setup(self, wall):
        from cave.geometry.meshes import load_mesh

        o = wall.config.scene.objects[0]
        self.mesh = wall.mesh(load_mesh(o.mesh), material=o.material, name="beads")
        self.model = None

    def draw(self, wall, eye):
        eye.draw_mesh(self.mesh, self.model, world=False)


class WithOverlay(HighlightViewer):
    def overlay(self, wall, overlay):
        overlay.rect(10, 10, 200, 12, (0.9, 0.7, 0.2, 0.9))
        overlay.rect(10, 30, 100, 12, (0.3, 0.3, 0.3, 0.8))


def wall_table(rounds: int, frames: int) -> None:
    from cave.wire.tracklog import read_log as _read
    from wall_node.app_host import WallAppHost
    from wall_node.compute import WallComputer, load_scene
    from wall_node.gl import GLRenderer, standalone_context

    cfg = config()
    ctx = standalone_context()
    samples, _ = _read(cfg.tracking.log)
    composer = FrameComposer(cfg)
    frames_in = []
    for k, s in enumerate(samples[: 40 * frames : 2]):
        composer.update(s)
        if k % 40 == 39:
            frames_in.append(composer.compose(len(frames_in)))
    frames_in = frames_in[:frames]
    items = load_scene(cfg)
    wall = cfg.wall("front")
    apps = {"bare": None, "viewer": HighlightViewer(), "own mesh": OwnBeads(), "overlay": WithOverlay()}
    setups = {}
    for name, app in apps.items():
        r = GLRenderer(cfg, wall, list(items), ctx=ctx)
        host = None
        if app is not None:
            host = WallAppHost(cfg, "front", app)
            r.attach_app(host)
        setups[name] = (r, host, WallComputer(cfg, wall, items))
    for r, host, comp in setups.values():  # warm: programs, uploads
        if host is not None:
            host.receive(0, frames_in[0])
        r.render(comp.compute(0, frames_in[0]))
    ctx.finish()
    if isinstance(apps["own mesh"], OwnBeads):
        m = frames_in[0].objects[0].matrix
        apps["own mesh"].model = m
    times: dict[str, list[float]] = {n: [] for n in apps}
    names = list(apps)
    for rnd in range(rounds):
        per: dict[str, list[float]] = {n: [] for n in apps}
        for k, frame in enumerate(frames_in):
            shift = (k + rnd) % len(names)  # each frame in another column order: no column always first
            for name in names[shift:] + names[:shift]:
                r, host, comp = setups[name]
                if name == "own mesh":
                    apps[name].model = frame.objects[0].matrix
                ctx.finish()
                t0 = time.perf_counter()
                wf = comp.compute(k, frame, defer=True)  # as the wall node computes
                if host is not None:
                    host.receive(k, frame)
                r.render(wf)
                _ = wf.entries  # the READY digest, as the wall node sends it
                ctx.finish()
                per[name].append((time.perf_counter() - t0) * 1e3)
        for name in names:
            times[name].append(statistics.median(per[name]))
    same = np.array_equal(setups["bare"][0].image("left"), setups["own mesh"][0].image("left"))
    base = times["bare"]
    print(f"\nWall: front wall, both eyes, 480x384, MSAA 0, {rounds} rounds x {len(frames_in)} frames, interleaved")
    print(f"{'column':<10} {'ms per frame':>20} {'ratio to bare':>22}")
    for name in apps:
        ratio = [t / b for t, b in zip(times[name], base)]
        print(f"{name:<10} {spread(times[name]):>20} {spread(ratio):>22}")
    print(f"own mesh image == bare image (left eye, last frame): {same}")
    for r, _, _ in setups.values():
        r.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="fewer rounds and frames")
    a = p.parse_args(argv)
    master_table(3 if a.quick else 7, 100 if a.quick else 400)
    wall_table(3 if a.quick else 7, 8 if a.quick else 30)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
