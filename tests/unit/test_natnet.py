"""NatNet (OptiTrack Motive) 3.x and 4.x: the decoder round-trips every section, never raises on
garbage, keeps what is safe, and agrees bit for bit with an independent decoder (issue 26)."""

from __future__ import annotations

import math
import random
import struct

import pytest

from tracking.natnet import (
    LAYOUT_3,
    LAYOUT_40P,
    LAYOUT_41,
    NAT_FRAMEOFDATA,
    NatNetFrame,
    NatNetReceiver,
    RigidBody,
    RigidBodyDescription,
    ServerInfo,
    connect_request,
    decode,
    layout_for,
    parse_version,
)
from tracking.natnet_emulator import (
    CLOCK_HZ,
    WAND_ID,
    demo_frame,
    encode_frame,
    encode_model_def,
    encode_server_info,
    frame_payload,
    fuzz_natnet,
    message,
)

VERSIONS = [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)]


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def rounded(f: NatNetFrame) -> NatNetFrame:
    """``f`` with every pose value as float32 carries it (what a decoder must give back exactly)."""

    def body(b: RigidBody) -> RigidBody:
        return b._replace(pos=tuple(map(f32, b.pos)), quat=tuple(map(f32, b.quat)), error=f32(b.error))

    f.rigid_bodies = [body(b) for b in f.rigid_bodies]
    f.skeletons = [(i, [body(b) for b in bones]) for i, bones in f.skeletons]
    return f


@pytest.mark.parametrize("version", VERSIONS)
def test_round_trip_of_every_section(version):
    lay = layout_for(version)
    sent = rounded(demo_frame(41, 7.25, lay, frozenset({WAND_ID})))
    for v in (version, None):  # the version given, and found by fit
        d = decode(encode_frame(sent, version), v)
        assert d.problems == [] and d.message_id == NAT_FRAMEOFDATA and not d.broken
        got = d.frame
        assert got.layout == lay.name and got.frame == 41
        head, wand = got.rigid_bodies
        assert head == sent.rigid_bodies[0] and head.valid and head.id == 1
        assert wand.id == WAND_ID and not wand.valid  # the tracking-valid flag (params bit 0) off
        assert got.skeletons == sent.skeletons and got.skeletons[0][1][1].id == (7 << 16) | 2
        assert (
            len(got.marker_sets) == 2 and got.marker_sets[0][0] == "head" and len(got.marker_sets[0][1]) == 3
        )
        assert len(got.legacy_markers) == 1 and len(got.labeled_markers) == 3
        assert [m.id >> 16 for m in got.labeled_markers] == [1, 1, 1] and got.labeled_markers[
            0
        ].params == 0x0C
        assert got.force_plates == [(1, [[0.0, 0.5], [1.0, 1.5]])] and got.devices == [(2, [[0.25]])]
        assert len(got.assets) == (1 if lay.assets else 0)
        assert got.timestamp == 7.25 and got.timecode == sent.timecode
        assert (got.mid_exposure, got.data_received, got.transmit) == (
            sent.mid_exposure, sent.data_received, sent.transmit)  # fmt: skip
        assert got.latency_s(CLOCK_HZ) == pytest.approx(0.004) and got.latency_s(None) is None
        assert (got.precision_s is not None) == lay.precision and got.params == 0


def test_layouts_of_the_versions():
    assert [layout_for(v) for v in ((2, 9), (3, 0), (3, 1), (4, 0), (4, 1), (4, 4))] == [
        None, LAYOUT_3, LAYOUT_3, LAYOUT_3, LAYOUT_41, LAYOUT_41]  # fmt: skip
    assert parse_version("auto") is None and parse_version("4.1") == (4, 1)
    with pytest.raises(ValueError):
        parse_version("four")


def test_a_40_server_with_precision_timestamps_is_found_by_fit():
    """NatNetClient.py reads the precision words from 4.0 on, PacketClient.cpp from 4.1: both fit."""
    f = demo_frame(3, 1.0, LAYOUT_40P)
    data = encode_frame(f, (4, 0), layout=LAYOUT_40P)
    assert decode(data, None).frame.layout == LAYOUT_40P.name
    wrong = decode(data, (4, 0))  # read as PacketClient's 4.0: two words too many
    assert wrong.broken and "timestamps lost" in wrong.problems[0] and len(wrong.frame.rigid_bodies) == 2


@pytest.mark.parametrize("version, other", [((3, 1), (4, 1)), ((4, 1), (3, 1))])
def test_a_wrong_version_is_one_problem_and_no_bodies(version, other):
    data = encode_frame(demo_frame(5, 2.0, layout_for(version)), version)
    d = decode(data, other)
    assert d.broken and len(d.problems) == 1 and (d.frame is None or d.frame.rigid_bodies == [])
    assert "frame dropped" in d.problems[0] or "timestamps lost" in d.problems[0]


def test_bad_bodies_are_dropped_alone():
    f = demo_frame(9, 3.0, LAYOUT_41)
    f.rigid_bodies = [
        RigidBody(1, (math.nan, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),
        RigidBody(2, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 0.5), 0.0, True),
        RigidBody(3, (0.0, 1e9, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),
        RigidBody(-4, (0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),
        RigidBody(5, (0.5, 1.5, -0.5), (0.0, 0.0, 0.0, 1.0), 0.0, True),
        RigidBody(6, (math.nan,) * 3, (0.0,) * 4, 0.0, False),  # untracked: its values are not used
    ]
    for v in ((4, 1), None):
        d = decode(encode_frame(f, (4, 1)), v)
        assert [b.id for b in d.frame.rigid_bodies] == [5, 6] and d.dropped == 4 and not d.broken
        assert len(d.problems) == 4 and all("body dropped" in p for p in d.problems)
        assert d.frame.timestamp == 3.0  # the rest of the frame is whole


@pytest.mark.parametrize("version", [(3, 1), (4, 1)])
def test_a_frame_cut_after_its_rigid_bodies_keeps_them(version):
    data = encode_frame(demo_frame(12, 4.0, layout_for(version)), version)
    cut = data[: len(data) - 40]  # the suffix and a bit more gone
    d = decode(cut, version)
    assert [b.id for b in d.frame.rigid_bodies] == [1, 2] and d.frame.timestamp is None
    assert d.frame.mid_exposure is None and any("cut off" in p for p in d.problems) and d.broken
    early = decode(data[:30], version)  # cut inside the marker sets: nothing is safe
    assert early.frame is None and any("frame dropped" in p for p in early.problems)


def test_oversized_counts_and_sizes_are_problems_not_allocations():
    payload = bytearray(frame_payload(demo_frame(1, 1.0, LAYOUT_41), LAYOUT_41))
    for at, value in ((4, 2**31 - 1), (8, 2**31 - 1), (4, -5)):  # marker set count, its byte size
        bad = bytearray(payload)
        bad[at : at + 4] = struct.pack("<i", value)
        d = decode(message(NAT_FRAMEOFDATA, bytes(bad)), (4, 1))
        assert d.frame is None and "does not fit" in d.problems[0]


def test_a_41_section_that_does_not_fill_its_size_is_refused():
    f = demo_frame(1, 1.0, LAYOUT_41)
    payload = bytearray(frame_payload(f, LAYOUT_41))
    i = payload.index(struct.pack("<i", 2) + struct.pack("<i", 76))  # 2 rigid bodies, 76 bytes
    payload[i + 4 : i + 8] = struct.pack("<i", 80)
    d = decode(message(NAT_FRAMEOFDATA, bytes(payload)), (4, 1))
    assert d.frame is None and "do not fill their byte size" in d.problems[0]


def test_server_info_and_model_definitions():
    info = ServerInfo("Motive", (3, 1, 2, 0), (4, 1, 0, 0), CLOCK_HZ, 1511, True, "239.255.42.99")
    data = encode_server_info(info)
    assert len(data) == 4 + 279 and decode(data).server == info
    old = ServerInfo("Motive", (2, 3, 0, 0), (2, 9, 0, 0))
    assert decode(encode_server_info(old)).server == old  # a 2.x server: sSender only
    no_clock = data[: 4 + 264] + struct.pack("<Q", 0) + data[4 + 272 :]
    for broken in (data[:100], message(1, data[4:100]), message(1, b"\xff" * 279), no_clock):
        d = decode(broken)
        assert d.server is None and d.problems
    bodies = [
        RigidBodyDescription("head", 1, -1, (0.0, 0.0, 0.0)),
        RigidBodyDescription("wand", 2, -1, (0.5, 0, 0)),
    ]
    assert decode(encode_model_def(bodies, (4, 1)), (4, 1)).models == bodies
    assert decode(encode_model_def(bodies, (3, 1)), (3, 1)).models == bodies
    # 4.1: a dataset this decoder does not read (a force plate) is skipped by its byte size
    one = encode_model_def(bodies[1:], (4, 1))[8:]  # the wand's dataset, after the header and the count
    plate = struct.pack("<ii", 3, 10) + b"\x01" * 10
    d = decode(message(5, struct.pack("<i", 2) + plate + one), (4, 1))
    assert d.models == bodies[1:] and d.problems == []
    before = decode(message(5, struct.pack("<i", 2) + plate[:4] + plate[8:] + one[4:]), (3, 1))
    assert before.models == [] and before.problems == []  # 3.x: no size to skip by, the reading stops
    overrun = decode(message(5, struct.pack("<i", 1) + struct.pack("<ii", 1, 3) + one[8:]), (4, 1))
    assert "overruns its byte size" in overrun.problems[0] or "does not fit" in overrun.problems[0]
    assert len(connect_request()) == 4 + 273 and connect_request()[4:8] == b"Ping"


def test_messages_that_are_not_frames():
    assert decode(b"\x07").problems[0].startswith("NatNet message of 1 bytes")
    assert decode(struct.pack("<HH", 10, 0)).problems == []  # a keep-alive: nothing, quietly
    assert "not one NatNet defines" in decode(struct.pack("<HH", 42, 0)).problems[0]
    extra = encode_frame(demo_frame(1, 1.0, LAYOUT_3), (3, 1)) + b"junk"
    d = decode(extra, (3, 1))
    assert len(d.frame.rigid_bodies) == 2 and "4 bytes after" in d.problems[0]


def test_before_3_0_is_refused_with_a_problem():
    data = encode_frame(demo_frame(1, 1.0, LAYOUT_3), (3, 1))
    d = decode(data, (2, 9))
    assert d.frame is None and "before 3.0 are not supported" in d.problems[0]


def test_fuzz_never_raises_and_never_invents_a_bad_body():
    r = fuzz_natnet(3000, seed=26)
    assert r.ok, (r.unexpected, r.bad_bodies)
    assert r.frames > 300 and r.problems > 1000  # the fuzz reached the frame decoder, and was refused often


def test_random_bytes_under_every_version_never_raise():
    rng = random.Random(7)
    for k in range(2000):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 120)))
        if k % 2:
            data = struct.pack("<HH", NAT_FRAMEOFDATA, len(data)) + data
        for v in (None, (3, 0), (4, 1)):
            d = decode(data, v)
            assert all(isinstance(p, str) and "\n" not in p for p in d.problems)


# ------------------------------------------------------------------------------ the receiver, fed directly
class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def rx():
    clock = FakeClock()
    r = NatNetReceiver("", "unicast", command_port=9, interface="127.0.0.1", clock=clock, silent_warn_s=2.0)
    r.fake = clock
    yield r
    r.close()


def frames(rx, numbers, version=(4, 1), occluded=frozenset(), dt=1 / 120):
    out = []
    for n in numbers:
        rx.fake.t += dt
        out += rx.feed(
            encode_frame(demo_frame(n, n / 120, layout_for(version), occluded), version), rx.fake.t
        )
    return out


def test_receiver_orders_frames_and_counts_what_the_network_did(rx):
    got = frames(rx, [1, 2, 3, 5, 4, 5, 6, 6, 9])
    assert [r.station for _, r in got] == [1, 2] * 6  # 1 2 3 5 6 9: 4 late, 5 and 6 again duplicates
    assert (rx.late, rx.duplicates, rx.missed, rx.restarts) == (1, 2, 3, 0)
    assert rx.status == "running" and rx.frame.frame == 9 and rx.layout == LAYOUT_41.name


def test_receiver_follows_a_restart(rx, caplog):
    frames(rx, range(500, 510))
    got = frames(rx, [1])  # far back: Motive restarted
    assert rx.restarts == 1 and len(got) == 2 and "Motive restarted" in caplog.text
    frames(rx, range(2, 5))
    assert rx.restarts == 1 and rx.frame.frame == 4
    frames(rx, [20, 30])
    assert frames(rx, [25]) == [] and rx.late == 1  # a late datagram is not a restart
    frames(rx, [28, 27])  # with 25, three in a row behind the newest: a restart after all
    assert rx.restarts == 2 and rx.frame.frame == 27
    frames(rx, [10], dt=1.0)  # a small step back after a silence: a restart too
    assert rx.restarts == 3


def test_receiver_holds_an_untracked_body_and_marks_it(rx):
    first = frames(rx, [1], occluded=frozenset({WAND_ID}))
    assert [r.station for _, r in first] == [1] and rx.unheld == 1  # no good pose yet: not delivered
    good = [r for _, r in frames(rx, [2]) if r.station == WAND_ID][0]
    held = [r for _, r in frames(rx, [3, 4], occluded=frozenset({WAND_ID})) if r.station == WAND_ID]
    assert len(held) == 2 and all(
        not r.pose_valid and r.pos == good.pos and r.quat == good.quat for r in held
    )
    assert good.pose_valid


def test_receiver_time_stamps_are_mid_exposure(rx):
    rx.feed(
        encode_server_info(ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), CLOCK_HZ, 1511, False)), rx.fake.t
    )
    (t, r), _ = frames(rx, [1])
    assert rx.latency_s == pytest.approx(0.004) and t == pytest.approx(rx.fake.t - 0.004)
    assert r.device_time == pytest.approx(1 / 120, abs=1e-6)  # mid-exposure ticks / clock rate
    rx.stamp = "arrival"
    (t, _), _ = frames(rx, [2])
    assert t == rx.fake.t


def test_receiver_counts_garbage_and_a_wrong_configured_version(rx):
    rx.configured_version, rx._layout = (3, 1), LAYOUT_3
    assert frames(rx, [1, 2]) == [] and rx.bad_datagrams == 2 and rx.problems.total == 2
    rx.configured_version, rx._layout = None, LAYOUT_3  # auto: the frames' own layout wins
    assert len(frames(rx, [3])) == 2 and rx.layout == LAYOUT_41.name
    rx.feed(b"\x00" * 3, rx.fake.t)
    assert rx.problems.total == 3 and rx.status == "running"  # the refitted frame was no problem


# ------------------------------------------------------------------------------ the independent decoder
@pytest.mark.parametrize("version", VERSIONS)
def test_poses_agree_bit_for_bit_with_the_natnet_package(version):
    """The PyPI package ``natnet`` (an independent pure-Python NatNet client) decodes the same
    packets: frame numbers, rigid bodies (id, position, quaternion, tracking-valid flag), skeleton
    bones, labeled markers and the hi-res stamps agree exactly. (It reads no 4.1 precision
    timestamp, so its 4.1 frame params are another field's bytes: not compared.) Skips only where
    the package cannot be imported."""
    pytest.importorskip("natnet", reason="the independent NatNet decoder (PyPI 'natnet') is not installed")
    from natnet.data_frame import DataFrame
    from natnet.packet_buffer import PacketBuffer
    from natnet.version import Version as TheirVersion

    rng = random.Random(hash(version) & 0xFFFF)
    worst = 0.0
    for k in range(200):
        occluded = frozenset({WAND_ID}) if k % 7 == 0 else frozenset()
        data = encode_frame(demo_frame(k + 1, rng.uniform(0, 30), layout_for(version), occluded), version)
        ours = decode(data, version).frame
        theirs = DataFrame.read_from_buffer(PacketBuffer(data[4:]), TheirVersion(*version))
        assert theirs.prefix.frame_number == ours.frame
        assert len(theirs.rigid_bodies) == len(ours.rigid_bodies)
        for a, b in zip(ours.rigid_bodies, theirs.rigid_bodies, strict=True):
            assert (a.id, a.valid) == (b.id_num, b.tracking_valid)
            dp = max(abs(x - y) for x, y in zip(a.pos, b.pos, strict=True))
            dq = max(abs(x - y) for x, y in zip(a.quat, b.rot, strict=True))
            worst = max(worst, dp, dq)
            assert dp <= 1e-9 and dq == 0.0 and a.pos == tuple(b.pos)  # bit for bit
        bones = [bone for _, bs in ours.skeletons for bone in bs]
        assert [(x.id, x.pos, x.quat) for x in bones] == [
            (y.id_num, y.pos, y.rot) for s in theirs.skeletons for y in s.rigid_bodies]  # fmt: skip
        assert [(m.id, m.pos) for m in ours.labeled_markers] == [
            (m.id_num, m.pos) for m in theirs.labeled_markers
        ]
        s = theirs.suffix
        assert (s.timecode, s.timestamp, s.stamp_camera_mid_exposure, s.stamp_transmit) == (
            ours.timecode, ours.timestamp, ours.mid_exposure, ours.transmit)  # fmt: skip
    assert worst == 0.0
