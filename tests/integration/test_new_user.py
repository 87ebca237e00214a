"""What a new user meets first (issue 21, points 13-19), through the real ``cave`` command:
a copied walls.yaml runs, a bad log is refused before anything is written, an interrupted
report is whole or absent, ``--app-option`` reaches the application in every process, ``cave
pattern`` says how far it is."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from cave.config import default_config_path
from tests.integration.helpers import ROOT, cave, jsonl
from tests.timing import scaled

FAST = ("--renderer", "null", "--resolution", "64x48")  # the walls draw nothing: a quick run
REPORT = ("stats.json", "latency.png", "omega.png", "preview", "preview.gif")


# ------------------------------------------------------------------ 13: a copied walls.yaml
def test_a_copied_walls_yaml_runs_from_another_folder(tmp_path):
    copy = tmp_path / "mine" / "walls.yaml"
    copy.parent.mkdir()
    shutil.copy(default_config_path(), copy)
    check = cave("check", str(copy))
    assert check.returncode == 0, check.stderr
    assert "tracking.log: 'demo_tracklog.jsonl' is not next to this file; using the bundled" in check.stdout
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "tools.cli", "run", "--config", str(copy), "--frames", "10",
                        "--out", str(out), *FAST], cwd=tmp_path, capture_output=True, text=True,
                       timeout=scaled(240))  # fmt: skip (from another folder than the checkout)
    assert r.returncode == 0, r.stderr
    stats = json.loads((out / "stats.json").read_text())
    assert stats["frames"] == 10 and Path(stats["log"]).name == "demo_tracklog.jsonl"


def test_a_config_whose_log_is_missing_names_the_key_and_the_file_before_anything(tmp_path):
    copy = tmp_path / "walls.yaml"
    copy.write_text(default_config_path().read_text().replace("log: demo_tracklog.jsonl", "log: gone.jsonl"))
    check = cave("check", str(copy))
    assert check.returncode == 0 and "tracking.log" in check.stdout and "gone.jsonl" in check.stdout
    out = tmp_path / "out"
    r = cave("run", "--config", str(copy), "--frames", "5", "--out", str(out), *FAST)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {copy}: tracking.log: ") and "gone.jsonl" in lines[0]
    assert "--log" not in lines[0].split("give")[0]  # the option the user never gave is not the culprit
    assert r.stdout == ""  # no summary
    assert not out.exists()


def test_cave_check_warns_of_a_log_that_is_no_tracking_log(tmp_path):
    (tmp_path / "mine.jsonl").write_text("garbage\n")
    copy = tmp_path / "walls.yaml"
    copy.write_text(default_config_path().read_text().replace("log: demo_tracklog.jsonl", "log: mine.jsonl"))
    check = cave("check", str(copy))
    assert check.returncode == 0, check.stderr
    warned = [x.strip() for x in check.stdout.splitlines() if x.strip().startswith("tracking.log:")]
    assert len(warned) == 1 and "mine.jsonl:1: not a cave tracking log" in warned[0], check.stdout


# ------------------------------------------------------------------ 14: a bad log leaves nothing
@pytest.mark.parametrize("content", ["garbage\n", '{"format": "cave-tracklog", "version": 1}\nnot json\n'],
                         ids=["no header", "no sample"])  # fmt: skip
def test_a_bad_log_exits_2_writes_nothing_and_the_corrected_rerun_needs_no_overwrite(tmp_path, content):
    bad = tmp_path / "bad.jsonl"
    bad.write_text(content)
    out = tmp_path / "out"
    r = cave("run", "--log", str(bad), "--frames", "5", "--out", str(out), *FAST)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --log: ") and str(bad) in lines[0], lines
    assert r.stdout == "" and not out.exists()
    existing = tmp_path / "kept"
    existing.mkdir()
    r = cave("run", "--log", str(bad), "--frames", "5", "--out", str(existing), *FAST)
    assert r.returncode == 2 and list(existing.iterdir()) == []  # a folder that was there stays, empty
    good = cave("run", "--frames", "5", "--out", str(out), *FAST, timeout=240)
    assert good.returncode == 0, good.stderr


def test_a_run_whose_walls_fail_before_any_frame_leaves_nothing(tmp_path):
    bad_mesh = tmp_path / "bad.obj"
    bad_mesh.write_text("v x y z\nf 1 2 3\n")  # a file the loader takes, a mesh no wall can read
    config = tmp_path / "walls.yaml"
    config.write_text(default_config_path().read_text().replace("builtin:beads", str(bad_mesh))
                      .replace("log: demo_tracklog.jsonl", f"log: {ROOT / 'config' / 'demo_tracklog.jsonl'}"))
    out = tmp_path / "out"
    r = cave("run", "--config", str(config), "--frames", "5", "--out", str(out), *FAST, timeout=240)
    assert r.returncode == 1, r.stderr
    assert r.stdout == ""  # no summary of nothing
    errors = [x for x in r.stderr.splitlines() if x.startswith("error: ")]
    assert len(errors) == 4 and all("bad.obj" in x for x in errors[:-1]), r.stderr
    assert errors[-1].startswith(f"error: no frame was drawn: nothing is kept in {out} (the children's logs: ")
    kept = Path(errors[-1].rsplit(": ", 1)[1].rstrip(")"))
    for line in errors[:-1]:  # each names its log where it now is, outside --out
        named = Path(line.rsplit("(log: ", 1)[1].rstrip(")"))
        assert named.parent == kept and "bad.obj" in named.read_text()
    assert not out.exists()
    shutil.rmtree(kept.parent)


def test_an_overwrite_that_draws_nothing_gives_the_previous_run_back(tmp_path):
    out = tmp_path / "out"
    first = cave("run", "--frames", "5", "--out", str(out), *FAST, timeout=240)
    assert first.returncode == 0, first.stderr
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    bad_mesh = tmp_path / "bad.obj"
    bad_mesh.write_text("v x y z\nf 1 2 3\n")
    config = tmp_path / "walls.yaml"
    config.write_text(default_config_path().read_text().replace("builtin:beads", str(bad_mesh))
                      .replace("log: demo_tracklog.jsonl", f"log: {ROOT / 'config' / 'demo_tracklog.jsonl'}"))
    r = cave("run", "--config", str(config), "--overwrite", "--frames", "5", "--out", str(out), *FAST, timeout=240)
    assert r.returncode == 1 and "the previous run's outputs are back" in r.stderr, r.stderr
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before  # the good run is not lost to one that drew nothing
    again = cave("run", "--frames", "5", "--overwrite", "--out", str(out), *FAST, timeout=240)
    assert again.returncode == 0 and sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [
        ".cave-run", ".lock"], again.stderr


# ------------------------------------------------------------------ 15: Ctrl-C while the report is written
def test_a_second_ctrl_c_during_the_report_leaves_it_whole_or_absent(procs, tmp_path):
    out = tmp_path / "out"
    run = procs("run", "--frames", "400", "--every", "1", "--speed", "2", "--resolution", "96x80",
                "--out", str(out))  # fmt: skip
    run.expect(r"cave run: [1-9]\d* frames", timeout=240)  # frames were written: a report to make
    run.p.send_signal(signal.SIGINT)
    run.expect(r"cave run: writing the report", timeout=120)
    run.p.send_signal(signal.SIGINT)
    assert run.wait(120) == 130, run.text
    present = {name: (out / name).exists() for name in REPORT}
    assert not (out / ".report.part").exists()
    assert all(present.values()) or not any(present.values()), present
    if not any(present.values()):
        assert "report abandoned" in run.text, run.text
    assert (out / "frames").is_dir() and (out / "logs").is_dir()  # what the walls drew stays


def test_the_first_ctrl_c_says_what_it_does_and_the_report_is_whole(procs, tmp_path):
    out = tmp_path / "out"
    run = procs("run", "--frames", "400", "--every", "5", "--speed", "2", "--resolution", "96x80",
                "--out", str(out))  # fmt: skip
    run.expect(r"cave run: [1-9]\d* frames", timeout=240)
    run.p.send_signal(signal.SIGINT)
    run.expect(r"cave run: stopping every child", timeout=60)
    line = run.expect(r"cave run: writing the report", timeout=120)
    assert "previews" in line and "Ctrl-C again" in line, line
    assert run.wait(240) == 130, run.text
    assert all((out / name).exists() for name in REPORT)
    stats = json.loads((out / "stats.json").read_text())
    assert stats["frames"] > 0
    assert len(list((out / "preview").iterdir())) == len(list((out / "frames" / "front").glob("*_left.png")))


# ------------------------------------------------------------------ 18: --app-option
def test_app_options_reach_the_application_on_the_master_and_every_wall(tmp_path):
    out = tmp_path / "out"
    r = cave("run", "--app", "tests.integration.apps:EventLog", "--app-option", f"out={tmp_path}",
             "--app-option", "every=5", "--frames", "30", "--every", "100", "--out", str(out), *FAST,
             timeout=240)  # fmt: skip
    assert r.returncode == 0, r.stderr
    for wall in ("left", "front", "right"):
        rows = jsonl(tmp_path / f"app_{wall}.jsonl")  # the walls got out=
        sent = [e[4]["from_frame"] for row in rows for e in row["events"]]
        assert sent and all(f % 5 == 0 for f in sent), (wall, sent)  # the master got every=5
        assert len(sent) == len(set(sent)) == 30 // 5


@pytest.mark.parametrize("command", [("run",), ("sim",), ("master",), ("wall", "front"), ("view", "--viewer", "x")])
def test_every_command_with_app_takes_app_option_and_refuses_a_malformed_one(command, tmp_path):
    help_text = cave(*command, "--help").stdout
    assert "--app-option KEY=VALUE" in help_text
    r = cave(*command, "--app-option", "novalue", "--out" if command == ("run",) else "--config",
             str(tmp_path / "o") if command == ("run",) else str(default_config_path()))  # fmt: skip
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert "argument --app-option: expected KEY=VALUE" in lines[-1] and "'novalue'" in lines[-1], lines
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ 19: cave pattern's progress
def test_pattern_all_prints_progress_with_an_estimate(tmp_path):
    r = cave("pattern", "--kind", "all", "--out", str(tmp_path / "p"), "--config", str(ROOT / "config" / "walls.yaml"),
             timeout=scaled(600))  # fmt: skip
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.startswith("cave pattern:")]
    assert lines[0].startswith("cave pattern: 3 walls x 6 kinds")
    steps = [x for x in lines if " done (" in x]
    assert len(steps) == 18 and steps[-1].startswith("cave pattern: right ramps done (18 of 18)")
    assert all(" s left" in x for x in steps[:-1]) and "0 s left" in steps[-1]
    assert len(r.stdout.splitlines()) == len(list((tmp_path / "p").iterdir()))
