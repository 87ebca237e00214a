"""``cave wall NAME``: run one wall's node (usually one per render host).

A wall pins numpy's BLAS to one thread, hands a large mesh's leftover heap back and chooses its
MSAA samples as :mod:`wall_node.host` says (``--msaa auto``, what ``cave run`` passes unless
walls.yaml or its command line sets the samples, uses fewer on a software GL renderer).

``--master-endpoints FILE`` (what ``cave run`` passes): the master's addresses are those it
writes to FILE (``cave master --endpoints``) once it has bound its sockets, not walls.yaml's. The
wall loads its scene and makes its GL renderer first, then waits for FILE: so ``cave run`` starts
the walls together with the master, whose ports are only known once it is up.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from cave.config import Config, ConfigError, Wall, load_config
from cave.errors import CaveError
from cluster.endpoints import wait_for_endpoints
from wall_node.host import (
    pin_blas_threads,
    release_free_heap,
)

if TYPE_CHECKING:
    import moderngl

    from wall_node.compute import SceneItem
    from wall_node.renderer import Renderer

log = logging.getLogger("cave.wall")


class WallArgumentError(CaveError, ValueError):
    """A ``cave wall`` option that does not parse."""


def parse_size(text: str) -> tuple[int, int]:
    """``--resolution WxH`` as (width, height) pixels, both at least 1."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise WallArgumentError(f"--resolution must look like 640x512, got {text!r}") from None
    if w < 1 or h < 1:
        raise WallArgumentError(f"--resolution must be at least 1x1 pixels, got {text!r}")
    return w, h


def parse_position(text: str) -> tuple[int, int]:
    """``--window-at X,Y`` as desktop pixels."""
    try:
        x, y = (int(v) for v in text.split(","))
    except ValueError:
        raise WallArgumentError(f"--window-at must look like 40,60, got {text!r}") from None
    return x, y


def make_renderer(a: argparse.Namespace, config: Config, wall: Wall, items: list[SceneItem],
                  ctx: moderngl.Context | None = None) -> Renderer:  # fmt: skip
    """The renderer this command line asks for: null, or GL with a window or offscreen output
    (:func:`wall_node.local.wall_renderer`). ``ctx``: the GL context of an offscreen output."""
    from wall_node.local import wall_renderer

    return wall_renderer(config, wall, items, null=a.renderer == "null",
                         window=a.window or (wall.display == "window" and not a.headless),
                         window_at=parse_position(a.window_at) if a.window_at else None,
                         size=parse_size(a.resolution) if a.resolution else None,
                         folder=Path(a.out) / wall.name if a.out else None, every=a.every,
                         msaa_option=getattr(a, "msaa", None), ctx=ctx)  # fmt: skip


def _keys_problem(ctx, config: Config, name: str) -> str | None:
    """The wall's CURVE keys checked once, up front (a link made and closed): the error, or None."""
    from cluster.sockets import SecurityError, wall_link

    try:
        wall_link(ctx, config.cluster, name).close()
    except SecurityError as exc:
        return str(exc)
    return None


def run(a: argparse.Namespace) -> int:
    """``cave wall`` with its options parsed (:func:`tools.roles.wall_args`)."""
    try:
        if a.resolution:
            parse_size(a.resolution)
        if a.window_at:
            parse_position(a.window_at)
    except WallArgumentError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        config = load_config(a.config)
        wall = config.wall(a.name)
        if getattr(a, "overlay", False):  # --overlay: the statistics overlay (render.overlay)
            config = replace(config, render=replace(config.render, overlay=True))
    except ConfigError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=sys.stderr)
        return 2
    from cave.app import AppError, with_app
    from wall_node.app_host import WallAppHost

    try:
        config = with_app(config, a.app, a.app_option)
        app_host = WallAppHost(config, wall.name)  # the application loads here: a bad one is one line
    except AppError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    blas = pin_blas_threads(1)
    from cave.geometry.meshes import trimesh_without_scipy_when_needed

    trimesh_without_scipy_when_needed()  # 42 MiB less (see there); the built-in beads need no trimesh
    from cluster.sockets import new_context, wall_link
    from wall_node.compute import load_scene
    from wall_node.local import describe_output, run_header
    from wall_node.node import WallNode

    ctx = new_context()
    problem = None if a.master_endpoints else _keys_problem(ctx, config, wall.name)  # (else once they are known)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        ctx.term()
        return 2
    try:
        items = load_scene(config)
        release_free_heap()
        renderer = make_renderer(a, config, wall, items)
        release_free_heap()
        if a.master_endpoints:
            master, ready = wait_for_endpoints(a.master_endpoints)
            config = replace(config, cluster=replace(config.cluster, master=master, ready=ready))
            problem = _keys_problem(ctx, config, wall.name)
            if problem:
                print(f"error: {problem}", file=sys.stderr)
                renderer.close()
                ctx.destroy(linger=0)
                return 2
        node = WallNode(config, wall.name, lambda: wall_link(ctx, config.cluster, wall.name), renderer,
                        exit_on_bye=a.exit_on_bye, scene=items, presented_log=a.presented,
                        presented_header=run_header(renderer, blas), app_host=app_host)  # fmt: skip
    except (CaveError, OSError) as exc:
        print(f"error: wall {wall.name}: {exc}", file=sys.stderr)
        ctx.destroy(linger=0)
        return 2
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    log.info("wall %s: %s, connecting to %s", wall.name, describe_output(renderer, wall), config.cluster.master)
    log.info("wall %s: BLAS threads %s", wall.name,
             ", ".join(f"{k} {v}" for k, v in blas.items()) or "not pinned (threadpoolctl is not installed)")  # fmt: skip
    try:
        node.run(a.max_frames, should_stop=lambda: stop["now"])
    except KeyboardInterrupt:
        pass
    finally:
        renderer.close()
        node.link.close()
        ctx.term()
    log.info("wall %s: presented %d frames, %d stale, %d bad messages", wall.name, node.presented,
             node.stale_frames, node.bad_messages)  # fmt: skip
    return 0
