"""Issue 25's must-show for adaptive procedures, with the simulated observer and ``--show none``:
30 simulated participants (threshold 0.12, slope 3, lapse 0.02), QUEST+ and a 1-up-2-down
staircase: the 95 % intervals hold the true threshold for >= 85 % of them and the median error
is <= 0.02; the same seeds give the same results file byte for byte; a wrong observer (threshold
0.30) is detected (its intervals exclude 0.12); a session cut short goes on where it stopped.
Deterministic (seeded): no clock, no walls."""

from __future__ import annotations

import contextlib
import io
import json
import statistics
from pathlib import Path

import pytest
import yaml

from tools import study as study_cli

PARTICIPANTS = 30


def study_file(folder: Path, kind: str, task: str = "yes_no") -> Path:
    procedure = {"kind": kind, "factor": "darkening", "question": "emph" if task == "yes_no" else "which",
                 "task": task, "range": [0.0, 0.4]}  # fmt: skip
    procedure |= {"start": 0.3, "rule": "1-up-2-down", "steps": [0.08, 0.04, 0.02, 0.01]} if kind == "staircase" else {"trials": 40}
    data = {"kind": "cave study", "version": 1, "name": f"{kind}_{task}", "seed": 3,
            "objects": {"C": {"mesh": "builtin:torus", "diffuse": [0.3, 0.3, 0.3]}}, "conditions": {"object": ["C"]},
            "questions": [{"id": "emph", "text": "Emphasized?", "scale": "yes_no"},
                          {"id": "which", "text": "Which interval looked more emphasized?", "scale": {"min": 1, "max": 2}}],
            "procedure": procedure}  # fmt: skip
    path = folder / f"{kind}_{task}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def cli(*argv: str) -> int:
    with contextlib.redirect_stdout(io.StringIO()):
        return study_cli.main(list(argv))


def run_all(study: Path, out: Path, threshold: float, n: int = PARTICIPANTS) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    results = out / "results.jsonl"
    for i in range(1, n + 1):
        assert cli("run", str(study), "--participant", f"P{i:02d}", "--answer-with", "observer", "--observer",
                   f"threshold={threshold},slope=3,lapse=0.02,seed={i}", "--show", "none", "--out", str(out),
                   "--results", str(results)) == 0  # fmt: skip
    assert cli("report", str(results), "--out", str(out / "report")) == 0
    rows = json.loads((out / "report" / "report.json").read_text())
    assert len(rows) == n and all(set(r) >= {"participant", "condition", "threshold", "ci95", "slope", "trials"} for r in rows)
    return rows


@pytest.mark.parametrize("kind", ["quest_plus", "staircase"])
def test_thresholds_of_30_simulated_participants_are_covered_and_close(tmp_path, kind):
    rows = run_all(study_file(tmp_path, kind), tmp_path / "out", 0.12)
    covered = sum(r["ci95"][0] <= 0.12 <= r["ci95"][1] for r in rows)
    error = statistics.median(abs(r["threshold"] - 0.12) for r in rows)
    assert covered >= 0.85 * PARTICIPANTS, (covered, rows)
    assert error <= 0.02, error
    assert (tmp_path / "out" / "report" / "fits" / "P01_only.png").stat().st_size > 1000
    table = yaml.safe_load((tmp_path / "out" / "report" / "darkening.yaml").read_text())
    assert list(table["darkening"]) == [0.3] and abs(table["darkening"][0.3] - 0.12) < 0.02  # Table 2 from thresholds


def test_the_same_seeds_give_the_same_results_file_and_a_cut_session_goes_on(tmp_path):
    study = study_file(tmp_path, "staircase")
    files = []
    for name in ("a", "b"):
        run_all(study, tmp_path / name, 0.12, n=3)
        files.append((tmp_path / name / "results.jsonl").read_bytes())
    assert files[0] == files[1]
    header = json.loads(files[0].split(b"\n")[0])
    assert set(header["display"]["walls"]) == {"front", "left", "right"}  # the bundled CAVE the answers were given on
    assert header["display"]["walls"]["front"]["stereo"] == "quad_buffer"
    lines = files[0].split(b"\n")
    cut = tmp_path / "c" / "results.jsonl"
    cut.parent.mkdir()
    cut.write_bytes(b"\n".join(lines[:25]) + b"\n" + lines[25][:30])  # a crash in the middle of a line
    for i in range(1, 4):
        assert cli("run", str(study), "--participant", f"P{i:02d}", "--answer-with", "observer", "--observer",
                   f"threshold=0.12,slope=3,lapse=0.02,seed={i}", "--show", "none", "--out", str(tmp_path / "c"),
                   "--results", str(cut)) == 0  # fmt: skip
    assert cut.read_bytes() == files[0]


def test_a_wrong_observer_is_detected(tmp_path):
    rows = run_all(study_file(tmp_path, "quest_plus"), tmp_path / "out", 0.30, n=10)
    assert all(not r["ci95"][0] <= 0.12 <= r["ci95"][1] for r in rows)
    assert statistics.median(r["threshold"] for r in rows) == pytest.approx(0.30, abs=0.03)


def test_a_2afc_staircase_recovers_the_threshold_and_balances_the_intervals(tmp_path):
    rows = run_all(study_file(tmp_path, "staircase", "2afc"), tmp_path / "out", 0.12, n=8)
    assert statistics.median(abs(r["threshold"] - 0.12) for r in rows) <= 0.03
    lines = [json.loads(x) for x in (tmp_path / "out" / "results.jsonl").read_text().splitlines()[1:]]
    targets = [rec["procedure"]["target"] for rec in lines]
    assert set(targets) == {1, 2} and 0.35 < targets.count(1) / len(targets) < 0.65
    assert all(rec["answer"] in (1, 2) for rec in lines)


def test_observer_options_are_checked_before_anything_runs(tmp_path, capsys):
    study = study_file(tmp_path, "staircase")
    plain = tmp_path / "plain.yaml"
    data = yaml.safe_load(study.read_text())
    del data["procedure"]
    plain.write_text(yaml.safe_dump(data))
    for argv, message in ((["--answer-with", "observer"], "--answer-with observer needs --observer SPEC"),
                          (["--answer-with", "observer", "--observer", "slope=3"], "--observer: missing threshold"),
                          (["--observer", "threshold=0.1,slope=3", "--answers", str(study)], "--observer goes with"),
                          (["--show", "none", "--answers", str(study)], "--show none shows nothing to answer about")):  # fmt: skip
        assert study_cli.main(["run", str(study), "--participant", "P", "--out", str(tmp_path / "o"), *argv]) == 2
        assert message in capsys.readouterr().err
    assert study_cli.main(["run", str(plain), "--participant", "P", "--answer-with", "observer", "--observer",
                           "threshold=0.1,slope=3", "--show", "none"]) == 2  # fmt: skip
    assert "has no procedure: section" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_between_subjects_levels_are_balanced_capped_and_kept(tmp_path, capsys):
    """``between: {factor: mode, cap: 2}``: each participant sees one highlight model, given to the
    level with the fewest participants so far; a fifth participant is refused; a participant
    who comes back keeps their level."""
    study = study_file(tmp_path, "quest_plus")
    data = yaml.safe_load(study.read_text())
    data["conditions"] = {"object": ["C"], "mode": ["switch", "binocular"]}
    data["between"] = {"factor": "mode", "cap": 2}
    data["procedure"]["trials"] = 5
    study.write_text(yaml.safe_dump(data))
    results = tmp_path / "out" / "results.jsonl"
    (tmp_path / "out").mkdir()

    def run(p: str) -> int:
        return study_cli.main(["run", str(study), "--participant", p, "--answer-with", "observer", "--observer",
                               "threshold=0.12,slope=3,seed=1", "--show", "none", "--out", str(tmp_path / "out"),
                               "--results", str(results)])  # fmt: skip

    for p in ("P1", "P2", "P3", "P4"):
        assert run(p) == 0
    lines = [json.loads(x) for x in results.read_text().splitlines()[1:]]
    seen = {p: {rec["factors"]["mode"] for rec in lines if rec["participant"] == p} for p in ("P1", "P2", "P3", "P4")}
    assert seen == {"P1": {"switch"}, "P2": {"binocular"}, "P3": {"switch"}, "P4": {"binocular"}}
    assert all(len([r for r in lines if r["participant"] == p]) == 5 for p in seen)  # one track each
    capsys.readouterr()
    assert run("P5") == 2
    assert "every level of mode has its 2 participants (switch: 2, binocular: 2)" in capsys.readouterr().err
    assert run("P1") == 0  # back again: the same level, nothing left to ask
    assert "participant P1 sees mode = switch" in capsys.readouterr().out
    assert len(results.read_text().splitlines()) == 1 + 20


@pytest.mark.parametrize("between, message", [
    ({"factor": "mode", "cap": 0}, "between.cap: must be at least 1"),
    ({"factor": "object", "cap": 3}, "the conditions do not vary object"),
    ({"factor": "colour", "cap": 3}, "between.factor: expected one of object"),
])  # fmt: skip
def test_a_bad_between_section_is_one_line(tmp_path, between, message):
    from cave.study import StudyError, parse_study

    data = yaml.safe_load(study_file(tmp_path, "quest_plus").read_text())
    data["conditions"] = {"object": ["C"], "mode": ["switch", "binocular"]}
    data["between"] = between
    with pytest.raises(StudyError) as err:
        parse_study(data, "s.yaml")
    assert len(err.value.errors) == 1 and message in err.value.errors[0]
