"""DTrack datagrams and the VRPN message codec."""

import random
import struct

import numpy as np
import pytest

from cave.geometry.poses import quat_from_euler, quat_to_matrix
from tracking.dtrack import FLYSTICK_BASE, MARKER_BASE, DTrackError, parse_dtrack
from tracking.vrpn import (
    POS_QUAT_TYPE,
    SENDER_DESCRIPTION,
    TYPE_DESCRIPTION,
    VrpnError,
    VrpnTracker,
    check_cookie,
    cookie,
    encode_description,
    encode_message,
    encode_pos_quat,
    pad8,
    parse_messages,
)


def col_major(q):
    return " ".join(f"{v:.6f}" for v in quat_to_matrix(q).T.ravel())


def test_dtrack_6d_6df2_3d_and_unknown_lines():
    q = quat_from_euler((0.3, -0.2, 1.0), "xyz")
    text = (
        "fr 21753\r\nts 39596.024\r\n6dcal 2\r\n"
        f"6d 2 [0 1.000][326.848 -187.216 109.503 -160.4704 -3.6963 -7.0913][{col_major(q)}] "
        f"[1 -1.000][0 0 0][{col_major([0, 0, 0, 1])}]\n"
        f"6df2 1 1 [0 1.000 8 2][100 200 300][{col_major([0, 0, 0, 1])}][5 0.5 -0.25]\n"
        "3d 1 [7 1.000][10.0 20.0 30.0]\n"
        "gl 0\nwhatever 1 2 3\n"
    )
    f = parse_dtrack(text.encode())
    assert f.frame == 21753 and f.timestamp == pytest.approx(39596.024)
    body, stick, marker = f.records  # the body with quality -1 is dropped
    assert body.station == 1 and body.pos == pytest.approx((0.326848, -0.187216, 0.109503))
    assert min(np.abs(np.subtract(body.quat, q)).max(), np.abs(np.add(body.quat, q)).max()) < 1e-5
    assert stick.station == FLYSTICK_BASE + 1 and stick.buttons == 5 and stick.axes == (0.5, -0.25)
    assert marker.station == MARKER_BASE + 8 and marker.pos == pytest.approx((0.01, 0.02, 0.03))


def test_dtrack_v1_blocks_without_angles_are_accepted():
    f = parse_dtrack(f"6d 1 [3 0.9][1 2 3][{col_major([0, 0, 0, 1])}]".encode())
    assert f.records[0].station == 4


@pytest.mark.parametrize(
    "text, kept",
    [
        ("6d 2 [0 1.0][1 2 3][1 0 0 0 1 0 0 0 1]", 1),  # count says 2, one body: the body is kept
        ("6d 1 [0 1.0][1 2 3][1 0 0 0 1 0 0 0 2]", 0),  # not a rotation
        ("6d 1 [0 1.0][1 2 x][1 0 0 0 1 0 0 0 1]", 0),
        ("6d 1 [0 1.0][1 2 nan][1 0 0 0 1 0 0 0 1]", 0),
        ("6df2 1 1 [0 1.0 8 2][1 2 3][1 0 0 0 1 0 0 0 1][5 0.5]", 0),  # controls missing
    ],
)
def test_dtrack_malformed_known_lines_are_named_not_raised(text, kept):
    f = parse_dtrack(text.encode())
    assert len(f.records) == kept
    assert f.problems and all(p.startswith("DTrack line ") and "\n" not in p for p in f.problems)
    assert f.dropped == (1 if text.startswith(("6d ", "6df2")) else 0)


def test_dtrack_garbage_datagram_raises_its_error():
    with pytest.raises(DTrackError, match="no DTrack line"):
        parse_dtrack(b"\x00\xff GET / HTTP/1.1\r\n")


def test_dtrack_fuzz_raises_only_its_error():
    rng = random.Random(3)
    base = f"fr 1\n6d 1 [0 1.0][1 2 3][{col_major([0, 0, 0, 1])}]\n".encode()
    for _ in range(3000):
        data = bytearray(base)
        for _ in range(rng.randrange(1, 6)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        try:
            f = parse_dtrack(bytes(data))
        except DTrackError:
            continue
        for r in f.records:
            assert abs(np.linalg.norm(r.quat) - 1) < 1e-6 and np.isfinite(r.pos).all()


def test_vrpn_cookie_and_framing():
    c = cookie()
    assert len(c) == 24 and c.startswith(b"vrpn: ver. 07.38  0")
    check_cookie(b"vrpn: ver. 07.35  0".ljust(24, b"\0"))  # same major version
    with pytest.raises(VrpnError):
        check_cookie(b"HTTP/1.1 200 OK".ljust(24, b"\0"))
    m = encode_message(3, 7, b"abc", 10, 20, 1)
    assert struct.unpack(">IiiiiI", m[:24]) == (27, 10, 20, 3, 7, 1) and len(m) == 32
    assert pad8(27 - 24) == 8 and m[27:] == b"\0" * 5


def test_vrpn_messages_map_names_and_decode_pos_quat():
    stream = (
        encode_description(0, SENDER_DESCRIPTION, "Tracker0")
        + encode_description(1, SENDER_DESCRIPTION, "Other")
        + encode_description(5, TYPE_DESCRIPTION, POS_QUAT_TYPE)
        + encode_pos_quat(0, 5, 1, (0.1, 1.6, 0.2), (0, 0, 0.6, 0.8), 3, 500000)
        + encode_pos_quat(1, 5, 0, (9, 9, 9), (0, 0, 0, 1))  # another device: ignored
    )
    split = len(stream) - 10
    msgs, used = parse_messages(stream[:split])
    assert used < split and len(msgs) == 4
    more, used2 = parse_messages(stream[used:])
    assert used + used2 == len(stream)
    tracker = VrpnTracker("Tracker0")
    records = [r for r in (tracker.handle(m) for m in msgs + more) if r is not None]
    (r,) = records
    assert r.station == 2 and r.pos == (0.1, 1.6, 0.2) and r.quat == pytest.approx((0, 0, 0.6, 0.8))
    assert r.device_time == pytest.approx(3.5)


def test_vrpn_impossible_length_is_an_error():
    with pytest.raises(VrpnError):
        parse_messages(struct.pack(">IiiiiI", 3, 0, 0, 0, 0, 0))


def test_vrpn_fuzz_raises_only_its_error_and_yields_only_valid_records():
    rng = random.Random(5)
    good = encode_description(0, SENDER_DESCRIPTION, "Tracker0") + encode_description(
        7, TYPE_DESCRIPTION, POS_QUAT_TYPE
    )
    good += b"".join(
        encode_pos_quat(0, 7, k % 3, (0.1 * k, 1.6, 0.0), (0.0, 0.0, 0.6, 0.8)) for k in range(1500)
    )
    streams = [bytes(rng.randrange(256) for _ in range(100_000))]
    for _ in range(20):
        data = bytearray(good)
        for _ in range(30):
            data[rng.randrange(len(data))] = rng.randrange(256)
        streams.append(bytes(data))
    total = 0
    for stream in streams:
        tracker = VrpnTracker("Tracker0")
        buf = stream
        try:
            msgs, used = parse_messages(buf)
        except VrpnError:
            continue
        assert 0 <= used <= len(buf)
        for m in msgs:
            try:
                r = tracker.handle(m)
            except VrpnError:
                continue
            if r is not None:
                total += 1
                assert r.station >= 1 and abs(np.linalg.norm(r.quat) - 1) < 1e-9 and np.isfinite(r.pos).all()
    assert sum(len(s) for s in streams) >= 100_000 and total > 1000
