"""The results of a ``cave run``: stats.json, plots, unfolded previews, the summary table.

Everything here is read from this run's folder only (``cave run`` empties it first): the
master's ``logs/frames.jsonl`` and ``logs/summary.json``, each wall's ``logs/presented_*.jsonl``
and the PNGs under ``frames/``. Every field of ``stats.json`` is described in docs/outputs.md.

Units and conventions: times in ``stats.json`` are seconds since the run's start, the earlier of
the first head sample and the first FRAME (``time_origin_t`` keeps that instant on the master's
monotonic clock); latencies are milliseconds. A *blink* is a suppression episode: an object's
state leaving ``none`` for ``left`` or ``right``; every change of state (back to ``none``
included) is a state change. The *READY spread* is the time between a frame's first and last
READY at the master (the master's ``swap_skew_ms``): how far apart the walls finished drawing,
not a measurement of the displays' swaps. The *swap spread* is that: first to last of the times
the walls' swaps returned (``swap_spread_ms``, each wall's time mapped onto the master's clock
through its clock estimate, ``clocks``: :mod:`master.timing`).
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from cave.config import Config
from master.stats import FrameStats, Summary, read_frame_stats

log = logging.getLogger("cave.run")
FRAME_PNG = re.compile(r"frame(\d+)_(left|right|centre)\.png$")
#: the most pictures in preview.gif (longer runs are sampled evenly; it still plays in real time)
GIF_MAX_FRAMES = 200
#: the shortest GIF frame (s): viewers play shorter delays slowly (often as 0.1 s)
GIF_MIN_FRAME_S = 0.02
#: the GIF's width at most (pixels)
GIF_WIDTH = 900
LABEL_H = 16  # pixels of the eye label above each row of a preview


def _jsonl(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a torn last line of a killed child
    return out


def _stats(values) -> dict:
    v = sorted(x for x in values if x is not None and math.isfinite(x))
    if not v:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    return {"p50": round(v[len(v) // 2], 3), "p99": round(v[min(len(v) - 1, int(0.99 * len(v)))], 3),
            "max": round(v[-1], 3), "n": len(v)}  # fmt: skip


def time_origin(rows: list[FrameStats], summary: Summary) -> float | None:
    """The run's start on the master's clock: the earlier of its first head sample and FRAME."""
    starts = [t for t in (summary.first_head_t, rows[0].publish_t if rows else None) if t is not None]
    return min(starts) if starts else None


def _rel(t: float | None, t0: float | None) -> float | None:
    return None if t is None or t0 is None else round(t - t0, 6)


def blinks(events: Iterable[Mapping[str, Any]]) -> dict[str, int]:
    """Suppression episodes per object: how often its state left ``none`` for an eye."""
    state: dict[str, str] = {}
    out: dict[str, int] = {}
    for e in events:
        name = str(e.get("object", ""))
        before, now = state.get(name, "none"), e.get("suppressed")
        if before == "none" and now in ("left", "right"):
            out[name] = out.get(name, 0) + 1
        state[name] = str(now)
    return out


def same_frames(presented: Mapping[str, list[int]]) -> tuple[bool, str]:
    """Whether every wall presented the same frames, at least one each; and why not."""
    empty = [w for w, v in presented.items() if not v]
    if not presented:
        return False, "no walls"
    if empty:
        return False, f"{', '.join(empty)} presented no frame"
    sets = [set(v) for v in presented.values()]
    if all(s == sets[0] for s in sets):
        return True, ""
    return False, "the walls presented different frames"


def _switch_intervals(rows: list[FrameStats], name: str):
    """(start, end, eye) from per-frame object states."""
    out: list[tuple[float | None, float | None, str]] = []
    current, since = "none", None
    for r in rows:
        o = next((x for x in r.objects if x.name == name), None)
        t = r.sample_t
        if o is None or t is None:
            continue
        if o.suppressed != current:
            if current != "none":
                out.append((since, t, current))
            current, since = o.suppressed, t
    if current != "none" and rows:
        out.append((since, rows[-1].sample_t, current))
    return out


def latency_series(rows: list[FrameStats]) -> list[tuple[str, list[float]]]:
    """The per-frame series of latency.png (ms), each with its label."""
    nan = math.nan
    return [
        (
            "tracker sample -> FRAME publish",
            [nan if r.sample_age_ms is None else r.sample_age_ms for r in rows],
        ),
        ("FRAME -> last READY", [max(r.ready_ms.values(), default=nan) for r in rows]),
        ("FRAME -> SWAP", [r.barrier_wait_ms for r in rows]),
        ("READY spread (first to last READY)", [r.swap_skew_ms for r in rows]),
        ("swap spread (first to last swap returned)", [nan if r.swap_spread_ms is None else r.swap_spread_ms
                                                       for r in rows]),  # fmt: skip
    ]


STYLES = (("tab:blue", "-", "o"), ("tab:orange", "--", "s"), ("tab:green", "-.", "^"), ("tab:red", ":", "D"),
          ("tab:purple", "-", "v"))  # fmt: skip


def latency_figure(t: np.ndarray, rows: list[FrameStats]):
    """One panel per series (shared time axis), so no series hides another."""
    import matplotlib.pyplot as plt

    series = latency_series(rows)
    fig, axes = plt.subplots(len(series), 1, figsize=(9, 2.0 * len(series)), sharex=True, squeeze=False)
    every = max(1, len(rows) // 40)
    for ax, (label, values), (colour, style, marker) in zip(axes[:, 0], series, STYLES, strict=False):
        ax.plot(t, values, color=colour, ls=style, marker=marker, markevery=every, ms=3, lw=0.9, label=label)
        ax.set_ylabel("ms")
        ax.legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title("cave run: latency per frame")
    axes[-1, 0].set_xlabel("time since the run's start (s)")
    fig.tight_layout()
    return fig


def write_plots(out: Path, config: Config, rows: list[FrameStats], t0: float | None = None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: list[Path] = []
    rows = [r for r in rows if r.sample_t is not None]
    if not rows:
        return paths
    t0 = (rows[0].sample_t or 0.0) if t0 is None else t0  # rows[0] has a sample_t
    t = np.array([(r.sample_t or 0.0) - t0 for r in rows])
    fig = latency_figure(t, rows)
    paths.append(out / "latency.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 4))
    colours = {"left": "tab:orange", "right": "tab:green"}
    for k, o in enumerate(config.scene.objects):
        omega = [next((x.omega for x in r.objects if x.name == o.name), math.nan) for r in rows]
        ax.plot(t, omega, lw=0.8, ls=STYLES[k % len(STYLES)][1], label=f"omega of {o.name}")
        for start, end, eye in _switch_intervals(rows, o.name):
            ax.axvspan(start - t0, end - t0, color=colours.get(eye, "grey"), alpha=0.25, lw=0)
    ax.axhline(config.highlight.threshold_omega, color="red", lw=1, ls="--", label="threshold (2 pi rad/s)")
    ax.plot([], [], color=colours["left"], alpha=0.4, lw=6, label="left eye without highlight")
    ax.plot([], [], color=colours["right"], alpha=0.4, lw=6, label="right eye without highlight")
    ax.set_xlabel("time since the run's start (s)")
    ax.set_ylabel("rad/s")
    ax.set_title("line-of-sight angular velocity and eye switching")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    paths.append(out / "omega.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _frame_files(out: Path, config: Config) -> dict[int, dict[str, dict[str, Path]]]:
    """frame number -> wall -> eye -> PNG, from this run's ``frames/``."""
    frames: dict[int, dict[str, dict[str, Path]]] = {}
    for wall in config.walls:
        folder = out / "frames" / wall.name
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            m = FRAME_PNG.search(p.name)
            if m:
                frames.setdefault(int(m.group(1)), {}).setdefault(wall.name, {})[m.group(2)] = p
    return frames


def _read(path: Path) -> np.ndarray | None:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (OSError, ValueError) as exc:  # a PNG torn by a killed wall: leave it out
        log.warning("preview: cannot read %s (%s); left out", path, exc)
        return None


def _font():
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=LABEL_H - 4)
    except (TypeError, OSError, ImportError):  # Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


def both_eyes(config: Config, walls: Mapping[str, Mapping[str, Path]]) -> np.ndarray | None:
    """The unfolded picture of each eye, stacked (left eye above the right), each labelled.

    A mono wall's one image stands in both rows; a run of mono walls gives one row.
    """
    from PIL import Image, ImageDraw

    from tools.preview import unfolded

    eyes = ("left", "right") if any({"left", "right"} & set(e) for e in walls.values()) else ("centre",)
    rows = []
    for eye in eyes:
        images = {}
        for wall, files in walls.items():
            path = files.get(eye) or files.get("centre")
            img = _read(path) if path is not None else None
            if img is not None:
                images[wall] = img
        if not images:
            continue
        picture = unfolded(config, images)
        band = np.full((LABEL_H, picture.shape[1], 3), 20, np.uint8)
        label = Image.fromarray(band)
        ImageDraw.Draw(label).text(
            (4, 1), f"{eye} eye" if eye != "centre" else "mono", fill=(230, 230, 230), font=_font()
        )
        rows.append(np.vstack([np.asarray(label), picture]))
    if not rows:
        return None
    width = max(r.shape[1] for r in rows)
    padded = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=40) for r in rows]
    return np.vstack(padded)


def gif_schedule(times: list[float], max_frames: int = GIF_MAX_FRAMES, min_s: float = GIF_MIN_FRAME_S):
    """Which pictures (indices into ``times``, seconds, increasing) the GIF shows, and each one's
    duration in ms (multiples of 10, the GIF's unit), so that it plays in real time.

    Pictures closer than ``min_s`` and beyond ``max_frames`` are left out (the one before holds
    the longer); rounding is done on the running time, so it does not add up over a long GIF.
    """
    if not times:
        return [], []
    span = times[-1] - times[0]
    step = max(min_s, span / max(1, max_frames - 1) if len(times) > max_frames else 0.0)
    chosen = [0]
    for i in range(1, len(times)):
        if times[i] - times[chosen[-1]] >= step - 1e-9:
            chosen.append(i)
    gaps = [times[b] - times[a] for a, b in zip(chosen, chosen[1:], strict=False)]
    last = sorted(gaps)[len(gaps) // 2] if gaps else max(min_s, 0.1)
    ends = [times[i] - times[0] for i in chosen[1:]] + [span + last]
    cs = [round(e * 100) for e in ends]  # centiseconds of running time
    durations = [10 * max(2, b - a) for a, b in zip([0, *cs[:-1]], cs, strict=False)]
    return chosen, durations


def write_previews(
    out: Path, config: Config, frame_times: Mapping[int, float] | None = None, dest: Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[Path], Path | None]:
    """``preview/frame<N>.png`` (both eyes) for every frame written under ``out/frames``, and
    ``preview.gif``, into ``dest`` (default ``out``); ``progress(done, total)`` before each preview
    and each picture of the GIF (the two halves of the time it takes).

    ``frame_times``: frame number -> seconds (the run's clock), for a GIF in real time; frames
    without a time are placed at the configured frame rate.
    """
    from PIL import Image

    frames = _frame_files(out, config)
    previews: list[Path] = []
    numbers: list[int] = []
    dest = out if dest is None else dest
    folder = dest / "preview"
    folder.mkdir(exist_ok=True)
    work = len(frames) + min(len(frames), GIF_MAX_FRAMES)  # previews, then the GIF's pictures

    def did(done: int) -> None:
        if progress is not None:
            progress(done, work)

    for done, number in enumerate(sorted(frames)):
        did(done)
        picture = both_eyes(config, frames[number])
        if picture is None:
            continue
        path = folder / f"frame{number:06d}.png"
        Image.fromarray(picture).save(path)
        previews.append(path)
        numbers.append(number)
    gif = None
    if previews:
        known = frame_times or {}
        period = 1.0 / config.cluster.frame_rate
        times = [known.get(n, n * period) for n in numbers]
        order = sorted(range(len(times)), key=lambda i: times[i])
        chosen, durations = gif_schedule([times[i] for i in order])
        pictures = []
        work = len(frames) + len(chosen)
        for done, k in enumerate(chosen, len(frames)):
            did(done)
            with Image.open(previews[order[k]]) as im:
                scale = min(1.0, GIF_WIDTH / im.width)
                pictures.append(
                    im.convert("RGB").resize((max(1, int(im.width * scale)), max(1, int(im.height * scale))))
                )
        gif = dest / "preview.gif"
        pictures[0].save(gif, save_all=True, append_images=pictures[1:], duration=durations, loop=0)
    return previews, gif


def _walls_line(config: Config, used: Mapping[str, Any] | None) -> str:
    """``left, front, right: 480x384 offscreen, both eyes as PNG (walls.yaml: 1400x1120 quad_buffer)``"""
    names = [w.name for w in config.walls]
    if not used:
        return ", ".join(names)
    groups: dict[str, list[str]] = {}
    for name in names:
        u = used.get(name)
        if u is None:
            text = "not started"
        elif u.output == "none":
            text = f"no rendering (--renderer null; walls.yaml: {u.configured})"
        else:
            how = "offscreen" if u.output == "offscreen" else "in a window"
            text = f"{u.resolution[0]}x{u.resolution[1]} {how}, {u.stereo} (walls.yaml: {u.configured})"
        groups.setdefault(text, []).append(name)
    return "; ".join(f"{', '.join(ws)}: {text}" for text, ws in groups.items())


def clocks_line(clocks: Mapping[str, Mapping[str, Any]]) -> str:
    """``front +10800000.042 ms (round trip 0.52 ms, drift 0.00 ppm); left, right: the master's clock``."""
    same = [w for w, c in clocks.items() if c.get("same_clock")]
    parts = [f"{w} {c['offset_ms']:+.3f} ms (round trip {c['delay_ms']:.2f} ms, drift {c['drift_ppm']:.2f} ppm)"
             for w, c in clocks.items() if not c.get("same_clock")]  # fmt: skip
    if same:
        parts.append(f"{', '.join(same)}: the master's clock")
    return "; ".join(parts) or "no wall reported its times"


def rendering_line(headers: Mapping[str, Mapping[str, Any]]) -> str:
    """``msaa 0 (software renderer llvmpipe; walls.yaml: 4); BLAS 1 thread``, per group of walls.

    ``headers``: wall -> the first record of its presented log (see ``wall_node.local.run_header``).
    """
    groups: dict[str, list[str]] = {}
    for name, h in headers.items():
        parts = []
        if h.get("msaa") is not None:
            why = f" ({h['msaa_why']})" if h.get("msaa_why") else ""
            parts.append(f"msaa {h['msaa']}{why}")
        blas = h.get("blas_threads")
        if isinstance(blas, dict):
            counts = sorted({int(v) for v in blas.values() if isinstance(v, int | float)})
            parts.append("BLAS " + "/".join(map(str, counts)) + (" thread" if counts == [1] else " threads")
                         if counts else "BLAS threads not pinned")  # fmt: skip
        if parts:
            groups.setdefault("; ".join(parts), []).append(name)
    if not groups:
        return "not reported"
    if len(groups) == 1:
        return next(iter(groups))
    return "; ".join(f"{', '.join(ws)}: {text}" for text, ws in groups.items())


def app_report(summary: Summary, records: Mapping[str, list[dict]]) -> dict[str, Any]:
    """The application's outcome: the master's counts (summary.json) and each wall's (the last
    record of its presented log, written when the wall stops)."""
    walls = {}
    for name, rs in records.items():
        last = next((r for r in reversed(rs) if isinstance(r, dict) and "app_errors" in r), None)
        if last is not None:
            walls[name] = {"errors": last["app_errors"], "by_callback": last.get("app_errors_by_callback", {}),
                           "ignored_payloads": last.get("app_ignored_payloads", 0)}  # fmt: skip
    problems = (summary.app_errors + summary.app_payload_errors + summary.app_dropped_messages
                + sum(w["errors"] + w["ignored_payloads"] for w in walls.values()))  # fmt: skip
    return {"name": summary.app or "HighlightViewer", "master_errors": summary.app_errors,
            "master_errors_by_callback": summary.app_errors_by_callback, "payload_errors": summary.app_payload_errors,
            "dropped_messages": summary.app_dropped_messages, "failed_updates": summary.app_failed_updates,
            "walls": walls, "problems": problems}  # fmt: skip


def app_line(a: Mapping[str, Any]) -> str:
    """One summary line: the application and what went wrong with it, where to look."""
    if not a["problems"]:
        return f"{a['name']}: no errors"
    parts = []

    def calls(by: Mapping[str, int]) -> str:
        return ", ".join(f"{k} {v}" for k, v in by.items())

    if a["master_errors"]:
        parts.append(f"master {a['master_errors']} errors ({calls(a['master_errors_by_callback'])})")
    if a["payload_errors"] or a["dropped_messages"]:
        parts.append(f"{a['payload_errors']} payloads not sent, {a['dropped_messages']} messages dropped")
    for wall, w in a["walls"].items():
        if w["errors"]:
            parts.append(f"{wall} {w['errors']} errors ({calls(w['by_callback'])})")
        if w["ignored_payloads"]:
            parts.append(f"{wall} ignored {w['ignored_payloads']} payloads")
    return f"{a['name']}: " + "; ".join(parts) + " (the first of each in logs/master.log, logs/wall_*.log)"


def write_report(out: Path, config: Config, log_path: str, used: Mapping[str, Any] | None = None,
                 dest: Path | None = None, progress: Callable[[int, int], None] | None = None) -> str:
    """Write stats.json, the plots, previews and GIF of the run in ``out`` into ``dest``
    (default ``out``; ``cave run`` gives a folder it then moves into ``out``, so that an
    interrupted report is whole or absent); return the summary table, which names the files as
    they are in ``out``.

    ``used``: wall -> :class:`tools.launch.WallUse`, what each wall drew in this run;
    ``progress(done, total)``: as the previews and the GIF's pictures are made (the long part).
    """
    dest = out if dest is None else dest
    logs = out / "logs"
    rows = read_frame_stats(logs / "frames.jsonl")
    summary = Summary.read(logs / "summary.json")
    records = {w.name: _jsonl(logs / f"presented_{w.name}.jsonl") for w in config.walls}
    presented = {name: [r["frame"] for r in rs if "frame" in r] for name, rs in records.items()}
    rendering = {name: rs[0] for name, rs in records.items() if rs and isinstance(rs[0], dict) and "frame" not in rs[0]}
    same, why_not = same_frames(presented)
    application = app_report(summary, records)
    t0 = time_origin(rows, summary)
    events = [dict(e, t=_rel(e.get("t"), t0)) for e in summary.switch_events]
    blink_count = blinks(summary.switch_events)
    latency = {
        "sample_to_publish": _stats(r.sample_age_ms for r in rows),
        "publish_to_ready": _stats(v for r in rows for v in r.ready_ms.values()),
        "publish_to_swap": _stats(r.barrier_wait_ms for r in rows),
        "ready_spread": _stats(r.swap_skew_ms for r in rows),
        "swap_spread": _stats(r.swap_spread_ms for r in rows),
        "publish_to_wall": _stats(v for r in rows for v in r.frame_latency_ms.values()),
        "publish_to_swapped": _stats(v for r in rows for v in r.swap_ms.values()),
        "render": _stats(v for r in rows for v in r.render_ms.values()),
    }
    span = rows[-1].publish_t - rows[0].publish_t if len(rows) > 1 else 0.0
    fps = (len(rows) - 1) / span if span > 0 else 0.0
    plots = [out / p.name for p in write_plots(dest, config, rows, t0)]
    frame_times = {r.frame: (r.sample_t if r.sample_t is not None else r.publish_t) for r in rows}
    previews, written_gif = write_previews(out, config, frame_times, dest, progress)
    gif = out / written_gif.name if written_gif is not None else None
    per_frame = []
    for r in rows:
        d = asdict(r)
        d["publish_t"], d["sample_t"] = _rel(r.publish_t, t0), _rel(r.sample_t, t0)
        d["ready_spread_ms"] = d.pop("swap_skew_ms")
        per_frame.append(d)
    stats = {
        "config": str(config.path),
        "log": log_path,
        "time_origin_t": t0,
        "frames": len(rows),
        "fps": round(fps, 3),
        "walls": [w.name for w in config.walls],
        "walls_used": {k: asdict(v) for k, v in (used or {}).items()},
        "walls_rendering": rendering,
        "presented": {w: len(v) for w, v in presented.items()},
        "same_frames_on_every_wall": same,
        "late": summary.late,
        "drops": summary.drops,
        "divergences": summary.divergences,
        "bad_messages": summary.bad_messages,
        "impostors": summary.impostors,
        "clocks": summary.clocks,
        "application": application,
        "latency_ms": latency,
        "first_head_t": _rel(summary.first_head_t, t0),
        "last_head_t": _rel(summary.last_head_t, t0),
        "blinks": blink_count,
        "state_changes": len(events),
        "switch_events": events,
        "interaction_events": summary.interaction_events,
        "stale_frames": summary.stale_frames,
        "outages": [asdict(o) for o in summary.outages],
        "skipped_log_lines": summary.skipped_log_lines,
        "clock_restarts": summary.clock_restarts,
        "outside_episodes": summary.outside_episodes,
        "outside_events": summary.outside_events,
        "tracking_problems": summary.tracking_problems,
        "per_frame": per_frame,
    }
    (dest / "stats.json").write_text(json.dumps(stats, indent=1))
    return _summary_table(out, config, used, rows, summary, fps=fps, same=same, why_not=why_not, rendering=rendering,
                          latency=latency, blink_count=blink_count, events=events, application=application,
                          previews=previews, gif=gif, plots=plots)  # fmt: skip


def _summary_table(out: Path, config: Config, used: Mapping[str, Any] | None, rows: list, summary: Summary, *,
                   fps: float, same: bool, why_not: str, rendering: dict, latency: dict, blink_count: dict,
                   events: list, application: dict, previews: list, gif: Path | None, plots: list) -> str:  # fmt: skip
    """The table ``cave run`` prints at the end (the files named as they are in ``out``)."""
    outage_s = sum(o.seconds for o in summary.outages)
    omega_max = max((o.omega for r in rows for o in r.objects), default=0.0)
    images = sum(1 for _ in (out / "frames").rglob("*.png")) if (out / "frames").is_dir() else 0

    def row(name, s):
        f = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        return f"  {name:<24}{f(s['p50']):>9}{f(s['p99']):>9}{f(s['max']):>9}"

    flapping = ", ".join(f"{w} left out {n}x" for w, n in summary.drops.items()) or "none"
    per_object = ", ".join(f"{n} of {o}" for o, n in blink_count.items())
    lines = [
        "",
        "cave run summary",
        f"  frames                  {len(rows)} at {fps:.1f} fps; every wall presented the same frames: "
        + ("yes" if same else f"NO ({why_not})"),
        f"  walls                   {_walls_line(config, used)}",
        f"  rendering               {rendering_line(rendering)}",
        f"  barrier                 late: {summary.late or 'none'}; divergences: {summary.divergences}; "
        f"left out: {flapping}",
        f"  {'latency (ms)':<24}{'p50':>9}{'p99':>9}{'max':>9}",
        row("tracker -> FRAME", latency["sample_to_publish"]),
        row("FRAME -> READY", latency["publish_to_ready"]),
        row("FRAME -> SWAP", latency["publish_to_swap"]),
        row("READY spread", latency["ready_spread"]),
        row("swap spread", latency["swap_spread"]),
        row("wall compute + draw", latency["render"]),
        f"  clocks                  {clocks_line(summary.clocks)}",
        f"  blinks                  {sum(blink_count.values())} suppression episodes"
        + (f" ({per_object})" if per_object else "")
        + f"; {len(events)} state changes; omega up to {omega_max:.2f} rad/s, threshold "
        f"{config.highlight.threshold_omega:.2f}",
        f"  wand                    {', '.join(e['event'] for e in summary.interaction_events) or 'no grab'}",
        *([f"  application             {app_line(application)}"] if application["name"] != "HighlightViewer"
          or application["problems"] else []),
        f"  tracking                {summary.stale_frames} stale frames in {len(summary.outages)} outages "
        f"({outage_s:.1f} s); {summary.skipped_log_lines} log lines skipped; head outside the CAVE "
        f"{summary.outside_episodes}x" + (f"; the clock jumped back {summary.clock_restarts}x (restarted)"
                                          if summary.clock_restarts else ""),
        *(f"    {line}" for line in summary.tracking_problems[:5]),
        f"  images                  {images} PNG in {out / 'frames'}; {len(previews)} previews (both eyes) in "
        f"{out / 'preview'}" + (f"; {gif}" if gif else ""),
        f"  stats                   {out / 'stats.json'}; plots: {', '.join(str(p) for p in plots) or 'none'}",
    ]
    return "\n".join(lines)
