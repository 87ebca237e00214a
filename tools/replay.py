"""``cave replay SESSION``: show a recorded session again, on the walls or into images and a video.

A session file (:mod:`cave.wire.session`, written by ``cave master/run --record-session``) holds
every message the master published, byte for byte, and the READYs it received. Two ways back:

* **to the walls** (the default): this process acts as the master. It binds the configured
  sockets (``tcp://HOST:*`` ports with ``--endpoints FILE``, as ``cave master``), waits up to
  ``--wait-walls`` s for the walls' HELLO, publishes each recorded FRAME at its recorded time
  (divided by ``--speed``; 0 = as fast as the walls answer), collects READY and sends SWAP
  with the master's own frame loop (:class:`master.conductor.Conductor`: with CURVE, a message
  naming another wall than its key's is ignored), so ``cave wall`` processes show the
  session exactly. The FRAMEs go out as recorded (frame number, flags, body and extension
  block); only the header's send time is this process's clock (:func:`cave.wire.session.restamp`).
  Each wall's READY digest is compared with the recorded one of the same wall and frame, and
  walls are compared with each other (as the master does). Digests that differ end the replay
  with status 1; ``--summary FILE`` writes the counts as JSON.
* **into images** (``--render DIR``), as fast as this machine draws: every FRAME is computed
  and drawn for each wall (``--walls``) in this process, with one headless GL context
  (:class:`wall_node.local.LocalWall`: the computer, renderer and application host ``cave
  wall`` draws with). Every ``--every``-th frame
  is written as ``DIR/frames/<wall>/frame<N>_<eye>.png`` and ``DIR/preview/frame<N>.png`` (the
  unfolded walls, left eye above right), the names and pixels ``cave run`` writes, and with
  ``--video FILE`` the previews become an H.264 MP4 (imageio-ffmpeg; ``pip install
  'cave-cluster[video]'``) at the recorded frame rate (``--fps``).

The configuration is the one the session was recorded with (kept in the file), unless
``--config`` names another (walls elsewhere, other addresses; its scene must have as many
objects as the FRAMEs). Times are seconds.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from cave.config import Config, ConfigError, load_config, parse_config
from cave.errors import CaveError
from cave.wire.protocol import FRAME, Frame, Ready
from cave.wire.session import Record, file_sha256, iter_session, read_header
from cave.wire.tracklog import LogProblems
from tools import options
from wall_node.host import MSAA_CHOICES

log = logging.getLogger("cave.replay")
#: a progress line at least every this many seconds (and every 5 % of the frames)
PROGRESS_S = 10.0
#: how many differing frames the summary lists in full (all are counted)
KEEP_DIFFERENCES = 20


class ReplayError(CaveError, ValueError):
    """A session or an option that cannot be replayed (one line, naming what)."""


def parse_args(argv):
    p = options.parser("cave replay", "Replay a recorded session (cave run/master --record-session): "
                       "to the walls, or into PNG images and a video.")  # fmt: skip
    p.add_argument("session", type=options.input_file, help="the session file (JSON Lines)")
    p.add_argument("--config", type=options.input_file,
                   help="walls.yaml to use instead of the configuration recorded in the session")  # fmt: skip
    walls = p.add_argument_group("to the walls (the default)")
    walls.add_argument("--speed", type=options.nonnegative_float, default=1.0,
                       help="replay speed factor (0 = as fast as the walls answer)")  # fmt: skip
    walls.add_argument("--endpoints", metavar="FILE", type=options.output_file,
                       help="write the bound FRAME and READY addresses here as JSON (for ports given as *)")  # fmt: skip
    walls.add_argument("--wait-walls", type=options.nonnegative_float, default=10.0, metavar="S",
                       help="wait up to S s for every wall's HELLO before the first FRAME")  # fmt: skip
    walls.add_argument("--summary", type=options.output_file,
                       help="write the replay's counts (frames, READY digests compared and differing) as JSON")  # fmt: skip
    images = p.add_argument_group("into images (--render)")
    images.add_argument("--render", metavar="DIR", type=options.output_folder,
                        help="draw every wall here instead of sending to walls (frames/, preview/)")  # fmt: skip
    images.add_argument("--walls", help="only these walls, comma-separated (default: every wall)")
    images.add_argument("--every", type=options.positive_int, default=1,
                        help="write the images of every K-th frame (frame number divisible by K, as cave run)")  # fmt: skip
    images.add_argument("--video", metavar="FILE", type=options.output_file,
                        help="also write the previews as an MP4 video (needs imageio-ffmpeg)")  # fmt: skip
    images.add_argument("--fps", type=options.positive_float,
                        help="video frames per second (default: the recorded frame rate / --every)")  # fmt: skip
    images.add_argument("--resolution", type=options.size, help="override every wall's resolution, WxH")
    images.add_argument("--msaa", choices=MSAA_CHOICES,
                        help="samples per pixel: a number, or auto = render.msaa on a GPU and 0 on a "
                             "software GL renderer (default: what cave run's walls use: render.msaa "
                             "where walls.yaml sets it, else auto)")  # fmt: skip
    a = p.parse_args(argv)
    if a.render is None:
        given = [name for name in ("walls", "video", "fps", "resolution") if getattr(a, name) is not None]
        if a.every != 1:
            given.append("every")
        if given:
            p.error(f"--{given[0]} needs --render DIR")
    else:
        given = [name for name in ("endpoints", "summary") if getattr(a, name) is not None]
        if given:
            p.error(f"--{given[0]} is for a replay to the walls, not with --render")
    return a


# ----------------------------------------------------------------------------- the session


def session_config(session: Path, header: dict, override: str | None) -> Config:
    """The configuration to replay with: ``override``, else the one recorded in the header
    (``config_yaml``), else the file it names (a warning if its bytes changed since)."""
    if override:
        return load_config(override)
    text = header.get("config_yaml")
    if text:
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ReplayError(f"{session}:1: the recorded configuration is not YAML: {exc}") from None
        base = Path(header.get("config") or session).parent
        return parse_config(data, base, f"{session} (recorded configuration)")
    path = header.get("config")
    if not path or not Path(path).is_file():
        raise ReplayError(f"{session}:1: the session names no configuration that exists here "
                          f"({path or 'none'}); give --config")  # fmt: skip
    if header.get("config_sha256") and file_sha256(path) != header["config_sha256"]:
        log.warning("%s changed since the session was recorded; replaying with it as it is now", path)
    return load_config(path)


def scan(session: Path) -> tuple[int, list[float], LogProblems]:
    """One pass over the file: (number of FRAMEs, their times, the problems found)."""
    problems = LogProblems(logger=log, name=str(session))
    times = [r.t for r in iter_session(session, problems) if r.message.kind == FRAME and not r.incoming]
    return len(times), times, problems


def groups(session: Path) -> Iterator[tuple[Record, dict[str, int]]]:
    """Each published FRAME with the READY digests recorded for it (wall -> digest) among the
    records up to the next FRAME (the barrier's READYs come between a FRAME and its SWAP)."""
    pending: Record | None = None
    ready: dict[str, int] = {}
    for r in iter_session(session, LogProblems()):  # problems were reported by scan()
        m = r.message
        if m.kind == FRAME and not r.incoming:
            if pending is not None:
                yield pending, ready
            pending, ready = r, {}
        elif (r.incoming and isinstance(m.body, Ready) and pending is not None
              and m.frame == pending.message.frame):  # fmt: skip
            ready.setdefault(m.body.name, m.body.digest)
    if pending is not None:
        yield pending, ready


def check_scene(config: Config, first: Frame, where: str) -> None:
    if len(first.objects) != len(config.scene.objects):
        raise ReplayError(f"{where}: the session's FRAMEs have {len(first.objects)} objects, the configuration's "
                          f"scene has {len(config.scene.objects)}; give the --config it was recorded with")  # fmt: skip


class Progress:
    """A line on stderr every 5 % of the frames or every :data:`PROGRESS_S` s."""

    def __init__(self, total: int, what: str, clock=time.monotonic):
        self.total, self.what, self.clock = total, what, clock
        self.start = self.last = clock()
        self.step = max(1, total // 20)
        self.done = 0

    def tick(self) -> None:
        self.done += 1
        now = self.clock()
        if self.done % self.step == 0 or now - self.last >= PROGRESS_S or self.done == self.total:
            self.last = now
            rate = self.done / max(now - self.start, 1e-9)
            left = (self.total - self.done) / rate if rate > 0 else math.nan
            print(f"replay: {self.what} {self.done}/{self.total} frames ({100 * self.done / max(1, self.total):.0f} %), "
                  f"{rate:.1f} fps, about {left:.0f} s left", file=sys.stderr, flush=True)  # fmt: skip

    @property
    def fps(self) -> float:
        return self.done / max(self.clock() - self.start, 1e-9)


# ----------------------------------------------------------------------------- to the walls


class Comparison:
    """READY digests of the replay's walls against the recording's (and against each other)."""

    def __init__(self) -> None:
        self.compared = 0  # (frame, wall) pairs with a recorded digest
        self.frames_compared: set[int] = set()
        self.differ: list[str] = []
        self.differ_count = 0
        self.divergences = 0
        self.answered: dict[str, int] = {}  # wall -> READYs for the frame open

    def check(self, number: int, recorded: dict[str, int], got: dict[str, int]) -> None:
        for wall, digest in sorted(got.items()):
            self.answered[wall] = self.answered.get(wall, 0) + 1
            want = recorded.get(wall)
            if want is None:
                continue
            self.compared += 1
            self.frames_compared.add(number)
            if want != digest:
                self.differ_count += 1
                if len(self.differ) < KEEP_DIFFERENCES:
                    self.differ.append(f"frame {number}: wall {wall} READY digest {digest:08x}, recorded {want:08x}")

    def as_dict(self) -> dict[str, Any]:
        return {"ready_compared": self.compared, "frames_compared": len(self.frames_compared),
                "ready_differ": self.differ_count, "differences": self.differ,
                "divergences": self.divergences, "ready_by_wall": self.answered}  # fmt: skip


def _bind(a: argparse.Namespace, session: Path, config: Config):
    """(ZeroMQ context, the master's sockets) for a replay to the walls, bound as ``cave master``."""
    from cluster.sockets import master_link, new_context

    c = config.cluster
    if not a.config and not a.endpoints and "*" in (c.master + c.ready):
        raise ReplayError(f"{session}: it was recorded with ports the system chose ({c.master}, {c.ready}: "
                          "cave run or cave sim), which no wall knows; give the walls' walls.yaml with --config "
                          "FILE, or --endpoints FILE to say where the ports are")  # fmt: skip
    ctx = new_context()
    try:
        return ctx, master_link(ctx, c, [w.name for w in config.walls])
    except (CaveError, OSError) as exc:
        ctx.term()
        raise ReplayError(str(exc)) from None


def _send_session(a: argparse.Namespace, session: Path, config: Config, conductor, comparison: Comparison,
                  progress: Progress) -> tuple[int, float]:  # fmt: skip
    """Each recorded FRAME at its time, through the master's barrier; (frames sent, the largest
    |sent - due| in ms of a FRAME sent on time: the schedule is rebased after a slow barrier)."""
    from cave.wire.session import restamp
    from cluster.recording import send_bytes

    clock, out = conductor.clock, conductor.link.out
    frames, timing_ms = 0, 0.0
    start: float | None = None
    first_t = 0.0
    for record, recorded in groups(session):
        m = record.message
        if start is None:
            assert isinstance(m.body, Frame)  # groups() yields FRAME records
            check_scene(config, m.body, f"{session}:{record.line}")
            start, first_t = clock(), record.t
            progress.start = progress.last = clock()
        due = start + (record.t - first_t) / a.speed if a.speed > 0 else clock()
        while clock() < due:
            conductor.drain(min(0.05, max(0.0, due - clock())))
        if clock() - due > 0.1:  # behind (a slow barrier): keep the recorded spacing from now on
            start += clock() - due
            due = clock()
        sent, _ = conductor.conduct(m.frame, lambda t, data=record.data: send_bytes(out, restamp(data, t)))
        timing_ms = max(timing_ms, abs(sent - due) * 1e3)
        comparison.check(m.frame, recorded, conductor.digests)
        frames += 1
        progress.tick()
    return frames, timing_ms


def to_walls(a: argparse.Namespace, session: Path, config: Config, total: int) -> int:
    from cluster.endpoints import write_endpoints
    from master.conductor import Conductor

    ctx, link = _bind(a, session, config)
    conductor = Conductor.configured(link, config, time.monotonic, log)
    comparison = Comparison()
    frames, timing_ms = 0, 0.0
    progress = Progress(total, "sent")
    try:
        log.info("replay publishing on %s, collecting READY on %s", *link.endpoints)
        if a.endpoints:
            write_endpoints(a.endpoints, link.endpoints)
        missing = conductor.wait_for_walls(a.wait_walls)
        if missing:
            log.warning("starting without walls %s (no HELLO within %.1f s)", ", ".join(missing), a.wait_walls)
        frames, timing_ms = _send_session(a, session, config, conductor, comparison, progress)
    except KeyboardInterrupt:
        print("cave replay: interrupted", file=sys.stderr)
    finally:
        conductor.finish(max(0, conductor.barrier.frame + 1))
        link.close()
        ctx.term()
    comparison.divergences = conductor.divergences
    return _report_to_walls(a, frames, progress, timing_ms, comparison, dict(conductor.late))


def _report_to_walls(a: argparse.Namespace, frames: int, progress: Progress, timing_ms: float,
                     comparison: Comparison, late_walls: dict[str, int]) -> int:  # fmt: skip
    """The summary file and line of a replay to the walls; 1 where digests differ."""
    summary = {"frames": frames, "speed": a.speed, "fps": round(progress.fps, 2), "timing_error_ms": round(timing_ms, 3),
               "late": late_walls, **comparison.as_dict()}  # fmt: skip
    if a.summary:
        Path(a.summary).write_text(json.dumps(summary, indent=1) + "\n")
    print(f"cave replay: {frames} frames sent to the walls at speed {a.speed:g} ({progress.fps:.1f} fps, "
          f"each within {timing_ms:.1f} ms of its recorded time); "
          f"READY digests compared with the recording: {comparison.compared} in {len(comparison.frames_compared)} "
          f"frames, {comparison.differ_count} differ; {comparison.divergences} divergences between walls; "
          f"late walls {late_walls or 'none'}")  # fmt: skip
    for line in comparison.differ:
        print(f"  {line}")
    if comparison.differ_count or comparison.divergences:
        print(f"error: the walls' READY digests differ from the recording in {comparison.differ_count} cases "
              f"({comparison.divergences} divergences between walls): they did not show the session exactly",
              file=sys.stderr)  # fmt: skip
        return 1
    return 0


# ----------------------------------------------------------------------------- into images


class Video:
    """An H.264 MP4 of equally sized RGB pictures through imageio-ffmpeg (padded to even sizes)."""

    def __init__(self, path: str, fps: float):
        import imageio_ffmpeg

        self.path, self.fps, self.module = path, fps, imageio_ffmpeg
        self.writer: Any = None
        self.size: tuple[int, int] | None = None
        self.frames = 0

    def add(self, picture) -> None:
        import numpy as np

        h, w = picture.shape[:2]
        if self.size is None:
            self.size = (w + w % 2, h + h % 2)
            self.writer = self.module.write_frames(self.path, self.size, fps=self.fps, codec="libx264",
                                                   pix_fmt_out="yuv420p", macro_block_size=2,
                                                   ffmpeg_log_level="error")  # fmt: skip
            self.writer.send(None)
        W, H = self.size
        canvas = np.full((H, W, 3), 40, np.uint8)
        canvas[: min(h, H), : min(w, W)] = picture[:H, :W, :3]
        self.writer.send(np.ascontiguousarray(canvas).tobytes())
        self.frames += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


def recorded_fps(times: list[float], every: int, fallback: float) -> float:
    """The frame rate of the recording (median FRAME spacing), divided by ``every``."""
    gaps = sorted(b - a for a, b in zip(times, times[1:]) if b > a)
    rate = 1.0 / gaps[len(gaps) // 2] if gaps else fallback
    return max(0.1, rate / every)


def _chosen_walls(a: argparse.Namespace, config: Config) -> list[str]:
    chosen = [w.strip() for w in a.walls.split(",")] if a.walls else [w.name for w in config.walls]
    known = [w.name for w in config.walls]
    unknown = [w for w in chosen if w not in known]
    if unknown or not chosen:
        raise ReplayError(f"--walls: no wall {', '.join(unknown) or '(none given)'} (walls: {', '.join(known)})")
    return chosen


def _draw_session(a: argparse.Namespace, session: Path, config: Config, walls: dict, out: Path,
                  video: Video | None, progress: Progress) -> tuple[int, int]:  # fmt: skip
    """Every FRAME computed for each wall, every ``--every``-th drawn and written; (PNGs, previews)."""
    from PIL import Image

    from tools.report import FRAME_PNG, both_eyes

    written = previews = 0
    for k, (record, _) in enumerate(groups(session)):
        m = record.message
        frame = m.body
        assert isinstance(frame, Frame)  # groups() yields FRAME records
        if k == 0:
            check_scene(config, frame, f"{session}:{record.line}")
        number = m.frame
        draw = number % a.every == 0
        files: dict[str, dict[str, Path]] = {}
        for name, wall in walls.items():
            wall.step(number, frame, draw)  # every frame computed: frusta keep their state
            if not draw:
                continue
            for path in wall.renderer.output.write(number):  # what present writes
                written += 1
                match = FRAME_PNG.search(path.name)  # projector outputs' images are not in the preview
                if match:
                    files.setdefault(name, {})[match.group(2)] = path
        if draw and files:
            picture = both_eyes(config, files)
            if picture is not None:
                Image.fromarray(picture).save(out / "preview" / f"frame{number:06d}.png")
                previews += 1
                if video is not None:
                    video.add(picture)
        progress.tick()
    return written, previews


def into_images(a: argparse.Namespace, session: Path, config: Config, total: int, times: list[float]) -> int:
    from wall_node.compute import load_scene
    from wall_node.gl import standalone_context
    from wall_node.host import choose_msaa, gl_renderer_name, wall_msaa_option
    from wall_node.local import LocalWall, too_large

    chosen = _chosen_walls(a, config)
    video = None
    if a.video:
        try:
            video = Video(a.video, a.fps or recorded_fps(times, a.every, config.cluster.frame_rate))
        except ImportError:
            raise ReplayError("--video needs imageio-ffmpeg: pip install 'cave-cluster[video]'") from None
    out = Path(a.render)
    items = load_scene(config)
    ctx = standalone_context()
    option = wall_msaa_option(a.msaa, config.render.msaa is not None)  # as cave run's walls
    msaa, why = choose_msaa(option, config.render.msaa, gl_renderer_name(ctx))
    problem = too_large(ctx, [config.wall(name) for name in chosen], a.resolution)
    if problem:
        raise ReplayError(problem)
    log.info("replay: %d walls (%s) into %s, msaa %d (%s), every %d frame(s)", len(chosen), ", ".join(chosen),
             out, msaa, why, a.every)  # fmt: skip
    (out / "preview").mkdir(parents=True, exist_ok=True)
    # per wall its own scene list (an application may change one wall's darkening) and application host
    walls = {name: LocalWall.build(config, config.wall(name), items=items, ctx=ctx, size=a.resolution, msaa=msaa,
                                   files=out / "frames" / name, every=1) for name in chosen}  # fmt: skip
    progress = Progress(total, "drawn")
    written = previews = 0
    try:
        written, previews = _draw_session(a, session, config, walls, out, video, progress)
    except KeyboardInterrupt:
        print("cave replay: interrupted", file=sys.stderr)
    finally:
        for wall in walls.values():
            wall.close()
        if video is not None:
            video.close()
    print(f"cave replay: {progress.done} frames drawn for {len(walls)} walls in {progress.clock() - progress.start:.1f} s "
          f"({progress.fps:.1f} fps); {written} PNG in {out / 'frames'}, {previews} previews in {out / 'preview'}"
          + (f"; video {a.video} ({video.frames} pictures at {video.fps:g} fps)" if video else ""))  # fmt: skip
    return 0


# ----------------------------------------------------------------------------- entry


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    session = Path(a.session)
    try:
        header = read_header(session)
        config = session_config(session, header, a.config)
        total, times, problems = scan(session)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=sys.stderr)
        return 2
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if problems.total:
        log.warning("%s: %s", session, problems.summary())
    if total == 0:
        print(f"error: {session}: no FRAME to replay", file=sys.stderr)
        return 2
    try:
        if a.render is not None:
            return into_images(a, session, config, total, times)
        return to_walls(a, session, config, total)
    except (CaveError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
