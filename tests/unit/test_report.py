"""cave run's report from a synthetic run folder: what stats.json, the previews, the GIF, the plots
and the summary say (issue 12: outputs that cannot mislead)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cave.config import load_config
from master.stats import FrameStats, ObjectStats, Summary
from tools.launch import RunOptions, run_config, walls_used
from tools.report import blinks, gif_schedule, latency_figure, read_frame_stats, same_frames, write_report

ORIGIN = 5000.0  # the master's monotonic clock at the first head sample
FPS = 50.0
EVERY = 10
FRAMES = 60
#: (time since the first head sample, object state) of the eye-switch events
EVENTS = [(0.30, "left"), (0.42, "none"), (0.60, "right"), (0.70, "left"), (0.80, "none")]


def state_at(t: float) -> str:
    state = "none"
    for when, s in EVENTS:
        if t >= when:
            state = s
    return state


@pytest.fixture
def config(default_config_path):
    return load_config(default_config_path)


def make_run(out: Path, config, presented: dict[str, list[int]] | None = None, images: bool = True) -> None:
    """A run folder as the master and the walls leave it: frames 0..59 at 50 fps, every 10th as PNG
    (left eye black but for a mark, right eye white), the eye-switch events above."""
    logs = out / "logs"
    logs.mkdir(parents=True)
    names = [w.name for w in config.walls]
    obj = config.scene.objects[0].name
    with (logs / "frames.jsonl").open("w") as f:
        for n in range(FRAMES):
            publish = ORIGIN + 0.005 + n / FPS
            sample = publish - 0.002
            row = FrameStats(
                frame=n, publish_t=publish, sample_t=sample, sample_age_ms=2.0 + n % 3, master_us=50.0,
                barrier_wait_ms=9.0 + n % 5, swap_skew_ms=1.0 + n % 2,
                ready_ms={w: 5.0 + k for k, w in enumerate(names)}, render_ms={w: 3.0 for w in names},
                late=[], rejoined=[], live=names, divergence=[],
                objects=[ObjectStats(obj, 1.0, state_at(sample - ORIGIN), False, False)],
            )  # fmt: skip
            f.write(row.to_json() + "\n")
    Summary(
        frames=FRAMES,
        first_head_t=ORIGIN,
        last_head_t=ORIGIN + (FRAMES - 1) / FPS,
        switch_events=[{"t": ORIGIN + t, "object": obj, "suppressed": s} for t, s in EVENTS],
    ).write(logs / "summary.json")
    if presented is None:
        presented = {w: list(range(FRAMES)) for w in names}
    for w, frames in presented.items():
        lines = [json.dumps({"frame": n}) for n in frames]
        (logs / f"presented_{w}.jsonl").write_text("".join(x + "\n" for x in lines))
    if images:
        from PIL import Image

        for w in names:
            folder = out / "frames" / w
            folder.mkdir(parents=True)
            for n in range(0, FRAMES, EVERY):
                left = Image.new("RGB", (80, 64), (0, 0, 0))
                left.paste((100 + n, 0, 0), (0, 0, 8, 8))  # a mark that differs per frame
                left.save(folder / f"frame{n:06d}_left.png")
                Image.new("RGB", (80, 64), (255, 255, 255)).save(folder / f"frame{n:06d}_right.png")


def report(tmp_path, config, **kw):
    make_run(tmp_path, config, **kw)
    used = walls_used(run_config(config, RunOptions(out=tmp_path)), RunOptions(out=tmp_path))
    text = write_report(tmp_path, config, "demo.jsonl", used)
    return text, json.loads((tmp_path / "stats.json").read_text())


def test_stats_times_are_seconds_since_the_runs_start(tmp_path, config):
    _, stats = report(tmp_path, config)
    assert stats["time_origin_t"] == pytest.approx(ORIGIN)
    first, last = stats["per_frame"][0], stats["per_frame"][-1]
    assert first["publish_t"] == pytest.approx(0.005) and first["sample_t"] == pytest.approx(0.003)
    assert last["publish_t"] == pytest.approx(0.005 + (FRAMES - 1) / FPS)
    assert [(e["t"], e["suppressed"]) for e in stats["switch_events"]] == [
        (pytest.approx(t), s) for t, s in EVENTS
    ]
    assert stats["first_head_t"] == 0.0 and stats["last_head_t"] == pytest.approx((FRAMES - 1) / FPS)


def test_blinks_are_counted_apart_from_state_changes(tmp_path, config):
    text, stats = report(tmp_path, config)
    obj = config.scene.objects[0].name
    # none->left, none->right: two episodes (right->left continues one); five changes of state
    assert stats["blinks"] == {obj: 2} and stats["state_changes"] == len(EVENTS) == 5
    assert "2 suppression episodes" in text and "5 state changes" in text
    assert "eye-switch events" not in text
    assert blinks([{"object": "a", "suppressed": "left"}, {"object": "b", "suppressed": "right"},
                   {"object": "a", "suppressed": "none"}, {"object": "a", "suppressed": "left"}]) == {"a": 2, "b": 1}  # fmt: skip


def test_the_ready_spread_is_called_what_it_is(tmp_path, config):
    text, stats = report(tmp_path, config)
    assert "READY spread" in text and "swap skew" not in text
    assert stats["latency_ms"]["ready_spread"]["max"] == 2.0 and "swap_skew" not in stats["latency_ms"]
    assert stats["per_frame"][1]["ready_spread_ms"] == 2.0 and "swap_skew_ms" not in stats["per_frame"][1]


def test_no_yes_for_walls_that_presented_nothing(tmp_path, config):
    names = [w.name for w in config.walls]
    text, stats = report(tmp_path, config, presented={w: [] for w in names}, images=False)
    assert "every wall presented the same frames: yes" not in text and not stats["same_frames_on_every_wall"]
    assert "presented no frame" in text
    assert same_frames({"a": [1, 2], "b": [1, 2]}) == (True, "")
    assert same_frames({"a": [1, 2], "b": []}) == (False, "b presented no frame")
    assert same_frames({"a": [1, 2], "b": [1]})[0] is False


def test_previews_show_both_eyes(tmp_path, config):
    from PIL import Image

    report(tmp_path, config)
    previews = sorted((tmp_path / "preview").glob("frame*.png"))
    assert len(previews) == FRAMES // EVERY
    img = np.asarray(Image.open(previews[0]).convert("RGB")).astype(int)
    white = (img == 255).all(axis=-1)  # the right eye's pixels (every left-eye image is black)
    black = (img == 0).all(axis=-1)
    rows_white = np.flatnonzero(white.any(axis=1))
    rows_black = np.flatnonzero(black.sum(axis=1) > img.shape[1] // 2)
    assert rows_white.size and rows_black.size
    assert rows_black.max() < rows_white.min()  # left eye above, right eye below
    assert rows_white.size >= 0.3 * img.shape[0] and rows_black.size >= 0.3 * img.shape[0]


def test_the_gif_plays_in_real_time(tmp_path, config):
    from PIL import Image

    report(tmp_path, config)
    with Image.open(tmp_path / "preview.gif") as gif:
        durations = []
        for k in range(gif.n_frames):
            gif.seek(k)
            durations.append(gif.info["duration"])
    assert len(durations) == FRAMES // EVERY
    assert durations == [1000 * EVERY / FPS] * len(durations)  # 200 ms apart in the session


def test_gif_schedule_keeps_real_time_when_it_leaves_pictures_out():
    times = [k / 60 for k in range(600)]  # every frame of 10 s at 60 fps
    chosen, durations = gif_schedule(times, max_frames=100)
    assert len(chosen) <= 100 and chosen[0] == 0
    assert all(d >= 20 and d % 10 == 0 for d in durations)
    assert sum(durations[:-1]) == pytest.approx(1000 * times[chosen[-1]], abs=10)
    fast = gif_schedule([k / 120 for k in range(12)])[1]  # 120 fps: shown at 50 fps at most
    assert all(d >= 20 for d in fast) and sum(fast[:-1]) == pytest.approx(1000 * 10 / 120, abs=10)


def test_latency_plot_gives_every_series_its_own_panel(tmp_path, config):
    make_run(tmp_path, config, images=False)
    rows = read_frame_stats(tmp_path / "logs" / "frames.jsonl")
    t = np.array([r.publish_t - ORIGIN for r in rows])
    fig = latency_figure(t, rows)
    assert len(fig.axes) == 5
    labels = [[line.get_label() for line in ax.get_lines()] for ax in fig.axes]
    assert all(len(x) == 1 for x in labels) and len({x[0] for x in labels}) == 5
    assert any("READY spread" in x[0] for x in labels) and any("swap spread" in x[0] for x in labels)
    write_report(tmp_path, config, "demo.jsonl")
    assert (tmp_path / "latency.png").is_file()


def test_the_summary_names_the_resolution_and_stereo_mode_in_use(tmp_path, config):
    text, stats = report(tmp_path, config)
    walls = next(line for line in text.splitlines() if line.strip().startswith("walls"))
    assert "480x384 offscreen" in walls and "both eyes as PNG" in walls
    assert "walls.yaml: 1400x1120 quad_buffer" in walls
    assert stats["walls_used"]["front"]["resolution"] == [480, 384]
    o = RunOptions(out=tmp_path, window=True, stereo="side_by_side", resolution="320x256")
    used = walls_used(run_config(config, o), o)
    assert used["front"].resolution == (320, 256) and used["front"].stereo == "side_by_side"
    assert used["front"].output == "window"


def test_clocks_line_names_the_walls_off_the_masters_clock():
    from tools.report import clocks_line

    line = clocks_line({"front": {"offset_ms": 10800000.042, "drift_ppm": 0.0, "delay_ms": 0.52, "same_clock": False},
                        "left": {"offset_ms": 0.01, "drift_ppm": 0.0, "delay_ms": 0.4, "same_clock": True}})  # fmt: skip
    assert line == "front +10800000.042 ms (round trip 0.52 ms, drift 0.00 ppm); left: the master's clock"
    assert clocks_line({}) == "no wall reported its times"


def test_a_stats_row_is_written_as_asdict_would_and_reads_back():
    """FrameStats.to_json builds the row by hand (no deep copy): the same bytes as
    json.dumps(asdict(row)) for rows with every field set, and from_dict reads them back equal."""
    from dataclasses import asdict

    rng = np.random.default_rng(2)
    for k in range(20):
        walls = [f"w{i}" for i in range(int(rng.integers(0, 6)))]
        row = FrameStats(
            frame=k, publish_t=float(rng.random()), sample_t=None if k % 3 == 0 else float(rng.random()),
            sample_age_ms=float(rng.random()), master_us=float(rng.random()), barrier_wait_ms=float(rng.random()),
            swap_skew_ms=float(rng.random()), ready_ms={w: float(rng.random()) for w in walls},
            render_ms={w: float(rng.random()) for w in walls}, late=walls[:1], rejoined=walls[1:2], live=walls,
            divergence=walls[2:3], objects=[ObjectStats(f"o{j}", float(rng.random()), "left", bool(j % 2), False)
                                            for j in range(int(rng.integers(0, 3)))],
            tracking_stale=bool(k % 2), probation=walls[3:], swap_ms={w: float(rng.random()) for w in walls},
            swap_spread_ms=None if k % 4 == 0 else float(rng.random()),
            gpu_done_ms={w: float(rng.random()) for w in walls[:2]}, frame_latency_ms={w: 0.5 for w in walls},
        )  # fmt: skip
        text = row.to_json()
        assert text == json.dumps(asdict(row), allow_nan=False)
        assert FrameStats.from_dict(json.loads(text)) == row
