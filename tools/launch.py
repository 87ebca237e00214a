"""The launch plan of ``cave run`` (pure: no processes, no sockets, no files).

``run_config(config, options, addresses)`` is the configuration this run uses: the cluster on
the given loopback addresses, the replayed log, every wall's stereo override and, offscreen, a
barrier relaxed for software GL on shared cores. ``plan(...)`` turns it into each child's command
line. ``cave run`` writes the run config with :func:`cave.config.dump_config`, so every path
in it was resolved once, by :func:`cave.config.load_config`.

``RunOptions.msaa`` is each GL wall's ``--msaa``: ``auto`` (``cave run``'s default when
walls.yaml does not set ``render.msaa``: fewer samples on a software GL renderer, see
``wall_node.host``), a number (``cave run --msaa N``), or None (``render.msaa`` as configured).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from cave.config import Config

HEADLESS_RESOLUTION = "480x384"
#: Offscreen runs share this machine's cores among all walls (and often render in software):
#: the barrier waits this long before it leaves a wall out, instead of a real CAVE's 200 ms.
RUN_BARRIER_MS = 2000.0
#: How long the master waits for every wall's HELLO (shader compilation on software GL is slow).
WAIT_WALLS_S = 120


@dataclass(frozen=True)
class RunOptions:
    """What ``cave run``'s command line says about the run (see ``tools.run.parse_args``)."""

    out: Path
    log: str | None = None
    frames: int | None = None
    duration: float | None = None
    speed: float = 1.0
    every: int = 10
    resolution: str | None = None
    window: bool = False
    stereo: str | None = None
    overlay: bool = False  # every wall's statistics overlay (render.overlay) on for this run
    renderer: str = "gl"
    msaa: str | None = None  # each GL wall's --msaa: "auto", a number, or None = render.msaa


@dataclass(frozen=True)
class ChildPlan:
    name: str  # "wall front", "master", "tracking server"
    argv: tuple[str, ...]  # the ``cave`` subcommand and its arguments
    log_path: Path
    #: started together with the master, not once it is up: it needs nothing from the master (a
    #: tracking server) or waits for its addresses itself (a wall with ``--master-endpoints``,
    #: which loads its scene and GL meanwhile)
    with_master: bool = False


@dataclass(frozen=True)
class Plan:
    children: tuple[ChildPlan, ...]  # walls and a tracking server; those not ``with_master`` start once it is up
    master: ChildPlan


#: the master's addresses before it has bound them: loopback, ports of the system's choosing
ANY_PORT = ("tcp://127.0.0.1:*", "tcp://127.0.0.1:*")


def endpoints_path(o: RunOptions) -> Path:
    return o.out / "logs" / "endpoints.json"


def run_config(config: Config, o: RunOptions, master: str = ANY_PORT[0], ready: str = ANY_PORT[1]) -> Config:
    """The configuration of this run, with the cluster at ``master`` / ``ready``."""
    cluster = replace(config.cluster, master=master, ready=ready)
    if not o.window and cluster.barrier_timeout_ms < RUN_BARRIER_MS:
        cluster = replace(cluster, barrier_timeout_ms=RUN_BARRIER_MS)
    walls = config.walls
    if o.stereo:
        walls = tuple(replace(w, stereo=type(w.stereo)(o.stereo)) for w in walls)
    tracking = replace(config.tracking, log=str(Path(o.log).resolve()) if o.log else config.tracking.log)
    render = replace(config.render, overlay=True) if o.overlay else config.render
    return replace(config, cluster=cluster, walls=walls, tracking=tracking, render=render)


@dataclass(frozen=True)
class WallUse:
    """How a wall of this run draws: its size in pixels, where it draws, and in what stereo mode."""

    resolution: tuple[int, int]
    output: str  # "offscreen" (each eye to PNG), "window" or "none" (the null renderer)
    stereo: str  # the stereo mode in effect ("both eyes as PNG" offscreen)
    configured: str  # what walls.yaml says, e.g. "1400x1120 quad_buffer"


def _size(text: str | None) -> tuple[int, int] | None:
    try:
        w, h = (int(v) for v in (text or "").lower().split("x"))
    except ValueError:
        return None  # the wall reports the bad --resolution itself
    return (w, h)


def walls_used(config: Config, o: RunOptions) -> dict[str, WallUse]:
    """What each wall of ``config`` (the run config) draws in this run, as :func:`plan` starts it."""
    out: dict[str, WallUse] = {}
    for w in config.walls:
        configured = f"{w.resolution[0]}x{w.resolution[1]} {w.stereo}"
        if o.renderer != "gl":
            out[w.name] = WallUse((0, 0), "none", "none", configured)
        elif o.window:
            out[w.name] = WallUse(
                _size(o.resolution) or (w.resolution[0], w.resolution[1]), "window", str(w.stereo), configured
            )
        else:
            size = _size(o.resolution or HEADLESS_RESOLUTION) or (0, 0)
            eyes = "one eye (mono) as PNG" if str(w.stereo) == "mono" else "both eyes as PNG"
            out[w.name] = WallUse(size, "offscreen", eyes, configured)
    return out


def plan(config: Config, config_path: Path, o: RunOptions, server: str | None = None) -> Plan:
    """Each child's command line; ``server`` is the tracking server's address where one is used.

    The master writes the addresses it bound to ``logs/endpoints.json`` (``--endpoints``). When
    the master reads the tracker itself (no ``server``), the walls read them there
    (``--master-endpoints``) and start together with the master. With a tracking server, the
    server starts together with the master (it needs nothing from it) and the walls once the
    master is up: walls ready before the server publishes would have the master start its
    frames without samples.
    """
    logs, frames_dir = o.out / "logs", o.out / "frames"
    resolution = o.resolution or HEADLESS_RESOLUTION
    try:
        width = int(resolution.lower().split("x")[0])
    except ValueError:
        width = 480  # the wall reports the bad --resolution itself
    children = []
    early = server is None
    for k, wall in enumerate(config.walls):
        argv = ["wall", wall.name, "--config", str(config_path), "--exit-on-bye", "--renderer", o.renderer,
                "--presented", str(logs / f"presented_{wall.name}.jsonl")]  # fmt: skip
        if early:
            argv += ["--master-endpoints", str(endpoints_path(o))]
        if o.renderer == "gl":
            if o.window:  # desktop windows side by side, in the walls' order
                argv += ["--window", "--window-at", f"{20 + k * (width + 16)},40"]
            else:
                argv += ["--headless", "--out", str(frames_dir), "--every", str(o.every)]
            argv += ["--resolution", resolution]
            if o.msaa is not None:
                argv += ["--msaa", o.msaa]
        children.append(ChildPlan(f"wall {wall.name}", tuple(argv), logs / f"wall_{wall.name}.log", with_master=early))
    margs = ["master", "--config", str(config_path), "--speed", str(o.speed), "--wait-walls", str(WAIT_WALLS_S),
             "--stats", str(logs / "frames.jsonl"), "--summary", str(logs / "summary.json"),
             "--endpoints", str(endpoints_path(o))]  # fmt: skip
    log = config.tracking.log
    if server is not None:
        children.append(ChildPlan("tracking server", ("track", "--config", str(config_path), "--source", "replay",
                                  "--log", log, "--speed", str(o.speed), "--publish", server),
                                  logs / "track.log", with_master=True))  # fmt: skip
        # it starts beside the master: the first frame (and --duration) waits for its first sample
        margs += ["--source", "server", "--port", server, "--wait-tracking", str(WAIT_WALLS_S)]
    else:
        margs += ["--source", "replay", "--log", log]
    if o.frames:
        margs += ["--frames", str(o.frames)]
    if o.duration:
        margs += ["--duration", str(o.duration)]
    return Plan(tuple(children), ChildPlan("master", tuple(margs), logs / "master.log"))
