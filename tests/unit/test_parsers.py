"""FASTRAK / IS-900 and Flock parsers on records built from the format rules, plus fuzzing."""

import math
import random
import struct

import numpy as np
import pytest

from cave.geometry.poses import quat_from_euler
from tracking.fastrak import CM, INCH, FastrakFormat, encode_fastrak, parse_fastrak
from tracking.flock import POSITION_ANGLES, POSITION_QUATERNION, FlockFormat, encode_flock, parse_flock
from tracking.records import Record, quat_from_zyx_deg

FORMATS = [
    FastrakFormat((2, 11, 16, 0), binary=True),
    FastrakFormat((2, 11, 16, 0), binary=False),
    FastrakFormat((2, 4, 1), binary=False, unit_m=INCH),
    FastrakFormat((2, 4, 1), binary=True, unit_m=INCH),
    FastrakFormat((2, 11, 21, 22, 23, 0), binary=True, stations=frozenset(range(1, 13))),
    FastrakFormat((2, 11, 21, 22, 23, 0), binary=False, stations=frozenset(range(1, 13))),
]
FLOCKS = [
    FlockFormat(POSITION_QUATERNION),
    FlockFormat(POSITION_ANGLES),
    FlockFormat(POSITION_QUATERNION, group=True),
    FlockFormat(POSITION_ANGLES, group=True, full_scale_in=72.0),
    FlockFormat(POSITION_QUATERNION, group=True, full_scale_in=144.0, ert=True),
]


def some_records(n, stations=(1, 2), seed=0, with_time=False):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        out.append(
            Record(
                stations[k % len(stations)], tuple(rng.uniform(-0.5, 0.5, 3)), tuple(q),
                buttons=int(rng.integers(0, 2)), axes=tuple(rng.uniform(-1, 1, 2).round(2)),
                device_time=k * 0.01 if with_time else None,
            )
        )  # fmt: skip
    return out


def same_rotation(a, b, tol):
    return min(np.abs(np.subtract(a, b)).max(), np.abs(np.add(a, b)).max()) < tol


def check_valid(records, fmt_stations):
    for r in records:
        assert r.station in fmt_stations
        assert all(math.isfinite(v) for v in (*r.pos, *r.quat))
        assert abs(np.linalg.norm(r.quat) - 1) < 1e-9


def test_fastrak_binary_record_byte_layout():
    fmt = FastrakFormat((2, 11, 16, 0), binary=True, unit_m=CM)
    r = Record(2, (0.01, -0.02, 0.5), (0.0, 0.0, 0.0, 1.0), buttons=1)
    data = encode_fastrak(r, fmt)
    assert len(data) == fmt.record_size == 3 + 12 + 16 + 2 + 1
    assert data[:3] == b"02 " and data[-3:] == b" 1 "
    assert struct.unpack("<3f", data[3:15]) == pytest.approx((1.0, -2.0, 50.0))
    assert struct.unpack("<4f", data[15:31]) == (1.0, 0.0, 0.0, 0.0)  # w, x, y, z on the wire


def test_fastrak_ascii_fields_touch_and_are_cut_by_column():
    fmt = FastrakFormat((2, 4, 1), binary=False, unit_m=INCH)
    data = b"01 -123.45  10.00-100.00 -90.00  45.50 179.99\r\n"
    (r,) = parse_fastrak(data, fmt).records
    assert r.pos == pytest.approx((-123.45 * INCH, 10.0 * INCH, -100.0 * INCH))
    assert same_rotation(r.quat, quat_from_euler((-90.0, 45.5, 179.99), "zyx", degrees=True), 1e-12)


@pytest.mark.parametrize("fmt", FORMATS, ids=lambda f: f"{f.items}-{'bin' if f.binary else 'ascii'}")
def test_fastrak_round_trip(fmt):
    stations = (1, 2, 11, 12) if max(fmt.stations) > 4 else (1, 2)
    recs = some_records(40, stations, with_time=21 in fmt.items)
    stream = b"".join(encode_fastrak(r, fmt) for r in recs)
    res = parse_fastrak(stream, fmt)
    assert len(res.records) == 40 and res.consumed == len(stream) and res.resyncs == 0
    tol = 2e-4 if fmt.binary else 6e-4
    for a, b in zip(recs, res.records):
        assert a.station == b.station
        assert np.allclose(a.pos, b.pos, atol=1e-6 if fmt.binary else 0.006 * fmt.unit_m + 1e-9)
        assert same_rotation(a.quat, b.quat, tol if 11 in fmt.items else 2e-3)
        if 22 in fmt.items:
            assert b.buttons == a.buttons and np.allclose(b.axes, a.axes, atol=0.01)
        if 21 in fmt.items:
            assert b.device_time == pytest.approx(a.device_time, abs=1e-3)


@pytest.mark.parametrize("fmt", FORMATS[:2], ids=["bin", "ascii"])
def test_fastrak_resync_after_truncation_garbage_and_dropped_byte(fmt):
    recs = some_records(6)
    enc = [encode_fastrak(r, fmt) for r in recs]
    truncated = enc[0] + enc[1][:-7] + enc[2]  # a record cut short
    garbage = enc[0] + b"\xff\x00garbage0x9" + enc[1] + enc[2]
    dropped = enc[0] + enc[1][:10] + enc[1][11:] + enc[2]  # one byte lost mid-record
    for stream in (truncated, garbage, dropped):
        res = parse_fastrak(stream, fmt)
        stations_and_pos = [(r.station, round(r.pos[0], 4)) for r in res.records]
        want = [(recs[k].station, round(recs[k].pos[0], 4)) for k in (0, 2)]
        assert stations_and_pos[0] == want[0] and stations_and_pos[-1] == want[1]
        assert res.resyncs >= 1 and res.consumed == len(stream)
    # an incomplete record at the end is kept for the next read, not dropped
    res = parse_fastrak(enc[0] + enc[1][:12], fmt)
    assert len(res.records) == 1 and res.consumed == len(enc[0])


def test_fastrak_rejects_broken_invariants():
    fmt = FormatsBin = FORMATS[0]
    good = encode_fastrak(some_records(1)[0], FormatsBin)
    bad = [
        b"1" + good[1:],  # not a data record
        good[:1] + b"7" + good[2:],  # station not configured
        good[:2] + b"#" + good[3:],  # error byte neither space nor letter
        good[:-1] + b"x",  # trailing space missing
        good[:3] + struct.pack("<3f", math.nan, 0, 0) + good[15:],
        good[:15] + struct.pack("<4f", 0.5, 0.5, 0.5, 0.0) + good[31:],  # |q| = 0.87
        good[:-3] + b" 7 ",  # stylus neither 0 nor 1
    ]
    for data in bad:
        assert parse_fastrak(data, fmt).records == []


def test_is900_hex_station_and_buttons():
    fmt = FORMATS[4]
    r = Record(
        12, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0), buttons=0b100001, axes=(1.0, -1.0), device_time=12.5
    )
    data = encode_fastrak(r, fmt)
    assert data[1:2] == b"C"
    (got,) = parse_fastrak(data, fmt).records
    assert got.station == 12 and got.buttons == 0b100001 and got.device_time == pytest.approx(12.5)
    assert got.axes == pytest.approx((1.0, -1.0), abs=0.01)


def test_euler_conversion_matches_cave_poses():
    for az, el, roll in ((10, 20, 30), (-170, 80, 5), (179, -89, -179)):
        assert same_rotation(
            quat_from_zyx_deg(az, el, roll), quat_from_euler((az, el, roll), "zyx", True), 1e-12
        )


@pytest.mark.parametrize("fmt", FLOCKS, ids=lambda f: f"{f.mode}-g{int(f.group)}-{f.full_scale_in:g}")
def test_flock_round_trip_and_phasing(fmt):
    recs = some_records(30, (1, 2) if fmt.group else (1,))
    enc = [encode_flock(r, fmt) for r in recs]
    for e in enc:
        assert len(e) == fmt.record_size and e[0] & 0x80 and not any(b & 0x80 for b in e[1:])
    res = parse_flock(b"".join(enc), fmt)
    assert len(res.records) == 30 and res.resyncs == 0
    step = fmt.full_scale_in / 32768 * 0.0254 * 4
    for a, b in zip(recs, res.records):
        assert np.allclose(a.pos, b.pos, atol=step) and a.station == b.station
        assert same_rotation(a.quat, b.quat, 3e-3)


def test_flock_word_encoding_rule():
    # W = 0x1234: lsb = (W >> 2) & 0x7F, msb = (W >> 9) & 0x7F; phasing bit on byte 0
    fmt = FlockFormat(POSITION_ANGLES)
    w = 0x1234
    word = bytes([((w >> 2) & 0x7F) | 0x80, (w >> 9) & 0x7F])
    rest = bytes([0, 0] * 5)
    (r,) = parse_flock(word + rest, fmt).records
    assert r.pos[0] == pytest.approx((0x1234 & ~3) * 36 / 32768 * 0.0254)
    neg = bytes([0x80 | 0x00, 0x40]) + rest  # msb 0x40 -> bit 15 set -> negative
    (r,) = parse_flock(neg, fmt).records
    assert r.pos[0] == pytest.approx(-32768 * 36 / 32768 * 0.0254)


def test_flock_resync_after_dropped_byte_and_bad_group_address():
    fmt = FlockFormat(POSITION_QUATERNION, group=True)
    recs = some_records(4, (1, 2))
    enc = [encode_flock(r, fmt) for r in recs]
    dropped = enc[0] + enc[1][:5] + enc[1][6:] + enc[2] + enc[3]
    res = parse_flock(dropped, fmt)
    assert [r.station for r in res.records] == [1, 1, 2] and res.resyncs == 1
    bad_address = enc[0][:-1] + bytes([40])
    assert parse_flock(bad_address + enc[1], fmt).records[0].station == 2


def mutate(stream: bytes, rng: random.Random, n: int) -> bytes:
    data = bytearray(stream)
    for _ in range(n):
        k = rng.randrange(len(data))
        op = rng.random()
        if op < 0.4:
            data[k] = rng.randrange(256)
        elif op < 0.7:
            del data[k]
        else:
            data.insert(k, rng.randrange(256))
    return bytes(data)


@pytest.mark.parametrize(
    "which", ["fastrak-bin", "fastrak-ascii", "isense-bin", "flock-quat", "flock-angles"]
)
def test_fuzz_never_raises_and_never_invents_records(which):
    rng = random.Random(which)
    if which.startswith("flock"):
        fmt = FlockFormat(POSITION_QUATERNION if "quat" in which else POSITION_ANGLES, group=True)
        parse, enc, stations = parse_flock, encode_flock, set(range(1, 31))
    else:
        fmt = {"fastrak-bin": FORMATS[0], "fastrak-ascii": FORMATS[1], "isense-bin": FORMATS[4]}[which]
        parse, enc, stations = parse_fastrak, encode_fastrak, fmt.stations
    random_bytes = bytes(rng.randrange(256) for _ in range(100_000))
    good = b"".join(enc(r, fmt) for r in some_records(3000, (1, 2)))
    mutated = mutate(good, rng, 3000)
    for stream in (random_bytes, mutated[:100_000], b"0" * 5000, b"01 " * 3000):
        for start in range(0, len(stream), 8192):  # fed in chunks, as a driver would
            res = parse(stream[start : start + 8192], fmt)
            assert 0 <= res.consumed <= len(stream[start : start + 8192])
            check_valid(res.records, stations)
    assert len(parse(mutated, fmt).records) > 1000  # most good records survive the mutations
