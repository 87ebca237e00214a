"""``cave study`` end to end: scripted answers over a short log on a small one-wall CAVE, the
results file, resuming after a stop, the report, and its darkening table used by a config;
answers from the wand: SAMPLE messages over a real localhost ZeroMQ publisher (an XPUB that
hears each subscription, so the test sends only once the subscriber is there: no sleeps), and
``--live`` through a fake live tracker (the DTrack emulator) whose Flystick answers."""

from __future__ import annotations

import io
import json
import threading
import time
from collections.abc import Sequence

import pytest
import yaml
import zmq

from cave.config import load_config
from cave.geometry.samples import TrackerSample, make_sample
from cave.model.highlight import object_darkening
from cave.study import LIKERT7, YES_NO, Question, StudyError, Trial, read_results
from cave.wire.protocol import Message
from cave.wire.tracklog import TrackLogWriter
from cluster.sockets import Outbox, bind_random, free_port, new_context
from tests.integration.helpers import ROOT
from tools.study import main as study_main
from tools.study_wand import AskingServer, SubscribedFeed, WandAnswers
from tracking.dtrack_emulator import Body, DTrackEmulator, demo_frame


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


# ------------------------------------------------------------------------------------------
# Answers from the wand
# ------------------------------------------------------------------------------------------


def wand(buttons: int = 0, x: float = 0.0, sensor: str = "wand") -> TrackerSample:
    return make_sample(time.monotonic(), sensor, (0.1, 1.0, 0.2), buttons=buttons, axes=(x, 0.0))


#: one yes (held: one press), a score moved 4 -> 5 -> 6 -> 5 -> 6 and confirmed, then yes and
#: no together (ignored) and a no; a head sample with buttons down in between changes nothing
SCRIPT = [wand(0), wand(0b10, sensor="head"), wand(0b10), wand(0b10), wand(0),
          wand(0, 0.6), wand(0, 0.9), wand(0, 0.4), wand(0, 0.6), wand(0, 0.2), wand(0, 0.7), wand(0, 0.0),
          wand(0, -0.8), wand(0, 0.0), wand(0, 0.55), wand(0, 0.0), wand(0b10), wand(0b10), wand(0),
          wand(0b110), wand(0), wand(0b100)]  # fmt: skip


class WandPublisher:
    """A tracking server stand-in: SAMPLE messages encoded as the server does (an Outbox of
    :class:`cave.wire.protocol.Message`), on an XPUB that hears every subscription; each new
    subscriber (one per asking phase) gets the next script, sent once it has subscribed."""

    def __init__(self, ctx: zmq.Context, scripts: Sequence[Sequence[TrackerSample]]):
        self.sock = ctx.socket(zmq.XPUB)
        self.sock.setsockopt(zmq.XPUB_VERBOSE, 1)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.address = bind_random(self.sock)
        self.out, self.scripts = Outbox(self.sock), [list(sc) for sc in scripts]
        self.served = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        for n, script in enumerate(self.scripts):
            while not self.stop.is_set():
                if poller.poll(100) and self.sock.recv()[:1] == b"\x01":  # a subscription (0 = gone)
                    break
            else:
                return
            for i, sample in enumerate(script):
                assert self.out.send(Message(sample, frame=n * 1000 + i, send_time=time.monotonic()))
            self.served += 1

    def __enter__(self) -> WandPublisher:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(5)
        self.sock.close()


QUESTIONS = (Question("emphasized", "Emphasized?", YES_NO), Question("metallic", "Metallic?", LIKERT7),
             Question("unnatural", "Unnatural?", YES_NO))  # fmt: skip


def test_wand_answers_over_a_zeromq_publisher(tmp_path):
    ctx = new_context()
    try:
        with WandPublisher(ctx, [SCRIPT]) as pub:
            out = io.StringIO()
            answers = WandAnswers(lambda *_: SubscribedFeed(pub.address, ctx), timeout_s=20.0, out=out)
            answers.begin(tmp_path / "run_config.yaml", "", tmp_path / "logs")
            try:
                got = [answers.ask(Trial("A-d10", 1), q) for q in QUESTIONS]
            finally:
                answers.end()
        assert got == [True, 6, False] and pub.served == 1
        text = out.getvalue()
        assert "Metallic? (1-7 (7=Definitely yes, 1=Definitely no); wand: joystick right/left" in text
        moves = [line.split(": ", 1)[1] for line in text.splitlines() if line.startswith("  selection:")]
        assert moves == ["1 2 3 [4] 5 6 7", "1 2 3 4 [5] 6 7", "1 2 3 4 5 [6] 7", "1 2 3 4 [5] 6 7", "1 2 3 4 5 [6] 7"]
        assert "ignored: buttons 1 (yes) and 2 (no) pressed together" in text
        logged = (tmp_path / "logs" / "answering.log").read_text()
        assert logged.count("answer: ") == 3 and "answer: 6" in logged
    finally:
        ctx.term()


def test_wand_question_times_out_and_a_replayed_log_that_ends_is_an_error(tmp_path, setup):
    ctx = new_context()
    try:
        with WandPublisher(ctx, [[wand(0), wand(0, 0.9)]]) as pub:  # a push, never a confirm
            answers = WandAnswers(lambda *_: SubscribedFeed(pub.address, ctx), timeout_s=0.4, out=io.StringIO())
            answers.begin(tmp_path / "c.yaml", "", tmp_path / "logs")
            start = time.monotonic()
            try:
                assert answers.ask(Trial("A-d10", 1), QUESTIONS[1]) is None
            finally:
                answers.end()
            assert 0.4 <= time.monotonic() - start < 5.0
        assert "no answer within 0.4 s: nothing recorded" in (tmp_path / "logs" / "answering.log").read_text()
        # the runner's own tracking server for the questions, replaying a log of three samples
        short = tmp_path / "short.jsonl"
        with TrackLogWriter(short, source="test") as w:
            for k in range(3):
                w.write(make_sample(k * 0.01, "wand", (0.0, 1.0, 0.0)))
        answers = WandAnswers(AskingServer(None, False, ctx), timeout_s=60.0, out=io.StringIO())
        answers.begin(setup / "walls.yaml", str(short), tmp_path / "logs2")
        try:
            with pytest.raises(StudyError, match="tracking server \\(answers\\) exited with status 0 while a "
                               "question waited for the wand.*a replayed log ran out"):  # fmt: skip
                answers.ask(Trial("A-d10", 1), QUESTIONS[0])
        finally:
            answers.end()
    finally:
        ctx.term()


def _wand_study(d, **over):
    study = yaml.safe_load((d / "study.yaml").read_text())
    study["conditions"]["darkening"] = [0.1]  # conditions A and C (only the object varies)
    study.update(answer_timeout_s=30, **over)
    (d / "wand_study.yaml").write_text(yaml.safe_dump(study))
    return d / "wand_study.yaml"


def test_study_run_answers_with_the_wand(setup, capsys):
    d = setup
    study = _wand_study(d, answer_buttons={"yes": 3, "no": 4, "confirm": 5})
    first = [wand(0), wand(0b1000), wand(0), wand(0, 0.9), wand(0, 0.0), wand(0, 0.9), wand(0, 0.0), wand(0b100000)]
    second = [wand(0), wand(0b10), wand(0b10000), wand(0, -0.7), wand(0), wand(0b100000)]  # button 1 is nothing now
    ctx = new_context()
    try:
        with WandPublisher(ctx, [first, second]) as pub:
            rc = study_main(["run", str(study), "--participant", "P1", "--config", str(d / "walls.yaml"),
                             "--answer-with", "wand", "--wand-from", pub.address, "--out", str(d / "out"),
                             "--renderer", "null"])  # fmt: skip
            assert rc == 0 and pub.served == 2
    finally:
        ctx.term()
    text = capsys.readouterr().out
    assert "wand: button 3 = yes, button 4 = no" in text and "button 5 confirms" in text
    res = read_results(d / "out" / "results.jsonl")
    got = {(a["condition"], a["question"]): a["answer"] for a in res.answers}
    assert got == {("A", "emphasized"): True, ("A", "metallic"): 6,
                   ("C", "emphasized"): False, ("C", "metallic"): 3}  # fmt: skip
    assert all(a["answered"] >= a["asked"] >= a["shown_to"] for a in res.answers)
    assert (d / "out" / "P1" / "C_r1" / "logs" / "answering.log").read_text().count("answer: ") == 2


def test_study_run_answer_options_are_checked(setup, capsys):
    d = setup
    base = ["run", str(d / "study.yaml"), "--participant", "P1", "--config", str(d / "walls.yaml")]
    assert study_main([*base, "--answer-with", "script"]) == 2
    assert capsys.readouterr().err.strip() == "error: --answer-with script needs --answers FILE"
    assert study_main([*base, "--answer-with", "wand", "--answers", str(d / "answers.yaml")]) == 2
    assert capsys.readouterr().err.strip() == "error: --answers FILE is a script; it cannot go with --answer-with wand"
    assert study_main([*base, "--wand-from", "tcp://127.0.0.1:1"]) == 2
    assert capsys.readouterr().err.strip() == "error: --wand-from goes with --answer-with wand, not keyboard"
    assert study_main([*base, "--answer-with", "wand", "--wand-from", "127.0.0.1:5"]) == 2
    assert "expected a ZeroMQ address" in capsys.readouterr().err


@pytest.mark.slow
def test_study_run_live_with_a_fake_dtrack_whose_flystick_answers(setup):
    """``--live`` end to end: the showing's tracking server reads the DTrack emulator (the head
    summary comes from it), then the runner's own ``cave track`` reads it again for the
    questions; the Flystick presses button 1 every 0.4 s and never moves its stick."""
    d = setup
    udp = free_port()
    walls = yaml.safe_load((d / "walls.yaml").read_text())
    walls["tracking"].update(source="dtrack", udp_port=udp, sensors={"head": 1, "wand": 101})
    (d / "live.yaml").write_text(yaml.safe_dump(walls))
    study = _wand_study(d)
    study_data = yaml.safe_load(study.read_text())
    study_data["conditions"]["object"] = ["A"]
    study.write_text(yaml.safe_dump(study_data))

    def frames(t: float) -> tuple[list[Body], list[Body], list[Body]]:
        bodies, sticks, markers = demo_frame(t)
        s = sticks[0]
        return bodies, [Body(s.id, s.pos, s.quat, s.quality, 0b10 if t % 0.4 < 0.2 else 0, (0.0, 0.0))], markers

    with DTrackEmulator(udp, rate_hz=60.0, frame_source=frames):
        rc = study_main(["run", str(study), "--participant", "P1", "--config", str(d / "live.yaml"), "--live",
                         "--answer-with", "wand", "--out", str(d / "out"), "--renderer", "null"])  # fmt: skip
    assert rc == 0
    res = read_results(d / "out" / "results.jsonl")
    got = {(a["condition"], a["question"]): a["answer"] for a in res.answers}
    assert got == {("only", "emphasized"): True, ("only", "metallic"): 4}  # yes; the middle score confirmed
    head = res.answers[0]["head"]
    assert head["samples"] > 0 and 1.0 < head["mean"][1] < 2.0  # the emulator's demo head, m
    logs = d / "out" / "P1" / "only_r1" / "logs"
    assert "tracking from dtrack" in (logs / "track_answers.log").read_text()


def test_the_participants_eyes_and_the_viewing_distance_are_recorded(setup, capsys):
    """``--ipd`` is the run's eye separation and goes with every answer, with ``--eye-height``;
    each showing's viewing distance (head sensor to the object) is recorded and reported."""
    d = setup
    assert _run(d, "--ipd", "0.061", "--eye-height", "1.62") == 0
    cfg = load_config(d / "out" / "P1" / "A-d10_r1" / "run_config.yaml")
    assert cfg.viewer.eye_separation == 0.061
    res = read_results(d / "out" / "results.jsonl")
    assert res.answers and all(a["viewer"] == {"ipd": 0.061, "ipd_entered": True, "eye_height": 1.62} for a in res.answers)
    for a in res.answers:
        dist, mean = a["distance_m"], a["head"]["mean"]
        position = (0.0, 1.2, -0.5)  # the study objects' default position
        assert dist["min"] <= dist["mean"] <= dist["max"] and 0.2 < dist["mean"] < 3.0
        assert abs(dist["mean"] - sum((m - p) ** 2 for m, p in zip(mean, position, strict=True)) ** 0.5) < 0.2
    capsys.readouterr()
    assert study_main(["report", str(d / "out" / "results.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "## Viewing distance per trial" in out and "| P1 | A-d10 | 1 |" in out and "| 61.0 |" in out
    with pytest.raises(SystemExit) as exit_:
        study_main(["run", str(d / "study.yaml"), "--participant", "P2", "--ipd", "63"])
    assert exit_.value.code == 2 and "metres, not millimetres?" in capsys.readouterr().err


def test_a_2afc_staircase_runs_through_the_cluster_with_the_wand(setup, capsys):
    """Issue 25's must-show: a 2AFC design end to end through ``cave run``'s cluster with scripted
    wand input. Each trial shows two intervals (the staircase's level and the reference, in the
    seeded order), then the wand answers which one (scale 1..2: the selection starts at 1, the
    joystick steps it to 2, the confirm button answers); the staircase moves on the answers."""
    d = setup
    study = yaml.safe_load((d / "study.yaml").read_text())
    study["conditions"] = {"object": ["A"]}
    study["questions"] = [{"id": "which", "text": "Which interval looked more emphasised?", "scale": {"min": 1, "max": 2}}]
    study.pop("report")
    study.update(answer_timeout_s=30, answer_buttons={"yes": 3, "no": 4, "confirm": 5},
                 procedure={"kind": "staircase", "question": "which", "task": "2afc", "reference": 0.0,
                            "start": 0.3, "steps": [0.1], "rule": "1-up-1-down", "max_trials": 3, "reversals": 9})  # fmt: skip
    path = d / "afc.yaml"
    path.write_text(yaml.safe_dump(study))
    choose_two = [wand(0), wand(0, 0.9), wand(0, 0.0), wand(0b100000)]  # step to 2, confirm
    ctx = new_context()
    try:
        with WandPublisher(ctx, [choose_two] * 3) as pub:
            rc = study_main(["run", str(path), "--participant", "P1", "--config", str(d / "walls.yaml"),
                             "--answer-with", "wand", "--wand-from", pub.address, "--out", str(d / "out"),
                             "--renderer", "null"])  # fmt: skip
            assert rc == 0 and pub.served == 3
    finally:
        ctx.term()
    res = read_results(d / "out" / "results.jsonl")
    assert [a["answer"] for a in res.answers] == [2, 2, 2]
    targets = [a["procedure"]["target"] for a in res.answers]
    levels = [a["procedure"]["level"] for a in res.answers]
    # 1-up-1-down: a correct choice (target 2) lowers the level by 0.1, a wrong one raises it
    expected = [0.3]
    for t in targets[:-1]:
        expected.append(round(min(max(expected[-1] + (-0.1 if t == 2 else 0.1), 0.0), 0.4), 12))
    assert levels == pytest.approx(expected)
    shown = [(s["repetition"], s["interval"], s["factors"]["darkening"]) for s in res.showings]
    assert len(shown) == 6 and all(s[0] in (1, 2, 3) for s in shown)
    for k, (t, level) in enumerate(zip(targets, levels, strict=True), 1):
        by_interval = {i: dark for rep, i, dark in shown if rep == k}
        assert by_interval == {t: pytest.approx(level), 3 - t: 0.0}  # the level in the target interval, else the reference
    assert all(a["shown_to"] >= a["shown_from"] for a in res.showings)
    assert "Which interval" in capsys.readouterr().out


def test_an_adjustment_runs_through_the_cluster_with_the_wand(setup):
    """Issue 25's must-show: the method of adjustment end to end through ``cave run``'s cluster with
    scripted wand input. Each cycle shows the level, then the joystick says how many steps to
    move it (scale -3..3, the selection starts at 0) and the confirm button answers; 0 says it
    matches. Here: +2 steps of 0.05 from 0.2, then a match at 0.3."""
    d = setup
    study = yaml.safe_load((d / "study.yaml").read_text())
    study["conditions"] = {"object": ["A"]}
    study["questions"] = [{"id": "move", "text": "Steps to move the darkening (0: it matches)?",
                           "scale": {"min": -3, "max": 3}}]  # fmt: skip
    study.pop("report")
    study.update(answer_timeout_s=30, answer_buttons={"yes": 3, "no": 4, "confirm": 5},
                 procedure={"kind": "adjustment", "task": "adjust", "question": "move", "start": 0.2,
                            "steps": [0.05], "trials": 1, "max_trials": 5})  # fmt: skip
    path = d / "adjust.yaml"
    path.write_text(yaml.safe_dump(study))
    up_two = [wand(0), wand(0, 0.9), wand(0, 0.0), wand(0, 0.9), wand(0, 0.0), wand(0b100000)]
    match = [wand(0), wand(0b100000)]
    ctx = new_context()
    try:
        with WandPublisher(ctx, [up_two, match]) as pub:
            rc = study_main(["run", str(path), "--participant", "P1", "--config", str(d / "walls.yaml"),
                             "--answer-with", "wand", "--wand-from", pub.address, "--out", str(d / "out"),
                             "--renderer", "null"])  # fmt: skip
            assert rc == 0 and pub.served == 2
    finally:
        ctx.term()
    res = read_results(d / "out" / "results.jsonl")
    assert [a["answer"] for a in res.answers] == [2, 0]
    assert [a["procedure"]["level"] for a in res.answers] == pytest.approx([0.2, 0.3])
    assert [s["factors"]["darkening"] for s in res.showings] == pytest.approx([0.2, 0.3])  # what each cycle showed
    assert study_main(["report", str(d / "out" / "results.jsonl"), "--out", str(d / "report")]) == 0
    (row,) = json.loads((d / "report" / "report.json").read_text())
    assert row["threshold"] == pytest.approx(0.3) and row["trials"] == 2 and row["slope"] is None
