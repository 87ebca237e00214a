"""The results of a ``cave run``: stats.json, plots, unfolded previews, the summary table."""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict
from pathlib import Path

import numpy as np

from cave.config import Config
from master.stats import FrameStats, Summary, read_frame_stats

FRAME_PNG = re.compile(r"frame(\d+)_(left|right|centre)\.png$")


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


def _switch_intervals(rows: list[FrameStats], name: str):
    """(start, end, eye) from per-frame object states."""
    out, current, since = [], "none", None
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


def write_plots(out: Path, config: Config, rows: list[FrameStats]) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    rows = [r for r in rows if r.sample_t is not None]
    if not rows:
        return paths
    t0 = rows[0].sample_t or 0.0
    t = np.array([(r.sample_t or 0.0) - t0 for r in rows])
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, [r.sample_age_ms for r in rows], lw=0.8, label="tracker sample -> FRAME publish")
    ax.plot(
        t, [max(r.ready_ms.values(), default=math.nan) for r in rows], lw=0.8, label="FRAME -> last READY"
    )
    ax.plot(t, [r.barrier_wait_ms for r in rows], lw=0.8, label="FRAME -> SWAP")
    ax.plot(t, [r.swap_skew_ms for r in rows], lw=0.8, label="swap skew (READY spread)")
    ax.set_xlabel("session time (s)")
    ax.set_ylabel("ms")
    ax.set_title("cave run: latency per frame")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "latency.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 4))
    colours = {"left": "tab:orange", "right": "tab:green"}
    for o in config.scene.objects:
        ax.plot(t, [next(x.omega for x in r.objects if x.name == o.name) for r in rows], lw=0.8,
                label=f"omega of {o.name}")  # fmt: skip
        for start, end, eye in _switch_intervals(rows, o.name):
            ax.axvspan(start - t0, end - t0, color=colours.get(eye, "grey"), alpha=0.25, lw=0)
    ax.axhline(config.highlight.threshold_omega, color="red", lw=1, ls="--", label="threshold (2 pi rad/s)")
    ax.plot([], [], color=colours["left"], alpha=0.4, lw=6, label="left eye without highlight")
    ax.plot([], [], color=colours["right"], alpha=0.4, lw=6, label="right eye without highlight")
    ax.set_xlabel("session time (s)")
    ax.set_ylabel("rad/s")
    ax.set_title("line-of-sight angular velocity and eye switching")
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    paths.append(out / "omega.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def write_previews(out: Path, config: Config) -> tuple[list[Path], Path | None]:
    from PIL import Image

    from tools.preview import unfolded

    frames: dict[int, dict[str, Path]] = {}
    for wall in config.walls:
        folder = out / "frames" / wall.name
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            m = FRAME_PNG.search(p.name)
            if m and m.group(2) in ("left", "centre"):
                frames.setdefault(int(m.group(1)), {})[wall.name] = p
    previews = []
    folder = out / "preview"
    folder.mkdir(exist_ok=True)
    for number in sorted(frames):
        images = {w: np.asarray(Image.open(p).convert("RGB")) for w, p in frames[number].items()}
        path = folder / f"frame{number:06d}.png"
        Image.fromarray(unfolded(config, images)).save(path)
        previews.append(path)
    gif = None
    if previews:
        pictures = [Image.open(p) for p in previews[:200]]
        scale = min(1.0, 900 / pictures[0].width)
        small = [
            im.resize((max(1, int(im.width * scale)), max(1, int(im.height * scale)))) for im in pictures
        ]
        gif = out / "preview.gif"
        small[0].save(gif, save_all=True, append_images=small[1:], duration=100, loop=0)
    return previews, gif


def write_report(out: Path, config: Config, log_path: str) -> str:
    logs = out / "logs"
    rows = read_frame_stats(logs / "frames.jsonl")
    summary = Summary.read(logs / "summary.json")
    presented = {w.name: [r["frame"] for r in _jsonl(logs / f"presented_{w.name}.jsonl") if "frame" in r]
                 for w in config.walls}  # fmt: skip
    sets = [set(v) for v in presented.values()]
    same = bool(sets) and all(s == sets[0] for s in sets)
    first = summary.first_head_t
    events = [
        dict(e, t_rel=round(e["t"] - first, 6) if first is not None else None) for e in summary.switch_events
    ]
    latency = {
        "sample_to_publish": _stats(r.sample_age_ms for r in rows),
        "publish_to_ready": _stats(v for r in rows for v in r.ready_ms.values()),
        "publish_to_swap": _stats(r.barrier_wait_ms for r in rows),
        "swap_skew": _stats(r.swap_skew_ms for r in rows),
        "render": _stats(v for r in rows for v in r.render_ms.values()),
    }
    span = rows[-1].publish_t - rows[0].publish_t if len(rows) > 1 else 0.0
    fps = (len(rows) - 1) / span if span > 0 else 0.0
    plots = write_plots(out, config, rows)
    previews, gif = write_previews(out, config)
    outage_s = sum(o.seconds for o in summary.outages)
    stats = {
        "config": str(config.path),
        "log": log_path,
        "frames": len(rows),
        "fps": round(fps, 3),
        "walls": [w.name for w in config.walls],
        "presented": {w: len(v) for w, v in presented.items()},
        "same_frames_on_every_wall": same,
        "late": summary.late,
        "drops": summary.drops,
        "divergences": summary.divergences,
        "bad_messages": summary.bad_messages,
        "impostors": summary.impostors,
        "latency_ms": latency,
        "first_head_t": first,
        "last_head_t": summary.last_head_t,
        "switch_events": events,
        "interaction_events": summary.interaction_events,
        "stale_frames": summary.stale_frames,
        "outages": [asdict(o) for o in summary.outages],
        "skipped_log_lines": summary.skipped_log_lines,
        "outside_episodes": summary.outside_episodes,
        "outside_events": summary.outside_events,
        "tracking_problems": summary.tracking_problems,
        "per_frame": [asdict(r) for r in rows],
    }
    (out / "stats.json").write_text(json.dumps(stats, indent=1))
    omega_max = max((o.omega for r in rows for o in r.objects), default=0.0)
    images = sum(1 for _ in (out / "frames").rglob("*.png")) if (out / "frames").is_dir() else 0

    def row(name, s):
        f = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        return f"  {name:<24}{f(s['p50']):>9}{f(s['p99']):>9}{f(s['max']):>9}"

    flapping = ", ".join(f"{w} left out {n}x" for w, n in summary.drops.items()) or "none"
    lines = [
        "",
        "cave run summary",
        f"  frames                  {len(rows)} at {fps:.1f} fps; every wall presented the same frames: {'yes' if same else 'NO'}",
        f"  walls                   {', '.join(presented)}; late: {summary.late or 'none'}; "
        f"divergences: {summary.divergences}; left out: {flapping}",
        f"  {'latency (ms)':<24}{'p50':>9}{'p99':>9}{'max':>9}",
        row("tracker -> FRAME", latency["sample_to_publish"]),
        row("FRAME -> READY", latency["publish_to_ready"]),
        row("FRAME -> SWAP", latency["publish_to_swap"]),
        row("swap skew", latency["swap_skew"]),
        row("wall compute + draw", latency["render"]),
        f"  eye-switch events       {len(events)} (omega up to {omega_max:.2f} rad/s, threshold "
        f"{config.highlight.threshold_omega:.2f})",
        f"  wand                    {', '.join(e['event'] for e in summary.interaction_events) or 'no grab'}",
        f"  tracking                {summary.stale_frames} stale frames in {len(summary.outages)} outages "
        f"({outage_s:.1f} s); {summary.skipped_log_lines} log lines skipped; head outside the CAVE "
        f"{summary.outside_episodes}x",
        *(f"    {line}" for line in summary.tracking_problems[:5]),
        f"  images                  {images} PNG in {out / 'frames'}; {len(previews)} previews in {out / 'preview'}"
        + (f"; {gif}" if gif else ""),
        f"  stats                   {out / 'stats.json'}; plots: {', '.join(str(p) for p in plots) or 'none'}",
    ]
    return "\n".join(lines)
