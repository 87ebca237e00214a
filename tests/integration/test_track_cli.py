"""``cave track`` as a real process: replay -> publish + record, a FASTRAK on a pty, bad input."""

import json
import subprocess
import sys
from pathlib import Path

import zmq

from cave.geometry.samples import TrackerSample
from cave.wire.protocol import decode
from cave.wire.tracklog import read_log
from tests.integration.helpers import ROOT, cave, free_port
from tests.timing import scaled
from tracking.emulator import Emulator

DEMO = str(ROOT / "config" / "demo_tracklog.jsonl")


def test_replay_publishes_and_records(tmp_path):
    port = free_port()
    ctx = zmq.Context()
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.setsockopt(zmq.LINGER, 0)
    sub.connect(f"tcp://127.0.0.1:{port}")
    out = tmp_path / "out.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "track", "--source", "replay", "--log", DEMO, "--speed", "2",
         "--publish", f"tcp://127.0.0.1:{port}", "--record", str(out), "--count", "400"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    received = []
    poller = zmq.Poller()
    poller.register(sub, zmq.POLLIN)
    while len(received) < 50 and poller.poll(5000):
        received.append(decode(sub.recv()).body)
    _, err = proc.communicate(timeout=scaled(30))
    sub.close()
    ctx.term()
    assert proc.returncode == 0, err
    assert len(received) == 50 and all(isinstance(s, TrackerSample) for s in received)
    samples, problems = read_log(out)
    assert len(samples) == 400 and problems.lines == []
    original, _ = read_log(DEMO)
    assert [s.sensor for s in samples] == [s.sensor for s in original[:400]]
    assert samples[10].pos == original[10].pos  # CAVE-frame log, identity calibration
    assert samples[-1].t - samples[0].t < (original[399].t - original[0].t)  # twice as fast


def test_fastrak_on_a_pty_records_ten_samples(tmp_path):
    emu = Emulator("fastrak")
    out = tmp_path / "ten.jsonl"
    try:
        r = cave("track", "--source", "fastrak", "--port", emu.path, "--record", str(out), "--count", "10")
    finally:
        emu.close()
    assert r.returncode == 0, r.stderr
    samples, problems = read_log(out)
    assert len(samples) == 10 and {s.sensor for s in samples} == {"head", "wand"}
    assert json.loads(out.read_text().splitlines()[0])["source"] == "fastrak"


def test_a_missing_port_is_waited_for_and_a_bad_address_is_one_clear_line():
    r = cave("track", "--source", "fastrak", "--port", "/dev/does-not-exist", "--count", "1", "--duration", "1.5")
    assert r.returncode == 1 and "Traceback" not in r.stderr  # waited the whole time, did not die
    waiting = [line for line in r.stderr.splitlines() if "waiting for it" in line]
    assert len(waiting) == 1 and "/dev/does-not-exist" in waiting[0]
    assert "stopped after 0 of 1 samples" in r.stderr
    r = cave("track", "--source", "fastrak", "--port", "nosuchscheme://x", "--count", "1")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "nosuchscheme://x" in errors[0]


def test_malformed_log_lines_are_reported_not_fatal(tmp_path):
    log = tmp_path / "bad.jsonl"
    lines = Path(DEMO).read_text().splitlines()[:21]
    lines[5] = '{"t": oops'
    log.write_text("\n".join(lines) + "\n" + '{"t": 9.0, "sensor": "he')
    out = tmp_path / "o.jsonl"
    r = cave("track", "--source", "replay", "--log", str(log), "--speed", "0", "--record", str(out))
    assert r.returncode == 0, r.stderr
    assert "bad.jsonl:6: invalid JSON" in r.stderr and "bad.jsonl:22: torn last line" in r.stderr
    assert len(read_log(out)[0]) == 19
    r = cave("track", "--source", "replay", "--log", str(tmp_path / "none.jsonl"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "cannot read" in r.stderr


def test_master_replays_past_every_bad_line_and_reports_them_like_track(tmp_path):
    from tests.integration.helpers import cluster_config

    lines = Path(DEMO).read_bytes().splitlines()[:241]
    bad = [b'{"t": 0.5, "sensor": "head", "pos": [0, 1, 0], "axes": 0}',
           b'{"t": 1' + b"0" * 400 + b', "sensor": "head", "pos": [0, 1, 0]}', b"[" * 4000 + b"]" * 4000,
           b'{"t": 0.5, "sensor": "head", "pos": [NaN, 1, 0]}', b"\xff\xfe not utf-8", b'{"t": oops']  # fmt: skip
    log = tmp_path / "bad.jsonl"
    log.write_bytes(b"\n".join([lines[0], *lines[1:4], *bad, *lines[4:]]) + b"\n")  # bad lines 5..10
    config = cluster_config(tmp_path)
    summary = tmp_path / "summary.json"
    r = cave("master", "--config", str(config), "--log", str(log), "--speed", "0", "--duration", "20",
             "--summary", str(summary))  # fmt: skip
    assert r.returncode == 0, r.stderr
    for number in range(5, 10):
        assert r.stderr.count(f"bad.jsonl:{number}: ") == 2, number  # once as it happens, once at the end
    assert "bad.jsonl:10: " not in r.stderr and "counting them" in r.stderr  # the sixth is counted
    assert "bad.jsonl:5: invalid sample" in r.stderr and "bad.jsonl:9: not UTF-8 text" in r.stderr
    assert "... and 1 more tracking problems (6 in all)" in r.stderr
    t = cave("track", "--source", "replay", "--log", str(log), "--speed", "0")
    assert t.returncode == 0 and "... and 1 more tracking problems (6 in all)" in t.stderr
    for number in range(5, 10):
        assert t.stderr.count(f"bad.jsonl:{number}: ") == 2
