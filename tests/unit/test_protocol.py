"""The wire codec: golden bytes, property round trips, and a decoder fuzz test."""

import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cave.geometry.samples import TrackerSample
from cave.wire.protocol import (
    HEADER,
    READY_TIMING,
    SWAP_STATS,
    Bye,
    Frame,
    Hello,
    Message,
    ObjectState,
    ProtocolError,
    Ready,
    Swap,
    decode,
    encode,
)

GOLDEN = {
    # header: "CAVE", version 1, type, flags (u16), frame (u64), send time (f64), all little-endian
    "swap": (Message(Swap(), frame=7, send_time=1.5), "43415645010400000700000000000000000000000000f83f"),
    "hello": (Message(Hello("front")), "4341564501010000000000000000000000000000000000000566726f6e7401"),
    "bye": (Message(Bye("left"), frame=3), "434156450105000003000000000000000000000000000000046c656674"),
    "ready": (
        Message(Ready("left", 0xDEADBEEF, 2.0), frame=258, send_time=0.5, flags=1),
        "43415645010301000201000000000000000000000000e03fefbeadde0000000000000040046c6566740000",
    ),
    "sample": (
        Message(TrackerSample(1.0, "head", (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), 3, (0.5,)), frame=1),
        "43415645010600000100000000000000"
        "0000000000000000"
        "000000000000f03f"
        "0000000000000000"
        "000000000000f03f"
        "0000000000000000"
        "0000000000000000"
        "0000000000000000"
        "0000000000000000"
        "000000000000f03f"
        "03000000"
        "01"
        "000000000000e03f"
        "04"
        "68656164",
    ),
}

IDENTITY = tuple(float(v) for v in (1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1))


def a_frame(n_objects=2):
    objs = tuple(
        ObjectState(
            IDENTITY[:3] + (0.1 * k,) + IDENTITY[4:],
            ("none", "left", "right")[k % 3],
            k % 2 == 1,
            k == 0,
            7.5,
        )
        for k in range(n_objects)
    )
    return Frame(12.25, (0.0, 1.6, 0.3), (0.0, 0.0, 0.0, 1.0), (-0.032, 1.52, 0.25), (0.032, 1.52, 0.25),
                 (0.2, 1.1, 0.0), (0.0, 0.6, 0.0, 0.8), 1, 1, True, objs)  # fmt: skip


@pytest.mark.parametrize("name", GOLDEN)
def test_golden_bytes(name):
    message, hexdata = GOLDEN[name]
    assert encode(message).hex() == hexdata
    assert decode(bytes.fromhex(hexdata)) == message


def test_frame_layout_golden():
    data = encode(Message(a_frame(1), frame=9, send_time=2.0))
    assert len(data) == 24 + 8 * 21 + 4 + 1 + 1 + 2 + (16 * 8 + 1 + 1 + 2 + 8)
    assert data[24:32] == struct.pack("<d", 12.25)
    assert data[24 + 8 * 21 : 24 + 8 * 21 + 8] == bytes.fromhex("0100000001010100")
    # object 0: no eye suppressed (00), grabbed (flags bit1: 02), reserved 0000, omega 7.5
    assert data[-12:] == bytes.fromhex("00020000") + struct.pack("<d", 7.5)
    assert data[24 + 8 * 21 + 8 : 24 + 8 * 21 + 8 + 8 * 4] == struct.pack("<4d", 1, 0, 0, 0)  # model row 0


finite = st.floats(-1e6, 1e6, allow_nan=False)
names = st.text(st.characters(min_codepoint=33, max_codepoint=126), min_size=1, max_size=20)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**64 - 1), finite, st.integers(0, 65535), names, st.integers(0, 2**32 - 1), finite)
def test_round_trip_small_messages(frame, t, flags, name, digest, ms):
    for body in (
        Swap(),
        Hello(name),
        Bye(name),
        Ready(name, digest, ms),
        Ready(name, digest, ms, ((1, 2, digest),)),
    ):
        m = Message(body, frame=frame, send_time=t, flags=flags)
        # the flags that say a block follows are the encoder's: set from the body, whatever was asked
        owned = {Swap: SWAP_STATS, Ready: READY_TIMING}.get(type(body), 0)
        assert decode(encode(m)) == Message(body, frame=frame, send_time=t, flags=flags & ~owned)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 6), finite, st.lists(finite, min_size=3, max_size=3), st.integers(0, 2**32 - 1),
       st.lists(st.floats(-1, 1), max_size=4))  # fmt: skip
def test_round_trip_frame_and_sample(n, t, pos, buttons, axes):
    f = a_frame(n)
    f = Frame(
        t,
        tuple(pos),
        f.head_quat,
        f.eye_left,
        f.eye_right,
        f.wand_pos,
        f.wand_quat,
        buttons,
        0,
        False,
        f.objects,
    )
    m = Message(f, frame=n)
    assert decode(encode(m)) == m
    s = Message(TrackerSample(t, "wand", tuple(pos), (0.0, 0.6, 0.0, 0.8), buttons, tuple(axes)))
    assert decode(encode(s)) == s


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: b"EVAC" + d[4:], "magic"),
        (lambda d: d[:4] + b"\x02" + d[5:], "version"),
        (lambda d: d[:5] + b"\x09" + d[6:], "unknown message type"),
        (lambda d: d[:-1], "length|objects"),
        (lambda d: d + b"\0", "length|objects|trailing"),
        (lambda d: d[:16] + struct.pack("<d", float("nan")) + d[24:], "non-finite"),
        (lambda d: d[:24] + struct.pack("<d", float("inf")) + d[32:], "non-finite"),
        (lambda d: d[:56] + struct.pack("<d", 5.0) + d[64:], "quaternion"),
        (lambda d: d[:10], "shorter"),
    ],
)
def test_decoder_rejects(mutate, match):
    data = encode(Message(a_frame(2), frame=1))
    with pytest.raises(ProtocolError, match=match):
        decode(mutate(data))


def test_encoder_rejects_bad_content():
    with pytest.raises(ProtocolError):
        encode(Message(Hello("")))
    with pytest.raises(ProtocolError):
        encode(Message(Hello("x" * 65)))
    with pytest.raises(ProtocolError):
        encode(Message(Ready("a", 1, float("nan"))))


def test_fuzz_decoder_raises_only_protocol_error():
    rng = random.Random(11)
    seeds = [encode(m) for m, _ in GOLDEN.values()] + [encode(Message(a_frame(3), frame=5))]
    for _ in range(20000):
        data = bytearray(rng.choice(seeds))
        op = rng.random()
        if op < 0.3:
            data = bytearray(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
            if rng.random() < 0.5:
                data[:6] = b"CAVE\x01" + bytes([rng.randrange(1, 7)])
        else:
            for _ in range(rng.randrange(1, 5)):
                k = rng.randrange(len(data))
                if rng.random() < 0.6:
                    data[k] = rng.randrange(256)
                elif rng.random() < 0.5:
                    del data[k]
                else:
                    data.insert(k, rng.randrange(256))
        try:
            m = decode(bytes(data))
        except ProtocolError:
            continue
        assert encode(m) is not None  # whatever decodes re-encodes: it is a valid message
    assert HEADER.size == 24
