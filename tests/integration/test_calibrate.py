"""``cave calibrate`` and ``cave track --show`` as an operator runs them: files in, lines out.

The tracker is simulated with a known transform and FASTRAK-like noise (0.8 mm RMS): the
sensor is held still at each marked point, moved between points, and its button pressed once
per point. The recovered calibration must lie within the noise of the true one.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cave.config import load_config
from cave.geometry.fit import matrix_from_rotate_deg
from cave.geometry.poses import quat_from_matrix, quat_to_matrix
from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import TrackLogWriter
from tests.timing import scaled
from tools import calibrate

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "walls.yaml"
POINTS = [("floor front left", (-1.5, 0.0, -1.5)), ("floor front right", (1.5, 0.0, -1.5)),
          ("floor back right", (1.5, 0.0, 1.0)), ("floor back left", (-1.5, 0.0, 1.0)),
          ("front wall top left", (-1.5, 2.4, -1.5)), ("centre", (0.0, 1.5, 0.0))]  # fmt: skip
TRUE_DEG, TRUE_T = (2.0, 91.0, -3.0), np.array([0.25, 0.9, -0.35])
NOISE = 0.0008  # m RMS
RATE = 120.0


def _tracker_of(p_cave, scale: float = 1.0) -> np.ndarray:
    return matrix_from_rotate_deg(TRUE_DEG).T @ (np.asarray(p_cave) - TRUE_T) / scale


def write_points(path: Path, points=POINTS) -> Path:
    if path.suffix == ".csv":
        path.write_text("name,x,y,z\n" + "".join(f"{n},{x},{y},{z}\n" for n, (x, y, z) in points))
    else:
        path.write_text("points:\n" + "".join(f"  - {{name: {n}, at: [{x}, {y}, {z}]}}\n" for n, (x, y, z) in points))
    return path


def write_raw_log(path: Path, points=POINTS, scale: float = 1.0, seed: int = 5, hold: float = 1.6,
                  move: float = 0.8, offsets=None) -> Path:  # fmt: skip
    """A raw (tracker-frame) log of the wand: still at each point, the button pressed mid-hold."""
    rng = np.random.default_rng(seed)
    q = tuple(quat_from_matrix(matrix_from_rotate_deg((10.0, 20.0, 30.0))))
    offsets = offsets or {}
    t = 0.0
    with TrackLogWriter(path, frame="tracker", calibrated=False, source="test") as w:
        cave_points = [np.asarray(p) + offsets.get(i, 0.0) for i, (_, p) in enumerate(points)]
        for i, here in enumerate(cave_points):
            for k in range(int(hold * RATE)):
                p = _tracker_of(here, scale) + rng.normal(0, NOISE / scale, 3)
                pressed = 1 if abs(k / RATE - hold / 2) < 0.1 else 0
                w.write(TrackerSample(t, "wand", tuple(p), q, pressed))
                w.write(TrackerSample(t, "head", (0.0, 1.7, 0.0)))
                t += 1 / RATE
            if i + 1 < len(cave_points):
                a, b = _tracker_of(here, scale), _tracker_of(cave_points[i + 1], scale)
                for k in range(int(move * RATE)):
                    w.write(TrackerSample(t, "wand", tuple(a + (b - a) * (k + 1) / (move * RATE)), q))
                    t += 1 / RATE
    return path


def cave(*args: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tools.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          input=stdin, timeout=scaled(120))  # fmt: skip


def _angle_deg(a, b) -> float:
    return math.degrees(math.acos(min(1.0, (np.trace(a.T @ b) - 1) / 2)))


def _check_recovered(path: Path, scale: float = 1.0, tolerance: float = 4 * NOISE):
    c = load_config(path).tracking.tracker_to_cave
    assert np.linalg.norm(np.array(c.translate) - TRUE_T) < tolerance
    assert _angle_deg(matrix_from_rotate_deg(c.rotate_deg), matrix_from_rotate_deg(TRUE_DEG)) < 0.2
    assert c.scale == pytest.approx(scale, rel=3e-3)
    return c


@pytest.mark.parametrize("suffix", [".yaml", ".csv"])
def test_tracker_calibration_from_a_recorded_log_recovers_the_transform(tmp_path, suffix):
    log, points = write_raw_log(tmp_path / "raw.jsonl"), write_points(tmp_path / f"points{suffix}")
    out = tmp_path / "calibrated.yaml"
    before = CONFIG.read_text()
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--write", str(out))
    assert r.returncode == 0, r.stderr
    assert "RMS" in r.stdout and r.stdout.count(" mm") >= len(POINTS)
    assert "floor back right" in r.stdout and "outlier" not in r.stdout
    c = _check_recovered(out)
    assert c.scale == 1.0
    # everything else is the bundled config's, and the bundled file itself is untouched
    new, old = load_config(out), load_config(CONFIG)
    assert new.walls == old.walls and new.scene == old.scene and new.cluster == old.cluster
    assert CONFIG.read_text() == before
    again = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--write", str(out))
    assert again.returncode == 2 and "exists" in again.stderr and len(again.stderr.strip().splitlines()) == 1


def test_inch_readings_with_the_scale_fitted(tmp_path):
    inch = 0.0254
    log, points = write_raw_log(tmp_path / "raw.jsonl", scale=inch), write_points(tmp_path / "p.yaml")
    out = tmp_path / "new.yaml"
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--fit-scale",
             "--radius", "0.2", "--write", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    _check_recovered(out, scale=inch)


def test_a_log_recorded_through_the_old_calibration_composes_with_it(tmp_path):
    """`cave track --record` writes CAVE-frame samples: the old calibration is composed in."""
    cfg = tmp_path / "old.yaml"
    text = CONFIG.read_text().replace("tracker_to_cave:", "tracker_to_cave:\n    translate: [0.5, 0.0, 0.2]\n"
                                      "    rotate_deg: [0.0, 30.0, 0.0]\n  old_tracker_to_cave:", 1)  # fmt: skip
    assert "old_tracker_to_cave" in text, "the bundled walls.yaml must have a tracker_to_cave key to edit"
    raw = write_raw_log(tmp_path / "raw.jsonl")
    record = tmp_path / "recorded.jsonl"
    # write the old config with dump_config so the key layout is the schema's
    from dataclasses import replace

    from cave.config import Calibration, dump_config

    base = load_config(CONFIG)
    old = replace(base, tracking=replace(base.tracking, tracker_to_cave=Calibration((0.5, 0.0, 0.2), (0.0, 30.0, 0.0))))
    cfg.write_text(dump_config(old))
    r = cave("track", "--config", str(cfg), "--source", "replay", "--log", str(raw), "--speed", "0",
             "--record", str(record))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert '"frame":"cave"' in record.read_text().splitlines()[0]
    out = tmp_path / "new.yaml"
    r = cave("calibrate", "tracker", "--config", str(cfg), "--points", str(write_points(tmp_path / "p.yaml")),
             "--log", str(record), "--write", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    _check_recovered(out)


def test_a_point_held_off_its_mark_is_flagged_and_not_written_until_dropped(tmp_path):
    log = write_raw_log(tmp_path / "raw.jsonl", offsets={2: np.array([0.0, 0.05, 0.0])})
    points, out = write_points(tmp_path / "p.yaml"), tmp_path / "new.yaml"
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--write", str(out))
    assert r.returncode == 1 and not out.exists()
    assert "<- outlier" in r.stdout and "point 3 (floor back right)" in r.stderr
    flagged = [line for line in r.stdout.splitlines() if "<- outlier" in line]
    assert len(flagged) == 1 and "floor back right" in flagged[0]
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--drop", "3", "--write", str(out))
    assert r.returncode == 0, r.stderr
    _check_recovered(out)


def test_a_fit_with_a_large_rms_is_not_written_unless_accepted(tmp_path):
    """Points 3 % too far apart (a wrong tape): every residual is large and none stands out."""
    log, out = write_raw_log(tmp_path / "raw.jsonl"), tmp_path / "new.yaml"
    points = write_points(tmp_path / "p.yaml", [(n, tuple(1.03 * v for v in p)) for n, p in POINTS])
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--write", str(out))
    assert r.returncode == 1 and not out.exists() and "outlier" not in r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "RMS residual" in lines[0] and "--max-rms 20 mm" in lines[0], r.stderr
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--max-rms", "200",
             "--write", str(out))  # fmt: skip
    assert r.returncode == 0 and out.exists(), r.stderr
    out.unlink()
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--keep-outliers",
             "--write", str(out))  # fmt: skip
    assert r.returncode == 0 and out.exists(), r.stderr


def test_mirrored_points_are_refused_with_one_line(tmp_path):
    log, out = write_raw_log(tmp_path / "raw.jsonl"), tmp_path / "new.yaml"
    points = write_points(tmp_path / "p.yaml", [(n, (x, y, -z)) for n, (x, y, z) in POINTS])
    r = cave("calibrate", "tracker", "--points", str(points), "--log", str(log), "--write", str(out))
    assert r.returncode == 2 and not out.exists()
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "mirrored" in lines[0] and "one axis is flipped" in lines[0], r.stderr


def test_live_calibration_takes_a_point_per_button_press(tmp_path):
    """--live reads the source (here the raw log replayed at full speed) and takes a point at
    every press of the wand's button, averaging the next 0.5 s."""
    log, points, out = write_raw_log(tmp_path / "raw.jsonl"), write_points(tmp_path / "p.yaml"), tmp_path / "n.yaml"
    r = cave("calibrate", "tracker", "--points", str(points), "--live", "--source", "replay", "--replay", str(log),
             "--speed", "0", "--average", "0.5", "--write", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("press Enter or a button") == len(POINTS)
    assert r.stderr.count("taken:") == len(POINTS)
    _check_recovered(out)


def test_live_source_that_ends_early_is_one_line(tmp_path):
    log = write_raw_log(tmp_path / "raw.jsonl", points=POINTS[:3])
    r = cave("calibrate", "tracker", "--points", str(write_points(tmp_path / "p.yaml")), "--live",
             "--source", "replay", "--replay", str(log), "--speed", "0", "--average", "0.5")  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == "error: the tracking source ended after 3 of 6 points"


@pytest.mark.parametrize(
    "points, log_points, words",
    [
        (POINTS[:3], POINTS[:3], "at least 4"),
        ([(f"p{i}", (0.5 * i, 1.0, 0.0)) for i in range(5)], None, "one line"),
        (POINTS, POINTS[:5], "5 still stretches"),
    ],
)
def test_degenerate_or_mismatched_points_are_refused_with_one_line(tmp_path, points, log_points, words):
    log = write_raw_log(tmp_path / "raw.jsonl", points=log_points or points)
    out = tmp_path / "new.yaml"
    r = cave("calibrate", "tracker", "--points", str(write_points(tmp_path / "p.yaml", points)), "--log", str(log),
             "--write", str(out))  # fmt: skip
    assert r.returncode == 2 and not out.exists()
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


@pytest.mark.parametrize(
    "name, text, words",
    [
        ("p.yaml", "points:\n  - [0, 0]\n", "points[0]: expected 3 finite numbers"),
        ("p.yaml", "points:\n  - {name: a, pos: [0, 0, 0]}\n", "expected {name: ..., at: [x, y, z]}"),
        ("p.yaml", "points: [\n", "not YAML"),
        ("p.yaml", "points:\n  - [0, .nan, 0]\n", "finite"),
        ("p.csv", "name,x,y,z\na,1,2,three\n", "p.csv:2: x, y, z must be numbers"),
        ("p.csv", "1,2\n", "p.csv:1: expected x,y,z or name,x,y,z"),
        ("p.yaml", "", "expected a list of points"),
        ("p.yaml", "points:\n  - {name: a, at: [0, 1" + "0" * 400 + ", 0]}\n", "points[0].at: expected 3 finite"),
        ("p.yaml", "points:\n  - [0, 0, -1" + "0" * 400 + "]\n", "p.yaml: points[0]: expected 3 finite"),
    ],
)
def test_bad_points_files_name_the_line(tmp_path, name, text, words):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(calibrate.CalibrateError) as info:
        calibrate.read_points(path)
    assert words in str(info.value) and "\n" not in str(info.value)


def test_write_never_replaces_the_config_read(tmp_path):
    cfg = tmp_path / "walls.yaml"
    cfg.write_text(CONFIG.read_text())
    log, points = write_raw_log(tmp_path / "raw.jsonl"), write_points(tmp_path / "p.yaml")
    before = cfg.read_text()
    r = cave("calibrate", "tracker", "--config", str(cfg), "--points", str(points), "--log", str(log),
             "--write", str(cfg))  # fmt: skip
    assert r.returncode == 2 and cfg.read_text() == before


def write_pivot_log(path: Path, tip, pivot, n: int = 600, noise: float = NOISE, seed: int = 2) -> Path:
    rng = np.random.default_rng(seed)
    with TrackLogWriter(path, frame="cave", calibrated=True, source="test") as w:
        for k in range(n):
            a = 2 * math.pi * k / 200
            tilt = 0.5 * (0.6 + 0.4 * math.sin(a * 0.37))  # rad: a cone about the tip, swaying
            axis = np.array([math.cos(a), math.sin(a), 0.0])
            q = np.concatenate([axis * math.sin(tilt / 2), [math.cos(tilt / 2)]])
            pos = np.asarray(pivot) - quat_to_matrix(q) @ np.asarray(tip) + rng.normal(0, noise, 3)
            w.write(TrackerSample(k / RATE, "wand", tuple(pos), tuple(q)))
    return path


def test_pivot_calibration_recovers_the_wand_tip(tmp_path):
    tip, pivot = (0.012, -0.004, -0.21), (0.3, 1.0, -0.5)
    log, out = write_pivot_log(tmp_path / "pivot.jsonl", tip, pivot), tmp_path / "new.yaml"
    r = cave("calibrate", "pivot", "--log", str(log), "--write", str(out))
    assert r.returncode == 0, r.stderr
    assert "residual RMS" in r.stdout
    got = np.array(load_config(out).tracking.wand_to_tip)
    assert np.linalg.norm(got - tip) < 4 * NOISE


def test_pivot_about_one_axis_is_refused(tmp_path):
    path = tmp_path / "spin.jsonl"
    with TrackLogWriter(path, frame="cave", calibrated=True) as w:
        for k in range(300):
            a = k / 50
            w.write(TrackerSample(k / RATE, "wand", (0.0, 1.0, 0.0), (0.0, 0.0, math.sin(a / 2), math.cos(a / 2))))
    r = cave("calibrate", "pivot", "--log", str(path))
    assert r.returncode == 2 and "two different axes" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_head_to_eyes_from_a_still_head_and_a_measured_midpoint(tmp_path):
    from cave.geometry.poses import eye_positions

    q = tuple(quat_from_matrix(matrix_from_rotate_deg((-10.0, 35.0, 5.0))))
    head, eyes = np.array([0.1, 1.75, 0.2]), np.array([0.06, 1.66, 0.16])
    path, out = tmp_path / "head.jsonl", tmp_path / "new.yaml"
    rng = np.random.default_rng(1)
    with TrackLogWriter(path, frame="cave", calibrated=True) as w:
        for k in range(360):
            w.write(TrackerSample(k / RATE, "head", tuple(head + rng.normal(0, NOISE, 3)), q))
    r = cave("calibrate", "eyes", "--log", str(path), "--eyes", ",".join(map(str, eyes)), "--write", str(out))
    assert r.returncode == 0, r.stderr
    offset = load_config(out).viewer.head_to_eyes
    assert np.linalg.norm(eye_positions(head, q, 0.064, offset)["centre"] - eyes) < 3 * NOISE
    assert load_config(out).tracking == load_config(CONFIG).tracking


def test_bad_options_are_one_line_each(tmp_path):
    r = cave("calibrate", "eyes", "--log", str(tmp_path / "none.jsonl"), "--eyes", "1,2")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = cave("calibrate", "eyes", "--log", str(write_pivot_log(tmp_path / "x.jsonl", (0, 0, 0), (0, 0, 0))),
             "--eyes", "1,2")  # fmt: skip
    assert r.returncode == 2 and "expected X,Y,Z" in r.stderr and "Traceback" not in r.stderr


# ------------------------------------------------------------------------------ cave track --show
DEMO = ROOT / "config" / "demo_tracklog.jsonl"


def _rates(line: str) -> dict[str, float]:
    tail = line.split("rates: ", 1)[1]
    return {name: float(hz) for name, hz, _ in (part.split() for part in tail.split(", "))}


def test_show_prints_poses_nearest_wall_and_rates_from_the_demo_log():
    r = cave("track", "--source", "replay", "--log", str(DEMO), "--speed", "0", "--count", "2400", "--show")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines and "\r" not in r.stdout  # not a terminal: whole lines
    last = lines[-1]
    assert last.startswith("head (") and "| wand (" in last and "rot [" in last
    assert any(f"m from {wall}" in last for wall in ("front", "left", "right"))
    rates = _rates(last)
    assert set(rates) == {"head", "wand"} and all(115 <= hz <= 125 for hz in rates.values())  # the log's 120 Hz


def test_show_refreshes_about_once_a_second_off_a_terminal():
    r = cave("track", "--source", "replay", "--log", str(DEMO), "--speed", "1", "--duration", "2.6", "--show")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert 2 <= len(lines) <= 4, lines  # at ~1 s, ~2 s and the last view at the end
    assert all(115 <= hz <= 125 for line in lines[:-1] for hz in _rates(line).values())


def test_monitor_names_the_nearest_wall_and_rewrites_one_line_on_a_terminal():
    import io

    from tracking.server import Monitor

    now = [0.0]
    out = io.StringIO()
    m = Monitor(load_config(CONFIG), stream=out, clock=lambda: now[0], tty=True, width=400)
    for k in range(11):  # the eye midpoint 0.5 m in front of the front wall (z = -1.5), 100 Hz
        m.write(TrackerSample(k / 100, "head", (0.0, 1.5, -1.0 + 0.05)))  # head_to_eyes z -0.05
    assert not m.tick()  # not due yet: nothing printed
    now[0] = 0.6
    assert m.tick()
    text = out.getvalue()
    assert text.startswith("\r") and "\n" not in text and "eyes 0.50 m from front" in text
    assert "rates: head 100 Hz" in text and "OUTSIDE" not in text
    m.write(TrackerSample(1.0, "wand", (1.7, 1.0, 0.0), buttons=1))  # beyond the right wall
    now[0] = 1.2
    m.tick()
    assert "tip -0.20 m from right OUTSIDE" in out.getvalue() and "buttons 0x1" in out.getvalue()
    m.close()
    assert out.getvalue().endswith("\n")
    narrow = io.StringIO()
    m = Monitor(load_config(CONFIG), stream=narrow, tty=True, width=40)
    m.write(TrackerSample(0.0, "head", (0.0, 1.5, 0.0)))
    m.tick(force=True)
    assert len(narrow.getvalue()) == len("\r") + 39 + len("\x1b[K")  # one row: never wraps
