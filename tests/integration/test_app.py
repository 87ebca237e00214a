"""The application API across real processes: a master and three walls over 127.0.0.1.

Every wall must see every event in the same frame (the FRAME carries them), the state that
the master's update set for that frame, and a payload over the limit must be one clear line
while the walls keep the last state that fitted.
"""

from __future__ import annotations

import json
import math

from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import TrackLogWriter
from tests.integration.helpers import cluster_config, jsonl
from tests.timing import scaled

WALLS = ("left", "front", "right")
APP = "tests.integration.apps:EventLog"


def press_log(path, seconds=3.0, rate=60.0, presses=((0.5, 0.7), (1.2, 1.25), (2.0, 2.4))):
    """A still head and a wand that presses button 1 in the given (down, up) intervals."""
    with TrackLogWriter(path) as w:
        for k in range(int(seconds * rate)):
            t = k / rate
            down = any(a <= t < b for a, b in presses)
            w.write(TrackerSample(t, "head", (0.0, 1.65, 0.2), (0.0, 0.0, 0.0, 1.0)))
            w.write(TrackerSample(t, "wand", (0.2, 1.2, -0.2), (0.0, 0.0, 0.0, 1.0), 2 if down else 0,
                                  (math.sin(t), 0.0)))
    return path


def run_cluster(procs, tmp_path, frames=150, **options):
    log = press_log(tmp_path / "presses.jsonl")
    config = cluster_config(tmp_path, app={"name": APP, "options": {"out": str(tmp_path), **options}},
                            tracking={"log": str(log)})
    walls = [procs("wall", n, "--config", str(config), "--renderer", "null", "--exit-on-bye") for n in WALLS]
    master = procs("master", "--config", str(config), "--frames", str(frames), "--wait-walls", f"{scaled(20):.1f}",
                   "--summary", str(tmp_path / "summary.json"))  # fmt: skip
    assert master.wait(scaled(90)) == 0, master.text
    for w in walls:
        assert w.wait(scaled(30)) == 0, w.text
    rows = {n: [r for r in jsonl(tmp_path / f"app_{n}.jsonl") if r["frame"] >= 0] for n in WALLS}
    return rows, master


def test_every_wall_sees_every_event_in_the_same_frame(procs, tmp_path):
    rows, master = run_cluster(procs, tmp_path)
    by_frame = {n: {r["frame"]: r for r in rows[n]} for n in WALLS}
    common = set.intersection(*(set(v) for v in by_frame.values()))
    assert len(common) >= 140
    assert len({by_frame["left"][f]["seed"] for f in common}) == len(common)  # a seed per frame
    assert sum(by_frame["left"][f]["dt"] > 0 for f in common) >= 100  # the replayed log's 60 Hz steps
    for f in sorted(common):
        first = by_frame["left"][f]
        assert by_frame["front"][f] == first == by_frame["right"][f], f"frame {f} differs between walls"
        assert first["state"]["count"] == f + 1  # the update of frame f set this frame's state
        # the master's dt and random draws, the same bits on every wall (issue 24)
        assert first["dt"] == first["state"]["dt"] and first["noise"] == first["state"]["noise"]
    events = [e for r in rows["front"] for e in r["events"]]
    seqs = [e[0] for e in events]
    assert seqs == sorted(seqs) and len(seqs) == len(set(seqs))  # each once, in order
    messages = [e for e in events if e[1] == "message"]
    assert [m[4]["from_frame"] for m in messages] == [f for f in range(150) if f % 7 == 0 and f in common]
    assert all(m[3] == m[4]["from_frame"] for m in messages)  # delivered in the frame that sent it
    presses = [e for e in events if e[1] == "press"]
    assert [p[2] for p in presses] == [1, 1, 1]  # wand button 1, three presses in the log
    assert any(e[1] == "axis" for e in events)


def test_a_payload_over_the_limit_is_one_line_and_the_walls_keep_the_last_good_state(procs, tmp_path):
    rows, master = run_cluster(procs, tmp_path, frames=60, blob_at=40, blob_bytes=200000)
    lines = [line for line in master.text.splitlines() if "exceeds app.max_payload_bytes" in line]
    assert lines and "application 'EventLog'" in lines[0] and "frame 40" in lines[0] and "state.blob" in lines[0]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["app"] == "EventLog" and summary["app_payload_errors"] == 20
    front = {r["frame"]: r for r in rows["front"]}
    assert front[39]["state"]["count"] == 40
    assert all(front[f]["state"]["count"] == 40 for f in range(40, 60) if f in front)  # the last state that fitted


def test_cave_run_reports_the_applications_failures_on_both_sides(tmp_path):
    from tests.integration.helpers import cave

    out = tmp_path / "out"
    r = cave("run", "--app", "tests.integration.apps:Clumsy", "--frames", "30", "--every", "100",
             "--resolution", "64x48", "--out", str(out), timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr
    line = next(x for x in r.stdout.splitlines() if x.strip().startswith("application"))
    assert "Clumsy: master 25 errors (update 25)" in line, line
    stats = json.loads((out / "stats.json").read_text())["application"]
    assert stats["master_errors"] == 25 and stats["problems"] > 25
    for wall in ("left", "front", "right"):
        drawn = stats["walls"][wall]["by_callback"]["draw"]
        assert drawn >= 60 and f"{wall} {stats['walls'][wall]['errors']} errors (draw {drawn})" in line
    assert "draw bug" in (out / "logs" / "wall_front.log").read_text()
