"""The FRAME extension block (navigation, extra viewers, application payload): round trips,
and garbage (every truncation, random byte flips, lying lengths) is only ever a ProtocolError."""

from __future__ import annotations

import json
import random
import struct

import pytest

from cave.wire.protocol import (
    FRAME_EXTENDED,
    HEADER,
    MAX_PAYLOAD,
    Frame,
    Message,
    ObjectState,
    ProtocolError,
    ViewerObject,
    ViewerState,
    decode,
    encode,
)

NAV = (2.0, 0.0, 0.0, 0.5, 0.0, 2.0, 0.0, -1.0, 0.0, 0.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)
OBJ = ObjectState((1.0, 0, 0, 0, 0, 1.0, 0, 1.2, 0, 0, 1.0, -0.5, 0, 0, 0, 1.0), "left", True, False, 7.5)


def extended() -> Frame:
    viewers = (ViewerState("second", (-0.03, 1.5, 0.2), (0.03, 1.5, 0.2), True, (ViewerObject("right", True, 9.0),)),
               ViewerState("audience", (0.0, 1.2, 1.0), (0.06, 1.2, 1.0), False, (ViewerObject(),)))  # fmt: skip
    payload = json.dumps({"app": "A", "v": 2, "state": {"x": [1, 2.5]}, "events": []}).encode()
    return Frame(1.25, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), (-0.032, 1.6, 0.0), (0.032, 1.6, 0.0),
                 objects=(OBJ,), navigation=NAV, viewers=viewers, app=payload)  # fmt: skip


def test_an_extended_frame_round_trips_and_sets_its_flag():
    raw = encode(Message(extended(), frame=9, flags=1))
    m = decode(raw)
    assert m.flags == 1 | FRAME_EXTENDED and m.body == extended()
    assert m.body.app_data == {"app": "A", "v": 2, "state": {"x": [1, 2.5]}, "events": []}
    plain = Frame(1.25, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), (-0.032, 1.6, 0.0), (0.032, 1.6, 0.0), objects=(OBJ,))
    raw_plain = encode(Message(plain, flags=FRAME_EXTENDED))  # a stray flag on a plain frame is cleared
    assert decode(raw_plain).flags == 0 and len(raw_plain) < len(raw)


def test_every_truncation_is_a_protocol_error():
    raw = encode(Message(extended()))
    for n in range(len(raw)):
        with pytest.raises(ProtocolError):
            decode(raw[:n])


def test_random_byte_flips_are_only_ever_protocol_errors():
    raw = bytearray(encode(Message(extended())))
    rng = random.Random(14)
    outcomes = {"ok": 0, "error": 0}
    for _ in range(4000):
        b = bytearray(raw)
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(HEADER.size, len(b))] = rng.randrange(256)
        try:
            m = decode(bytes(b))
        except ProtocolError:
            outcomes["error"] += 1
            continue
        outcomes["ok"] += 1
        assert m.body.app == b"" or isinstance(m.body.app_data, dict)  # a payload that decodes is an object
        assert decode(encode(m)).body == m.body  # and what decodes re-encodes to the same content
    assert outcomes["error"] > 100 and outcomes["ok"] > 100


def test_lying_lengths_and_bad_values_are_refused():
    good = encode(Message(extended()))
    tail = good.rindex(struct.pack("<I", len(extended().app)))
    for n in (len(extended().app) + 1, MAX_PAYLOAD + 1, 0xFFFFFFFF):
        with pytest.raises(ProtocolError, match="payload length"):
            decode(good[:tail] + struct.pack("<I", n) + good[tail + 4 :])
    with pytest.raises(ProtocolError, match="not affine"):
        decode(encode(Message(Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (0, 1.6, 0), (0.06, 1.6, 0),
                                    navigation=NAV[:12] + (0.0, 0.0, 1.0, 1.0)))))  # fmt: skip
    with pytest.raises(ProtocolError, match="object states"):
        encode(Message(Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (0, 1.6, 0), (0.06, 1.6, 0), objects=(OBJ,),
                             viewers=(ViewerState("v", (0, 1, 0), (0, 1, 0)),))))  # fmt: skip
    with pytest.raises(ProtocolError, match="non-finite"):
        encode(Message(Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (0, 1.6, 0), (0.06, 1.6, 0),
                             navigation=(float("nan"),) + NAV[1:])))  # fmt: skip
    with pytest.raises(ProtocolError, match="at most"):
        encode(Message(Frame(0.0, (0, 1.6, 0), (0, 0, 0, 1), (0, 1.6, 0), (0.06, 1.6, 0), app=b"{}" * MAX_PAYLOAD)))
