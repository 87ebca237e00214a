"""cave.study: study files, designs, results files, the report maths against the paper's tables."""

from __future__ import annotations

import dataclasses
import json
import math
from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import config_data, default_config_path, load_config, parse_config
from cave.model.darkening import DarkeningTableError, darkening_table_text, read_darkening_table
from cave.model.highlight import TABLE2_LEVELS, table2_darkening
from cave.study import (
    NO_SWITCHING_OMEGA,
    Results,
    ResultsWriter,
    StudyError,
    answers_from_table2,
    condition_config,
    correlations,
    darkening_points,
    design,
    head_summary,
    load_study,
    parse_study,
    pearson,
    read_results,
    remaining,
    table2,
    table3,
    williams_rows,
)

ROOT = Path(__file__).resolve().parents[2]
#: the paper's Table 2, transcribed from the paper (counts per level 5 … 30 %)
PAPER_TABLE2 = {"unnatural": {"A": (0, 1, 5, 6, 2, 1), "B": (0, 0, 6, 6, 3, 0), "C": (0, 1, 1, 3, 8, 2)},
                "emphasized": {"A": (0, 11, 4, 0, 0, 0), "B": (0, 5, 10, 0, 0, 0), "C": (0, 3, 5, 6, 1, 0)}}  # fmt: skip
REFL = {"A": 0.7, "B": 0.5, "C": 0.3}


def small(**over) -> dict:
    d = {"kind": "cave study", "version": 1, "name": "s", "duration_s": 1,
         "objects": {"A": {"mesh": "builtin:sphere", "diffuse": [0.7] * 3}, "C": {"mesh": "builtin:sphere", "diffuse": [0.3] * 3}},
         "conditions": {"object": ["A", "C"], "darkening": [0.1, 0.2]},
         "questions": [{"id": "emphasized", "text": "?", "scale": "yes_no"}, {"id": "m", "text": "?", "scale": "1-7"}]}  # fmt: skip
    d.update(over)
    return d


def test_the_papers_table2_counts_give_its_percentages():
    answers = answers_from_table2(PAPER_TABLE2, TABLE2_LEVELS, REFL)
    rows = {(r.question, r.object): r for r in table2(answers)}
    for q, per in PAPER_TABLE2.items():
        for obj, counts in per.items():
            assert tuple(rows[(q, obj)].counts.values()) == counts and rows[(q, obj)].never == 0
    means = [round(rows[("emphasized", o)].mean_level * 100, 2) for o in "ABC"]
    assert means == [11.33, 13.33, 16.67]
    points = darkening_points(answers, "emphasized")
    assert [x for x, _ in points] == [0.3, 0.5, 0.7]
    for x, y in points:  # the study's table is what Table 2 gives today
        assert y == pytest.approx(table2_darkening((x, x, x)), abs=1e-12)


def test_first_yes_is_the_lowest_level_and_no_yes_is_counted_never():
    f = {"object": "A", "reflectivity": 0.7, "switching": True, "threshold_omega": 6.28}
    ans = [{"participant": p, "repetition": 1, "question": "q", "condition": f"d{lv}", "answer": yes,
            "factors": {**f, "darkening": lv}} for p, lv, yes in
           [("1", 0.1, False), ("1", 0.2, True), ("1", 0.3, True), ("2", 0.3, True), ("2", 0.1, True),
            ("3", 0.1, False), ("3", 0.2, False), ("3", 0.3, False)]]  # fmt: skip
    (row,) = table2(ans)
    assert row.counts == {0.1: 1, 0.2: 1, 0.3: 0} and row.never == 1
    assert row.mean_level == pytest.approx(0.15)


def test_table3_histograms_and_means_of_the_papers_counts():
    paper = {"a": (6, 8, 1, 0, 0, 0, 0), "b": (5, 5, 4, 1, 0, 0, 0), "c": (8, 0, 4, 2, 1, 0, 0)}  # scores 7 .. 1
    ans = []
    for q, counts in paper.items():
        p = 0
        for score, n in zip(range(7, 0, -1), counts, strict=True):
            for _ in range(n):
                p += 1
                ans.append({"participant": f"P{p}", "condition": "proposed", "repetition": 1, "question": q,
                            "answer": score, "scale": [1, 7], "factors": {}})  # fmt: skip
    rows = {r.question: r for r in table3(ans)}
    assert {q: tuple(r.counts.values()) for q, r in rows.items()} == paper
    assert [round(rows[q].mean, 3) for q in "abc"] == [round(95 / 15, 3), round(89 / 15, 3), round(87 / 15, 3)]
    assert all(rows[q].n == 15 for q in "abc")


def test_pearson_agrees_with_numpy_and_pairs_by_participant():
    rng = np.random.default_rng(3)
    x = rng.integers(1, 8, 20)
    y = np.clip(x + rng.integers(-2, 3, 20), 1, 7)
    assert pearson(list(x), list(y)) == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-12)
    assert math.isnan(pearson([1, 1, 1], [1, 2, 3])) and math.isnan(pearson([1], [2]))
    ans = [{"participant": f"P{i}", "condition": "c", "repetition": 1, "question": q, "answer": int(v), "factors": {}}
           for q, vals in (("a", x), ("b", y)) for i, v in enumerate(vals)]  # fmt: skip
    ans = [a for a in ans if not (a["question"] == "b" and a["participant"] == "P0")]  # one unpaired answer
    ((qa, qb, r, n),) = correlations(ans)
    assert (qa, qb, n) == ("a", "b", 19)
    assert r == pytest.approx(np.corrcoef(x[1:], y[1:])[0, 1], abs=1e-12)


def test_williams_square_is_balanced():
    for n in (2, 4, 6):
        rows = williams_rows(n)
        assert all(sorted(r) == list(range(n)) for r in rows)
        assert all(sorted(col) == list(range(n)) for col in zip(*rows, strict=True))
        pairs = [p for r in rows for p in pairwise(r)]
        assert len(pairs) == len(set(pairs)) == n * (n - 1)
    rows = williams_rows(3)
    assert len(rows) == 6
    pairs = [p for r in rows for p in pairwise(r)]
    assert all(pairs.count(p) == 2 for p in set(pairs)) and len(set(pairs)) == 6


def test_orders_fixed_random_latin_square():
    s = parse_study(small())
    assert [t.condition for t in design(s, "P1")] == ["A-d10", "A-d20", "C-d10", "C-d20"]
    r = parse_study(small(order="random", seed=5, repetitions=2))
    one, again, other = design(r, "P1"), design(r, "P1"), design(r, "P2")
    assert one == again and [t.condition for t in one] != [t.condition for t in other] or one[:4] != one[4:]
    assert sorted(t.key for t in one) == sorted((c, k) for c in ("A-d10", "A-d20", "C-d10", "C-d20") for k in (1, 2))
    sq = parse_study(small(order="latin_square", participants=["P1", "P2", "P3", "P4"]))
    orders = [[t.condition for t in design(sq, p)] for p in ("P1", "P2", "P3", "P4")]
    assert all(sorted({o[k] for o in orders}) == sorted(orders[0]) for k in range(4))  # each position: every condition
    with pytest.raises(StudyError, match="'P9' is not listed"):
        design(sq, "P9")


@pytest.mark.parametrize("change, where", [
    ({"kind": "study"}, "kind"),
    ({"version": 2}, "version"),
    ({"order": "rnd"}, "study.order"),
    ({"duration_s": 0}, "study.duration_s"),
    ({"conditions": {"object": ["Z"]}}, "conditions.object[0]"),
    ({"conditions": {"darkening": [1.5]}}, "conditions.darkening[0]"),
    ({"conditions": {"switching": ["yes"]}}, "conditions.switching[0]"),
    ({"conditions": {"colour": [1]}}, "conditions.colour"),
    ({"objects": {"A": {"mesh": "nowhere.obj"}, "C": {"mesh": "builtin:cube"}}}, "objects.A.mesh"),
    ({"questions": [{"id": "q", "text": "?", "scale": "1-5"}]}, "questions[0].scale"),
    ({"questions": [{"id": "q", "text": "?", "scale": "yes_no", "when": {"darkening": [0.5]}}]}, "questions.q.when"),
    ({"report": {"darkening_from": "m"}}, "report.darkening_from"),
])  # fmt: skip
def test_bad_study_files_get_one_line_naming_file_and_key(change, where):
    with pytest.raises(StudyError) as caught:
        parse_study(small(**change), path="s.yaml")
    assert len(caught.value.errors) == 1, caught.value.errors
    assert caught.value.errors[0].startswith(f"s.yaml: {where}"), caught.value.errors


def test_examples_load_with_the_papers_design(tmp_path):
    for name in ("study_table2.yaml", "study_table3.yaml"):
        (tmp_path / name).write_text((ROOT / "examples" / name).read_text())
    (tmp_path / "cow.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    t2 = load_study(tmp_path / "study_table2.yaml")
    assert len(t2.conditions) == 18 and [q.id for q in t2.questions] == ["unnatural", "emphasized"]
    assert sorted({c.darkening for c in t2.conditions}) == list(TABLE2_LEVELS)
    assert sorted(o.reflectivity for o in t2.objects.values()) == [0.3, 0.5, 0.7]
    t3 = load_study(tmp_path / "study_table3.yaml")
    assert [c.id for c in t3.conditions] == ["conventional", "proposed"]
    assert t3.questions_for(t3.condition("conventional")) == () and len(t3.questions_for(t3.condition("proposed"))) == 3


def test_condition_config_switching_darkening_and_object():
    base = load_config(default_config_path())
    s = parse_study(small(conditions=[{"label": "off", "object": "C", "darkening": 0.25, "switching": False},
                                      {"label": "on", "object": "A", "threshold_omega": 3.0}]))  # fmt: skip
    off = condition_config(base, s, s.condition("off"))
    assert [o.name for o in off.scene.objects] == ["C"] and off.scene.objects[0].material.diffuse == (0.3,) * 3
    assert off.highlight.darkening == 0.25 and off.highlight.threshold_omega == NO_SWITCHING_OMEGA
    on = condition_config(base, s, s.condition("on"))
    assert on.highlight.darkening is None and on.highlight.threshold_omega == 3.0
    parse_config(config_data(on))  # a derived config is a valid config


def _answer(writer, cond, q, value, participant="P1"):
    writer.answer({"participant": participant, "condition": cond, "repetition": 1, "question": q, "answer": value,
                   "factors": {"object": "A", "reflectivity": 0.7, "darkening": 0.1}})  # fmt: skip


def test_results_survive_a_torn_line_and_resume_skips_answered(tmp_path):
    s = parse_study(small())
    path = tmp_path / "r.jsonl"
    w = ResultsWriter(path, s)
    _answer(w, "A-d10", "emphasized", True)
    _answer(w, "A-d10", "m", 6)
    _answer(w, "A-d20", "emphasized", False)
    w.close()
    with path.open("a") as f:
        f.write('{"type":"answer","partic')  # a crash mid-line
    res = read_results(path)
    assert len(res.answers) == 3 and len(res.dropped) == 1 and "line 5" in res.dropped[0]
    todo = remaining(s, "P1", res)
    assert [(t.condition, [q.id for q in qs]) for t, qs in todo] == [
        ("A-d20", ["m"]), ("C-d10", ["emphasized", "m"]), ("C-d20", ["emphasized", "m"])]
    w2 = ResultsWriter(path, s)  # drops the torn line, appends after it
    _answer(w2, "A-d20", "m", 3)
    w2.close()
    again = read_results(path)
    assert len(again.answers) == 4 and again.dropped == []
    assert all(json.loads(line) for line in path.read_text().splitlines())
    with pytest.raises(StudyError, match="written for study"):
        ResultsWriter(path, parse_study(small(repetitions=2)))  # another design


def test_bad_results_lines_name_file_and_line(tmp_path):
    path = tmp_path / "r.jsonl"
    w = ResultsWriter(path, parse_study(small()))
    w.close()
    with path.open("a") as f:
        f.write('{"type":"answer","participant":"P1","condition":"c","repetition":1,"question":"q","answer":"maybe",'
                '"factors":{"object":"A","reflectivity":0.7}}\n{"type": "answer"}\n')  # fmt: skip
    with pytest.raises(StudyError, match=r"r.jsonl: line 2: answer: expected"):
        read_results(path)
    with pytest.raises(StudyError, match="not a cave study results file"):
        p2 = tmp_path / "x.jsonl"
        p2.write_text('{"format": "other"}\n')
        read_results(p2)


def test_head_summary():
    s = head_summary([(0, 1.6, 0), (0.3, 1.6, 0.4), (0.3, 1.6, 0.4)])
    assert s["samples"] == 3 and s["path_m"] == pytest.approx(0.5) and s["mean"] == pytest.approx([0.2, 1.6, 0.8 / 3], abs=1e-6)
    assert head_summary([]) == {"samples": 0, "mean": None, "path_m": 0.0}


def test_darkening_table_file_and_from_study_changes_the_darkening(tmp_path):
    answers = answers_from_table2({"emphasized": {"A": (0, 0, 0, 0, 10, 0), "C": (0, 0, 0, 0, 0, 10)}},
                                  TABLE2_LEVELS, REFL)  # fmt: skip
    points = darkening_points(answers, "emphasized")
    assert [x for x, _ in points] == [0.3, 0.7] and [y for _, y in points] == pytest.approx([0.30, 0.25])
    table = tmp_path / "darkening.yaml"
    table.write_text(darkening_table_text(points, source="test"))
    assert read_darkening_table(table) == points  # written exactly (repr), read back equal
    d = config_data(load_config(default_config_path()))
    d["highlight"]["darkening"] = {"from_study": "darkening.yaml"}
    (tmp_path / "walls.yaml").write_text(yaml.safe_dump(d))
    c = load_config(tmp_path / "walls.yaml")
    assert c.highlight.darkening.points == points
    from cave.model.highlight import object_darkening

    assert object_darkening(c.highlight.darkening, (0.7,) * 3) == pytest.approx(0.25)
    assert object_darkening(c.highlight.darkening, (0.5,) * 3) == pytest.approx(0.275)
    assert object_darkening(None, (0.7,) * 3) == pytest.approx(0.11333, abs=1e-4)
    bad = tmp_path / "bad.yaml"
    bad.write_text("kind: cave darkening table\nversion: 1\ndarkening: {0.5: 2}\n")
    with pytest.raises(DarkeningTableError, match=r"bad.yaml: darkening.0.5: expected a fraction"):
        read_darkening_table(bad)
    d["highlight"]["darkening"] = {"from_study": str(bad)}
    with pytest.raises(ValueError, match=r"highlight.darkening.from_study: .*bad.yaml: darkening.0.5"):
        parse_config(d)


def test_results_writer_fsyncs_every_line(tmp_path, monkeypatch):
    import os

    synced = []
    monkeypatch.setattr(os, "fsync", lambda fd: synced.append(fd))
    w = ResultsWriter(tmp_path / "r.jsonl", parse_study(small()))
    _answer(w, "A-d10", "m", 5)
    w.close()
    assert len(synced) == 2  # header and answer, each before the call returned
    assert dataclasses.is_dataclass(Results)
