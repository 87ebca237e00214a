"""NatNet over localhost UDP against the rude Motive emulator (issue 26).

Unicast (connect, keep-alives, reconnect after Motive restarts and forgets its clients) and
multicast (the group joined on the loopback interface; skipped with the reason where the
machine cannot), drops, reordering, duplicates and garbage, a restart into another NatNet
version, a body that loses tracking, and ``cave master --source natnet`` surviving all of it.
Every wait is a bounded loop on reads or log lines (tests/timing.py deadlines), never a sleep.
"""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import replace

import pytest
import yaml

from cluster.sockets import free_port
from tests.integration.helpers import ROOT, Proc, read_until_true
from tests.timing import scaled
from tracking.natnet import NatNetReceiver
from tracking.natnet_emulator import WAND_ID, NatNetEmulator, Rudeness
from tracking.records import LinkError
from tracking.sources import RecordSource

ROLES = {1: "head", WAND_ID: "wand"}


class Pump:
    """Reads a source (50 ms at a time) into ``got`` until a condition holds, or fails the test."""

    def __init__(self, source) -> None:
        self.source, self.got = source, []

    def until(self, condition, what: str, timeout: float = 5.0) -> None:
        deadline = time.monotonic() + scaled(timeout)
        while not condition():
            if time.monotonic() >= deadline:
                pytest.fail(f"timed out waiting for {what}; status {self.source.status}, "
                            f"problems {list(self.source.problems)[:3]}")  # fmt: skip
            self.got += self.source.read(0.05)

    def heads(self, mark: int = 0) -> int:
        return sum(1 for s in self.got[mark:] if s.sensor == "head")


@pytest.fixture
def emulators():
    made: list[NatNetEmulator] = []

    def make(**kw) -> NatNetEmulator:
        emu = NatNetEmulator(**kw)
        made.append(emu)
        return emu.start()

    yield make
    for emu in made:
        emu.stop()


def unicast(emu: NatNetEmulator, **kw) -> NatNetReceiver:
    kw.setdefault("silent_warn_s", 0.5)
    kw.setdefault("reconnect_max_s", 0.2)
    return NatNetReceiver("127.0.0.1", "unicast", command_port=emu.port, interface="127.0.0.1", **kw)


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_unicast_head_and_wand_with_timing(emulators, version):
    emu = emulators(version=version, rate_hz=200.0)
    rx = unicast(emu)
    source = RecordSource(rx, ROLES)
    p = Pump(source)
    assert rx.status == "waiting"
    p.until(lambda: p.heads() >= 10 and any(s.sensor == "wand" for s in p.got), "head and wand samples")
    assert rx.status == "running" and rx.server is not None and rx.server.version == version
    assert rx.version == version and rx.bad_datagrams == 0 and emu.connects >= 1
    assert rx.latency_s == pytest.approx(0.004, abs=1e-6)  # transmit - mid-exposure, by the server's clock
    head = [s for s in p.got if s.sensor == "head"][-1]
    assert 1.0 < head.pos[1] < 2.0  # the demo head at standing height, metres, y up
    p.until(lambda: emu.keepalives >= 1, "a keep-alive", timeout=5.0)
    source.close()


def test_multicast_from_the_group_on_loopback(emulators):
    data_port = free_port()
    emu = emulators(version=(4, 1), mode="multicast", data_port=data_port, rate_hz=200.0)
    try:
        rx = NatNetReceiver("127.0.0.1", "multicast", command_port=emu.port, data_port=data_port,
                            interface="127.0.0.1", silent_warn_s=0.5)  # fmt: skip
    except LinkError as exc:
        pytest.skip(f"this machine cannot join a multicast group on loopback: {exc}")
    source = RecordSource(rx, ROLES)
    p = Pump(source)
    try:
        p.until(lambda: p.heads() >= 10, "head samples from the group")
    except pytest.fail.Exception:
        if rx.frames == 0:
            pytest.skip("joined the group but no multicast datagram arrives on loopback on this machine")
        raise
    assert rx.server is not None and rx.server.multicast and rx.layout == "4.1+"
    assert emu.clients and emu.connects >= 1  # asked for SERVERINFO once; the stream is the group's
    source.close()


def test_multicast_without_a_server_address_finds_the_layout(emulators):
    data_port = free_port()
    emu = emulators(version=(3, 1), mode="multicast", data_port=data_port, rate_hz=200.0)
    try:
        rx = NatNetReceiver("", "multicast", data_port=data_port, interface="127.0.0.1", silent_warn_s=0.5)
    except LinkError as exc:
        pytest.skip(f"this machine cannot join a multicast group on loopback: {exc}")
    p = Pump(RecordSource(rx, ROLES))
    try:
        p.until(lambda: p.heads() >= 5, "head samples from the group")
    except pytest.fail.Exception:
        if rx.frames == 0:
            pytest.skip("joined the group but no multicast datagram arrives on loopback on this machine")
        raise
    assert rx.server is None and rx.layout == "3.0-4.0" and rx.latency_s is None and emu.connects == 0
    rx.close()


def test_a_rude_stream_and_restarts_into_another_version(emulators):
    rude = Rudeness(drop=0.1, reorder=0.1, duplicate=0.1, garbage_every=15, seed=26)
    emu = emulators(version=(4, 1), rate_hz=250.0, rude=rude)
    rx = unicast(emu)
    source = RecordSource(rx, ROLES)
    p = Pump(source)
    p.until(lambda: p.heads() >= 100 and rx.late and rx.duplicates and rx.bad_datagrams, "a rude stream")
    assert rx.status == "running" and source.invalid == 0 and rx.missed > 0 and rx.frame is not None
    assert all(s.sensor in ("head", "wand") for s in p.got)  # garbage never became a sample
    for n, version in enumerate(((3, 1), (4, 2), (3, 0)), start=1):
        mark = len(p.got)
        emu.restart(version)  # frame numbers from 0, clients forgotten: the receiver connects again
        p.until(lambda mark=mark, version=version: p.heads(mark) >= 30 and rx.version == version,
                f"frames after restart {n}",
                timeout=10.0)  # fmt: skip
        assert rx.layout == ("4.1+" if version >= (4, 1) else "3.0-4.0")
    assert rx.restarts >= 1 and emu.connects >= 4 and rx.status == "running"
    source.close()


def test_a_silent_motive_is_lost_then_running_again(emulators):
    emu = emulators(version=(4, 1), rate_hz=200.0)
    rx = unicast(emu)
    p = Pump(RecordSource(rx, ROLES))
    p.until(lambda: p.heads() >= 5, "first samples")
    emu.pause()
    assert read_until_true(rx, lambda: rx.status == "lost")
    emu.resume()
    mark = len(p.got)
    p.until(lambda: rx.status == "running" and p.heads(mark) >= 5, "samples again")
    rx.close()


def test_a_body_that_loses_tracking_is_held_and_marked(emulators):
    emu = emulators(version=(3, 1), rate_hz=200.0)
    rx = unicast(emu)
    p = Pump(rx)
    p.until(lambda: sum(r.station == WAND_ID for _, r in p.got) >= 5, "the wand")
    emu.occluded = {WAND_ID}
    p.until(lambda: sum(r.station == WAND_ID and not r.pose_valid for _, r in p.got) >= 5, "the held wand")
    held = [r for _, r in p.got if r.station == WAND_ID and not r.pose_valid]
    last_good = [r for _, r in p.got if r.station == WAND_ID and r.pose_valid][-1]
    assert all(r.pos == last_good.pos and r.quat == last_good.quat for r in held)
    assert all(r.pose_valid for _, r in p.got if r.station == 1)  # the head goes on being tracked
    emu.occluded = set()
    mark = len(p.got)
    p.until(lambda: any(r.station == WAND_ID and r.pose_valid for _, r in p.got[mark:]), "the wand back")
    rx.close()


def test_open_source_from_the_config_and_the_port_override(emulators):
    from cave.config import default_config_path, load_config
    from tracking.sources import SourceError, open_source

    emu = emulators(version=(4, 1), rate_hz=200.0)
    c = load_config(default_config_path())
    natnet = replace(c.tracking.natnet, mode="unicast", interface="127.0.0.1")
    t = replace(c.tracking, source="natnet", natnet=natnet, sensors={"head": 1, "wand": WAND_ID},
                silent_warn_s=0.5, reconnect_max_s=0.2)  # fmt: skip
    config = replace(c, tracking=t)
    source = open_source(config, port=f"127.0.0.1:{emu.port}")
    p = Pump(source)
    p.until(lambda: {"head", "wand"} <= {s.sensor for s in p.got}, "head and wand through open_source")
    source.close()
    with pytest.raises(SourceError, match="HOST:COMMAND_PORT"):
        open_source(config, port="127.0.0.1:notaport")


def test_the_emulator_command_line(emulators):
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tracking.natnet_emulator", "--command-port", str(port), "--rate", "100",
         "--duration", "30", "--garbage-every", "5", "--drop", "0.1", "--version", "3.1"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        rx = NatNetReceiver(
            "127.0.0.1", "unicast", command_port=port, interface="127.0.0.1", reconnect_max_s=0.2
        )
        assert read_until_true(rx, lambda: rx.frames >= 10 and rx.bad_datagrams >= 1, timeout=15.0)
        rx.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=scaled(10))
    assert "NatNet emulator: NatNet 3.1" in out and "Traceback" not in err


@pytest.mark.slow
def test_cave_master_survives_restarts_drops_and_garbage(tmp_path, emulators):
    rude = Rudeness(drop=0.05, reorder=0.05, duplicate=0.05, garbage_every=25, seed=1)
    emu = emulators(version=(4, 1), rate_hz=120.0, rude=rude)
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["tracking"].update(sensors={"head": 1, "wand": WAND_ID}, silent_warn_s=1.0, reconnect_max_s=0.5,
                            natnet={"mode": "unicast", "interface": "127.0.0.1"})  # fmt: skip
    data["cluster"].update(master="tcp://127.0.0.1:*", ready="tcp://127.0.0.1:*")
    config = tmp_path / "walls.yaml"
    config.write_text(yaml.safe_dump(data))
    m = Proc("master", "--config", str(config), "--source", "natnet", "--port", f"127.0.0.1:{emu.port}",
             "--duration", "120", "--summary", str(tmp_path / "summary.json"))  # fmt: skip
    try:
        m.expect("NatNet unicast .*: first frame")  # the first poses
        for version in ((3, 1), (4, 1)):
            emu.pause()
            m.expect("tracking stale: no head sample for", new=True)
            emu.restart(version)  # Motive back, frame numbers from 0, this client forgotten
            emu.resume()
            m.expect("tracking back after", timeout=30, new=True)
    finally:
        m.kill(sig=15)
    assert m.wait() == 0, m.text
    assert "Traceback" not in m.text
    assert emu.connects >= 3  # connected again after each restart
