"""cluster.inbox: receive, decode, count; 20 000 malformed messages give a handful of log lines."""

from __future__ import annotations

import logging

import zmq

from cave.wire.protocol import Hello, Message, encode
from cluster.inbox import Inbox, RateLimitedWarning
from cluster.sockets import bind_random, new_context


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_rate_limited_warning_shows_a_burst_then_one_line_per_interval(caplog):
    clock = Clock()
    warn = RateLimitedWarning(logging.getLogger("t"), burst=3, interval_s=10.0, clock=clock)
    with caplog.at_level(logging.WARNING, logger="t"):
        for k in range(20_000):
            clock.t = k * 0.001  # 20 s of a message every millisecond
            warn("bad message %d", k)
    lines = [r.getMessage() for r in caplog.records]
    assert warn.count == 20_000
    assert len(lines) == 3 + 1  # the burst at 0 s, then one line 10 s later (at 10.002 s)
    assert lines[3] == "bad message 10002; 10003 so far (9999 more not shown)"


def test_the_inbox_decodes_good_messages_and_counts_bad_ones(caplog):
    ctx = new_context()
    pull = ctx.socket(zmq.PULL)
    push = ctx.socket(zmq.PUSH)
    try:
        push.connect(bind_random(pull))
        inbox = Inbox(pull, "test")
        good = encode(Message(Hello("front")))
        with caplog.at_level(logging.WARNING, logger="cave.cluster"):
            for k in range(2000):
                push.send(b"CAVE\x01\x02garbage" if k % 2 else good)
            got = []
            while len(got) + inbox.bad < 2000:
                got += inbox.drain(2.0)
        assert len(got) == 1000 and inbox.bad == 1000
        assert all(r.message.body == Hello("front") and r.peer is None for r in got)
        assert len(caplog.records) <= 6  # rate-limited
    finally:
        push.close(linger=0)
        inbox.close()
        ctx.term()
