"""VRPN buttons and analogs (golden bytes), device plans, every address form, the receiver's
behaviour without a server, and the fuzz of the whole client parser."""

from __future__ import annotations

import logging
import socket
import struct
import time

import pytest

from cave.config import Vrpn
from cave.errors import CaveError
from tests.timing import scaled
from tracking.vrpn import (
    ANALOG_TYPE,
    BUTTON_CHANGE_TYPE,
    BUTTON_STATES_TYPE,
    POS_QUAT_TYPE,
    SENDER_DESCRIPTION,
    TYPE_DESCRIPTION,
    VrpnAddress,
    VrpnAddressError,
    VrpnDecoder,
    VrpnReceiver,
    VrpnStream,
    cookie,
    decode_analog,
    decode_button_change,
    decode_button_states,
    encode_analog,
    encode_button_change,
    encode_button_states,
    encode_description,
    encode_message,
    encode_pos_quat,
    parse_address,
    parse_messages,
    plan_devices,
)
from tracking.vrpn_emulator import emulator_stream, fuzz_vrpn

# ------------------------------------------------------------------ golden bytes

# vrpn_Button Change from sender 3, type 7, t = 10 s 20 us, sequence 5: button 2 pressed
BUTTON_CHANGE_BYTES = bytes.fromhex(
    "00000020" "0000000a" "00000014" "00000003" "00000007" "00000005"  # length 24 + 8, time, ids, seq
    "00000002" "00000001"  # i32 button, i32 state
)
# vrpn_Button States: 3 buttons, 1 0 1 (16 payload bytes: no padding)
BUTTON_STATES_BYTES = bytes.fromhex(
    "00000028" "00000000" "00000000" "00000003" "00000008" "00000000"
    "00000003" "00000001" "00000000" "00000001"
)
# vrpn_Analog Channel: f64 count 2.0, then 0.5 and -1.0
ANALOG_BYTES = bytes.fromhex(
    "00000030" "00000000" "00000000" "00000004" "00000009" "00000000"
    "4000000000000000" "3fe0000000000000" "bff0000000000000"
)
# vrpn_Button States with 1 button: 8 payload bytes, length 32
BUTTON_STATES_ONE = bytes.fromhex("00000020000000000000000000000003000000080000000000000001" "00000001")


def test_button_change_golden_bytes_both_ways():
    assert encode_button_change(3, 7, 2, 1, 10, 20, 5) == BUTTON_CHANGE_BYTES
    (m,), used = parse_messages(BUTTON_CHANGE_BYTES)
    assert used == 32 and (m.sender, m.kind, m.seconds, m.microseconds) == (3, 7, 10, 20)
    assert decode_button_change(m.payload) == (2, 1)


def test_button_states_golden_bytes_both_ways():
    assert encode_button_states(3, 8, [1, 0, 1]) == BUTTON_STATES_BYTES
    (m,), used = parse_messages(BUTTON_STATES_BYTES)
    assert used == 40 and decode_button_states(m.payload) == (1, 0, 1)
    (one,), _ = parse_messages(BUTTON_STATES_ONE)
    assert decode_button_states(one.payload) == (1,)


def test_analog_golden_bytes_both_ways():
    assert encode_analog(4, 9, [0.5, -1.0]) == ANALOG_BYTES
    (m,), used = parse_messages(ANALOG_BYTES)
    assert used == 48 and decode_analog(m.payload) == (0.5, -1.0)


@pytest.mark.parametrize(
    "payload",
    [
        b"",
        struct.pack(">i", 2),  # too short
        struct.pack(">iii", 2, 1, 0),  # too long
        struct.pack(">ii", 256, 1),  # beyond vrpn_BUTTON_MAX_BUTTONS
        struct.pack(">ii", -1, 1),
    ],
)
def test_malformed_button_change_is_refused(payload):
    assert decode_button_change(payload) is None


@pytest.mark.parametrize(
    "payload",
    [
        b"\0\0\0",
        struct.pack(">i", 2) + struct.pack(">i", 1),  # says 2, has 1
        struct.pack(">i", 257) + b"\0" * 4 * 257,  # more than 256 buttons
        struct.pack(">i", -1),
    ],
)
def test_malformed_button_states_are_refused(payload):
    assert decode_button_states(payload) is None


@pytest.mark.parametrize(
    "payload",
    [
        b"\0" * 7,
        struct.pack(">dd", 2.0, 0.5),  # says 2, has 1
        struct.pack(">dd", 1.5, 0.5),  # not a whole count
        struct.pack(">d", 129.0) + b"\0" * 8 * 129,  # more than vrpn_CHANNEL_MAX
        struct.pack(">dd", float("nan"), 0.5),
        struct.pack(">dd", 1.0, float("inf")),
        struct.pack(">dd", 1.0, float("nan")),
    ],
)
def test_malformed_analog_is_refused(payload):
    assert decode_analog(payload) is None


# ------------------------------------------------------------------ devices and decoding

WAND_VRPN = Vrpn("Tracker0@h", buttons="Wand0", axes="Wand0")
SENSORS = {"head": 1, "wand": 2}


def described(senders: dict[str, int], types: dict[str, int]) -> bytes:
    return b"".join(encode_description(i, SENDER_DESCRIPTION, n) for n, i in senders.items()) + b"".join(
        encode_description(i, TYPE_DESCRIPTION, n) for n, i in types.items()
    )


S = {"Tracker0": 5, "Wand0": 2, "Other": 9}
T = {POS_QUAT_TYPE: 11, BUTTON_CHANGE_TYPE: 3, BUTTON_STATES_TYPE: 4, ANALOG_TYPE: 17}


def records_of(decoder: VrpnDecoder, data: bytes):
    msgs, used = parse_messages(data)
    assert used == len(data)
    out = []
    for m in msgs:
        out += decoder.handle(m)
    return out


def test_buttons_and_axes_join_the_wand_and_a_change_alone_yields_the_held_pose():
    d = VrpnDecoder(plan_devices("Tracker0", WAND_VRPN, SENSORS))
    got = records_of(d, described(S, T) + encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 1, 1))
    assert got == []  # no wand pose yet: the mask waits for it
    stream = encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 0, (0, 1.6, 0), (0, 0, 0, 1), 7, 0)
    stream += encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 1, (0.2, 1.0, -0.3), (0, 0, 0.6, 0.8), 7, 0)
    stream += encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 0, 1, 8, 0)  # press 0: 0b11
    stream += encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 0, 1, 8, 0)  # same again: nothing
    stream += encode_analog(S["Wand0"], T[ANALOG_TYPE], [0.25, -0.5], 9, 0)
    stream += encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 1, 0, 10, 0)  # release 1: 0b01
    stream += encode_button_states(S["Wand0"], T[BUTTON_STATES_TYPE], [0, 0, 1], 11, 0)  # 0b100
    stream += encode_button_change(S["Other"], T[BUTTON_CHANGE_TYPE], 5, 1)  # not the wand's device
    stream += encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 40, 1)  # beyond 32 bits: ignored
    got = records_of(d, stream)
    head, wand, *changes = got
    assert (head.station, head.buttons, head.axes) == (1, 0, ())
    assert (wand.station, wand.buttons, wand.pos) == (2, 0b10, (0.2, 1.0, -0.3))
    assert [(r.station, r.buttons, r.axes, r.device_time) for r in changes] == [
        (2, 0b11, (), 8.0),
        (2, 0b11, (0.25, -0.5), 9.0),
        (2, 0b01, (0.25, -0.5), 10.0),
        (2, 0b100, (0.25, -0.5), 11.0),
    ]
    assert all(r.pos == (0.2, 1.0, -0.3) and r.quat == pytest.approx((0, 0, 0.6, 0.8)) for r in changes)
    more = records_of(d, encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 1, (0.3, 1.0, -0.3), (0, 0, 0, 1)))
    assert [(r.buttons, r.axes) for r in more] == [(0b100, (0.25, -0.5))]
    assert d.dropped == 0


def test_malformed_payloads_of_known_types_are_dropped_and_counted_not_raised():
    seen = []
    d = VrpnDecoder(plan_devices("Tracker0", WAND_VRPN, SENSORS), on_drop=seen.append)
    stream = described(S, T)
    stream += encode_message(S["Wand0"], T[BUTTON_CHANGE_TYPE], b"\0" * 5)
    stream += encode_message(S["Wand0"], T[ANALOG_TYPE], struct.pack(">dd", 3.0, 1.0))
    stream += encode_message(S["Tracker0"], T[POS_QUAT_TYPE], b"\0" * 63)
    stream += encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 0, (float("nan"), 0, 0), (0, 0, 0, 1))
    stream += encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 0, (0, 0, 0), (0, 0, 0, 2))  # not unit
    stream += encode_description(5000, SENDER_DESCRIPTION, "Huge")  # id beyond VRPN's table
    assert records_of(d, stream) == []
    assert d.dropped == 6 == len(seen) and "Wand0 vrpn_Button Change" in seen[0]


def test_head_and_wand_on_two_devices_with_the_same_sensor_number():
    """Tracker0 sensor 0 is the head, Wand0 sensor 0 the wand: both "station 1" in walls.yaml."""
    vrpn = Vrpn("tcp://h:3883", head="Tracker0", wand="Wand0", buttons="Wand0")
    plan = plan_devices("", vrpn, {"head": 1, "wand": 1})
    d = VrpnDecoder(plan)
    stream = described(S, T)
    stream += encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 0, (0, 1.7, 0), (0, 0, 0, 1))
    stream += encode_pos_quat(S["Wand0"], T[POS_QUAT_TYPE], 0, (0.4, 1.1, 0), (0, 0, 0, 1))
    stream += encode_pos_quat(S["Tracker0"], T[POS_QUAT_TYPE], 1, (9, 9, 9), (0, 0, 0, 1))  # claims no role
    stream += encode_button_change(S["Wand0"], T[BUTTON_CHANGE_TYPE], 3, 1)
    got = [(plan.roles[r.station], r.pos[1], r.buttons) for r in records_of(d, stream)]
    assert got == [("head", 1.7, 0), ("wand", 1.1, 0), ("wand", 1.1, 8)]


def test_ids_are_per_connection_so_a_new_stream_maps_names_afresh():
    plan = plan_devices("Tracker0", Vrpn("Tracker0@h"), SENSORS)
    first = VrpnStream(plan)
    a = cookie() + described({"Tracker0": 1}, {POS_QUAT_TYPE: 2})
    a += encode_pos_quat(1, 2, 0, (0, 1, 0), (0, 0, 0, 1))
    assert [r.station for r in first.feed(a)] == [1]
    second = VrpnStream(plan)  # the server restarted: other ids; the old ones mean nothing now
    b = cookie() + described({"Other": 1, "Tracker0": 4}, {"vrpn_Base ping": 2, POS_QUAT_TYPE: 6})
    b += encode_pos_quat(1, 6, 0, (9, 9, 9), (0, 0, 0, 1)) + encode_pos_quat(4, 2, 0, (9, 9, 9), (0, 0, 0, 1))
    b += encode_pos_quat(4, 6, 1, (0, 1, 0), (0, 0, 0, 1))
    assert [r.station for r in second.feed(b)] == [2]


# ------------------------------------------------------------------ addresses


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("Tracker0@tracker.lab", ("Tracker0", "tracker.lab", 3883)),
        ("Tracker0@tracker.lab:3884", ("Tracker0", "tracker.lab", 3884)),
        ("Tracker0@tcp://tracker.lab:3883", ("Tracker0", "tracker.lab", 3883)),
        ("Tracker0@tcp://tracker.lab", ("Tracker0", "tracker.lab", 3883)),
        ("Tracker0@tcp:tracker.lab:4000", ("Tracker0", "tracker.lab", 4000)),
        ("Tracker0@x-vrpn://10.0.0.5:3883", ("Tracker0", "10.0.0.5", 3883)),
        ("Tracker0@x-vrpn:10.0.0.5", ("Tracker0", "10.0.0.5", 3883)),
        ("DTrack@127.0.0.1:3883", ("DTrack", "127.0.0.1", 3883)),
        ("tcp://tracker.lab:3883", ("", "tracker.lab", 3883)),  # the device named in the config
        ("x-vrpn://tracker.lab", ("", "tracker.lab", 3883)),
        ("tracker.lab:3890", ("", "tracker.lab", 3890)),
    ],
)
def test_every_address_form_vrpn_clients_accept(text, want):
    assert parse_address(text) == VrpnAddress(*want)


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("", "non-empty"),
        ("Tracker0@", "no host"),
        ("@tracker.lab", "no device"),
        ("Tracker0@tracker.lab:", "bad port"),
        ("Tracker0@tracker.lab:0", "bad port"),
        ("Tracker0@tracker.lab:70000", "bad port"),
        ("Tracker0@tracker.lab:38a3", "bad port"),
        ("Tracker0@tcp://", "no host"),
        ("Tracker0@tracker.lab:3883/x", "expected HOST[:PORT]"),
        ("Tracker0@x-vrsh://tracker.lab/vrpn_server,-f,vrpn.cfg", "rsh"),
        ("Tracker0@file:session.vrpn", "log file"),
        ("Tracker0@mpi://node1", "MPI"),
        ("Tracker0@udp://tracker.lab:3883", "unknown scheme 'udp'"),
        ("Tracker 0@tracker.lab", "white space"),
        ("a@b@c", "more than one"),
    ],
)
def test_bad_addresses_raise_one_line_naming_the_address(text, why):
    with pytest.raises(VrpnAddressError) as err:
        parse_address(text)
    msg = str(err.value)
    assert why in msg and "\n" not in msg and (repr(text) in msg or not text)
    assert isinstance(err.value, CaveError) and isinstance(err.value, ValueError)


def test_a_location_only_address_needs_the_device_in_the_config():
    with pytest.raises(VrpnAddressError, match="names no device"):
        VrpnReceiver(Vrpn("tcp://127.0.0.1:3883"), SENSORS)
    rx = VrpnReceiver(Vrpn("tcp://127.0.0.1:3883", head="Tracker0", wand="Wand0"), SENSORS)
    assert rx.plan.poses == {("Tracker0", 0): 1, ("Wand0", 1): 2} and rx.roles == {1: "head", 2: "wand"}
    rx.close()
    override = VrpnReceiver(Vrpn("Tracker0@a"), SENSORS, address="Head@b:4000")  # the --port override
    assert override.address == VrpnAddress("Head", "b", 4000) and override.plan.poses[("Head", 0)] == 1
    override.close()


# ------------------------------------------------------------------ the receiver without a server


def closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_no_server_is_waiting_not_an_error_and_reads_keep_their_timeout(caplog):
    caplog.set_level(logging.WARNING, logger="cave.tracking")
    rx = VrpnReceiver(f"Tracker0@127.0.0.1:{closed_port()}", reconnect_max_s=0.05)
    assert rx.status == "waiting" and rx.read(0) == []
    t0 = time.monotonic()
    assert rx.read(0.3) == []
    took = time.monotonic() - t0
    assert 0.25 <= took < 1.0, took
    assert rx.status == "waiting" and rx.backoff.failures >= 2  # it kept trying within the read
    assert rx.problems.total == 1 and "no server yet" in rx.problems[0] and "refused" in rx.problems[0]
    assert sum("no server yet" in r.getMessage() for r in caplog.records) == 1  # said once, not per try
    rx.close()
    assert rx.read(0.1) == []


def test_a_peer_that_is_not_vrpn_is_a_failed_attempt_not_an_exception():
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    rx = VrpnReceiver(f"Tracker0@127.0.0.1:{server.getsockname()[1]}", reconnect_max_s=5.0)
    conn = None
    deadline = time.monotonic() + scaled(5)
    while conn is None and time.monotonic() < deadline:
        rx.read(0.02)
        server.settimeout(0.02)
        try:
            conn, _ = server.accept()
        except TimeoutError:
            pass
    assert conn is not None
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
    deadline = time.monotonic() + scaled(5)
    while not rx.problems and time.monotonic() < deadline:
        rx.read(0.02)
    assert rx.status == "waiting" and "not a VRPN server" in rx.problems[0]
    rx.close()
    conn.close()
    server.close()


# ------------------------------------------------------------------ fuzz


def test_fuzz_parser_and_handlers_raise_only_vrpn_error_and_yield_only_valid_records():
    report = fuzz_vrpn(120_000, seed=10)
    assert report.bytes >= 100_000 and report.streams > 10
    assert report.unexpected == [] and report.invalid_records == 0
    assert report.messages > 300 and report.records > 30  # decoded through ...
    assert report.vrpn_errors > 0 and report.dropped > 0  # ... and both ways of refusing were taken


def test_emulator_stream_decodes_completely_when_unharmed():
    import random

    data = emulator_stream(random.Random(3), ticks=20)
    vrpn = Vrpn("Tracker0@h", wand="Wand0", buttons="Wand0", axes="Wand0")
    stream = VrpnStream(plan_devices("Tracker0", vrpn, {"head": 1, "wand": 1}))  # Wand0 sensor 0
    records = stream.feed(data)
    assert stream.buffer == bytearray() and stream.decoder.dropped == 0
    assert {r.station for r in records} == {1, 2} and sum(r.station == 1 for r in records) == 20


def test_the_server_name_is_looked_up_at_most_once_a_minute(monkeypatch):
    import socket as socket_module

    from tracking import vrpn

    calls = []
    real = socket_module.getaddrinfo

    def counting(*args, **kw):
        calls.append(args[0])
        return real("127.0.0.1", *args[1:], **kw)

    monkeypatch.setattr(vrpn.socket, "getaddrinfo", counting)
    t = [0.0]
    r = vrpn.VrpnReceiver("Tracker0@tracker.invalid:1", clock=lambda: t[0])
    for _ in range(5):  # nothing listens on port 1: every attempt fails, and is retried
        r._start_connect()
        if r._sock is not None:
            r._sock.close()
            r._sock = None
    assert calls == ["tracker.invalid"]
    t[0] = vrpn.RESOLVE_EVERY_S + 1
    r._start_connect()
    assert calls == ["tracker.invalid"] * 2
    r.close()
