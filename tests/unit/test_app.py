"""The application API's pure parts: loading, input events, the payload, the wall's event queue."""

from __future__ import annotations

import json

import pytest

from cave.app import (
    AppError,
    Application,
    Event,
    HighlightViewer,
    InputEvents,
    PayloadError,
    decode_payload,
    encode_payload,
    load_application,
)
from cave.config import load_config
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import Frame, Message, ProtocolError, decode, encode
from master.app_host import MasterAppHost
from wall_node.app_host import WallAppHost

CONFIG = load_config("config/walls.yaml")


class Counter(Application):
    payload_version = 2

    def __init__(self, options=None):
        super().__init__(options)
        self.seen: list[tuple[int, list[int]]] = []

    def update(self, master, update):
        master.state["n"] = master.state.get("n", 0) + 1
        if update.pressed(0):
            master.send({"press_at": update.frame})

    def frame(self, wall, frame):
        self.seen.append((frame.number, [e.seq for e in frame.events]))


def test_load_application_names_what_failed(tmp_path):
    assert isinstance(load_application(""), HighlightViewer)
    assert type(load_application("cave.app:HighlightViewer", {"a": 1})).__name__ == "HighlightViewer"
    with pytest.raises(AppError, match="no_such_module"):
        load_application("no_such_module:App")
    with pytest.raises(AppError, match="has no Nope"):
        load_application("cave.app:Nope")
    with pytest.raises(AppError, match="is not a cave.app.Application"):
        load_application("cave.app:Event")
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('boom at import')\n")
    with pytest.raises(AppError, match="RuntimeError: boom at import"):
        load_application(f"{broken}:App")
    good = tmp_path / "good.py"
    good.write_text("from cave.app import Application\nclass Mine(Application):\n    payload_version = 4\n")
    app = load_application(f"{good}:Mine", {"k": [1, 2]})
    assert app.name == "Mine" and app.options == {"k": [1, 2]} and app.payload_version == 4


def test_input_events_see_every_edge_between_frames():
    inputs = InputEvents()
    buttons = [0, 1, 1, 0, 5, 4, 0]
    for k, b in enumerate(buttons):
        inputs.sample(TrackerSample(float(k), "wand", (0, 0, 0), (0, 0, 0, 1), b, (0.0, 0.0)))
    kinds = [(e.kind, e.button, e.t) for e in inputs.take()]
    assert kinds == [("press", 0, 1.0), ("release", 0, 3.0), ("press", 0, 4.0), ("press", 2, 4.0),
                     ("release", 0, 5.0), ("release", 2, 6.0)]  # fmt: skip
    assert inputs.take() == []
    for k, x in enumerate([0.0, 0.01, 0.5, 0.52, 0.0]):
        inputs.sample(TrackerSample(float(k), "wand", (0, 0, 0), (0, 0, 0, 1), 0, (x, float("nan"))))
    assert [(e.axis, e.value) for e in inputs.take()] == [(0, 0.5), (0, 0.0)]


def test_payload_round_trip_and_limits():
    events = [Event("press", 1.5, "wand", button=1, seq=7), Event("message", 2.0, data={"x": [1, 2]}, seq=8)]
    raw = encode_payload("Counter", 2, {"level": 3}, events, 4096, frame=12)
    state, back = decode_payload(json.loads(raw), "Counter", 2, 12)
    assert state == {"level": 3} and [(e.kind, e.seq, e.button, e.data, e.frame) for e in back] == [
        ("press", 7, 1, None, 12), ("message", 8, -1, {"x": [1, 2]}, 12)]  # fmt: skip
    with pytest.raises(PayloadError, match=r"application 'Counter', frame 12: payload of \d+ bytes exceeds "
                       r"app.max_payload_bytes 300; largest: state.big"):  # fmt: skip
        encode_payload("Counter", 2, {"big": "x" * 400, "small": 1}, [], 300, frame=12)
    with pytest.raises(PayloadError, match="not strict JSON"):
        encode_payload("Counter", 2, {"bad": float("nan")}, [], 4096)
    with pytest.raises(PayloadError, match="not strict JSON"):
        encode_payload("Counter", 2, {"bad": object()}, [], 4096)
    with pytest.raises(PayloadError, match="application 'Other' version 2, this wall runs 'Counter' version 2"):
        decode_payload({"app": "Other", "v": 2, "state": {}, "events": []}, "Counter", 2, 0)


def frame_with(payload: bytes) -> Frame:
    return Frame(0.0, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), (-0.03, 1.6, 0.0), (0.03, 1.6, 0.0), app=payload)


def test_the_protocol_rejects_payloads_that_are_not_strict_json_objects():
    good = encode(Message(frame_with(b'{"app": "A", "v": 1, "state": {}, "events": []}')))
    assert decode(good).body.app_data["app"] == "A"
    for bad in (b"[1, 2]", b'{"a": NaN}', b"\xff\xfe", b'{"a": Infinity}', b"{" * 100000):
        with pytest.raises(ProtocolError, match="payload"):
            decode(encode(Message(frame_with(bad))))
    assert decode(encode(Message(frame_with(b"")))).body.app == b""  # no payload: no extension block


def host_pair(app_cls=Counter):
    from cave.frame.compose import FrameComposer

    composer = FrameComposer(CONFIG)
    master = MasterAppHost(CONFIG, app_cls(), composer)
    wall = WallAppHost(CONFIG, "front", app_cls())
    return composer, master, wall


def frame_of(composer, master, number: int, samples=()) -> Frame:
    from dataclasses import replace

    for s in samples:
        composer.update(s)
        master.sample(s)
    master.update(number, composer.latest)
    frame = composer.compose(number)
    return decode(encode(Message(replace(frame, app=master.payload(number, frame.sample_time)), frame=number))).body


def press(t: float, buttons: int) -> TrackerSample:
    return TrackerSample(t, "wand", (0.0, 1.0, -0.3), (0.0, 0.0, 0.0, 1.0), buttons, (0.0, 0.0))


def test_events_of_skipped_frames_reach_the_wall_once_and_in_order():
    composer, master, wall = host_pair()
    frames = [frame_of(composer, master, n, [press(n * 0.1, 1 if n % 2 else 0)]) for n in range(6)]
    wall.receive(0, frames[0])
    wall.skipped(1, frames[1])  # a slow wall: frames 1 and 2 arrive together with 3, only 3 is drawn
    wall.skipped(2, frames[2])
    wall.receive(3, frames[3])
    wall.receive(3, frames[3])  # the same frame again (a duplicate) delivers nothing new
    wall.receive(5, frames[5])  # frame 4 lost on the way
    got = wall.app.seen
    sent = {n: [e.seq for e in frames[n].app_data and
                [Event.from_json(x, n) for x in frames[n].app_data["events"]]] for n in range(6)}  # fmt: skip
    assert got[0] == (0, sent[0])
    assert got[1] == (3, sent[1] + sent[2] + sent[3])
    assert got[2] == (3, [])
    assert got[3] == (5, sent[5])  # frame 4's events were never received: they cannot be shown
    assert wall.context.state["n"] == 6


def test_a_restarted_master_numbers_its_events_again_and_the_wall_follows():
    composer, master, wall = host_pair()
    for n in range(3):
        wall.receive(n, frame_of(composer, master, n, [press(n, 1 if n % 2 else 0)]))
    composer, master, _ = host_pair()  # a new master: seq from 0, frames from 0
    wall.receive(0, frame_of(composer, master, 0, [press(10.0, 1)]))
    assert wall.app.seen[-1][1] == [0, 1]  # its press and the message it sent, numbered from 0 again


def test_a_payload_of_another_application_is_ignored_and_said_once(caplog):
    composer, master, _ = host_pair()
    wall = WallAppHost(CONFIG, "front", HighlightViewer())
    for n in range(3):
        wall.receive(n, frame_of(composer, master, n))
    assert wall.ignored_payloads == 3 and wall.context.state == {}
    assert sum("application payload ignored" in r.message for r in caplog.records) == 1


def test_the_built_in_viewer_sends_no_payload():
    composer, master, wall = host_pair(HighlightViewer)
    frame = frame_of(composer, master, 0, [press(0.0, 1)])
    assert frame.app == b"" and wall.receive(0, frame).events == ()


def test_callbacks_that_raise_are_counted_and_logged_once(caplog):
    class Broken(Application):
        def update(self, master, update):
            raise KeyError("oops")

        def frame(self, wall, frame):
            raise ValueError("bad frame")

    composer, master, wall = host_pair(Broken)
    for n in range(4):
        wall.receive(n, frame_of(composer, master, n))
    assert master.errors == 4 and wall.errors == 4
    texts = [r.message for r in caplog.records]
    assert sum("Broken.update failed" in t for t in texts) == 1 and sum("Broken.frame failed" in t for t in texts) == 1


def test_move_object_and_navigation_from_the_master_context():
    composer, master, _ = host_pair()
    ctx = master.context
    name = ctx.object_names[0]
    ctx.move_object(name, position=(0.5, 1.0, -1.0), orientation=(0, 0, 0, 2), scale=0.2)
    pose = composer.scene.objects[0]
    assert pose.position.tolist() == [0.5, 1.0, -1.0] and pose.orientation.tolist() == [0, 0, 0, 1.0]
    with pytest.raises(AppError, match="no scene object named 'nope'"):
        ctx.move_object("nope", position=(0, 0, 0))
    with pytest.raises(AppError, match="non-finite"):
        ctx.move_object(name, position=(float("nan"), 0, 0))
    with pytest.raises(AppError, match="scale must be positive"):
        ctx.move_object(name, scale=0.0)


def test_update_sees_the_newest_sample_of_every_sensor():
    seen = {}

    class Props(Application):
        def update(self, master, update):
            seen.update({k: v.pos for k, v in update.samples.items()})

    composer, master, _ = host_pair(Props)
    prop = TrackerSample(0.5, "prop", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
    frame_of(composer, master, 0, [press(0.4, 0), prop, TrackerSample(0.6, "head", (0, 1.6, 0), (0, 0, 0, 1))])
    assert seen == {"wand": (0.0, 1.0, -0.3), "prop": (1.0, 2.0, 3.0), "head": (0, 1.6, 0)}


def test_a_state_that_is_not_json_names_its_part_once_and_the_walls_keep_the_last_good(caplog):
    np = pytest.importorskip("numpy")

    class Bad(Application):
        def update(self, master, update):
            master.state["n"] = update.frame
            if update.frame >= 2:
                master.state["pos"] = np.zeros(3)

    composer, master, wall = host_pair(Bad)
    for n in range(6):
        wall.receive(n, frame_of(composer, master, n))
    assert wall.context.state == {"n": 1} and master.payload_errors == 4
    lines = [r.message for r in caplog.records if "not strict JSON" in r.message]
    assert len(lines) == 1 and "frame 2: state.pos (ndarray) is not strict JSON" in lines[0]


def test_a_bad_message_is_dropped_alone():
    class Sends(Application):
        def update(self, master, update):
            master.state["n"] = update.frame
            master.send({"bad": float("nan")})
            master.send({"good": update.frame})

    composer, master, wall = host_pair(Sends)
    seen = []
    wall.app.frame = lambda w, f: seen.extend(e.data for e in f.events)
    for n in range(3):
        wall.receive(n, frame_of(composer, master, n))
    assert seen == [{"good": 0}, {"good": 1}, {"good": 2}] and wall.context.state == {"n": 2}
    assert master.dropped_messages == 3 and master.payload_errors == 0


def test_different_failures_of_one_callback_are_each_reported(caplog):
    class TwoBugs(Application):
        def update(self, master, update):
            if update.frame < 3:
                raise ZeroDivisionError("first")
            raise KeyError("later_bug")

    composer, master, _ = host_pair(TwoBugs)
    for n in range(8):
        frame_of(composer, master, n)
    lines = [r.message for r in caplog.records if "TwoBugs.update failed" in r.message]
    assert master.errors == 8 and len(lines) == 2 and "test_app.py:" in lines[0]


def test_an_app_file_imports_its_neighbours_and_import_errors_say_where(tmp_path):
    (tmp_path / "helper_mod.py").write_text("VALUE = 42\n")
    (tmp_path / "uses.py").write_text("from helper_mod import VALUE\nfrom cave.app import Application\n"
                                      "class Uses(Application):\n    payload_version = VALUE\n")  # fmt: skip
    assert load_application(f"{tmp_path / 'uses.py'}:Uses").payload_version == 42
    (tmp_path / "broken2.py").write_text("x = 1\ny = undefined_name\n")
    with pytest.raises(AppError, match=r"importing it failed at broken2.py:2: NameError"):
        load_application(f"{tmp_path / 'broken2.py'}:App")


def test_the_apps_own_eye_switch_follows_the_head_as_the_scenes_does():
    """An eye_switch at the position of the walls.yaml object switches exactly as that object."""
    import math as m

    position = tuple(CONFIG.scene.objects[0].position)

    class Own(Application):
        def update(self, master, update):
            master.eye_switch("ball", position)

    composer, master, wall = host_pair(Own)
    got, expected = [], []
    for n in range(90):
        samples = []
        for k in range(2):  # two head samples per frame, turning at 3 rev/s for a while
            t = (2 * n + k) / 120.0
            yaw = 6 * m.pi * t if 20 <= n < 60 else 0.0
            samples.append(TrackerSample(t, "head", (0.0, 1.6, 0.4), (0.0, m.sin(yaw / 2), 0.0, m.cos(yaw / 2))))
        frame = frame_of(composer, master, n, samples)
        wall.receive(n, frame)
        got.append(wall.context.state["eye_switch"]["ball"])
        expected.append(frame.objects[0].suppressed)
    assert got == expected and {"left", "right"} <= set(got) and got[-1] == "none"


def test_a_state_schema_refuses_missing_unknown_and_mistyped_keys(caplog):
    class Typed(Application):
        state_schema = {"level": int, "name": str, "ratio": (float, None)}

        def start(self, master):
            master.state.update(level=0, name="a", ratio=None)

        def update(self, master, update):
            master.state["level"] = update.frame
            if update.frame == 2:
                master.state["level"] = "two"  # mistyped
            if update.frame == 3:
                master.state["extra"] = 1  # unknown
            if update.frame == 4:
                del master.state["extra"]
                master.state["ratio"] = 0.5

    composer, master, wall = host_pair(Typed)
    master.start()
    levels = []
    for n in range(6):
        wall.receive(n, frame_of(composer, master, n))
        levels.append(wall.context.state["level"])
    assert levels == [0, 1, 1, 1, 4, 5] and master.payload_errors == 2
    text = " ".join(r.message for r in caplog.records)
    assert "state.level must be an integer (state_schema), got str" in text
    assert "state.extra is not in the application's state_schema (level, name, ratio)" in text
    assert wall.context.state["ratio"] == 0.5 and wall.ignored_payloads == 0
