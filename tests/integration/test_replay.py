"""Whole-session record and replay: ``cave run --record-session``, then ``cave replay``.

The session is recorded once (20 frames of the bundled CAVE from the demo log, headless,
160x128, msaa 0, every frame written); then it is replayed into images (which must equal, byte
for byte, the PNGs the walls of ``cave run`` wrote) and to real ``cave wall`` processes (whose
READY digests must equal the recorded ones; a wall whose scene differs must be caught).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from cave.wire.protocol import BYE, FRAME, READY, SESSION_OVER, SWAP, encode
from cave.wire.session import read_session
from tests.integration.helpers import Proc, cave, cluster_config
from tests.timing import scaled
from tools.cli import main as cave_main

# one xdist worker for the whole file: its module fixture (a whole recorded run) is made once
pytestmark = [pytest.mark.gl, pytest.mark.xdist_group("replay")]
FRAMES = 20
WALLS = ("left", "front", "right")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    base = tmp_path_factory.mktemp("session")
    out, session = base / "run", base / "session.jsonl"
    r = cave("run", "--frames", str(FRAMES), "--every", "1", "--resolution", "160x128", "--msaa", "0",
             "--out", str(out), "--record-session", str(session), timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    return out, session


def pngs(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*.png"))}


def test_the_session_holds_every_message_the_master_published(recorded):
    out, session = recorded
    head, records, problems = read_session(session)
    assert problems.total == 0, problems.lines
    assert head["format"] == "cave-session" and len(yaml.safe_load(head["config_yaml"])["walls"]) == 3
    for r in records:
        assert encode(r.message) == r.data  # every message decodes to exactly its bytes
    published = [r for r in records if not r.incoming]
    frames = [r.message for r in published if r.message.kind == FRAME]
    assert [m.frame for m in frames] == list(range(FRAMES))
    assert [r.message.frame for r in published if r.message.kind == SWAP] == list(range(FRAMES))
    assert published[-1].message.kind == BYE and published[-1].message.flags & SESSION_OVER
    ready = [r.message for r in records if r.incoming and r.message.kind == READY]
    assert sorted((m.frame, m.body.name) for m in ready) == sorted((k, w) for k in range(FRAMES) for w in WALLS)
    # the recorded FRAMEs are the ones the master published: its own statistics of each frame agree
    rows = [json.loads(line) for line in (out / "logs" / "frames.jsonl").read_text().splitlines() if line.strip()]
    rows = [row for row in rows if "frame" in row]
    assert len(rows) == FRAMES
    for m, row in zip(frames, rows):
        assert m.frame == row["frame"] and m.send_time == pytest.approx(row["publish_t"], abs=1e-6)
        assert [o.suppressed for o in m.body.objects] == [o["suppressed"] for o in row["objects"]]
        assert [round(o.omega, 4) for o in m.body.objects] == [o["omega"] for o in row["objects"]]
    t = [r.t for r in published if r.message.kind == FRAME]
    assert all(b > a for a, b in zip(t, t[1:]))


def test_replayed_images_equal_the_images_of_the_run_byte_for_byte(recorded, tmp_path):
    out, session = recorded
    r = cave("replay", str(session), "--render", str(tmp_path / "replay"), "--resolution", "160x128", "--msaa", "0",
             timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    assert f"{FRAMES} frames drawn for 3 walls" in r.stdout
    assert "replay: drawn 20/20 frames (100 %)" in r.stderr  # progress
    ran, replayed = pngs(out / "frames"), pngs(tmp_path / "replay" / "frames")
    assert len(ran) == FRAMES * 3 * 2 and set(replayed) == set(ran)
    differ = [name for name in ran if ran[name] != replayed[name]]
    assert differ == []
    assert pngs(out / "preview") == pngs(tmp_path / "replay" / "preview")


def test_every_walls_and_video(recorded, tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out, session = recorded
    video = tmp_path / "s.mp4"
    r = cave("replay", str(session), "--render", str(tmp_path / "r"), "--resolution", "160x128", "--msaa", "0",
             "--every", "5", "--walls", "front", "--video", str(video), timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    got = pngs(tmp_path / "r" / "frames")
    want = {f"front/frame{k:06d}_{eye}.png" for k in (0, 5, 10, 15) for eye in ("left", "right")}
    assert set(got) == want
    assert all(got[name] == (out / "frames" / name).read_bytes() for name in want)
    frames, _ = ffmpeg.count_frames_and_secs(str(video))
    assert frames == 4


def test_a_missing_video_encoder_is_one_line(recorded, tmp_path, capsys, monkeypatch):
    import sys

    _, session = recorded
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    rc = cave_main(["replay", str(session), "--render", str(tmp_path / "r"), "--video", str(tmp_path / "v.mp4")])
    text = capsys.readouterr().err
    errors = [line for line in text.splitlines() if "error:" in line]
    assert rc == 2 and len(errors) == 1 and "imageio-ffmpeg" in errors[0] and "Traceback" not in text
    assert not (tmp_path / "r" / "frames").exists()  # refused before drawing anything


def test_a_session_with_bad_lines_replays_the_good_ones(recorded, tmp_path):
    _, session = recorded
    lines = session.read_bytes().splitlines(keepends=True)
    broken = tmp_path / "broken.jsonl"
    frame_lines = [k for k, line in enumerate(lines) if k and json.loads(line).get("in") is None][:3]
    lines[frame_lines[1]] = b'{"t": 0.5, "m": "not base64!"}\n'  # the first published HELLO heartbeat or FRAME
    broken.write_bytes(b"".join(lines) + b'{"t": 99, "m": "Q0FW')  # and a torn tail
    r = cave("replay", str(broken), "--render", str(tmp_path / "r"), "--resolution", "32x24", "--msaa", "0",
             "--walls", "front", timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"{broken}:{frame_lines[1] + 1}: bad base64" in r.stderr and "torn last line" in r.stderr


def _walls(config: Path, tmp_path: Path, gl_front: bool) -> list[Proc]:
    procs = []
    for w in WALLS:
        args = ["wall", w, "--config", str(config), "--exit-on-bye", "--presented", str(tmp_path / f"presented_{w}.jsonl")]
        if gl_front and w == "front":
            args += ["--headless", "--resolution", "160x128", "--msaa", "0", "--out", str(tmp_path / "frames")]
        else:
            args += ["--renderer", "null"]
        procs.append(Proc(*args))
    return procs


def _replay_to(walls_config: Path, session: Path, tmp_path: Path, gl_front: bool):
    procs = _walls(walls_config, tmp_path, gl_front)
    try:
        summary = tmp_path / "summary.json"
        r = cave("replay", str(session), "--config", str(walls_config), "--wait-walls", "120", "--summary",
                 str(summary), timeout=scaled(300))  # fmt: skip
        for p in procs:
            assert p.wait(scaled(60)) == 0
    finally:
        for p in procs:
            p.kill()  # only one that is still running (after a failure)
    return r, json.loads(summary.read_text())


def test_replayed_to_walls_they_answer_the_recorded_digests_and_show_the_same_images(recorded, tmp_path):
    out, session = recorded
    config = cluster_config(tmp_path, cluster={"barrier_timeout_ms": 10000})
    r, s = _replay_to(config, session, tmp_path, gl_front=True)
    assert r.returncode == 0, r.stderr + r.stdout
    assert s["frames"] == FRAMES and s["ready_differ"] == 0 and s["divergences"] == 0
    assert s["ready_compared"] == FRAMES * 3 and s["frames_compared"] == FRAMES and s["late"] == {}
    assert s["timing_error_ms"] < 1000 * 0.5  # each FRAME near its recorded time (a loaded machine may lag)
    for w in WALLS:
        rows = [json.loads(x) for x in (tmp_path / f"presented_{w}.jsonl").read_text().splitlines()]
        assert [row["frame"] for row in rows if "frame" in row] == list(range(FRAMES))
    ran, shown = pngs(out / "frames" / "front"), pngs(tmp_path / "frames" / "front")
    assert set(shown) == set(ran) and all(shown[k] == ran[k] for k in ran)  # the wall drew what the run drew


def test_a_wall_that_shows_something_else_is_reported(recorded, tmp_path):
    _, session = recorded
    config = cluster_config(tmp_path, cluster={"barrier_timeout_ms": 10000}, highlight={"neighbour_rings": 2})
    r, s = _replay_to(config, session, tmp_path, gl_front=False)
    assert r.returncode == 1, r.stderr + r.stdout
    assert s["ready_differ"] > 0 and s["differences"][0].startswith("frame ")
    errors = [line for line in r.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1 and "differ from the recording" in errors[0]


def test_a_cave_run_session_to_walls_without_their_config_is_one_line(recorded, capsys):
    from tools.replay import main

    _, session = recorded
    assert main([str(session), "--wait-walls", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "ports the system chose" in err and "--config" in err


def test_replayed_images_equal_the_run_s_when_walls_yaml_sets_msaa(tmp_path):
    """walls.yaml's render.msaa: cave run's walls use it as given, and so does cave replay
    --render by default (one MSAA policy: wall_node.host; issue 21.11)."""
    config = cluster_config(tmp_path, render={"msaa": 2})
    out, session = tmp_path / "run", tmp_path / "session.jsonl"
    r = cave("run", "--config", str(config), "--frames", "3", "--every", "1", "--resolution", "48x40",
             "--out", str(out), "--record-session", str(session), timeout=scaled(300))  # fmt: skip
    assert r.returncode == 0, r.stderr + r.stdout
    r = cave("replay", str(session), "--render", str(tmp_path / "replay"), "--resolution", "48x40", timeout=scaled(300))
    assert r.returncode == 0, r.stderr + r.stdout
    ran, replayed = pngs(out / "frames"), pngs(tmp_path / "replay" / "frames")
    assert len(ran) == 3 * 3 * 2 and set(replayed) == set(ran)
    assert [name for name in ran if ran[name] != replayed[name]] == []
