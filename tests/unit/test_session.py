"""The session file codec (cave.wire.session) and the recording outbox (cluster.recording)."""

from __future__ import annotations

import base64
import json

import pytest

from cave.wire.protocol import (
    BYE,
    FRAME,
    READY,
    SWAP,
    Bye,
    Frame,
    Message,
    ObjectState,
    Ready,
    Swap,
    decode,
    encode,
)
from cave.wire.session import (
    FORMAT,
    MAX_LINE_BYTES,
    SessionError,
    SessionWriter,
    iter_session,
    read_header,
    read_session,
    restamp,
)
from cave.wire.tracklog import LogProblems

NAV = (1.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, -2.0, 0.0, 0.0, 0.0, 1.0)


def frame(k: int, app: bytes = b"") -> Message:
    model = (1.0, 0.0, 0.0, 0.1 * k, 0.0, 1.0, 0.0, 1.2, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0)
    body = Frame(0.01 * k, (0.0, 1.65, 0.3), (0.0, 0.0, 0.0, 1.0), (-0.03, 1.6, 0.3), (0.03, 1.6, 0.3),
                 objects=(ObjectState(model, "left" if k % 2 else "none", True, False, 7.5 + k),),
                 navigation=NAV, app=app, parity=k % 2)  # fmt: skip
    return Message(body, frame=k, send_time=1000.0 + 0.016 * k)


def messages() -> list[tuple[bytes, bool]]:
    out = []
    for k in range(5):
        out.append((encode(frame(k, json.dumps({"app": "t", "v": 1, "state": {"k": k}, "events": []}).encode())), False))
        out.append((encode(Message(Ready("front", 0xDEADBEEF - k, 3.5, ((0, 0, 17 + k),)), frame=k)), True))
        out.append((encode(Message(Swap(), frame=k, send_time=1000.0 + 0.016 * k + 0.005)), False))
    out.append((encode(Message(Bye("master"), frame=5, flags=1)), False))
    return out


class Clock:
    def __init__(self):
        self.now = 50.0

    def __call__(self) -> float:
        self.now += 0.004
        return self.now


def write(path, items, config=None, **header):
    with SessionWriter(path, config, clock=Clock(), **header) as w:
        for data, incoming in items:
            w.write(data, incoming)
    return w


def test_round_trip_keeps_every_byte_order_time_and_direction(tmp_path):
    cfg = tmp_path / "walls.yaml"
    cfg.write_text("a: 1\n")
    items = messages()
    w = write(tmp_path / "s.jsonl", items, cfg, config_yaml="x: 2\n")
    assert w.count == len(items) and w.closed
    head, records, problems = read_session(tmp_path / "s.jsonl")
    assert head["format"] == FORMAT and head["config"] == str(cfg.resolve()) and head["config_yaml"] == "x: 2\n"
    import hashlib

    assert head["config_sha256"] == hashlib.sha256(b"a: 1\n").hexdigest()
    assert problems.total == 0
    assert [(r.data, r.incoming) for r in records] == items
    assert [r.message.kind for r in records[:3]] == [FRAME, READY, SWAP] and records[-1].message.kind == BYE
    assert records[0].t == 0.0 and all(b.t > a.t for a, b in zip(records, records[1:]))
    assert records[1].t == pytest.approx(0.004)
    f = records[0].message.body
    assert f.navigation == NAV and f.app_data["state"] == {"k": 0}  # the extension block survives
    assert [r.line for r in records] == list(range(2, 2 + len(items)))


def test_a_torn_last_line_is_reported_and_the_rest_kept(tmp_path):
    path = tmp_path / "s.jsonl"
    items = messages()
    write(path, items)
    text = path.read_bytes()
    path.write_bytes(text[:-25])  # the writer died mid-line
    problems = LogProblems()
    records = list(iter_session(path, problems))
    assert [r.data for r in records] == [d for d, _ in items[:-1]]
    assert problems.torn_tail and problems.kinds == {"torn last line": 1}
    assert f"{path}:{len(items) + 1}:" in problems.lines[0]


@pytest.mark.parametrize("line, kind", [
    (b"{not json", "invalid JSON"),
    (b'{"t": 0.5}', "invalid record"),
    (b'{"t": -1, "m": "AAAA"}', "invalid record"),
    (b'{"t": NaN, "m": "AAAA"}', "non-finite value"),
    (b'{"t": 0.5, "m": "AAAA", "x": 1}', "invalid record"),
    (b'{"t": 0.5, "m": "AAAA", "in": 3}', "invalid record"),
    (b'{"t": 0.5, "m": "@@@"}', "bad base64"),
    (b'{"t": 0.5, "m": "' + base64.b64encode(b"CAVE" + bytes(30)) + b'"}', "bad message"),
    (b'{"t": 0.0, "m": "' + base64.b64encode(encode(Message(Swap()))) + b'"}', "time goes back"),
    (b'{"t": 0.5, "m": "\xff\xfe"}', "not UTF-8 text"),
    (b"[1, 2]", "invalid record"),
])  # fmt: skip
def test_a_malformed_line_is_skipped_counted_and_named_by_its_number(tmp_path, line, kind):
    path = tmp_path / "s.jsonl"
    items = messages()
    write(path, items)
    lines = path.read_bytes().splitlines(keepends=True)
    lines.insert(4, line + b"\n")  # after the header and three records (their t is > 0)
    path.write_bytes(b"".join(lines))
    problems = LogProblems()
    records = list(iter_session(path, problems))
    assert [r.data for r in records] == [d for d, _ in items]  # every good line is kept
    assert problems.kinds == {kind: 1}, problems.lines
    assert problems.lines[0].startswith(f"{path}:5: {kind}")


def test_a_line_too_long_is_skipped_unread(tmp_path):
    path = tmp_path / "s.jsonl"
    write(path, messages()[:2])
    with path.open("ab") as f:
        f.write(b'{"t": 9, "m": "' + b"A" * (MAX_LINE_BYTES + 10) + b'"}\n')
        f.write(b'{"t": 9.5, "m": "' + base64.b64encode(encode(Message(Swap(), frame=3))) + b'"}\n')
    problems = LogProblems()
    records = list(iter_session(path, problems))
    assert len(records) == 3 and records[-1].message.frame == 3
    assert problems.kinds == {"line too long": 1} and f"{path}:4:" in problems.lines[0]


@pytest.mark.parametrize("first, want", [
    (b"", "it is empty"),
    (b"hello\n", "not a cave session file"),
    (b'{"format": "cave-tracklog", "version": 1}\n', "format must be 'cave-session'"),
    (b'{"format": "cave-session", "version": 7}\n', "version '7'"),
    (b'{"format": "cave-session", "version": 1, "config": 3}\n', "config must be a string"),
])  # fmt: skip
def test_a_wrong_header_is_one_error_naming_line_1(tmp_path, first, want):
    path = tmp_path / "s.jsonl"
    path.write_bytes(first + b'{"t": 0, "m": "AAAA"}\n' if first else b"")
    with pytest.raises(SessionError, match=want) as info:
        list(iter_session(path))
    assert str(path) in str(info.value)
    with pytest.raises(SessionError, match=want):
        read_header(path)


def test_a_missing_file_is_a_session_error(tmp_path):
    with pytest.raises(SessionError, match="cannot read"):
        read_header(tmp_path / "nope.jsonl")


def test_restamp_changes_only_the_send_time():
    data = encode(frame(3, b'{"app":"t","v":1}'))
    again = restamp(data, 77.25)
    assert len(again) == len(data) and again != data
    m, n = decode(data), decode(again)
    assert n.send_time == 77.25 and n.body == m.body and (n.frame, n.flags, n.kind) == (m.frame, m.flags, m.kind)
    assert again[:16] == data[:16] and again[24:] == data[24:]


def test_recording_outbox_sends_and_records_the_same_bytes(tmp_path):
    zmq = pytest.importorskip("zmq")
    from cluster.recording import record_link
    from cluster.sockets import Outbox

    ctx = zmq.Context()
    try:
        pull = ctx.socket(zmq.PULL)
        address = f"tcp://127.0.0.1:{pull.bind_to_random_port('tcp://127.0.0.1')}"
        push = ctx.socket(zmq.PUSH)
        push.connect(address)

        class Link:  # what record_link needs of a MasterLink: out and inbox
            def __init__(self):
                self.out = Outbox(push)
                self.inbox = FakeInbox()

        class FakeInbox:
            bad = 4

            def drain(self, timeout=0.0, most=1024):
                from cluster.inbox import Received

                return [Received(Message(Ready("left", 5, 1.0), frame=2))]

        link = Link()
        writer = SessionWriter(tmp_path / "s.jsonl")
        recorder = record_link(link, writer)
        sent = [frame(0, b'{"app":"x","v":1,"state":{},"events":[]}'), Message(Swap(), frame=0)]
        for m in sent:
            assert link.out.send(m)
        got = link.inbox.drain(0.1)
        assert got[0].message.body.name == "left" and link.inbox.bad == 4  # the inbox's own attributes
        link.out.send_last(Message(Bye("master"), frame=1, flags=1))
        writer.close()
        poller = zmq.Poller()
        poller.register(pull, zmq.POLLIN)
        wire = []
        while len(wire) < 3 and poller.poll(5000):
            wire.append(pull.recv())
        _, records, problems = read_session(tmp_path / "s.jsonl")
        published = [r.data for r in records if not r.incoming]
        assert wire == published == [encode(m) for m in [*sent, Message(Bye("master"), frame=1, flags=1)]]
        assert [r.message.body for r in records if r.incoming] == [Ready("left", 5, 1.0)]
        assert recorder.failed is None and problems.total == 0
        push.close(0)
        pull.close(0)
    finally:
        ctx.term()


def test_a_recording_that_fails_stops_alone_and_the_master_keeps_sending(tmp_path, caplog):
    zmq = pytest.importorskip("zmq")
    from cluster.recording import RecordingOutbox
    from cluster.sockets import Outbox

    ctx = zmq.Context()
    try:
        pub = ctx.socket(zmq.PUB)
        pub.bind_to_random_port("tcp://127.0.0.1")
        writer = SessionWriter(tmp_path / "s.jsonl")
        out = RecordingOutbox(Outbox(pub), writer)
        assert out.send(Message(Swap(), frame=0))
        writer._file.close()  # the file is gone under the writer (as on a full disk: write raises)
        assert out.send(Message(Swap(), frame=1))  # still sent
        assert out.send(Message(Swap(), frame=2))
        assert out.failed is not None and "s.jsonl" in out.failed
        assert sum("session recording stopped" in r.message for r in caplog.records) == 1
        pub.close(0)
    finally:
        ctx.term()
    _, records, _ = read_session(tmp_path / "s.jsonl")
    assert [r.message.frame for r in records] == [0]  # what was written stays readable


def test_a_second_recording_never_truncates_the_first(tmp_path):
    path = tmp_path / "s.jsonl"
    names = []
    for k in range(3):
        with SessionWriter(path) as w:
            w.write(encode(Message(Swap(), frame=k)))
            names.append(w.path.name)
    assert names == ["s.jsonl", "s-2.jsonl", "s-3.jsonl"]
    for k, name in enumerate(names):
        _, records, _ = read_session(tmp_path / name)
        assert [r.message.frame for r in records] == [k]
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    with SessionWriter(empty) as w:
        assert w.path == empty  # an empty file holds no recording: it is used
