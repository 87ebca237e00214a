"""``cave study`` end to end: scripted answers over a short log on a small one-wall CAVE, the
results file, resuming after a stop, the report, and its darkening table used by a config."""

from __future__ import annotations

import json

import pytest
import yaml

from cave.config import load_config
from cave.highlight import object_darkening
from cave.study import read_results
from tests.integration.helpers import ROOT
from tools.study import main as study_main


@pytest.fixture
def setup(tmp_path):
    walls = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    walls["walls"] = [w for w in walls["walls"] if w["name"] == "front"]
    walls["walls"][0]["resolution"] = [64, 48]
    walls["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    (tmp_path / "walls.yaml").write_text(yaml.safe_dump(walls))
    study = {"kind": "cave study", "version": 1, "name": "mini", "duration_s": 1.0, "order": "fixed",
             "objects": {"A": {"mesh": "builtin:sphere", "diffuse": [0.7] * 3, "scale": 0.2},
                         "C": {"mesh": "builtin:sphere", "diffuse": [0.3] * 3, "scale": 0.2}},
             "conditions": {"object": ["A", "C"], "darkening": [0.1, 0.3]},
             "questions": [{"id": "emphasized", "text": "Emphasized?", "scale": "yes_no"},
                           {"id": "metallic", "text": "Metallic?", "scale": "1-7"}],
             "report": {"darkening_from": "emphasized"}}  # fmt: skip
    (tmp_path / "study.yaml").write_text(yaml.safe_dump(study))
    answers = {"*": {"emphasized": "no", "metallic": 4}, "A-d10": {"emphasized": "yes", "metallic": 6},
               "C-d30": {"emphasized": True, "metallic": 7}}  # fmt: skip
    (tmp_path / "answers.yaml").write_text(yaml.safe_dump(answers))
    return tmp_path


def _run(d, *extra):
    return study_main(["run", str(d / "study.yaml"), "--participant", "P1", "--config", str(d / "walls.yaml"),
                       "--answers", str(d / "answers.yaml"), "--out", str(d / "out"), "--renderer", "null", *extra])  # fmt: skip


def test_study_runs_resumes_reports_and_feeds_the_darkening(setup, capsys):
    d = setup
    # a first session that stops after its first answers: the scripted answers lack C-d10
    partial = yaml.safe_load((d / "answers.yaml").read_text())
    partial["*"] = {"metallic": 4}  # no default for "emphasized": A-d30 has no answer for it
    (d / "partial.yaml").write_text(yaml.safe_dump(partial))
    rc = study_main(["run", str(d / "study.yaml"), "--participant", "P1", "--config", str(d / "walls.yaml"),
                     "--answers", str(d / "partial.yaml"), "--out", str(d / "out"), "--renderer", "null"])  # fmt: skip
    assert rc == 2 and "no answer for condition 'A-d30', question 'emphasized'" in capsys.readouterr().err
    first = read_results(d / "out" / "results.jsonl")
    assert [(a["condition"], a["question"]) for a in first.answers] == [("A-d10", "emphasized"), ("A-d10", "metallic")]
    # the same command again goes on where it stopped: A-d10 is not shown again
    assert _run(d) == 0
    res = read_results(d / "out" / "results.jsonl")
    assert [s["condition"] for s in res.showings] == ["A-d10", "A-d30", "A-d30", "C-d10", "C-d30"]
    keys = [(a["condition"], a["question"]) for a in res.answers]
    assert len(keys) == len(set(keys)) == 8
    for a in res.answers:
        assert a["participant"] == "P1" and a["repetition"] == 1 and a["answered"] >= a["asked"] >= a["shown_to"]
        assert a["frames"] > 0 and a["head"]["samples"] > 0 and a["head"]["path_m"] >= 0
        assert 1.0 < a["head"]["mean"][1] < 2.0  # a head height, m (the demo log's user stands)
    by = {(a["condition"], a["question"]): a["answer"] for a in res.answers}
    assert by[("A-d10", "emphasized")] is True and by[("C-d10", "emphasized")] is False and by[("C-d30", "metallic")] == 7
    # the derived run configs carry each condition's darkening
    run_cfg = load_config(d / "out" / "P1" / "C-d30_r1" / "run_config.yaml")
    assert run_cfg.highlight.darkening == 0.3 and [o.name for o in run_cfg.scene.objects] == ["C"]
    capsys.readouterr()
    assert study_main(["report", str(d / "out" / "results.jsonl"), "--out", str(d / "report")]) == 0
    text = capsys.readouterr().out
    assert "| emphasized | A (0.7) | 1 | 0 | 0 | 10.00 % |" in text
    assert "| emphasized | C (0.3) | 0 | 1 | 0 | 30.00 % |" in text
    assert "## Table 3 layout: metallic (n 4, mean 5.250)" in text
    table = d / "report" / "darkening.yaml"
    walls = yaml.safe_load((d / "walls.yaml").read_text())
    walls["highlight"]["darkening"] = {"from_study": str(table)}
    (d / "walls_study.yaml").write_text(yaml.safe_dump(walls))
    config = load_config(d / "walls_study.yaml")
    assert object_darkening(config.highlight.darkening, (0.7,) * 3) == pytest.approx(0.10)
    assert object_darkening(config.highlight.darkening, (0.3,) * 3) == pytest.approx(0.30)
    assert object_darkening(None, (0.3,) * 3) == pytest.approx(0.16667, abs=1e-4)  # Table 2 differs
    assert all(json.loads(line) for line in (d / "out" / "results.jsonl").read_text().splitlines())


def test_study_command_errors_are_one_line(setup, capsys):
    d = setup
    bad = yaml.safe_load((d / "study.yaml").read_text())
    bad["conditions"]["darkening"] = [0.1, 2]
    (d / "bad.yaml").write_text(yaml.safe_dump(bad))
    assert study_main(["run", str(d / "bad.yaml"), "--participant", "P1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {d / 'bad.yaml'}: conditions.darkening[1]: expected a fraction in [0, 1] or auto, got int 2"]
    assert study_main(["report", str(d / "study.yaml")]) == 2
    assert "line 1: not a JSON object" in capsys.readouterr().err
    assert study_main(["nosuch"]) == 2
