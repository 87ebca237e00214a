"""What a new user meets first (issue 21, points 13-19), where a unit test can show it:
a copied walls.yaml finds the bundled log, ``--app-option KEY=VALUE``, the simulator's walking
speed per second and its walls, ``cave pattern``'s progress estimate."""

from __future__ import annotations

import argparse
import io
import math
import shutil
from pathlib import Path

import pytest

from cave.config import default_config_path, demo_log_path, load_config

ROOT = Path(__file__).resolve().parents[2]


# ------------------------------------------------------------------ 13: a copied walls.yaml
def test_a_copied_walls_yaml_replays_the_bundled_log(tmp_path):
    copy = tmp_path / "walls.yaml"
    shutil.copy(default_config_path(), copy)
    config = load_config(copy)
    assert Path(config.tracking.log) == demo_log_path().resolve()
    assert Path(config.tracking.log).is_file()
    assert any("tracking.log" in w and "bundled" in w for w in config.warnings), config.warnings


def test_a_log_next_to_the_copy_wins_over_the_bundled_one(tmp_path):
    copy = tmp_path / "walls.yaml"
    shutil.copy(default_config_path(), copy)
    own = tmp_path / "demo_tracklog.jsonl"
    shutil.copy(demo_log_path(), own)
    config = load_config(copy)
    assert Path(config.tracking.log) == own.resolve()
    assert not any("tracking.log" in w for w in config.warnings)


def test_a_missing_log_is_a_warning_naming_the_key(tmp_path):
    copy = tmp_path / "walls.yaml"
    copy.write_text(default_config_path().read_text().replace("log: demo_tracklog.jsonl", "log: mine.jsonl"))
    config = load_config(copy)
    assert config.tracking.log == str((tmp_path / "mine.jsonl").resolve())
    assert [w for w in config.warnings if w.startswith("tracking.log:") and "mine.jsonl" in w and "does not exist" in w]


# ------------------------------------------------------------------ 18: --app-option
def test_app_option_values_are_yaml_scalars_or_strings():
    from tools.options import app_option

    assert app_option("count=3") == ("count", 3)
    assert app_option("speed=0.5") == ("speed", 0.5)
    assert app_option("on=true") == ("on", True)
    assert app_option("name=cow") == ("name", "cow")
    assert app_option("empty=") == ("empty", "")
    assert app_option("colour=[1, 0, 0]") == ("colour", [1, 0, 0])
    assert app_option("title=a: b: c") == ("title", "a: b: c")  # not YAML: the text as given
    assert app_option("when=2024-01-02") == ("when", "2024-01-02")  # a YAML date is no JSON value: text
    assert app_option("eq=a=b") == ("eq", "a=b")
    assert app_option("nothing=null") == ("nothing", None)


@pytest.mark.parametrize("text", ["noequals", "=3", " =3", "a b=1", "x=.nan", "x=.inf"])
def test_a_malformed_app_option_is_one_line_naming_it(text):
    from tools.options import app_option

    with pytest.raises(argparse.ArgumentTypeError) as info:
        app_option(text)
    message = str(info.value)
    assert "\n" not in message and repr(text) in message


def test_app_options_merge_over_the_configs():
    from dataclasses import replace

    from cave.app import configured, with_app

    base = load_config(default_config_path())
    base = replace(base, app=replace(base.app, options={"keep": 1, "change": "old"}))
    out = with_app(base, None, [("change", "new"), ("add", 2.5)])
    assert out.app.options == {"keep": 1, "change": "new", "add": 2.5}
    assert base.app.options == {"keep": 1, "change": "old"}  # the input is not changed
    _, app = configured(base, None, [("add", True)])
    assert app.options == {"keep": 1, "change": "old", "add": True}


# ------------------------------------------------------------------ 17: the simulator walks per second
@pytest.mark.parametrize("fps", [2.0, 3.0, 4.0, 10.0, 60.0])
def test_the_simulator_walks_one_metre_per_second_at_any_update_rate(fps):
    from tracking.simulator import SimulatorInput

    s = SimulatorInput(speed=1.0)
    s.samples(0.0)
    s.key("d", "press")  # sideways: no wall of a config in the way
    z0 = s.head_pos[0]
    for k in range(1, int(2 * fps) + 1):
        s.samples(k / fps)
    assert s.head_pos[0] - z0 == pytest.approx(2.0, rel=1e-9)


def test_a_tap_between_two_slow_updates_moves_at_most_a_tap():
    from tracking.simulator import MAX_TAP_S, SimulatorInput

    s = SimulatorInput(speed=1.0)
    s.samples(0.0)
    z0 = s.head_pos[2]
    s.key("w", "press")
    s.key("w", "release")
    s.samples(0.5)
    assert z0 - s.head_pos[2] == pytest.approx(MAX_TAP_S)


def test_the_simulated_head_stops_at_the_walls():
    from cave.geometry.outside import constraints, locate
    from tracking.simulator import WALL_MARGIN, SimulatorInput

    config = load_config(default_config_path())
    cave = constraints([(w.name, w.basis) for w in config.walls])
    for key, yaw in (("w", 0.0), ("a", 0.0), ("d", 0.0), ("w", 0.6), ("w", -0.6), ("s", 2.5)):
        s = SimulatorInput.from_config(config, speed=1.0)
        s.yaw = yaw
        s.samples(0.0)
        s.key(key, "press")
        for k in range(1, 101):
            s.samples(0.1 * k)  # 10 s at 1 m/s: far beyond every wall
        where = locate(s.head_pos, cave)
        assert where.min_plane_distance() == pytest.approx(WALL_MARGIN, abs=1e-9), (key, yaw, s.head_pos)
    s = SimulatorInput.from_config(config, speed=1.0)
    s.samples(0.0)
    s.key("s", "press")  # the open back of the bundled CAVE: walking out is allowed
    for k in range(1, 41):
        s.samples(0.1 * k)
    assert s.head_pos[2] > 3.0


# ------------------------------------------------------------------ 19: cave pattern's progress
def test_pattern_progress_says_how_far_and_how_long_is_left_per_kind():
    from tools.pattern import Progress

    now = [100.0]
    stream = io.StringIO()
    plan = [("left grid", "grid", 1.0), ("left eyes", "eyes", 1.0), ("front grid", "grid", 2.0),
            ("front eyes", "eyes", 2.0)]  # fmt: skip
    p = Progress(plan, clock=lambda: now[0], stream=stream)
    assert math.isnan(p.left())
    now[0] = 110.0
    p.step()  # grid: 10 s per unit; eyes not seen yet: the average, 10
    now[0] = 130.0
    p.step()  # eyes: 20 s per unit
    assert math.isclose(p.left(), 2 * 10 + 2 * 20)
    now[0] = 150.0
    p.step()
    now[0] = 190.0
    p.step()
    assert stream.getvalue().splitlines() == [
        "cave pattern: left grid done (1 of 4), 10 s, about 50 s left",
        "cave pattern: left eyes done (2 of 4), 30 s, about 60 s left",
        "cave pattern: front grid done (3 of 4), 50 s, about 40 s left",
        "cave pattern: front eyes done (4 of 4), 90 s, about 0 s left",
    ]


# ------------------------------------------------------------------ 15: the report is whole or absent
def test_a_report_interrupted_half_way_leaves_no_report_file(tmp_path, monkeypatch, capsys):
    import tools.report
    from tools.launch import RunOptions
    from tools.run import _report

    config = load_config(default_config_path())
    out = tmp_path / "out"
    (out / "logs").mkdir(parents=True)

    def previews_then_ctrl_c(_out, _config, _times=None, dest=None, progress=None):
        (dest / "preview").mkdir()
        (dest / "preview" / "frame000000.png").write_bytes(b"half")
        raise KeyboardInterrupt  # a second Ctrl-C, half-way through the previews

    monkeypatch.setattr(tools.report, "write_previews", previews_then_ctrl_c)
    assert _report(RunOptions(out=out), config, config, interrupted=True) == (None, None, True)
    assert sorted(p.name for p in out.iterdir()) == ["logs"]  # no preview, no .report.part
    err = capsys.readouterr().err
    assert "Ctrl-C again abandons it" in err and "report abandoned" in err


def test_a_ctrl_c_before_the_report_folder_is_made_is_said_to_abandon_it(tmp_path, monkeypatch, capsys):
    """The second Ctrl-C can land between the 'writing the report' line and the part folder."""
    from pathlib import Path

    from tools.launch import RunOptions
    from tools.run import _report

    config = load_config(default_config_path())
    out = tmp_path / "out"
    (out / "logs").mkdir(parents=True)
    made = Path.mkdir

    def ctrl_c_first(self, *args, **kw):
        if self.name == ".report.part":
            raise KeyboardInterrupt
        return made(self, *args, **kw)

    monkeypatch.setattr(Path, "mkdir", ctrl_c_first)
    assert _report(RunOptions(out=out), config, config, interrupted=True) == (None, None, True)
    assert sorted(p.name for p in out.iterdir()) == ["logs"]
    assert "report abandoned" in capsys.readouterr().err


def test_a_whole_report_is_moved_into_the_run_folder(tmp_path):
    from tools.launch import RunOptions
    from tools.run import _report

    config = load_config(default_config_path())
    out = tmp_path / "out"
    (out / "logs").mkdir(parents=True)
    summary, error, abandoned = _report(RunOptions(out=out), config, config, interrupted=False)
    assert error is None and not abandoned and f"{out / 'stats.json'}" in (summary or "")
    assert sorted(p.name for p in out.iterdir()) == ["logs", "preview", "stats.json"]


def test_the_report_says_how_far_its_previews_are(tmp_path, capsys):
    from PIL import Image

    from tools.report import write_previews
    from tools.run import _report_progress

    config = load_config(default_config_path())
    for w in config.walls:
        (tmp_path / "frames" / w.name).mkdir(parents=True)
        for n in (0, 10, 20):
            for eye in ("left", "right"):
                Image.new("RGB", (16, 12)).save(tmp_path / "frames" / w.name / f"frame{n:06d}_{eye}.png")
    calls: list[tuple[int, int]] = []
    previews, _ = write_previews(tmp_path, config, progress=lambda done, total: calls.append((done, total)))
    assert len(previews) == 3 and calls == [(k, 6) for k in range(6)]  # 3 previews, a GIF of 3
    say = _report_progress(every_s=0.0)
    say(0, 3)  # nothing done yet: no estimate to give
    say(2, 3)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("cave run: report: 2 of 3 pictures (the previews, then the GIF), ") and "s left" in lines[0]
