"""DTrack over localhost UDP: a receiver that nothing ends (issue 10).

A receiver with no sender for 3 s (on a fake clock, so no time is slept) keeps returning [] with
status "waiting", then tracks once the emulator sends; pauses, garbage and occlusion become
status, counts and held poses, never exceptions. Real-time waits are bounded loops on reads
that fail the test at their deadline.
"""

from __future__ import annotations

import json
import logging
import sys
import time

import pytest

from tests.integration.helpers import ROOT, cave, cluster_config
from tests.timing import scaled
from tracking.dtrack import FLYSTICK_BASE, DTrackReceiver
from tracking.dtrack_emulator import DTrackEmulator
from tracking.sources import RecordSource

ROLES = {1: "head", FLYSTICK_BASE + 1: "wand"}


class FakeClock:
    def __init__(self, t: float = 500.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def read_until(read, done, timeout: float = 5.0) -> list:
    """Call ``read()`` (each call blocks at most ~50 ms) until ``done(items)`` or fail."""
    got: list = []
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline:
        got += read()
        if done(got):
            return got
    pytest.fail(f"condition not met within {timeout} s; got {len(got)} items")


def drain(rx: DTrackReceiver, timeout: float = 2.0) -> None:
    """Read until one read of 0.1 s brings nothing (a datagram in flight has arrived), or fail."""
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline:
        if rx.read(0.1) == []:
            return
    pytest.fail("the paused sender kept sending")


@pytest.fixture
def link():
    clock = FakeClock()
    rx = DTrackReceiver(0, host="127.0.0.1", clock=clock, silent_warn_s=2.0)
    emulators: list[DTrackEmulator] = []

    def emulator(**kw) -> DTrackEmulator:
        emu = DTrackEmulator(rx.port, rate_hz=kw.pop("rate_hz", 200.0), **kw)
        emulators.append(emu)
        return emu

    yield rx, clock, emulator
    for emu in emulators:
        emu.stop()
    rx.close()


def test_no_sender_for_3_s_then_a_sender(link, caplog):
    rx, clock, emulator = link
    source = RecordSource(rx, ROLES)
    with caplog.at_level(logging.WARNING, "cave.tracking"):
        for k in range(24):  # 3 s without a sender, zero and short timeouts alike
            clock.t += 0.125
            assert source.read(0.0 if k % 2 else 0.002) == []
            assert rx.status == "waiting"
        assert [m for m in caplog.messages if "no data" in m] == [
            f"DTrack UDP 127.0.0.1:{rx.port}: no data for 2.0 s"
        ]
        emulator().start()
        got = read_until(lambda: source.read(0.05), lambda g: sum(s.sensor == "head" for s in g) >= 5)
        assert rx.status == "running" and rx.socket_errors == 0 and rx.bad_datagrams == 0
        assert {s.sensor for s in got} == {"head", "wand", "station1002"}  # and the 3d marker
        head = [s for s in got if s.sensor == "head"][-1]
        assert 1.0 < head.pos[1] < 2.0  # the demo head is at standing height
        assert len([m for m in caplog.messages if "data again" in m]) == 1


def test_a_sender_that_pauses_is_lost_then_running_again(link, caplog):
    rx, clock, emulator = link
    emu = emulator().start()
    read_until(lambda: rx.read(0.05), lambda g: len(g) >= 3)
    emu.pause()
    drain(rx)
    got_after_pause = rx.read(0.1)
    with caplog.at_level(logging.WARNING, "cave.tracking"):
        clock.t += 2.5
        assert rx.read(0.0) == got_after_pause == [] and rx.status == "lost"
        emu.resume()
        read_until(lambda: rx.read(0.05), lambda g: len(g) >= 3)
        assert rx.status == "running"
    assert [m for m in caplog.messages if "no data" in m or "data again" in m] == [
        f"DTrack UDP 127.0.0.1:{rx.port}: no data for 2.5 s",
        f"DTrack UDP 127.0.0.1:{rx.port}: data again after 2.5 s",
    ]


def test_garbage_between_datagrams_is_counted_and_tracking_goes_on(link):
    rx, clock, emulator = link
    emu = emulator(garbage_every=3)
    emu.send_garbage(b"6df2 1 1 [0 1.00 -32 1][1 2 3][1 0 0 0 1 0 0 0 1][]\n")  # the 52 bytes
    emu.send_garbage(b"fr 1\n6d 1 [1e60 1.0][1 2 3][1 0 0 0 1 0 0 0 1]\n")
    emu.start()
    got = read_until(
        lambda: rx.read(0.05), lambda g: sum(r.station == 1 for _, r in g) >= 20 and rx.bad_datagrams >= 8
    )
    assert rx.status == "running" and rx.dropped >= 2 and rx.problems.total >= 8
    assert all(r.station in ROLES or r.station > 1000 for _, r in got)


def test_flystick_release_during_occlusion_arrives_with_the_held_pose(link):
    rx, clock, emulator = link
    emu = emulator()
    emu.buttons_override = 1
    emu.start()
    pressed = read_until(
        lambda: [r for _, r in rx.read(0.05) if r.station == FLYSTICK_BASE + 1], lambda g: len(g) >= 3
    )
    assert all(r.buttons == 1 and r.pose_valid for r in pressed)
    emu.occluded = True
    emu.buttons_override = 0
    released = read_until(
        lambda: [r for _, r in rx.read(0.05) if r.station == FLYSTICK_BASE + 1 and not r.pose_valid],
        lambda g: len(g) >= 3,
    )
    last_good = [r for r in pressed if r.pose_valid][-1]
    assert released[-1].buttons == 0
    assert all(r.pos == released[0].pos for r in released)  # held, not moving, not the origin
    assert released[0].pos != (0.0, 0.0, 0.0) and abs(released[0].pos[1] - last_good.pos[1]) < 0.2


def test_old_6df_flystick_over_the_link(link):
    rx, clock, emulator = link
    emulator(old_flystick=True).start()
    got = read_until(lambda: rx.read(0.05), lambda g: sum(r.station == FLYSTICK_BASE + 1 for _, r in g) >= 3)
    assert all(len(r.axes) == 2 for _, r in got if r.station == FLYSTICK_BASE + 1)


def test_the_emulator_command_line(link):
    import subprocess

    rx, clock, _ = link
    proc = subprocess.Popen(
        [sys.executable, "-m", "tracking.dtrack_emulator", "--port", str(rx.port), "--rate", "100",
         "--duration", "30", "--garbage-every", "4"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        read_until(lambda: rx.read(0.05), lambda g: len(g) >= 10 and rx.bad_datagrams >= 1, timeout=scaled(15.0))
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=scaled(10))
    assert "sending to udp://127.0.0.1" in out and "Traceback" not in err


def test_cave_track_survives_a_late_sender_and_garbage(tmp_path):
    """End to end: ``cave track --source dtrack`` with nothing for 3 s, then a sender whose
    first datagrams are the ones that ended it before (IndexError, an id of 1e60)."""
    from cluster.sockets import free_port

    port = free_port()  # a TCP probe; UDP on the same number is as free in practice
    config = cluster_config(
        tmp_path, tracking={"sensors": {"head": 1, "wand": FLYSTICK_BASE + 1}, "silent_warn_s": 1.0}
    )
    record = tmp_path / "rec.jsonl"
    killers = (
        b"6df2 1 1 [0 1.00 -32 1][1 2 3][1 0 0 0 1 0 0 0 1][]\n",  # 52 bytes: IndexError
        b"fr 1\n6d 1 [1e60 1.0][1 2 3][1 0 0 0 1 0 0 0 1]\n",  # a station no SAMPLE can carry
        b"fr 2\n6d 2 [0 1.0][100 1600 0][1 0 0 0 1 0 0 0 1] [1 1.0][nan 0 0][1 0 0 0 1 0 0 0 1]\n",
        bytes(range(256)),
    )
    emu = DTrackEmulator(port, rate_hz=100.0, start_after_s=3.0, garbage_every=5, garbage_pool=killers)
    emu.start()
    try:
        result = cave("track", "--config", str(config), "--source", "dtrack", "--port", str(port),
                      "--duration", "5", "--record", str(record), "--publish", f"tcp://127.0.0.1:{free_port()}",
                      timeout=scaled(30))  # fmt: skip
    finally:
        emu.stop()
    assert result.returncode == 0, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    assert "no data for" in result.stderr  # the 3 s without a sender were noticed
    lines = [json.loads(x) for x in record.read_text().splitlines()[1:] if x.strip()]
    assert sum(1 for x in lines if x.get("sensor") == "head") >= 50
