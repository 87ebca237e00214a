"""Clocks across hosts (cluster.clock) and the wire's timing blocks (READY_TIMING, SWAP_STATS)."""

from __future__ import annotations

import random
import struct

import pytest

from cave.wire.protocol import (
    HEADER,
    READY,
    READY_TIMING,
    SWAP,
    SWAP_STATS,
    Message,
    ProtocolError,
    Ready,
    Swap,
    SwapStats,
    decode,
    encode,
)
from cluster.clock import Exchange, RemoteClock, fit_line


def exchanges(offset, drift, n, rng, base_delay=0.2e-3, busy=0.4, work=5e-3, start=100.0, period=1 / 60):
    """Simulated FRAME/READY round trips: the remote clock is local*(1+drift) + offset; legs of
    ``base_delay`` plus, in a ``busy`` share of the FRAMEs (the wall was presenting), a wait of up
    to 20 ms before the wall reads it, and in a tenth of the READYs one at the master."""
    out = []
    for k in range(n):
        t0 = start + k * period
        up = base_delay * (1 + rng.random()) + (rng.random() * 0.02 if rng.random() < busy else 0.0)
        down = base_delay * (1 + rng.random()) + (rng.random() * 0.02 if rng.random() < 0.1 else 0.0)
        remote = lambda t: t * (1 + drift) + offset  # noqa: E731
        t1 = remote(t0 + up)
        t2 = remote(t0 + up + work)
        t3 = t0 + up + work + down
        out.append((t0, t1, t2, t3))
    return out


def test_exchange_offset_and_delay_are_ntp_s():
    e = Exchange(10.0, 3610.002, 3610.007, 10.009)  # 2 ms each way, 5 ms of work, 3600 s ahead
    assert e.offset == pytest.approx(3600.0, abs=1e-9)
    assert e.delay == pytest.approx(0.004, abs=1e-9)


@pytest.mark.parametrize("offset", [3 * 3600.0, -12345.678, 0.0])
def test_offset_hours_off_is_found_within_a_tenth_of_a_ms_despite_one_sided_waits(offset):
    rng = random.Random(7)
    clock = RemoteClock()
    samples = exchanges(offset, 0.0, 600, rng)
    for s in samples:
        clock.add(*s)
    est = clock.estimate()
    assert est is not None and est.exchanges == 600
    assert abs(est.offset_s - offset) < 0.1e-3
    # a naive mean of the raw offsets is pulled by the waits (what the filter is for)
    naive = sum(Exchange(*s).offset for s in samples) / len(samples)
    assert abs(naive - offset) > 0.5e-3
    t_local = samples[-1][0]
    assert clock.to_local(t_local + offset) == pytest.approx(t_local, abs=0.1e-3)


def test_drift_is_fitted_and_the_offset_follows_it():
    rng = random.Random(3)
    drift = 50e-6  # 50 ppm: a poor crystal
    clock = RemoteClock(window=16, history=4096)
    samples = exchanges(7200.0, drift, 3600, rng)  # one minute at 60 Hz
    for s in samples:
        clock.add(*s)
    est = clock.estimate()
    assert est is not None and est.drift == pytest.approx(drift, abs=2e-6)
    t = samples[-1][0]
    assert clock.offset_at(t) == pytest.approx(7200.0 + drift * t, abs=0.1e-3)
    fixed = RemoteClock(window=16, history=4096)  # the same exchanges with the drift left out: off
    for s in samples:
        fixed.add(*s)
    e = fixed.estimate()
    assert abs(e.offset_s - (7200.0 + drift * t)) > 0.5e-3


def test_first_exchange_gives_an_estimate_and_bad_ones_are_ignored():
    clock = RemoteClock()
    assert clock.estimate() is None and clock.offset_at(5.0) == 0.0
    clock.add(1.0, float("nan"), 2.0, 3.0)
    clock.add(1.0, 5.0, 6.0, 1.5)  # the wall worked longer than the round trip: impossible
    assert not clock.known
    clock.add(1.0, 101.001, 101.002, 1.003)
    assert clock.estimate().offset_s == pytest.approx(100.0, abs=1e-9)


def test_fit_line():
    a, b, xm = fit_line([(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)])
    assert (a, b, xm) == pytest.approx((3.0, 2.0, 1.0))
    assert fit_line([(4.0, 2.0)]) == (2.0, 0.0, 4.0)


# ------------------------------------------------------------------ the wire
def test_ready_timing_round_trips_and_sets_its_flag():
    body = Ready("front", 7, 3.5, ((0, 1, 9),), received_t=12.5, swap_frame=41, swap_t=12.25, gpu_t=12.2)
    raw = encode(Message(body, frame=42, send_time=13.0))
    m = decode(raw)
    assert m.flags & READY_TIMING and m.body == body
    partial = Ready("front", 7, 3.5, received_t=1.0)
    back = decode(encode(Message(partial, frame=1))).body
    assert back.received_t == 1.0 and back.swap_t is None and back.gpu_t is None


def test_an_older_ready_without_the_block_still_decodes():
    # the bytes an older wall sends: header, digest, render ms, name, no entries, nothing after
    raw = HEADER.pack(b"CAVE", 1, READY, 0, 5, 1.0) + struct.pack("<Id", 3, 2.0) + b"\x04left" + b"\x00\x00"
    m = decode(raw)
    assert m.body == Ready("left", 3, 2.0) and m.body.received_t is None and not m.body.timed


def test_timing_block_lengths_are_checked():
    raw = encode(Message(Ready("front", 7, 3.5, received_t=1.0), frame=2))
    with pytest.raises(ProtocolError, match="timing block"):
        decode(raw[:-1])
    flagged = bytearray(encode(Message(Ready("front", 7, 3.5), frame=2)))
    flagged[6] |= READY_TIMING  # the flag without the block
    with pytest.raises(ProtocolError):
        decode(bytes(flagged))


def test_swap_stats_round_trip_and_an_empty_swap_is_unchanged():
    empty = encode(Message(Swap(), frame=3, send_time=1.0))
    assert empty == HEADER.pack(b"CAVE", 1, SWAP, 0, 3, 1.0)
    s = SwapStats(4.5, 0.75, 1.25, "right")
    m = decode(encode(Message(Swap(s), frame=3)))
    assert m.flags & SWAP_STATS and m.body.stats == SwapStats(4.5, 0.75, 1.25, "right")
    assert decode(encode(Message(Swap(SwapStats(1.0, 0.0)), frame=1))).body.stats.last_wall == ""
    with pytest.raises(ProtocolError):
        decode(encode(Message(Swap(s), frame=3))[:-2])


def test_a_clock_that_steps_is_followed_after_a_few_exchanges():
    rng = random.Random(5)
    clock = RemoteClock()
    for s in exchanges(3600.0, 0.0, 300, rng):
        clock.add(*s)
    assert clock.estimate().offset_s == pytest.approx(3600.0, abs=0.1e-3) and clock.steps == 0
    # the wall's host rebooted: its clock now reads 12 s
    after = exchanges(12.0 - 100.0 - 300 / 60, 0.0, 300, rng, start=100.0 + 300 / 60)
    for s in after[:2]:
        clock.add(*s)
    assert clock.steps == 0  # two odd exchanges are not yet a step
    for s in after[2:]:
        clock.add(*s)
    assert clock.steps == 1
    assert clock.offset_at(after[-1][0]) == pytest.approx(12.0 - 100.0 - 300 / 60, abs=0.1e-3)
