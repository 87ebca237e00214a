"""cave run's launch plan (pure): the run config and every child's command line."""

from __future__ import annotations

from pathlib import Path

import yaml

from cave.config import dump_config, load_config, parse_config
from tools.launch import ANY_PORT, RUN_BARRIER_MS, RunOptions, plan, run_config


def test_run_config_relaxes_the_barrier_offscreen_and_overrides_stereo(default_config_path, tmp_path):
    c = load_config(default_config_path)
    r = run_config(c, RunOptions(out=tmp_path, stereo="side_by_side", log="x.jsonl"))
    assert (r.cluster.master, r.cluster.ready) == ANY_PORT
    assert r.cluster.barrier_timeout_ms == RUN_BARRIER_MS and c.cluster.barrier_timeout_ms < RUN_BARRIER_MS
    assert {w.stereo for w in r.walls} == {"side_by_side"} and r.tracking.log == str(Path("x.jsonl").resolve())
    windowed = run_config(c, RunOptions(out=tmp_path, window=True))
    assert windowed.cluster.barrier_timeout_ms == c.cluster.barrier_timeout_ms and windowed.walls == c.walls
    # what cave run writes is what the children read: the same configuration
    back = parse_config(yaml.safe_load(dump_config(r)), base=tmp_path)
    assert back.walls == r.walls and back.cluster == r.cluster and back.tracking == r.tracking
    assert back.scene == r.scene


def test_plan_starts_a_wall_per_configured_wall_and_the_master_reports_its_ports(default_config_path, tmp_path):
    c = load_config(default_config_path)
    o = RunOptions(out=tmp_path, frames=50, renderer="gl")
    p = plan(c, tmp_path / "run_config.yaml", o)
    assert [ch.name for ch in p.children] == [f"wall {w.name}" for w in c.walls]
    front = p.children[1].argv
    assert front[:2] == ("wall", "front") and "--headless" in front and front[front.index("--resolution") + 1] == "480x384"
    m = p.master.argv
    assert m[0] == "master" and m[m.index("--endpoints") + 1] == str(tmp_path / "logs" / "endpoints.json")
    assert m[m.index("--frames") + 1] == "50" and m[m.index("--source") + 1] == "replay"
    with_server = plan(c, tmp_path / "r.yaml", o, server="tcp://127.0.0.1:6000")
    assert with_server.children[-1].name == "tracking server"
    assert with_server.master.argv[with_server.master.argv.index("--source") + 1] == "server"
    windows = plan(c, tmp_path / "r.yaml", RunOptions(out=tmp_path, window=True, resolution="300x200"))
    xs = [ch.argv[ch.argv.index("--window-at") + 1] for ch in windows.children]
    assert xs == ["20,40", "336,40", "652,40"]  # side by side, 16 px apart
