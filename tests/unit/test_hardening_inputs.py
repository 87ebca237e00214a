"""Issue 21: hostile or damaged inputs are refused with the reader's documented error, one line
naming the field and the place; nothing already good is lost and no process exits.

One test (or a few) per numbered point of the issue, each failing on the code before the fix,
then a small seeded fuzz run per surface that ``benchmarks/bench_fuzz.py`` drives at full size
(the same functions, small counts, not timed).
"""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path
from typing import Any

import pytest

from cave.app import Application, Event, PayloadError
from cave.config import ConfigError, load_config
from cave.files.numbers import brief, finite, integer
from cave.study import ResultsWriter, StudyError, parse_study, read_results
from cave.wire.protocol import Frame, Message, decode, encode
from tracking.dtrack import DTrackError, parse_dtrack
from wall_node.app_host import WallAppHost

ROOT = Path(__file__).resolve().parents[2]
BIG = int("9" * 400)  # a valid JSON / YAML integer that no float holds


# ------------------------------------------------------------------------------ the helpers
def test_numbers_helpers_never_raise():
    assert finite(BIG) is None and finite(-BIG) is None and finite(True) is None and finite("1") is None
    assert finite(float("nan")) is None and finite(3) == 3.0 and finite(-2.5) == -2.5
    assert integer(BIG, -1, 31) is None and integer(4.0, -1, 31) == 4 and integer(4.5, -1, 31) is None
    assert integer(32, -1, 31) is None and integer(False, -1, 31) is None and integer(float("inf"), 0, 9) is None
    assert "400 digits" in brief(BIG) and len(brief(BIG)) < 60 and brief("x" * 100).endswith("...")


# ------------------------------------------------------------------------------ point 1
class Keeper(Application):
    """Records the state each drawn frame carries."""

    payload_version = 1

    def __init__(self, options=None):
        super().__init__(options)
        self.states: list[dict] = []

    def frame(self, wall, app_frame):
        self.states.append(dict(app_frame.state))


def _frame(payload: dict) -> Frame:
    raw = json.dumps(payload).encode()  # json writes a 400-digit int as it is: valid JSON
    f = Frame(0.0, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), (-0.03, 1.6, 0.0), (0.03, 1.6, 0.0), app=raw)
    body = decode(encode(Message(f, frame=1))).body  # as the wall receives it
    assert isinstance(body, Frame)
    return body


@pytest.mark.parametrize("key", ["t", "seq", "button", "axis", "value"])
def test_an_event_with_a_400_digit_number_is_a_payload_error(key):
    with pytest.raises(PayloadError, match=f"frame 7: event {key} must be .*400 digits"):
        Event.from_json({"kind": "press", key: BIG}, 7)


@pytest.mark.parametrize("key, value", [("button", 32), ("axis", -2), ("seq", 2.5), ("t", True), ("button", 1e300)])
def test_out_of_range_event_fields_are_payload_errors(key, value):
    with pytest.raises(PayloadError, match=f"event {key}"):
        Event.from_json({"kind": "press", key: value}, 7)


@pytest.mark.parametrize("key", ["t", "seq", "button", "axis", "value"])
def test_a_hostile_frame_leaves_the_wall_running_with_its_last_good_state(key, caplog):
    config = load_config(ROOT / "config" / "walls.yaml")
    app = Keeper()
    wall = WallAppHost(config, "front", app)
    good = {"app": "Keeper", "v": 1, "state": {"level": 3}, "events": [{"kind": "message", "t": 1.0, "seq": 0}]}
    wall.receive(1, _frame(good))
    hostile = {**good, "state": {"level": 666}, "events": [{"kind": "press", "t": 1.0, "seq": 1, key: BIG}]}
    caplog.set_level(logging.WARNING, logger="cave.wall")
    wall.skipped(2, _frame(hostile))  # a frame the wall skips (parsed outside the drawing path)
    wall.receive(3, _frame(hostile))  # and one it draws
    assert app.states == [{"level": 3}, {"level": 3}]  # the last good state, not the hostile one
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "application payload ignored" in warnings[0] and f"event {key}" in warnings[0]
    assert "\n" not in warnings[0] and wall.ignored_payloads == 2


def test_a_wall_node_polled_with_a_hostile_frame_keeps_running(caplog):
    """The whole receive path of ``wall_node.node.WallNode.poll`` (was: OverflowError, exit 1)."""
    from types import SimpleNamespace

    from cluster.inbox import Received
    from wall_node.node import WallNode
    from wall_node.renderer import NullRenderer

    class Inbox:
        def __init__(self) -> None:
            self.waiting: list = []
            self.bad = 0

        def drain(self, timeout: float = 0.0) -> list:
            out, self.waiting = [Received(m) for m in self.waiting], []
            return out

        def close(self) -> None:
            pass

    link = SimpleNamespace(inbox=Inbox(), out=SimpleNamespace(send=lambda message: None, close=lambda: None),
                           close=lambda: None)  # fmt: skip
    config = load_config(ROOT / "config" / "walls.yaml")
    app = Keeper()
    node = WallNode(config, "front", lambda: link, NullRenderer(), clock=lambda: 100.0, scene=[],
                    app_host=WallAppHost(config, "front", app))  # fmt: skip
    good = {"app": "Keeper", "v": 1, "state": {"level": 3}, "events": []}
    hostile = {**good, "state": {"level": 666}, "events": [{"kind": "press", "t": BIG, "seq": 1}]}
    caplog.set_level(logging.WARNING, logger="cave.wall")
    for k, payload in enumerate((good, hostile, hostile), 1):
        link.inbox.waiting.append(Message(_frame(payload), frame=k))
        assert node.poll(0.0) is True  # the session goes on
    assert app.states == [{"level": 3}] * 3 and node.drawn == 3
    assert len([r for r in caplog.records if "application payload ignored" in r.getMessage()]) == 1


# ------------------------------------------------------------------------------ point 2
def _walls(tmp_path: Path, old: str, new: str) -> Path:
    text = (ROOT / "config" / "walls.yaml").read_text(encoding="utf-8")
    assert old in text
    text = text.replace(old, new).replace("log: demo_tracklog.jsonl", f"log: {ROOT / 'config' / 'demo_tracklog.jsonl'}")
    path = tmp_path / "walls.yaml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new, where", [
    ("eye_separation: 0.064", f"eye_separation: {BIG}", "viewer.eye_separation"),  # reader.number
    ("head_to_eyes: [0.0, -0.08, -0.05]", f"head_to_eyes: [0.0, {BIG}, -0.05]", "viewer.head_to_eyes"),  # vector
    ("baudrate: 115200", f"baudrate: {BIG}", "tracking.baudrate"),  # an integer no serial port takes
    ("baudrate: 115200", "baudrate: 1" + "0" * 5000, "invalid YAML at line "),
])  # fmt: skip
def test_a_huge_number_in_walls_yaml_is_one_config_error(tmp_path, old, new, where):
    path = _walls(tmp_path, old, new)
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    lines = caught.value.errors
    assert len(lines) == 1 and where in lines[0], lines
    if "invalid YAML" in where:  # the line of the number, found in the text
        number = 1 + path.read_text(encoding="utf-8")[: path.read_text(encoding="utf-8").index("1" + "0" * 5000)].count("\n")
        assert f"at line {number}: a number of more than 4300 digits" in lines[0], lines
    assert str(path) in lines[0] and len(lines[0]) < 300, lines


def test_cave_check_says_one_line_for_a_huge_number(tmp_path, capsys):
    from tools.check import main as check_main

    assert check_main([str(_walls(tmp_path, "eye_separation: 0.064", f"eye_separation: {BIG}"))]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "viewer.eye_separation" in err[0] and "Traceback" not in err[0], err


# ------------------------------------------------------------------------------ point 3
def _small_study(**over) -> dict:
    d = {"kind": "cave study", "version": 1, "name": "s", "duration_s": 1,
         "objects": {"A": {"mesh": "builtin:sphere", "diffuse": [0.7] * 3}},
         "conditions": {"object": ["A"], "darkening": [0.1, 0.2]},
         "questions": [{"id": "emphasized", "text": "?", "scale": "yes_no"}, {"id": "m", "text": "?", "scale": "1-7"}]}  # fmt: skip
    d.update(over)
    return d


def _results(tmp_path: Path, *extra: dict) -> Path:
    """A results file: two good answers, then ``extra`` answer lines written as they are."""
    w = ResultsWriter(tmp_path / "r.jsonl", parse_study(_small_study()))
    f = {"object": "A", "reflectivity": 0.7, "darkening": 0.1, "switching": True, "threshold_omega": 6.283185307}
    w.answer({"participant": "P1", "condition": "A-d10", "repetition": 1, "question": "emphasized", "answer": True,
              "scale": None, "factors": f})  # fmt: skip
    w.answer({"participant": "P1", "condition": "A-d10", "repetition": 1, "question": "m", "answer": 6,
              "scale": [1, 7], "factors": f})  # fmt: skip
    w.close()
    with (tmp_path / "r.jsonl").open("a", encoding="utf-8") as out:
        for rec in extra:
            line: dict[str, Any] = {"type": "answer", "participant": "P2", "condition": "A-d10", "repetition": 1, "question": "m",
                    "answer": 6, "scale": [1, 7], "factors": dict(f)}  # fmt: skip
            for key, value in rec.items():
                if key.startswith("factors."):
                    line["factors"][key[8:]] = value
                else:
                    line[key] = value
            out.write(json.dumps(line) + "\n")
    return tmp_path / "r.jsonl"


@pytest.mark.parametrize("change, words", [
    ({"scale": [1, 100000000000000000000]}, "scale: at most 101 scores"),  # was: the report never ended
    ({"scale": [1, BIG]}, "scale: at most 101 scores"),
    ({"factors.reflectivity": BIG}, "reflectivity"),  # was: OverflowError (study.py:632)
    ({"factors.threshold_omega": [1]}, "factors.threshold_omega"),  # was: TypeError unhashable (study.py:790)
    ({"factors.switching": "x"}, "factors.switching"),  # was: TypeError comparing in the sort (study.py:794)
    ({"factors.threshold_omega": "fast"}, "factors.threshold_omega"),
    ({"factors.darkening": BIG}, "factors.darkening"),
    ({"repetition": BIG}, "repetition"),
    ({"repetition": 0}, "repetition"),
    ({"factors": []}, "factors"),
])  # fmt: skip
def test_bad_results_lines_are_refused_naming_file_and_line(tmp_path, change, words):
    path = _results(tmp_path, change)
    with pytest.raises(StudyError) as caught:
        read_results(path)
    (line,) = caught.value.errors
    assert line.startswith(f"{path}: line 4: ") and words in line and "\n" not in line and len(line) < 300, line


def test_study_report_refuses_a_bad_line_with_one_line(tmp_path, capsys):
    from tools.study import main as study_main

    path = _results(tmp_path, {"factors.switching": "x"}, {"factors.switching": True})
    assert study_main(["report", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: line 4" in err[0] and "Traceback" not in err[0], err


def test_a_good_results_file_still_reports(tmp_path, capsys):
    from tools.study import main as study_main

    assert study_main(["report", str(_results(tmp_path, {}))]) == 0
    assert "Table 3 layout: m (n 2, mean 6.000)" in capsys.readouterr().out


def test_bad_showing_lines_are_refused_naming_file_and_line(tmp_path):
    path = _results(tmp_path)
    with path.open("a", encoding="utf-8") as out:
        out.write(json.dumps({"type": "showing", "participant": "P1", "condition": "A-d10", "repetition": "x"}) + "\n")
    with pytest.raises(StudyError, match=r"line 4: repetition: expected an integer"):
        read_results(path)


@pytest.mark.parametrize("change, where", [
    ({"conditions": {"object": ["A"], "darkening": [BIG, 0.1]}}, "conditions.darkening[0]"),  # was study.py:248
    ({"conditions": {"object": ["A"], "threshold_omega": [BIG]}}, "conditions.threshold_omega[0]"),
    ({"duration_s": BIG}, "study.duration_s"),
    ({"seed": BIG}, "study.seed"),
    ({"questions": [{"id": "q", "text": "?", "scale": {"min": -BIG, "max": 3}}]}, "questions[0].scale"),
])  # fmt: skip
def test_a_400_digit_integer_in_a_study_file_is_one_study_error(change, where):
    with pytest.raises(StudyError) as caught:
        parse_study(_small_study(**change), path="s.yaml")
    assert len(caught.value.errors) == 1 and caught.value.errors[0].startswith(f"s.yaml: {where}"), caught.value.errors


# ------------------------------------------------------------------------------ point 4
def _png(size=(64, 48)) -> bytes:
    from PIL import Image

    b = io.BytesIO()
    Image.new("L", size, 128).save(b, "PNG")
    return b.getvalue()


def _broken_chunk_png() -> bytes:
    """A grey PNG whose data chunk says it is empty: the next "chunk" is compressed data, and
    Pillow raises SyntaxError ("broken PNG file") from load()."""
    data = bytearray(_png())
    at = data.index(b"IDAT") - 4
    data[at : at + 4] = (0).to_bytes(4, "big")
    return bytes(data)


def _bomb_png() -> bytes:
    """A valid 20000x20000 grey PNG header and tiny data: Pillow's DecompressionBombError at open."""
    import struct
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", 20000, 20000, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 100)) + chunk(b"IEND", b"")


@pytest.mark.parametrize("make, words", [(_broken_chunk_png, "cannot read the blend mask"),
                                         (_bomb_png, "20000x20000")])  # fmt: skip
def test_a_damaged_blend_png_is_a_warp_error(tmp_path, make, words):
    pytest.importorskip("PIL")
    from cave.projectors import WarpError
    from wall_node.gl.present import read_blend_image

    path = tmp_path / "mask.png"
    path.write_bytes(make())
    with pytest.raises(WarpError, match=words) as caught:
        read_blend_image(path, (64, 48))
    assert str(path) in str(caught.value) and "\n" not in str(caught.value)


def test_read_blend_image_still_reads_a_good_mask(tmp_path):
    pytest.importorskip("PIL")
    from wall_node.gl.present import read_blend_image

    path = tmp_path / "mask.png"
    path.write_bytes(_png())
    a = read_blend_image(path, (64, 48))
    assert a.shape == (48, 64) and abs(float(a.mean()) - 128 / 255) < 1e-9


# ------------------------------------------------------------------------------ point 5
HEAD = "[0 1.0][100 1600 200][1 0 0 0 1 0 0 0 1]"


@pytest.mark.parametrize("line", ["fr x12", "fr", "fr 1 2", "fr -1", "fr 99999999999", "ts x", "ts 1e9", "ts nan"])
def test_a_malformed_frame_or_timestamp_line_drops_the_whole_datagram(line):
    with pytest.raises(DTrackError, match="datagram dropped") as caught:
        parse_dtrack(f"{line}\n6d 1 {HEAD}\n".encode())
    assert repr(line[:40]) in str(caught.value) and "\n" not in str(caught.value)


def test_a_datagram_with_good_frame_and_timestamp_lines_is_decoded():
    f = parse_dtrack(f"fr 12\nts 39596.024\n6d 1 {HEAD}\n".encode())
    assert f.frame == 12 and f.timestamp == pytest.approx(39596.024) and len(f.records) == 1


# ------------------------------------------------------------------------------ found by the fuzz run
def test_a_session_record_with_a_400_digit_time_is_a_skipped_line(tmp_path):
    from cave.wire.session import BadRecordError, parse_record

    with pytest.raises(BadRecordError, match="t must be a number of seconds >= 0, got 99999999"):
        parse_record(json.dumps({"t": BIG, "m": "Q0FWRQ=="}).encode())


def test_keystone_corners_and_app_options_with_a_400_digit_integer_are_config_errors(tmp_path):
    text = (ROOT / "config" / "two_projectors.yaml").read_text(encoding="utf-8")
    old = "warp: [[0.02, 0.01], [0.99, 0.03]"
    assert old in text
    path = tmp_path / "w.yaml"
    path.write_text(text.replace(old, f"warp: [[0.02, {BIG}], [0.99, 0.03]"), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"outputs\[0\]\.warp: expected four \[u, v\] corners"):
        load_config(path)
    path.write_text(_walls(tmp_path, "version: 1", "version: 1").read_text(encoding="utf-8")
                    + f"app: {{name: HighlightViewer, options: {{level: {BIG}}}}}\n", encoding="utf-8")  # fmt: skip
    with pytest.raises(ConfigError, match=r"app\.options\.level: expected a finite number, got 99999999\.\.\."):
        load_config(path)


@pytest.mark.parametrize("reader", ["walls", "study", "points"])
def test_yaml_nested_too_deeply_or_with_5000_digits_is_one_line(tmp_path, reader):
    from cave.study import load_study
    from tools.calibrate import CalibrateError, read_points

    for value, words in (("[" * 5000 + "1" + "]" * 5000, "nested too deeply"), ("1" + "0" * 5000, "4300 digits")):
        if reader == "walls":
            path, read, error = _walls(tmp_path, "eye_separation: 0.064", f"eye_separation: {value}"), load_config, ConfigError
        elif reader == "study":
            path, read, error = tmp_path / "s.yaml", load_study, StudyError
            path.write_text(f"kind: cave study\nversion: 1\nseed: {value}\n", encoding="utf-8")
        else:
            path, read, error = tmp_path / "p.yaml", read_points, CalibrateError
            path.write_text(f"- [0, 0, {value}]\n", encoding="utf-8")
        with pytest.raises(error, match=words) as caught:
            read(path)
        assert str(path) in str(caught.value) and "\n" not in str(caught.value)


# ------------------------------------------------------------------------------ seeded fuzz, small
@pytest.fixture(scope="module")
def fuzz_rows() -> dict:
    pytest.importorskip("PIL")
    from tools.fuzz_inputs import run

    logging.getLogger("cave.wall").setLevel(logging.ERROR)  # each ignored payload is logged once
    try:
        return {r.target: r for r in run(100, seed=3)}
    finally:
        logging.getLogger("cave.wall").setLevel(logging.NOTSET)


@pytest.mark.parametrize("target", ["application payload", "FRAME extension", "session files", "study files",
                                    "study results + report", "walls.yaml", "PFM warp maps", "blend PNG",
                                    "calibration points (csv)", "calibration points (yaml)", "tracking-log files",
                                    "MPCDI packages"])  # fmt: skip
def test_seeded_fuzz_raises_only_the_documented_error(fuzz_rows, target):
    row = fuzz_rows[target]
    assert row.inputs == 100 and row.refused + row.accepted + row.other == row.inputs
    assert row.other == 0, row.examples
    assert row.refused > 0 and row.accepted > 0  # both kinds came up: the documents are neither all good nor all bad


def test_the_fuzz_documents_are_seeded():
    import random

    from tools.fuzz_inputs import STUDY_SEED, documents

    a, b = documents([STUDY_SEED], random.Random(5)), documents([STUDY_SEED], random.Random(5))
    assert [next(a) for _ in range(50)] == [next(b) for _ in range(50)]
