"""DTrack per body: the parser drops bad bodies alone, Flysticks keep their controls while
occluded, and the receiver reports trouble as status instead of raising (issue 10)."""

from __future__ import annotations

import errno
import logging
import math
import socket

import pytest

from tracking.dtrack import (
    FLYSTICK_BASE,
    MARKER_BASE,
    MAX_PROBLEMS,
    DTrackError,
    DTrackReceiver,
    parse_dtrack,
)
from tracking.dtrack_emulator import Body, column_major, encode_datagram, fuzz_dtrack, record_problem
from tracking.sources import RecordSource

EYE = "1 0 0 0 1 0 0 0 1"
HEAD = f"[0 1.000][100 1600 200][{EYE}]"


class FakeClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def rx():
    clock = FakeClock()
    r = DTrackReceiver(0, host="127.0.0.1", clock=clock, silent_warn_s=2.0, sleep=lambda s: None)
    r.fake_clock = clock
    yield r
    r.close()


def send(rx: DTrackReceiver, data: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(data, ("127.0.0.1", rx.port))


def read_some(rx: DTrackReceiver, tries: int = 100) -> list:
    """Loopback delivery is not instant: read with a real timeout until something comes."""
    for _ in range(tries):
        got = rx.read(0.05)
        if got:
            return got
    return []


# ------------------------------------------------------------------ observed point 1
def test_zero_timeout_read_before_any_datagram_returns_nothing(rx):
    for timeout in (0.0, 0.0, 0.01, -1.0, float("nan")):
        assert rx.read(timeout) == []
    assert rx.status == "waiting" and rx.socket_errors == 0


def test_zero_timeout_read_returns_what_is_queued(rx):
    send(rx, f"fr 1\n6d 1 {HEAD}\n".encode())
    got = read_some(rx)
    assert [r.station for _, r in got] == [1] and rx.status == "running"
    assert rx.read(0.0) == []


class FailingSocket:
    """Looks readable to select (the real socket's descriptor) but every recv fails."""

    def __init__(self, real: socket.socket, code: int) -> None:
        self.real, self.code = real, code

    def fileno(self) -> int:
        return self.real.fileno()

    def recv(self, n: int) -> bytes:
        raise OSError(self.code, "injected failure")

    def close(self) -> None:
        self.real.close()

    def detach(self) -> int:
        return self.real.detach()


def test_socket_errors_are_status_not_exceptions(rx, caplog):
    real = rx.sock
    rx.sock = FailingSocket(real, errno.ENOBUFS)
    send(rx, f"fr 1\n6d 1 {HEAD}\n".encode())
    with caplog.at_level(logging.WARNING, "cave.tracking"):
        for _ in range(50):
            assert rx.read(0.05) == []
            if rx.socket_errors:
                break
    assert rx.socket_errors >= 1 and rx.status == "lost"
    assert "receive failed: injected failure" in rx.last_error and rx.problems.total >= 1
    rx.sock = real  # the failure passes: the queued datagram is still there
    assert [r.station for _, r in read_some(rx)] == [1] and rx.status == "running"


def test_an_unusable_socket_is_reopened_on_the_same_port(rx):
    port = rx.port
    real = rx.sock
    rx.sock = FailingSocket(real, errno.EBADF)
    send(rx, b"fr 1\n")
    for _ in range(50):
        rx.read(0.05)
        if rx.socket_errors:
            break
    assert rx.status == "lost" and "reopening" in rx.last_error
    real.close()  # the old descriptor is really gone now (FailingSocket.detach forgets it)
    rx.sock = FailingSocket(socket.socket(socket.AF_INET, socket.SOCK_DGRAM), errno.EBADF)
    assert rx.read(0.0) == []  # reopens here
    assert rx.port == port and rx.sock.getsockname()[1] == port
    send(rx, f"fr 2\n6d 1 {HEAD}\n".encode())
    assert [r.station for _, r in read_some(rx)] == [1] and rx.status == "running"


def test_read_after_close_returns_nothing(rx):
    rx.close()
    assert rx.read(0.0) == [] and rx.read(0.01) == []


# ------------------------------------------------------------------ observed point 4
def test_a_nan_in_one_body_drops_that_body_only():
    data = f"fr 5\n6d 3 {HEAD} [1 1.0][1 2 nan][{EYE}] [2 1.0][4 5 6][{EYE}]\n6df2 1 1 [0 1.0 8 2][0 1000 0][{EYE}][1 0 0]\n"
    f = parse_dtrack(data.encode())
    assert [r.station for r in f.records] == [1, 3, FLYSTICK_BASE + 1]
    assert f.frame == 5 and f.dropped == 1
    assert len(f.problems) == 1 and "body 2 of 3" in f.problems[0] and "non-finite" in f.problems[0]


def test_the_52_byte_datagram_that_raised_index_error():
    data = b"6df2 1 1 [0 1.00 -32 1][1 2 3][1 0 0 0 1 0 0 0 1][]\n"
    assert len(data) == 52
    f = parse_dtrack(data)
    assert f.records == [] and f.dropped == 1 and "button count" in f.problems[0]


@pytest.mark.parametrize(
    "ident, why",
    [
        ("1e60 1.0", "id"),
        ("-1 1.0", "id"),
        ("1.5 1.0", "id"),
        ("99 1.0", "id"),  # station 100 would collide with the Flysticks
        ("99999999999 1.0", "id"),
        ("0 nan", "quality"),
        ("0", "needs 2"),
        ("0 1.0 7", "needs 2"),
    ],
)
def test_ids_outside_what_dtrack_sends_are_rejected_per_body(ident, why):
    f = parse_dtrack(f"6d 2 [{ident}][1 2 3][{EYE}] [5 1.0][1 2 3][{EYE}]".encode())
    assert [r.station for r in f.records] == [6]
    assert f.dropped == 1 and why in f.problems[0]


@pytest.mark.parametrize(
    "line, dropped",
    [
        (f"6d 1e60 {HEAD}", 1),
        (f"6d -1 {HEAD}", 1),
        (f"6d 99999 {HEAD}", 1),
        (f"6d 1 {HEAD} [1 1.0][1 2 3]", 2),  # blocks do not form whole bodies
        (f"6df2 1e60 1 [0 1.0 8 2][0 0 0][{EYE}][1 0 0]", 1),
        (f"6df2 1 [0 1.0 8 2][0 0 0][{EYE}][1 0 0]", 1),  # ndef missing
    ],
)
def test_bad_counts_drop_their_line_only(line, dropped):
    f = parse_dtrack(f"fr 9\n{line}\n3d 1 [4 1.0][10 20 30]\n".encode())
    assert [r.station for r in f.records] == [MARKER_BASE + 5] and f.frame == 9
    assert f.dropped == dropped and "line dropped" in f.problems[0]


@pytest.mark.parametrize(
    "pos, rot, why",
    [
        ("1 2", EYE, "needs 3"),
        ("1 2 x", EYE, "non-numeric"),
        ("1e300 0 0", EYE, "beyond"),
        ("1 2 3", "1 0 0 0 1 0 0 0", "needs 9"),
        ("1 2 3", "1 0 0 0 1 0 0 0 -1", "not a rotation"),  # a reflection
        ("1 2 3", "1e300 0 0 0 1e300 0 0 0 1e300", "not a rotation"),  # would overflow the checks
        ("1 2 3", "0 0 0 0 0 0 0 0 0", "not a rotation"),
    ],
)
def test_malformed_poses_drop_their_body(pos, rot, why):
    f = parse_dtrack(f"6d 2 [0 1.0][{pos}][{rot}] [1 1.0][1 2 3][{EYE}]".encode())
    assert [r.station for r in f.records] == [2] and f.dropped == 1 and why in f.problems[0]


def test_duplicate_ids_keep_the_first():
    f = parse_dtrack(f"6d 2 {HEAD} [0 1.0][9 9 9][{EYE}]".encode())
    assert len(f.records) == 1 and f.records[0].pos == pytest.approx((0.1, 1.6, 0.2))
    assert "twice" in f.problems[0]


def test_bad_frame_and_timestamp_lines_drop_the_datagram():
    # issue 21.5: as ART's SDK, a datagram whose fr or ts line is malformed is not used at all
    for bad in ("fr 1e60", "ts 1e9"):
        with pytest.raises(DTrackError, match="datagram dropped"):
            parse_dtrack(f"{bad}\n6d 1 {HEAD}\n".encode())


def test_non_ascii_bytes_spoil_only_their_body():
    data = f"fr 1\n6d 2 {HEAD} [1 1.0][1 2 \xff][{EYE}]\n".encode("latin-1")
    f = parse_dtrack(data)
    assert [r.station for r in f.records] == [1] and f.dropped == 1


def test_a_datagram_with_nothing_dtrack_raises_its_error():
    with pytest.raises(DTrackError, match="no DTrack line"):
        parse_dtrack(b"\x00\x01\x02\xff\xfe")
    with pytest.raises(DTrackError):
        parse_dtrack(b"")


# ------------------------------------------------------------------ Flysticks
def test_6df2_untracked_flystick_keeps_buttons_and_joystick():
    zero = " ".join(["0"] * 9)
    f = parse_dtrack(
        f"6df2 2 2 [0 -1.000 8 2][0 0 0][{zero}][5 0.5 -2] [1 1.0 8 2][1 2 3][{EYE}][0 0 0]".encode()
    )
    occluded, seen = f.records
    assert occluded.station == FLYSTICK_BASE + 1 and not occluded.pose_valid
    assert occluded.buttons == 5 and occluded.axes == (0.5, -1.0)  # clamped to -1 .. 1
    assert occluded.pos == (0.0, 0.0, 0.0) and occluded.quat == (0.0, 0.0, 0.0, 1.0)
    assert seen.pose_valid and f.dropped == 0 and not f.problems


def test_6df2_broken_pose_keeps_controls_but_broken_controls_drop_the_flystick():
    f = parse_dtrack(f"6df2 1 1 [0 1.0 8 2][nan 0 0][{EYE}][3 0 0]".encode())
    assert f.records[0].buttons == 3 and not f.records[0].pose_valid and f.dropped == 1
    # unknown buttons are never reported as "all released"
    for controls in ("3 0", "x 0 0", "3 nan 0", "4294967296 0 0"):
        f = parse_dtrack(f"6df2 1 1 [0 1.0 8 2][1 2 3][{EYE}][{controls}]".encode())
        assert f.records == [] and f.dropped == 1, controls


def test_6df2_counts_beyond_the_sdk_limits_are_rejected():
    for ident in ("0 1.0 33 2", "0 1.0 8 9", "0 1.0 1e60 2", "0 1.0 8"):
        f = parse_dtrack(f"6df2 1 1 [{ident}][1 2 3][{EYE}][1 0 0]".encode())
        assert f.records == [] and f.dropped == 1, ident


def test_6df2_buttons_are_masked_to_their_count():
    f = parse_dtrack(f"6df2 1 1 [0 1.0 4 0][1 2 3][{EYE}][255]".encode())
    assert f.records[0].buttons == 0x0F and f.records[0].axes == ()


def test_old_6df_flystick_line_is_read():
    m = " ".join(f"{v:.6f}" for v in column_major((0.0, 0.0, math.sin(0.3), math.cos(0.3))))
    f = parse_dtrack(
        f"6df 2 [0 1.000 1][261.1 116.5 41.1 19.65 -57.35 116.59][{m}] [1 -1.000 0x22][0 0 0][{EYE}]".encode()
    )
    stick = f.records[0]
    assert stick.station == FLYSTICK_BASE + 1 and stick.buttons == 1 and stick.axes == (0.0, 0.0)
    assert stick.pos == pytest.approx((0.2611, 0.1165, 0.0411)) and stick.pose_valid
    assert stick.quat == pytest.approx((0.0, 0.0, math.sin(0.3), math.cos(0.3)))
    assert f.dropped == 1 and "buttons" in f.problems[0]  # "0x22" is not DTrack's decimal
    # joystick directions travel in bits 4..7 (ART's SDK): 0x20 left -1, 0x80 right +1, 0x10 -1, 0x40 +1
    for bt, axes in ((0x20, (-1.0, 0.0)), (0x80, (1.0, 0.0)), (0x10, (0.0, -1.0)), (0x40 | 0x80, (1.0, 1.0))):
        (stick,) = parse_dtrack(f"6df 1 [0 -1.000 {bt}][0 0 0 0 0 0][{' '.join(['0'] * 9)}]".encode()).records
        assert stick.axes == axes and stick.buttons == bt and not stick.pose_valid


def test_receiver_holds_the_last_good_pose_and_a_release_during_occlusion_releases(rx):
    stick = Body(0, (0.5, 1.0, -0.5), (0.0, 0.0, 0.0, 1.0), buttons=1)
    out = rx.feed(encode_datagram(1, 10.0, flysticks=[stick]), 1.0)
    assert [(r.buttons, r.pose_valid) for _, r in out] == [(1, True)]
    occluded = Body(0, (0.5, 1.0, -0.5), quality=-1.0, buttons=0)
    out = rx.feed(encode_datagram(2, 10.1, flysticks=[occluded]), 2.0)
    ((t, r),) = out
    assert t == 2.0 and r.buttons == 0 and not r.pose_valid
    assert r.pos == pytest.approx((0.5, 1.0, -0.5)) and r.quat == pytest.approx((0.0, 0.0, 0.0, 1.0))
    # through the source, the release reaches the consumer as a valid sample
    source = RecordSource(rx, {FLYSTICK_BASE + 1: "wand"})
    send(rx, encode_datagram(3, 10.2, flysticks=[occluded]))
    for _ in range(100):
        samples = source.read(0.05)
        if samples:
            break
    assert [(s.sensor, s.buttons, s.pos) for s in samples] == [("wand", 0, pytest.approx((0.5, 1.0, -0.5)))]


def test_a_flystick_never_seen_is_not_delivered_at_the_origin(rx):
    assert (
        rx.feed(encode_datagram(1, 1.0, flysticks=[Body(0, (0, 0, 0), quality=-1.0, buttons=1)]), 1.0) == []
    )
    assert rx.unheld == 1


# ------------------------------------------------------------------ status, problems, warnings
def test_status_waiting_running_lost_and_one_warning_each_way(rx, caplog):
    clock = rx.fake_clock
    with caplog.at_level(logging.WARNING, "cave.tracking"):
        for _ in range(30):  # 3 s of fake time without a sender
            clock.t += 0.1
            assert rx.read(0.0) == [] and rx.status == "waiting"
        silent = [m for m in caplog.messages if "no data" in m]
        assert len(silent) == 1 and "DTrack UDP 127.0.0.1" in silent[0]
        rx.feed(f"fr 1\n6d 1 {HEAD}\n".encode(), clock.t)
        rx.read(0.0)
        assert rx.status == "running"
        assert len([m for m in caplog.messages if "data again" in m]) == 1
        clock.t += 1.0
        rx.read(0.0)
        assert rx.status == "running"
        clock.t += 1.5
        for _ in range(5):
            rx.read(0.0)
        assert rx.status == "lost"
        assert len([m for m in caplog.messages if "no data" in m]) == 2


def test_problems_and_their_log_lines_are_bounded(rx, caplog):
    clock = rx.fake_clock
    with caplog.at_level(logging.WARNING, "cave.tracking"):
        for k in range(2000):
            rx.feed(f"fr {k}\n6d 2 {HEAD} [1 1.0][1 2 nan][{EYE}]\n".encode(), clock.t)
            clock.t += 0.01  # 20 s in all
        assert rx.dropped == 2000 and rx.bad_datagrams == 2000 and rx.problem_count == 2000
        assert (
            len(rx.problems) == MAX_PROBLEMS and "body 2 of 2" in rx.problems[0] and rx.problems.total == 2000
        )
        assert len(caplog.messages) <= 5
        clock.t += 60.0
        rx.feed(f"6d 1 [0 nan][1 2 3][{EYE}]\n".encode(), clock.t)
        assert "more problems in the last minute" in caplog.messages[-1]


def test_garbage_datagrams_are_counted_not_raised(rx):
    assert rx.feed(b"\xff\xfe\x00garbage", 1.0) == []
    assert rx.bad_datagrams == 1 and "no DTrack line" in rx.last_error and rx.errors == 1
    assert rx.status == "waiting"  # garbage is not DTrack data: still waiting for the tracker


# ------------------------------------------------------------------ emulator and fuzz
def test_emulator_datagrams_decode_to_what_was_sent():
    q = (0.1, -0.2, 0.3, math.sqrt(1 - 0.14))
    bodies = [Body(0, (0.1, 1.6, -0.2), q), Body(4, (1.0, 2.0, 3.0), quality=-1.0)]
    sticks = [Body(0, (0.3, 1.1, 0.0), q, buttons=0b101, axes=(0.25, -1.0))]
    for old in (False, True):
        f = parse_dtrack(encode_datagram(42, 3600.25, bodies, sticks, [Body(7, (0.0, 0.0, 0.01))], old))
        assert f.frame == 42 and f.timestamp == pytest.approx(3600.25) and not f.problems
        head, stick, marker = f.records  # the untracked body is not sent
        assert head.station == 1 and head.pos == pytest.approx((0.1, 1.6, -0.2), abs=1e-6)
        assert (
            min(max(abs(a - b) for a, b in zip(head.quat, q)), max(abs(a + b) for a, b in zip(head.quat, q)))
            < 1e-5
        )
        assert stick.station == FLYSTICK_BASE + 1
        # 6df: the joystick is bits 4..7 of the buttons (down: 0x10); 6df2 sends it as values
        assert (stick.buttons, stick.axes) == ((0b101 | 0x10, (0.0, -1.0)) if old else (0b101, (0.25, -1.0)))
        assert marker.station == MARKER_BASE + 8


def test_fuzz_raises_only_dtrack_error_and_invents_nothing():
    result = fuzz_dtrack(100_000, seed=10)
    assert result.bytes_fed >= 100_000 and result.datagrams > 100
    assert result.unexpected == [] and result.bad_records == []
    assert result.records > 0 and result.dropped > 0 and result.dtrack_errors > 0  # every path taken


def test_record_problem_catches_what_the_fuzz_must_not_see():
    from tracking.records import Record

    assert record_problem(Record(1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))) is None
    assert "station" in record_problem(Record(10**60, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    assert "non-finite" in record_problem(Record(1, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    assert "unit" in record_problem(Record(1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 2.0)))
