"""The generic serial driver over injected fake ports and a fake clock (no pty, no sleeping)."""

from __future__ import annotations

import inspect
import logging

import pytest

import tracking.serial_driver as serial_driver
from tracking.fastrak import FastrakFormat, encode_fastrak
from tracking.records import Record
from tracking.serial_driver import ClockMap, PortError, SerialTracker
from tracking.serial_protocols import PROTOCOLS, FastrakProtocol, FlockProtocol, Is900Protocol, make_protocol


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        assert dt >= 0
        self.t += dt


class Device:
    """What is plugged in behind the port name: ``present`` or not, bytes waiting to be read."""

    def __init__(self) -> None:
        self.present = False
        self.incoming = bytearray()
        self.written = bytearray()
        self.opens = 0
        self.attempts = 0
        self.fail_reads = False


class FakePort:
    def __init__(self, device: Device, clock: Clock) -> None:
        self.device, self.clock = device, clock
        self.timeout = 0.0
        self.rts = False

    def open(self) -> None:
        self.device.attempts += 1
        if not self.device.present:
            raise OSError(2, "No such file or directory")
        self.device.opens += 1

    def close(self) -> None:
        pass

    def write(self, data: bytes) -> None:
        self.device.written += data

    def flush(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        return len(self.device.incoming)

    def read(self, n: int) -> bytes:
        if self.device.fail_reads:
            raise OSError(5, "Input/output error")
        if not self.device.incoming:
            self.clock.t += self.timeout
            return b""
        out = bytes(self.device.incoming[:n])
        del self.device.incoming[:n]
        return out


FMT = FastrakFormat(items=(2, 11, 16, 0), binary=True, stations=frozenset({1, 2}))


def record_bytes(n: int = 1) -> bytes:
    return encode_fastrak(Record(1, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0)), FMT) * n


def make_driver(device: Device, clock: Clock, **kw) -> SerialTracker:
    return SerialTracker(
        "/dev/ttyFAKE", "fastrak", opener=lambda url, **_: FakePort(device, clock), clock=clock,
        sleep=clock.sleep, **kw,
    )  # fmt: skip


def test_protocol_objects_hold_every_device_difference() -> None:
    assert FastrakProtocol([1, 2]).init_commands(0) == b"cO1,2,11,16,0\rO2,2,11,16,0\rufC"
    assert FastrakProtocol([1]).init_commands(2).startswith(b"\r\x19c")
    assert FastrakProtocol([1], binary=False, continuous=False).init_commands(1) == b"\rcO1,2,11,16,0\ruF"
    assert Is900Protocol([1]).init_commands(0) == b"cO1,2,11,21,22,23,0\rufMT\rMZ\rC"
    assert FlockProtocol([1]).init_commands(0) == b"P\x03\x00\x00]@"
    assert FlockProtocol([1, 2]).init_commands(0) == b"P\x03\x00\x00P\x23\x01\xf1]\xf2]@"
    assert (FastrakProtocol([1]).poll_command, FlockProtocol([1]).poll_command) == (b"P", b"B")
    assert (FastrakProtocol([1]).stop_command, FlockProtocol([1]).stop_command) == (b"c", b"B")

    class Port:
        rts = False

    clock, port, levels = Clock(), Port(), []

    def sleep(dt: float) -> None:
        levels.append((port.rts, dt))

    FlockProtocol([1]).reset(port, sleep, 0.5)
    assert levels == [(True, 0.5)] and port.rts is False  # RTS pulsed high, then low again
    FastrakProtocol([1]).reset(port, clock.sleep, 0.5)
    assert clock.t == 1000.0  # FASTRAK resets by ^Y inside the init commands
    assert set(PROTOCOLS) == {"fastrak", "isense", "flock"}
    with pytest.raises(ValueError, match="one of"):
        make_protocol("polaris", [1])


def test_driver_has_no_device_specific_branch() -> None:
    source = inspect.getsource(serial_driver)
    assert "protocol ==" not in source and '"flock"' not in source and '"isense"' not in source


def test_a_driver_started_before_its_device_waits_with_back_off(caplog: pytest.LogCaptureFixture) -> None:
    clock, dev = Clock(), Device()
    d = make_driver(dev, clock, retry_s=0.5, reconnect_max_s=4.0, silent_warn_s=3.0)
    with caplog.at_level(logging.INFO, logger="cave.tracking.serial"):
        for _ in range(3000):  # 150 s of reads, no exception
            assert d.read(0.05) == []
        assert d.status == "waiting"
        # attempts spaced 0.5, 1, 2, 4, 4, ...: about 150 / 4 attempts, not one per read
        assert 36 <= dev.attempts <= 42
        messages = [r.getMessage() for r in caplog.records]
        assert messages.count("tracker on /dev/ttyFAKE: no data for 3.0 s") == 1
        assert sum("still trying" in m for m in messages) == 2  # once a minute
        assert len(d.problems) == 1 and "cannot open tracker port" in d.problems[0]
        dev.present = True
        dev.incoming += record_bytes(3)
        got = []
        for _ in range(200):
            got += d.read(0.05)
            if got:
                break
        assert len(got) == 3 and d.status == "running"
        assert b"O1,2,11,16,0\r" in dev.written
        assert any("data again after" in r.getMessage() for r in caplog.records)


def test_a_lost_port_is_status_not_an_exception_and_comes_back() -> None:
    clock, dev = Clock(), Device()
    dev.present = True
    d = make_driver(dev, clock, retry_s=0.1)
    d.open()
    dev.incoming += record_bytes(2)
    assert len(d.read(0.05)) == 2 and d.status == "running"
    dev.fail_reads, dev.present = True, False  # unplugged
    assert d.read(0.05) == [] and d.status == "lost"
    for _ in range(100):
        assert d.read(0.05) == []
    assert d.status == "lost" and d.port is None
    assert any("port lost" in p for p in d.problems)
    dev.fail_reads, dev.present = False, True
    dev.incoming += record_bytes(1)
    got = []
    for _ in range(400):
        got += d.read(0.05)
        if got:
            break
    assert len(got) == 1 and d.status == "running" and d.stats.reconnects == 1


def test_watchdog_resets_are_spaced_by_back_off_while_the_device_stays_silent() -> None:
    clock, dev = Clock(), Device()
    dev.present = True
    d = make_driver(dev, clock, watchdog_s=1.0, reconnect_max_s=8.0)
    d.open()
    for _ in range(1200):  # 60 s of silence
        d.read(0.05)
    # resets after 1, 2, 4, 8, 8, ... s: far fewer than the 60 a fixed 1 s watchdog gives
    assert 8 <= d.stats.resets <= 11
    assert d.status == "waiting"  # never delivered yet
    assert b"\r\x19c" in dev.written  # escalated to the device reset


def test_bad_port_address_is_refused_at_once() -> None:
    def opener(url, **_):
        raise ValueError("invalid URL, protocol 'foo' not known")

    d = SerialTracker("foo://x", "fastrak", opener=opener)
    with pytest.raises(PortError, match="foo://x"):
        d.open()


def test_clock_map_is_a_windowed_minimum_and_bounded() -> None:
    m = ClockMap(window_s=1.0, max_pairs=1000)
    assert m.map(0.0, 10.5) == pytest.approx(10.5)
    assert m.map(0.1, 10.7) == pytest.approx(10.6)  # buffered record: the earlier offset holds
    assert m.map(1.6, 12.2) == pytest.approx(12.2)  # the old minimum left the window (else 12.1)
    for k in range(100000):
        m.map(k * 1e-3, 20.0 + k * 1e-3 + (k % 7) * 1e-4)
    assert len(m._pairs) <= 1000 and m.offset == pytest.approx(20.0)
