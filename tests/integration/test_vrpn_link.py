"""The VRPN client against the rude emulator over 127.0.0.1: close, reset, freeze, restart on
the same port, a server that starts after its client, broken bytes; buttons and axes on the wire.

Every wait is a bounded poll that fails the test at its deadline; nothing sleeps.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import pytest

from cave.config import Vrpn
from tests.integration.helpers import free_port
from tests.timing import scaled
from tracking.sources import RecordSource
from tracking.vrpn import VrpnReceiver
from tracking.vrpn_emulator import VrpnEmulator

SENSORS = {"head": 1, "wand": 2}
HEAD = ((0.1, 1.6, 0.2), (0.0, 0.0, 0.0, 1.0))


class Pump:
    """Reads a receiver (50 ms at a time) and keeps what came, until a condition or a deadline."""

    def __init__(self, rx: VrpnReceiver):
        self.rx = rx
        self.got: list = []
        self.statuses: list[str] = [rx.status]

    def until(self, cond: Callable[[], bool], timeout: float = 5.0, what: str = "") -> None:
        deadline = time.monotonic() + scaled(timeout)
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what or cond}; status {self.rx.status}, " \
                                                f"problems {list(self.rx.problems)}"  # fmt: skip
            self.got += self.rx.read(0.05)
            if self.statuses[-1] != self.rx.status:
                self.statuses.append(self.rx.status)

    def heads_after(self, k: int) -> list:
        return [r for _, r in self.got[k:] if r.station == 1]


@pytest.fixture
def emulator():
    emu = VrpnEmulator(trackers={"Tracker0": 2}, buttons="Wand0", analog="Wand0", rate_hz=200.0)
    emu.set_pose("Tracker0", 0, *HEAD)
    yield emu
    emu.stop()


def receiver(port: int, **kw) -> VrpnReceiver:
    vrpn = Vrpn(f"Tracker0@tcp://127.0.0.1:{port}", buttons="Wand0", axes="Wand0")
    kw.setdefault("reconnect_max_s", 0.2)
    kw.setdefault("silent_warn_s", 0.5)
    return VrpnReceiver(vrpn, SENSORS, **kw)


def running_with_heads(p: Pump, after: int = 0, n: int = 5) -> Callable[[], bool]:
    return lambda: p.rx.status == "running" and len(p.heads_after(after)) >= n


@pytest.mark.parametrize("rudeness", ["close_clients", "reset_clients"])
def test_a_closed_or_reset_connection_is_lost_then_back_with_poses(emulator, rudeness, caplog):
    caplog.set_level(logging.INFO, logger="cave.tracking")
    rx = receiver(emulator.port)
    p = Pump(rx)
    p.until(running_with_heads(p), what="first poses")
    assert p.heads_after(0)[0].pos == HEAD[0]
    for round_ in range(2):
        assert emulator.wait_for(lambda e: e.clients == 1)
        assert getattr(emulator, rudeness)() == 1
        p.until(lambda: rx.status == "lost", what="lost")
        mark = len(p.got)
        p.until(running_with_heads(p, mark), what="back with poses")
        assert rx.losses == round_ + 1 and rx.connects == round_ + 2
    assert p.statuses[:5] == ["waiting", "running", "lost", "running", "lost"]
    why = "closed" if rudeness == "close_clients" else "reset"
    assert sum(f"connection lost (the server {why} the connection)" in line for line in rx.problems) == 2
    assert sum("reconnected after" in r.getMessage() for r in caplog.records) == 2
    rx.close()


def test_a_frozen_server_is_warned_about_and_resumes(emulator, caplog):
    caplog.set_level(logging.WARNING, logger="cave.tracking")
    rx = receiver(emulator.port, silent_warn_s=0.3)
    p = Pump(rx)
    p.until(running_with_heads(p), what="first poses")
    emulator.freeze()
    p.until(lambda: rx.silent, what="silence noticed")
    assert rx.status == "lost" and rx.losses == 0  # still connected: nothing to reconnect
    assert any("no data for" in r.getMessage() for r in caplog.records)
    assert any("server frozen?" in line for line in rx.problems)
    mark = len(p.got)
    emulator.thaw()
    p.until(running_with_heads(p, mark), what="poses after the thaw")
    assert not rx.silent and rx.connects == 1
    assert any("data again after" in r.getMessage() for r in caplog.records)
    rx.close()


def test_a_server_restarted_on_the_same_port_is_found_again(emulator):
    rx = receiver(emulator.port)
    p = Pump(rx)
    p.until(running_with_heads(p), what="first poses")
    port = emulator.port
    emulator.stop()  # its port now refuses
    p.until(lambda: rx.status == "lost", what="lost")
    p.until(lambda: rx.backoff.failures >= 2, what="refused attempts")  # attempts refused, no exception
    assert rx.status == "lost"
    emulator.set_pose("Tracker0", 0, (0.5, 1.5, 0.5), (0.0, 0.0, 0.0, 1.0))
    emulator.start()  # same port; new ids for every name
    assert emulator.port == port and emulator.starts == 2
    mark = len(p.got)
    p.until(running_with_heads(p, mark), what="poses from the new server")
    assert p.heads_after(mark)[-1].pos == (0.5, 1.5, 0.5)
    assert rx.losses == 1 and rx.connects == 2
    rx.close()


def test_a_client_started_before_its_server_waits_then_tracks():
    port = free_port()
    rx = receiver(port)
    p = Pump(rx)
    p.until(lambda: rx.backoff.failures >= 3, what="a few refused attempts")
    assert rx.status == "waiting" and p.got == []
    assert rx.problems.total == 1 and "no server yet" in rx.problems[0]
    with VrpnEmulator(port=port) as emu:
        emu.set_pose("Tracker0", 0, *HEAD)
        p.until(running_with_heads(p), what="poses once the server is up")
    assert rx.connects == 1 and rx.losses == 0
    rx.close()


def test_broken_bytes_from_the_server_mean_a_reconnection(emulator):
    rx = receiver(emulator.port)
    p = Pump(rx)
    p.until(running_with_heads(p), what="first poses")
    emulator.send_raw(b"\x00\x00\x00\x03" + b"\x00" * 20)  # a message length of 3: impossible
    p.until(lambda: rx.losses == 1, what="the loss")
    mark = len(p.got)
    p.until(running_with_heads(p, mark), what="poses after reconnecting")
    assert any("impossible" in line for line in rx.problems)
    rx.close()


def test_buttons_and_axes_reach_the_wand_samples(emulator):
    rx = receiver(emulator.port)
    source = RecordSource(rx, rx.roles)
    got: list = []

    def wand_has(buttons: int, axes: tuple) -> Callable[[], bool]:
        return lambda: any(s.sensor == "wand" and s.buttons == buttons and s.axes == axes for s in got)

    def pump(cond: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + scaled(5.0)
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            got.extend(source.read(0.05))

    pump(lambda: any(s.sensor == "head" for s in got) and any(s.sensor == "wand" for s in got), "head and wand")
    emulator.set_button(1, True)
    emulator.set_axes([0.5, -0.25])
    pump(wand_has(0b10, (0.5, -0.25)), "button 1 and the axes")
    emulator.set_button(1, False)
    emulator.set_button(3, True)
    pump(wand_has(0b1000, (0.5, -0.25)), "button 1 released, 3 pressed")
    assert all(s.buttons == 0 and s.axes == () for s in got if s.sensor == "head")
    assert rx.status == "running" and source.invalid == 0
    source.close()


def test_open_source_builds_the_receiver_from_the_config_and_survives_the_server(emulator):
    from dataclasses import replace

    from cave.config import default_config_path, load_config
    from tracking.sources import open_source

    c = load_config(default_config_path())
    vrpn = Vrpn(f"tcp://127.0.0.1:{emulator.port}", head="Tracker0", wand="Tracker0", buttons="Wand0", axes="Wand0")
    t = replace(c.tracking, source="vrpn", vrpn=vrpn, sensors=SENSORS, reconnect_max_s=0.2, silent_warn_s=0.5)
    source = open_source(replace(c, tracking=t))
    got: list = []

    def pump(cond: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + scaled(5.0)
        while not cond():
            assert time.monotonic() < deadline, f"timed out waiting for {what}; {source.status} {source.problems}"
            got.extend(source.read(0.05))

    pump(lambda: {"head", "wand"} <= {s.sensor for s in got}, "head and wand samples")
    emulator.set_button(0, True)
    pump(lambda: any(s.sensor == "wand" and s.buttons == 1 for s in got), "the wand's button")
    emulator.stop()
    pump(lambda: source.status == "lost", "lost")
    assert source.read(0.1) == []  # no exception, however long the server stays away
    emulator.start()
    mark = len(got)
    pump(lambda: source.status == "running" and any(s.sensor == "head" for s in got[mark:]), "back")
    assert any("connection lost" in line for line in source.problems)
    source.close()


class ShiftedClock:
    """The real monotonic clock, plus an offset a test can move forward (a minute in no time)."""

    def __init__(self) -> None:
        self.offset = 0.0

    def __call__(self) -> float:
        return time.monotonic() + self.offset


def test_malformed_messages_are_counted_and_their_warnings_rate_limited(emulator, caplog):
    caplog.set_level(logging.WARNING, logger="cave.tracking")
    clock = ShiftedClock()
    rx = receiver(emulator.port, clock=clock, silent_warn_s=30.0)
    p = Pump(rx)
    p.until(running_with_heads(p), what="first poses")
    emulator.send_malformed(200)
    p.until(lambda: rx.dropped == 200, what="200 drops")
    assert rx.status == "running" and rx.losses == 0  # a bad payload does not break the stream
    assert rx.problems.total == 200 and "vrpn_Button Change: bad payload (5 bytes)" in rx.problems[-1]
    lines = [r.getMessage() for r in caplog.records if "malformed" in r.getMessage()]
    assert len(lines) == 5 and lines[-1].endswith("(more this minute: counted)")
    clock.offset += 61.0
    p.until(lambda: any("195 more problems in the last minute" in r.getMessage() for r in caplog.records),
            what="the summary line")  # fmt: skip
    mark = len(p.got)
    p.until(running_with_heads(p, mark), what="poses go on")
    rx.close()
