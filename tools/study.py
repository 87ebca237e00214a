"""``cave study``: run the paper's experiment (§3.3) on the walls, and turn its answers into tables.

``cave study run STUDY.yaml --participant ID`` shows the participant's conditions one at a
time, in the study's order (:func:`cave.study.design`). Each condition runs the whole cluster
with ``cave run``'s machinery (:mod:`tools.launch` plan, :mod:`tools.supervise` supervisor):
the configuration derived for the condition (:func:`cave.study.condition_config`), the master
and every wall, and a tracking server that replays ``--log`` (default: the config's
``tracking.log``) or, with ``--live``, reads the configured tracker, and records the samples
of the showing (``logs/track.jsonl``), for ``duration_s`` seconds. Then the questions of the
condition are asked (``--answer-with``): typed in the terminal (``keyboard``, the default:
``y``/``n``, or a score), taken from a scripted answers file (``script``, ``--answers FILE``),
or given with the wand's buttons and joystick (``wand``, :mod:`tools.study_wand`: a tracking
server publishes the wand's samples while the questions are asked). Every answer goes to the
results file at once (flushed and fsynced). Run the same command again after a crash or Ctrl-C: answered trials are skipped,
a trial with questions left is shown again and only those are asked.

Folders: ``--out`` (default ``study_out``) holds ``<participant>/<condition>_r<rep>/`` with each
showing's run config and logs; ``--results`` (default ``OUT/results.jsonl``) the answers.

``cave study report RESULTS.jsonl [...] [--out DIR]`` prints the tables (Table 2 and 3
layouts, correlations) and writes ``report.md`` and, where the study names a
``report.darkening_from`` question, ``darkening.yaml`` for ``highlight.darkening: {from_study:
FILE}``.

Scripted answers (YAML): condition id -> question id -> answer, ``"*"`` for every condition::

    "*": {unnatural: no, emphasized: no}
    A-d15: {emphasized: yes}
"""

from __future__ import annotations

import argparse
import logging
import math
import shutil
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from cave.config import Config, default_config_path, dump_config, load_config, load_config_or_report
from cave.errors import CaveError
from cave.model.darkening import darkening_table_text
from cave.study import (
    Condition,
    Question,
    Results,
    ResultsWriter,
    Study,
    StudyError,
    Trial,
    condition_config,
    darkening_points,
    factors_of,
    format_report,
    head_summary,
    load_study,
    read_results,
    remaining,
)
from cave.study.design import between_level
from cave.study.psychometric import Observer
from cave.study.results import display_of
from cave.wire.tracklog import TrackLogError, iter_log
from cluster.sockets import free_port
from master.stats import read_frame_stats
from tools.launch import RunOptions, plan, run_config
from tools.options import input_file, output_file, output_folder
from tools.options import parser as options_parser
from tools.run import endpoints_into, resolution_text
from tools.study_adaptive import (
    ObserverAnswers,
    run_adaptive,
    threshold_rows,
    threshold_text,
    write_threshold_report,
)
from tools.supervise import Supervisor

log = logging.getLogger("cave.study")
ANSWER_WITH = ("keyboard", "script", "wand", "observer")
#: images of a showing are written this rarely (a study needs none; the logs are kept)
EVERY = 1_000_000


# ------------------------------------------------------------------------------------------
# Answers
# ------------------------------------------------------------------------------------------


class ScriptedAnswers:
    """Answers from a YAML file: condition id (or ``"*"``) -> question id -> answer."""

    def __init__(self, path: str):
        self.path = path
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise StudyError([f"{path}: cannot read the answers: {exc}".splitlines()[0]]) from None
        if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
            raise StudyError([f"{path}: expected a mapping of condition id to {{question: answer}}"])
        self.data = {str(k): {str(q): a for q, a in v.items()} for k, v in data.items()}

    def check(self, study: Study) -> None:
        """Every key names a condition (``ID``, ``ID#REP``) or ``"*"``, and every question exists:
        a typo would otherwise fall through to ``"*"`` and record the wrong answer."""
        ids, qids = {c.id for c in study.conditions}, [q.id for q in study.questions]
        problems = []
        for key, answers in self.data.items():
            cid, _, rep = key.partition("#")
            if key != "*" and (cid not in ids or (rep and not (rep.isdigit() and 1 <= int(rep) <= study.repetitions))):
                what = (f"repetition {rep!r} is not 1..{study.repetitions}" if cid in ids else
                        f"no condition {cid!r} in {study.path} ({', '.join(sorted(ids))})")  # fmt: skip
                problems.append(f"{self.path}: {key}: {what}")
            for qid in answers:
                if qid not in qids:
                    problems.append(f"{self.path}: {key}.{qid}: no question {qid!r} in {study.path} ({', '.join(qids)})")
        if problems:
            raise StudyError(problems)

    def begin(self, config_path: Path, replay_log: str, logs: Path) -> None:
        """Nothing to open for a script."""

    def end(self) -> None:
        """Nothing to close."""

    def ask(self, trial: Trial, question: Question) -> bool | int:
        for key in (f"{trial.condition}#{trial.repetition}", trial.condition, "*"):
            if question.id in self.data.get(key, {}):
                raw = self.data[key][question.id]
                text = ("yes" if raw else "no") if isinstance(raw, bool) else str(raw)
                value = question.scale.parse(text)
                if value is None:
                    raise StudyError([f"{self.path}: {key}.{question.id}: {raw!r} is not an answer on {question.scale.hint()}"])
                return value
        raise StudyError([f"{self.path}: no answer for condition {trial.condition!r}, question {question.id!r}"])


class KeyboardAnswers:
    """Answers typed in the terminal; a bad answer is asked again, end of input stops the session."""

    def begin(self, config_path: Path, replay_log: str, logs: Path) -> None:
        """Nothing to open for the keyboard."""

    def end(self) -> None:
        """Nothing to close."""

    def ask(self, trial: Trial, question: Question) -> bool | int:
        while True:
            try:
                text = input(f"[{trial.condition} #{trial.repetition}] {question.text} ({question.scale.hint()}): ")
            except EOFError:
                raise StudyError(["no more input: the session stops here; run the same command to go on"]) from None
            value = question.scale.parse(text)
            if value is not None:
                return value
            print(f"  please answer {question.scale.hint()}")


# ------------------------------------------------------------------------------------------
# One showing on the cluster
# ------------------------------------------------------------------------------------------


def show_condition(base: Config, study: Study, condition: Condition, folder: Path, a: argparse.Namespace,
                   stop: list[bool]) -> dict[str, Any]:  # fmt: skip
    """Run the cluster for one condition; returns times and the head summary (raises StudyError)."""
    if folder.exists():
        shutil.rmtree(folder)  # a showing that did not finish (crash): shown again from scratch
    logs = folder / "logs"
    logs.mkdir(parents=True)
    o = RunOptions(out=folder, log=a.log, duration=study.duration_s, every=EVERY, resolution=a.resolution,
                   window=a.window, renderer=a.renderer)  # fmt: skip
    run = run_config(condition_config(base, study, condition), o)
    path = folder / "run_config.yaml"
    path.write_text(dump_config(run))
    load_config(path)
    server = f"tcp://127.0.0.1:{free_port()}"
    p = plan(run, path, o, server)
    record = logs / "track.jsonl"
    children = []
    for child in p.children:
        if child.name == "tracking server":
            argv: tuple[str, ...] = ("track", "--config", str(path), "--publish", server, "--record", str(record))
            if not a.live:
                argv += ("--source", "replay", "--log", run.tracking.log)
            child = replace(child, argv=argv)  # started as planned (with the master)
        children.append(child)
    supervisor = Supervisor(replace(p, children=tuple(children)), "stop", study.duration_s, None, logs / "frames.jsonl")

    def on_interrupt() -> None:
        stop[0] = True

    started = time.time()
    status = supervisor.run_interruptible(endpoints_into(run, o, path), on_interrupt)
    ended = time.time()
    if supervisor.interrupted:
        raise StudyError(["interrupted: the session stops here; run the same command to go on"])
    if status or supervisor.failed:
        raise StudyError([f"condition {condition.id}: {line}" for line in supervisor.failed] or
                         [f"condition {condition.id}: the cluster ended with status {status} (logs: {logs})"])  # fmt: skip
    frames = read_frame_stats(logs / "frames.jsonl")
    if not frames:
        raise StudyError([f"condition {condition.id}: the walls showed no frame (logs: {logs})"])
    ts = [f.sample_t for f in frames if f.sample_t is not None]
    first, last = (min(ts), max(ts)) if ts else (float("inf"), float("-inf"))
    heads: list[tuple[float, float, float]] = []
    try:  # the head samples of the frames shown (not those of the start-up before them)
        heads = [s.pos for s in iter_log(record) if s.sensor == "head" and first - 1e-3 <= s.t <= last + 1e-3]
    except TrackLogError as exc:
        log.warning("condition %s: no head samples recorded (%s)", condition.id, exc)
    return {"shown_from": round(started, 3), "shown_to": round(ended, 3), "frames": len(frames),
            "shown_s": round(frames[-1].publish_t - frames[0].publish_t, 3), "head": head_summary(heads),
            "distance_m": viewing_distance(heads, study.objects[condition.object].position)}


def viewing_distance(heads: list[tuple[float, float, float]], position) -> dict[str, float] | None:
    """The head sensor's distance to the object's position (m, CAVE frame) over a showing: mean,
    min, max; None without head samples."""
    d = [math.dist(h, position) for h in heads]
    return {"mean": round(sum(d) / len(d), 4), "min": round(min(d), 4), "max": round(max(d), 4)} if d else None


# ------------------------------------------------------------------------------------------
# Commands
# ------------------------------------------------------------------------------------------


def _run_parser() -> argparse.ArgumentParser:
    p = options_parser("cave study run", "Show a participant the study's conditions on the walls and record the answers.")
    p.add_argument("study", type=input_file, help="the study file (YAML; docs/study.md)")
    p.add_argument("--participant", required=True, help="the participant's id (letters, digits, _ . -)")
    p.add_argument("--config", type=input_file, default=str(default_config_path()),
                   help="walls.yaml (default: the bundled CAVE)")  # fmt: skip
    p.add_argument("--answer-with", choices=ANSWER_WITH,
                   help="where answers come from: keyboard (the terminal), script (--answers FILE), wand (its buttons "
                        "and joystick; docs/study.md) (default: script with --answers, else keyboard)")  # fmt: skip
    p.add_argument("--answers", type=input_file, help="scripted answers (YAML; --answer-with script)")
    p.add_argument("--wand-from", metavar="ADDR",
                   help="--answer-with wand: subscribe to this running tracking server (tcp://HOST:PORT) "
                        "(default: a cave track of the showing's tracker, started for the questions)")  # fmt: skip
    p.add_argument("--observer", metavar="SPEC",
                   help="--answer-with observer: a simulated participant, e.g. threshold=0.12,slope=3,lapse=0.02,seed=7 "
                        "(a study with a procedure: docs/study.md)")  # fmt: skip
    p.add_argument("--ipd", type=ipd_metres, metavar="M",
                   help="the participant's interpupillary distance, m (0.045..0.08): the run's viewer.eye_separation, "
                        "recorded with every answer (default: walls.yaml's eye_separation)")  # fmt: skip
    p.add_argument("--eye-height", type=eye_height_metres, metavar="M",
                   help="the participant's eye height standing, m (1.0..2.2), recorded with every answer")
    p.add_argument("--show", choices=("walls", "none"), default="walls",
                   help="none: show nothing, start no walls (a simulated observer's session, in seconds)")
    p.add_argument("--results", type=output_file, help="the results file (JSON Lines; default: OUT/results.jsonl)")
    p.add_argument("--out", type=output_folder, default="study_out", help="folder for each showing's run config and logs")
    p.add_argument("--log", type=input_file, help="tracking log replayed in every condition (default: tracking.log)")
    p.add_argument("--live", action="store_true", help="read the configured tracker instead of replaying a log")
    p.add_argument("--resolution", type=resolution_text, help="wall resolution WxH for this session")
    p.add_argument("--window", action="store_true", help="open a window per wall (needs a display)")
    p.add_argument("--renderer", choices=("gl", "null"), default="gl", help=argparse.SUPPRESS)
    return p


def _metres(text: str, lo: float, hi: float, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {what} in metres, got {text!r}") from None
    if not lo <= value <= hi:
        raise argparse.ArgumentTypeError(f"expected {what} of {lo:g}..{hi:g} m, got {text} (metres, not millimetres?)")
    return value


def ipd_metres(text: str) -> float:
    """``--ipd``: an interpupillary distance in metres (0.045 .. 0.08)."""
    return _metres(text, 0.045, 0.08, "an interpupillary distance")


def eye_height_metres(text: str) -> float:
    """``--eye-height``: an eye height in metres (1.0 .. 2.2)."""
    return _metres(text, 1.0, 2.2, "an eye height")


def viewer_of(base: Config, a: argparse.Namespace) -> dict[str, Any]:
    """What every line of the participant records of the viewer: the IPD the run uses, the eye height."""
    return {"ipd": a.ipd if a.ipd is not None else base.viewer.eye_separation, "ipd_entered": a.ipd is not None,
            "eye_height": a.eye_height}  # fmt: skip


def wand_address_ok(address: str) -> bool:
    """``tcp://HOST:PORT`` with a host to connect to and a port 1..65535, or ``ipc://PATH``: checked
    before the first showing (zmq would refuse it, or wait for ever, only when the questions start)."""
    if address.startswith("ipc://"):
        return len(address) > len("ipc://")
    if not address.startswith("tcp://"):
        return False
    host, _, port = address[len("tcp://"):].rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    return bool(host) and host != "*" and port.isdigit() and 1 <= int(port) <= 65535


def check_meshes(study: Study) -> None:
    """Read every mesh file of the study once before the first showing: a bad one is one line
    naming the object now, not a wall's exit after the showings before it."""
    from cave.geometry.meshes import load_mesh

    problems, seen = [], set()
    for label, o in study.objects.items():
        if o.mesh.startswith("builtin:") or o.mesh in seen:
            continue
        seen.add(o.mesh)
        try:
            load_mesh(o.mesh)
        except CaveError as exc:
            problems.append(f"{study.path}: objects.{label}.mesh: {exc}")
    if problems:
        raise StudyError(problems)


def _run_options(a: argparse.Namespace) -> tuple[str, str]:
    """(how answers are given: script, keyboard or wand; the first option problem, or "")."""
    if not a.participant or not set(a.participant) <= set(
            "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-"):  # fmt: skip
        return "", f"--participant: expected letters, digits, '_', '.', '-', got {a.participant!r}"
    mode = a.answer_with or ("script" if a.answers else "keyboard")
    clash = ("--answer-with script needs --answers FILE" if mode == "script" and not a.answers else
             f"--answers FILE is a script; it cannot go with --answer-with {mode}" if mode != "script" and a.answers else
             f"--wand-from goes with --answer-with wand, not {mode}" if a.wand_from and mode != "wand" else
             "--answer-with observer needs --observer SPEC" if mode == "observer" and not a.observer else
             f"--observer goes with --answer-with observer, not {mode}" if a.observer and mode != "observer" else "")  # fmt: skip
    if clash:
        return mode, clash
    if a.wand_from and not wand_address_ok(a.wand_from):
        return mode, (f"--wand-from: expected a ZeroMQ address tcp://HOST:PORT (port 1..65535) or ipc://PATH, "
                      f"got {a.wand_from!r}")  # fmt: skip
    return mode, ""


def run_main(argv: list[str]) -> int:
    a = _run_parser().parse_args(argv)
    try:
        study = load_study(a.study)
    except StudyError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=sys.stderr)
        return 2
    mode, problem = _run_options(a)
    if not problem and mode == "observer" and study.procedure is None:
        problem = f"--answer-with observer answers a procedure's question; {a.study} has no procedure: section"
    if not problem and a.show == "none" and mode != "observer":
        problem = f"--show none shows nothing to answer about: it goes with --answer-with observer, not {mode}"
    observer = None
    if not problem and mode == "observer":
        try:
            observer = Observer.parse(a.observer)
        except ValueError as exc:
            problem = f"--observer: {exc}"
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    base = load_config_or_report(a.config)
    if base is None:
        return 2
    if a.ipd is not None:  # the participant's own eyes (recorded with every answer: viewer_of)
        base = replace(base, viewer=replace(base.viewer, eye_separation=a.ipd))
    viewer = viewer_of(base, a)
    check_meshes(study)
    out = Path(a.out)
    results_path = Path(a.results) if a.results else out / "results.jsonl"
    context = None
    if mode == "wand":
        from cluster.sockets import new_context
        from tools.study_wand import AskingServer, WandAnswers

        context = new_context()
        answers: Any = WandAnswers(AskingServer(a.wand_from, a.live, context), study.answer_buttons,
                                   study.answer_timeout_s)  # fmt: skip
    elif observer is not None:
        answers = ObserverAnswers(observer, study.procedure, a.participant)
    else:
        answers = ScriptedAnswers(a.answers) if mode == "script" else KeyboardAnswers()
        if isinstance(answers, ScriptedAnswers):
            answers.check(study)
    replay_log = str(Path(a.log).resolve()) if a.log else base.tracking.log
    try:
        writer = ResultsWriter(results_path, study, display_of(base))
    except BaseException:
        if context is not None:
            context.term()
        raise
    missed = 0
    level = _between(study, a.participant, writer)
    factor = study.between[0] if study.between is not None else ""

    def keep(cid: str) -> bool:  # between subjects: only the participant's level
        return level is None or study.condition(cid).factor(factor) == level

    if study.procedure is not None:
        stop = [False]

        def show(condition: Condition, folder: Path) -> dict[str, Any] | None:
            return None if a.show == "none" else show_condition(base, study, condition, folder, a, stop)

        try:
            return run_adaptive(study, a, answers, writer, show, viewer, keep)
        finally:
            writer.close()
            if context is not None:
                context.term()
    try:
        todo = [(t, qs) for t, qs in remaining(study, a.participant, writer.results) if keep(t.condition)]
        total = len(todo)
        print(f"cave study: {study.name}, participant {a.participant}: {total} showing(s) to go, "
              f"{study.duration_s:g} s each; results in {results_path}")  # fmt: skip
        stop = [False]
        for k, (trial, questions) in enumerate(todo, 1):
            condition = study.condition(trial.condition)
            print(f"[{k}/{total}] condition {trial.condition} (repetition {trial.repetition})", flush=True)
            folder = out / a.participant / f"{trial.condition}_r{trial.repetition}"
            shown = show_condition(base, study, condition, folder, a, stop)
            common = {"participant": a.participant, "condition": trial.condition, "repetition": trial.repetition,
                      "factors": factors_of(study, condition), "viewer": viewer, **shown}  # fmt: skip
            writer.showing(common)
            if not questions:
                continue
            answers.begin(folder / "run_config.yaml", replay_log, folder / "logs")
            try:
                for q in questions:
                    asked = time.time()
                    value = answers.ask(trial, q)
                    if value is None:  # the wand's answer_timeout_s ran out: nothing recorded
                        missed += 1
                        continue
                    scale = [q.scale.lo, q.scale.hi] if q.scale.kind == "score" else None
                    writer.answer({**common, "question": q.id, "answer": value, "scale": scale,
                                   "asked": round(asked, 3), "answered": round(time.time(), 3)})  # fmt: skip
            finally:
                answers.end()
        if missed:
            print(f"cave study: participant {a.participant}: {missed} question(s) not answered in "
                  f"{study.answer_timeout_s:g} s; run the same command to show those conditions again")  # fmt: skip
            return 1
        print(f"cave study: participant {a.participant} done ({len(writer.results.answers)} answers in {results_path})")
        return 0
    finally:
        writer.close()
        if context is not None:
            context.term()


def report_main(argv: list[str]) -> int:
    p = options_parser("cave study report", "The study's results as the paper's tables, and a darkening table.")
    p.add_argument("results", nargs="+", type=input_file, help="results file(s) of cave study run (JSON Lines)")
    p.add_argument("--out", type=output_folder, help="write report.md (and darkening.yaml) here")
    p.add_argument("--darkening-from", help="the yes/no question the darkening table is made from "
                   "(default: report.darkening_from of the study)")  # fmt: skip
    a = p.parse_args(argv)
    merged = None
    question = a.darkening_from
    seen: dict[tuple[str, str, int, str], str] = {}  # an answer's key -> the file it came from
    files: set[Path] = set()
    for path in a.results:
        if Path(path).resolve() in files:
            raise StudyError([f"{path}: given twice (its answers would count twice)"])
        files.add(Path(path).resolve())
        res = read_results(path)
        for rec in res.answers:
            key = (rec["participant"], rec["condition"], rec["repetition"], rec["question"])
            if key in seen:
                raise StudyError([f"{path}: participant {key[0]!r} answered {key[1]}#{key[2]} {key[3]!r} "
                                  f"already in {seen[key]} (the same answers twice?)"])  # fmt: skip
            seen[key] = str(path)
        if merged is None:
            merged = res
        elif (res.header.get("study"), res.header.get("design")) != (merged.header.get("study"), merged.header.get("design")):
            raise StudyError([f"{path}: results of study {res.header.get('study')!r} (design {res.header.get('design')}) "
                              f"cannot be merged with {merged.header.get('study')!r} (design {merged.header.get('design')})"])  # fmt: skip
        else:
            merged.answers += res.answers
            merged.dropped += res.dropped
        if question is None:
            question = res.header.get("darkening_from") or None
    assert merged is not None
    if merged.header.get("procedure") is not None:
        return _report_thresholds(merged, a)
    if a.darkening_from:
        kinds = {rec["question"]: isinstance(rec["answer"], bool) for rec in merged.answers}
        if a.darkening_from not in kinds:
            raise StudyError([f"--darkening-from: no answers to a question {a.darkening_from!r} "
                              f"(questions: {', '.join(sorted(kinds)) or 'none'})"])  # fmt: skip
        if not kinds[a.darkening_from]:
            raise StudyError([f"--darkening-from: {a.darkening_from!r} is a score question; it must be yes/no"])
    text = format_report(merged)
    points = darkening_points(merged.answers, question) if question else ()
    if question and not points:
        print(f"warning: no darkening table: question {question!r} has no Table 2 rows", file=sys.stderr)
    table = darkening_table_text(points, source=", ".join(str(Path(r).resolve()) for r in a.results)) if points else ""
    if points:
        text += f"\n## Darkening table (from {question!r})\n\n```yaml\n{table}```\n"
    print(text, end="")
    if a.out:
        out = Path(a.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.md").write_text(text, encoding="utf-8")
        if points:
            (out / "darkening.yaml").write_text(table, encoding="utf-8")
            print(f"wrote {out / 'darkening.yaml'}: use it with highlight.darkening: {{from_study: FILE}}")
    return 0


def _between(study: Study, participant: str, writer: ResultsWriter) -> Any:
    """The level of ``between.factor`` the participant sees (said once), or None without ``between``."""
    if study.between is None:
        return None
    factor = study.between[0]
    taken: dict[str, Any] = {}
    for rec in (*writer.results.showings, *writer.results.answers):
        f = rec.get("factors")
        if isinstance(f, dict) and factor in f:
            taken.setdefault(rec["participant"], f[factor])
    level = between_level(study, participant, taken)
    print(f"cave study: participant {participant} sees {factor} = {level} "
          f"({sum(1 for v in taken.values() if v == level) + (participant not in taken)} of at most {study.between[1]})")  # fmt: skip
    return level


def _report_thresholds(results: Results, a: argparse.Namespace) -> int:
    """The report of a study with a procedure: a fit per participant × condition (tools.study_adaptive)."""
    procedure, rows = threshold_rows(results, ", ".join(str(r) for r in a.results))
    print(threshold_text(procedure, rows), end="")
    if a.out:
        written = write_threshold_report(procedure, rows, Path(a.out), ", ".join(str(Path(r).resolve()) for r in a.results))
        print(f"wrote {written[0]} ({len(rows)} fits) and {len(written) - 1} more file(s) in {a.out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    usage = "usage: cave study run STUDY.yaml --participant ID [...] | cave study report RESULTS.jsonl [--out DIR]"
    if not argv or argv[0] in ("-h", "--help"):
        print(usage + "\n\n  run     show the conditions, ask the questions, record the answers\n"
              "  report  the paper's tables (Table 2, Table 3, correlations) and a darkening table")  # fmt: skip
        return 0 if argv else 2
    sub, rest = argv[0], argv[1:]
    try:
        if sub == "run":
            return run_main(rest)
        if sub == "report":
            return report_main(rest)
    except StudyError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C while a question waits (the showing handles its own)
        print("\nerror: interrupted: the session stops here; run the same command to go on", file=sys.stderr)
        return 2
    except CaveError as exc:
        print(f"error: cave study {sub}: {exc}", file=sys.stderr)
        return 2
    print(f"error: cave study: unknown subcommand {sub!r}\n{usage}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
