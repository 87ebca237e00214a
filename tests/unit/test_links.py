"""Backoff and SilenceWatch (tracking/links.py) on a fake clock."""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest

from tracking.links import Backoff, SilenceWatch


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_backoff_doubles_caps_and_resets() -> None:
    clock = FakeClock()
    b = Backoff(initial_s=0.5, max_s=3.0, clock=clock)
    assert b.due()
    waits = []
    for _ in range(6):
        b.failed()
        waits.append(b.wait_s)
        assert not b.due()
        clock.t += b.wait_s - 1e-6
        assert not b.due()
        clock.t += 1e-6
        assert b.due()
    assert waits == [0.5, 1.0, 2.0, 3.0, 3.0, 3.0]
    b.succeeded()
    assert b.due() and b.failures == 0
    b.failed()
    assert b.wait_s == 0.5


def test_backoff_reminds_once_a_minute() -> None:
    clock = FakeClock()
    b = Backoff(clock=clock)
    assert b.still_trying() is None
    b.failed()
    clock.t += 59.0
    assert b.still_trying() is None
    clock.t += 1.0
    assert b.still_trying() == pytest.approx(60.0)
    assert b.still_trying() is None
    clock.t += 60.0
    assert b.still_trying() == pytest.approx(120.0)
    b.succeeded()
    clock.t += 600.0
    assert b.still_trying() is None


def test_backoff_rejects_bad_values() -> None:
    with pytest.raises(ValueError):
        Backoff(initial_s=0.0)


def test_silence_warns_once_and_says_when_data_resumes(caplog: pytest.LogCaptureFixture) -> None:
    clock = FakeClock()
    log = logging.getLogger("test.links")
    w = SilenceWatch(3.0, "dev", log, clock)
    with caplog.at_level(logging.WARNING, logger="test.links"):
        for _ in range(10):
            clock.t += 0.5
            w.heard(clock.t)
            assert not w.check(clock.t)
        assert caplog.records == []
        for _ in range(20):
            clock.t += 0.5
            w.check(clock.t)
        assert [r.getMessage() for r in caplog.records] == ["dev: no data for 3.0 s"]
        w.heard(clock.t)
        assert not w.check(clock.t)
        w.check(clock.t)
        msgs = [r.getMessage() for r in caplog.records]
        assert msgs == ["dev: no data for 3.0 s", "dev: data again after 10.0 s"]
        assert w.episodes == 1


def test_links_imports_without_zmq_or_serial() -> None:
    code = ("import sys; sys.modules['zmq'] = None; sys.modules['serial'] = None; "
            "import tracking.links")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_wait_for_has_no_descriptor_limit_and_sees_data():
    import resource
    import socket

    import pytest

    from tracking.links import wait_for

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < 1200:
        if hard != resource.RLIM_INFINITY and hard < 1200:
            pytest.skip(f"this machine allows only {hard} open files")
        resource.setrlimit(resource.RLIMIT_NOFILE, (1200, hard))
    held = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(1100)]  # push numbers past 1023
    try:
        a, b = socket.socketpair()
        assert a.fileno() > 1023
        assert wait_for(a, 0.0) == 0  # nothing yet: the timeout
        b.send(b"x")
        assert wait_for(a, 1.0)  # readable
        assert wait_for(a, 0.0, write=True)  # and writable
        a.close(), b.close()
    finally:
        for s in held:
            s.close()
