"""Bad inputs of ``cave study`` and of darkening tables, as a new user writes them: each is one
line naming the file and the key (or line) and the value, never a traceback, and good inputs
still work. Study files, results files and answer scripts; ``tools.study`` in process with the
null renderer where a command is needed (nothing is shown: every case stops before a showing)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from cave.model.darkening import DarkeningTableError, read_darkening_table
from cave.study import ResultsWriter, StudyError, parse_study, read_results
from tools.study import main as study_main


def small(**over) -> dict:
    d = {"kind": "cave study", "version": 1, "name": "s", "duration_s": 1,
         "objects": {"A": {"mesh": "builtin:sphere", "diffuse": [0.7] * 3}, "C": {"mesh": "builtin:sphere", "diffuse": [0.3] * 3}},
         "conditions": {"object": ["A", "C"], "darkening": [0.1, 0.2]},
         "questions": [{"id": "emphasized", "text": "?", "scale": "yes_no"}, {"id": "m", "text": "?", "scale": "1-7"}]}  # fmt: skip
    d.update(over)
    return d


def _questions(**m_over) -> list[dict]:
    return [{"id": "emphasized", "text": "?", "scale": "yes_no"}, {"id": "m", "text": "?", **m_over}]


@pytest.mark.parametrize("change, where, words", [
    # was: an unknown factor under `when` raised AttributeError (a traceback)
    ({"questions": [{"id": "q", "text": "?", "scale": "yes_no", "when": {"colour": [1]}}]},
     "questions[0].when.colour", "unknown key"),
    # was: `conditions: {}` ran one condition of defaults without a word
    ({"conditions": {}}, "conditions", "empty mapping"),
    # was: two lines blaming the condition ids ("give each a distinct label") for a value listed twice
    ({"conditions": {"object": ["A"], "darkening": [0.1, 0.1]}}, "conditions.darkening[1]", "0.1 is listed twice"),
    # was: a question without scale was silently yes/no (a 1-7 question asked as yes/no)
    ({"questions": _questions()}, "questions[1].scale", "missing value"),
    # was: labels outside the scale were kept
    ({"questions": _questions(scale={"min": 1, "max": 5, "labels": {9: "x"}})}, "questions[1].scale.labels", "score 9"),
    # was: max 10**9 accepted (the report's histogram would have 10**9 columns)
    ({"questions": _questions(scale={"min": 1, "max": 10**9})}, "questions[1].scale", "at most 101 scores"),
    # was: a question-level `labels` key was accepted and ignored
    ({"questions": _questions(scale="1-7", labels={1: "no"})}, "questions[1].labels", "unknown key"),
])  # fmt: skip
def test_bad_study_files_are_one_line(change, where, words):
    with pytest.raises(StudyError) as caught:
        parse_study(small(**change), path="s.yaml")
    assert len(caught.value.errors) == 1, caught.value.errors
    assert caught.value.errors[0].startswith(f"s.yaml: {where}") and words in caught.value.errors[0], caught.value.errors


def test_a_mesh_that_is_a_folder_is_named_so(tmp_path):
    with pytest.raises(StudyError) as caught:
        parse_study(small(objects={"A": {"mesh": str(tmp_path)}, "C": {"mesh": "builtin:cube"}}), path="s.yaml")
    assert caught.value.errors == [f"s.yaml: objects.A.mesh: mesh file {str(tmp_path)!r} is a folder, not a file"]


def test_good_scales_still_parse():
    s = parse_study(small(questions=_questions(scale={"min": 0, "max": 100, "labels": {0: "no", 100: "yes"}})))
    assert (s.questions[1].scale.lo, s.questions[1].scale.hi) == (0, 100)


# ------------------------------------------------------------------------------------------
# The command: meshes read before the first showing, answer scripts checked against the study
# ------------------------------------------------------------------------------------------


@pytest.fixture
def files(tmp_path):
    (tmp_path / "walls.yaml").write_text((Path(__file__).resolve().parents[2] / "config" / "walls.yaml").read_text())
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(small()))
    (tmp_path / "answers.yaml").write_text(yaml.safe_dump({"*": {"emphasized": "no", "m": 4}}))
    return tmp_path


def _run(d: Path, study: str = "study.yaml", answers: str = "answers.yaml") -> int:
    return study_main(["run", str(d / study), "--participant", "P1", "--config", str(d / "walls.yaml"),
                       "--answers", str(d / answers), "--out", str(d / "out"), "--renderer", "null"])  # fmt: skip


def _err_lines(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


@pytest.mark.parametrize("content", [b"", b"hello world\n", bytes(range(256)) * 8])
def test_a_mesh_that_is_no_mesh_stops_the_run_before_any_showing(files, capsys, content):
    (files / "bad.obj").write_bytes(content)
    (files / "study.yaml").write_text(yaml.safe_dump(small(objects={"A": {"mesh": "bad.obj"}, "C": {"mesh": "builtin:cube"}})))
    assert _run(files) == 2
    err = _err_lines(capsys)
    assert len(err) == 1 and err[0].startswith(f"error: {files / 'study.yaml'}: objects.A.mesh: mesh file"), err
    assert not (files / "out").exists()  # no showing started, no results file


@pytest.mark.parametrize("script, words", [
    ({"*": {"emphasized": "no", "m": 4}, "A-d1O": {"emphasized": "yes"}}, "A-d1O: no condition 'A-d1O'"),
    ({"*": {"emphasized": "no", "metalic": 4}}, "*.metalic: no question 'metalic'"),
    ({"*": {"emphasized": "no", "m": 4}, "A-d10#2": {"m": 5}}, "A-d10#2: repetition '2' is not 1..1"),
])  # fmt: skip
def test_answer_scripts_naming_what_the_study_lacks_are_refused(files, capsys, script, words):
    (files / "answers.yaml").write_text(yaml.safe_dump(script))
    assert _run(files) == 2
    err = _err_lines(capsys)
    assert err == [f"error: {files / 'answers.yaml'}: {words}" + err[0].split(words, 1)[1]], err
    assert not (files / "out").exists()


# ------------------------------------------------------------------------------------------
# Results files
# ------------------------------------------------------------------------------------------


def _results(tmp_path: Path) -> Path:
    s = parse_study(small())
    w = ResultsWriter(tmp_path / "r.jsonl", s)
    f = {"object": "A", "reflectivity": 0.7, "darkening": 0.1}
    w.answer({"participant": "P1", "condition": "A-d10", "repetition": 1, "question": "emphasized",
              "answer": True, "scale": None, "factors": f})  # fmt: skip
    w.answer({"participant": "P1", "condition": "A-d10", "repetition": 1, "question": "m", "answer": 6,
              "scale": [1, 7], "factors": f})  # fmt: skip
    w.close()
    return tmp_path / "r.jsonl"


@pytest.mark.parametrize("old, new, words", [
    ('"answer":true', '"answer":99', "line 2: answer: a yes/no question (scale null) needs true or false, got int 99"),
    ('"answer":6', '"answer":9', "line 3: answer: expected a score 1..7, got int 9"),
    ('"darkening":0.1', '"darkening":5', "line 2: factors.darkening: expected a fraction in [0, 1] or null, got int 5"),
    ('"reflectivity":0.7', '"reflectivity":"x"', "line 2: factors: needs object and reflectivity"),
])  # fmt: skip
def test_results_lines_with_impossible_values_are_refused(tmp_path, old, new, words):
    path = _results(tmp_path)
    path.write_text(path.read_text().replace(old, new, 1))
    with pytest.raises(StudyError) as caught:
        read_results(path)
    assert caught.value.errors[0].startswith(f"{path}: {words}"), caught.value.errors


def test_results_blank_lines_binary_and_a_torn_header(tmp_path):
    path = _results(tmp_path)
    path.write_text("\n" + path.read_text() + "\n\n")  # an editor's empty lines lose nothing
    assert len(read_results(path).answers) == 2
    path.write_bytes(bytes(range(256)) * 4 + b"\n")
    with pytest.raises(StudyError, match=r"line 1: not a JSON object \(not a cave study results file\)"):
        read_results(path)
    path.write_text('{"format":"cave-study-res')
    with pytest.raises(StudyError, match="no complete header line"):
        read_results(path)
    path.write_text("")
    with pytest.raises(StudyError, match="empty results file"):
        read_results(path)


def test_report_refuses_the_same_answers_twice_and_an_unknown_darkening_question(tmp_path, capsys):
    path = _results(tmp_path)
    copy = tmp_path / "copy.jsonl"
    copy.write_bytes(path.read_bytes())
    assert study_main(["report", str(path)]) == 0
    assert "2 answer(s) from 1 participant(s): P1" in capsys.readouterr().out
    assert study_main(["report", str(path), str(path)]) == 2
    assert _err_lines(capsys) == [f"error: {path}: given twice (its answers would count twice)"]
    assert study_main(["report", str(path), str(copy)]) == 2
    assert _err_lines(capsys) == [f"error: {copy}: participant 'P1' answered A-d10#1 'emphasized' already in "
                                  f"{path} (the same answers twice?)"]  # fmt: skip
    assert study_main(["report", str(path), "--darkening-from", "nope"]) == 2
    assert _err_lines(capsys) == ["error: --darkening-from: no answers to a question 'nope' (questions: emphasized, m)"]
    assert study_main(["report", str(path), "--darkening-from", "m"]) == 2
    assert _err_lines(capsys) == ["error: --darkening-from: 'm' is a score question; it must be yes/no"]


# ------------------------------------------------------------------------------------------
# Darkening tables
# ------------------------------------------------------------------------------------------


def test_darkening_table_key_given_twice_and_empty_file(tmp_path):
    p = tmp_path / "d.yaml"
    p.write_text("kind: cave darkening table\nversion: 1\ndarkening: {0.3: 0.2, 0.30: 0.1}\n")
    with pytest.raises(DarkeningTableError) as caught:
        read_darkening_table(p)
    assert str(caught.value) == f"{p}: line 3: key 0.3 given twice"
    p.write_text("")
    with pytest.raises(DarkeningTableError, match="the file is empty"):
        read_darkening_table(p)
    p.write_text("kind: cave darkening table\nversion: 1\ndarkening:\n  0.3: 0.2\n  0.7: 0.1\n")
    assert read_darkening_table(p) == ((0.3, 0.2), (0.7, 0.1))
    p.write_text("kind: cave darkening table\nversion: 1\ndarkening: {0.5: 0.15}\n")  # one row: a constant
    assert read_darkening_table(p) == ((0.5, 0.15),)
    assert json.dumps(read_darkening_table(p))


# ------------------------------------------------------------------------------------------
# walls.yaml: highlight.darkening and highlight.sample_points
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("key, value, message", [
    # was: from_study '' fell back to auto without a word
    ("darkening", {"from_study": ""}, "highlight.darkening.from_study: expected a darkening table file, got ''"),
    # was: "expected a number", which hides auto and from_study
    ("darkening", "sometimes", "highlight.darkening: expected a fraction in [0, 1], auto or {from_study: FILE}, got 'sometimes'"),
    # was: 19 choices and "did you mean 'grid:10'?" for grid:0 ('grid:7' for grid:17)
    ("sample_points", "grid:0", "highlight.sample_points: expected one of vertices+centroid, vertices, centroid, exact or "
                                "grid:K with K an integer 1..16, got 'grid:0'"),
    ("sample_points", "grid:17", "with K an integer 1..16, got 'grid:17'"),
    ("sample_points", "grid:x", "with K an integer 1..16, got 'grid:x'"),
    ("classify", "maybe", "highlight.classify: expected one of cpu, gpu, got 'maybe'"),
])  # fmt: skip
def test_highlight_values_are_one_line(tmp_path, key, value, message):
    from cave.config import ConfigError, load_config

    walls = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "walls.yaml").read_text())
    walls["highlight"][key] = value
    (tmp_path / "walls.yaml").write_text(yaml.safe_dump(walls))
    with pytest.raises(ConfigError) as caught:
        load_config(tmp_path / "walls.yaml")
    lines = str(caught.value).splitlines()
    assert len(lines) == 1 and message in lines[0], lines


@pytest.mark.parametrize("value", ["grid:1", "grid:16", "vertices", "centroid", "vertices+centroid"])
def test_good_sample_points_load(tmp_path, value):
    from cave.config import load_config

    walls = yaml.safe_load((Path(__file__).resolve().parents[2] / "config" / "walls.yaml").read_text())
    walls["highlight"]["sample_points"] = value
    (tmp_path / "walls.yaml").write_text(yaml.safe_dump(walls))
    assert load_config(tmp_path / "walls.yaml").highlight.sample_points == value


@pytest.mark.parametrize("address", ["garbage", "tcp://127.0.0.1:notaport", "tcp://:5", "tcp://127.0.0.1:99999",
                                     "tcp://*:5556", "tcp://127.0.0.1:0", "ipc://"])  # fmt: skip
def test_wand_from_is_checked_before_the_first_showing(files, capsys, address):
    # was: a bad port or host showed the first condition, then failed (notaport) or waited for ever
    rc = study_main(["run", str(files / "study.yaml"), "--participant", "P1", "--config", str(files / "walls.yaml"),
                     "--answer-with", "wand", "--wand-from", address, "--out", str(files / "out"), "--renderer", "null"])  # fmt: skip
    assert rc == 2
    assert _err_lines(capsys) == [f"error: --wand-from: expected a ZeroMQ address tcp://HOST:PORT (port 1..65535) "
                                  f"or ipc://PATH, got {address!r}"]  # fmt: skip
    assert not (files / "out").exists()


def test_good_wand_addresses_pass():
    from tools.study import wand_address_ok

    assert all(map(wand_address_ok, ["tcp://127.0.0.1:5556", "tcp://tracker.local:7000", "tcp://[::1]:5556", "ipc:///tmp/w"]))
