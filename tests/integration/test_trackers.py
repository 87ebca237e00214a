"""Real pseudo-terminals with an emulated device, real UDP and TCP on 127.0.0.1."""

import os
import socket
import threading

import numpy as np
import pytest

from tests.integration.helpers import read_until, read_until_true
from tests.timing import scaled
from tracking.dtrack import DTrackReceiver
from tracking.emulator import Emulator
from tracking.serial_driver import SerialTracker
from tracking.sources import RecordSource
from tracking.vrpn import (
    POS_QUAT_TYPE,
    SENDER_DESCRIPTION,
    TYPE_DESCRIPTION,
    VrpnConnection,
    cookie,
    encode_description,
    encode_pos_quat,
)


@pytest.fixture
def emulators():
    made = []

    def make(*args, **kw):
        e = Emulator(*args, **kw)
        made.append(e)
        return e

    yield make
    for e in made:
        e.close()


@pytest.mark.parametrize(
    "protocol,binary", [("fastrak", True), ("fastrak", False), ("isense", True), ("flock", True)]
)
def test_driver_initialises_and_streams_over_a_pty(emulators, protocol, binary):
    emu = emulators(protocol)
    d = SerialTracker(emu.path, protocol, binary=binary)
    d.open()
    got = read_until(d, 40)
    d.close()
    assert len(got) >= 40 and d.stats.resyncs == 0
    assert {s.sensor for s in got} == {"head", "wand"}
    head = [s for s in got if s.sensor == "head"][-1]
    if protocol != "flock":  # the bird's 36" range clips the head height; its layout is tested in unit tests
        assert head.pos[1] == pytest.approx(1.65, abs=0.05)
    if protocol == "fastrak":
        assert (b"f" if binary else b"F") in emu.commands and b"O1,2,11,16,0\r" in emu.commands
    if protocol == "isense":  # device clock mapped to the host clock
        assert b"MT\rMZ\r" in emu.commands and d.clock_map.offset is not None
        times = [s.t for s in got if s.sensor == "head"]
        # never back in time; two records read in one chunk while the map settles may share one
        # (on a loaded machine the first arrives late and sets the offset): ClockMap's docstring
        assert np.all(np.diff(times) >= 0) and times[-1] > times[0]


def test_watchdog_resets_a_silent_device_and_recovers(emulators):
    emu = emulators("fastrak")
    d = SerialTracker(emu.path, "fastrak", watchdog_s=0.3)
    d.open()
    assert len(read_until(d, 10)) >= 10
    emu.silent = True
    before = emu.commands.count(b"O1,")
    assert read_until_true(d, lambda: d.stats.resets >= 1)  # after what the line still held
    emu.silent = False
    assert len(read_until(d, 10, timeout=scaled(3.0))) >= 10
    assert emu.commands.count(b"O1,") > before  # the initialisation was sent again
    assert b"\rc" in emu.commands  # escalation level 1 prefixes a CR
    d.close()


def test_port_disappears_mid_stream_and_driver_reconnects(emulators, tmp_path):
    link = tmp_path / "ttyTRACKER"
    first = emulators("fastrak")
    os.symlink(first.path, link)
    d = SerialTracker(str(link), "fastrak", retry_s=0.1)
    d.open()
    assert len(read_until(d, 10)) >= 10
    first.close()  # unplugged
    assert read_until_true(d, lambda: d.status == "lost"), d.status  # once what the pty held is read
    second = emulators("fastrak")  # plugged in again (a new pty behind the same name)
    os.unlink(link)
    os.symlink(second.path, link)
    assert len(read_until(d, 10, timeout=scaled(5.0))) >= 10
    assert d.stats.reconnects >= 1 and d.status == "running"
    d.close()


def test_garbage_on_the_line_is_skipped(emulators):
    emu = emulators("fastrak")
    d = SerialTracker(emu.path, "fastrak")
    d.open()
    read_until(d, 5)
    os.write(emu.master, b"\x00\xff0garbage0001 \x13" * 10)
    got = read_until(d, 20)
    assert len(got) >= 20 and d.stats.resyncs >= 1 and d.stats.skipped_bytes > 0
    d.close()


def test_dtrack_over_udp():
    rx = DTrackReceiver(0, host="127.0.0.1")
    source = RecordSource(rx, {1: "head", 101: "wand"})
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    eye = "1 0 0 0 1 0 0 0 1"
    for k in range(5):
        tx.sendto(f"fr {k}\n6d 1 [0 1.0][100 1600 {k}][{eye}]\n6df2 1 1 [0 1.0 8 2][0 1000 0][{eye}][1 0 0]\nxx junk\n".encode(),
                  ("127.0.0.1", rx.port))  # fmt: skip
    tx.sendto(b"6d 1 [0 1.0][broken", ("127.0.0.1", rx.port))
    got = read_until(source, 10)
    for _ in range(20):  # the broken datagram comes last: read until it has been seen
        if rx.errors:
            break
        got += source.read(0.05)
    tx.close()
    source.close()
    heads = [s for s in got if s.sensor == "head"]
    assert len(heads) == 5 and heads[0].pos == pytest.approx((0.1, 1.6, 0.0))
    assert [s.buttons for s in got if s.sensor == "wand"] == [1] * 5
    assert rx.errors == 1 and "DTrack line" in rx.last_error


def test_vrpn_against_an_in_test_server():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def serve():
        conn, _ = server.accept()
        conn.sendall(cookie())
        got = b""
        while len(got) < 24:
            got += conn.recv(24 - len(got))
        stream = encode_description(4, TYPE_DESCRIPTION, "vrpn_Base ping")
        stream += encode_description(9, TYPE_DESCRIPTION, POS_QUAT_TYPE)
        stream += encode_description(2, SENDER_DESCRIPTION, "Tracker0")
        for k in range(20):
            stream += encode_pos_quat(2, 9, k % 2, (0.0, 1.6, 0.01 * k), (0.0, 0.0, 0.0, 1.0), k, 0)
        conn.sendall(stream[:100])  # split across TCP segments
        conn.sendall(stream[100:])
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    c = VrpnConnection(f"Tracker0@127.0.0.1:{port}")
    source = RecordSource(c, {1: "head", 2: "wand"})
    got = []
    try:
        got = read_until(source, 20)
    except Exception as exc:  # the server closes at the end: LinkError after the data
        assert "closed" in str(exc)
    source.close()
    server.close()
    thread.join(2)
    assert len(got) == 20
    assert [s.sensor for s in got[:2]] == ["head", "wand"] and got[5].pos == pytest.approx((0.0, 1.6, 0.05))
