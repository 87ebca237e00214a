"""The results file (JSON Lines, :class:`ResultsWriter`): every answer survives a crash.

A header line, then one line per shown condition and per answer, each flushed and fsynced, so a
crash loses at most the line being written (a torn last line is dropped when the file is opened
again). An answer line carries participant, condition, repetition, the factors (object,
reflectivity, darkening, switching, threshold), the question, the answer (true/false or an
integer), the times (s since the epoch: shown from/to, asked, answered) and a head summary (mean
head-sensor position, m, CAVE frame; path length, m; sample count). :func:`read_results` checks
every field the report reads, bounded (a scale of at most :data:`MAX_SCALE_POINTS` scores,
integers within 32 bits, fractions in [0, 1], a positive threshold, strict JSON): a bad line is
one :class:`StudyError` naming file and line, never a report that crashes or does not end.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from cave.config.reader import show
from cave.files.jsonlines import strict_json
from cave.files.numbers import finite
from cave.study.design import Trial, design
from cave.study.studyfile import MAX_SCALE_POINTS, PAPER_OMEGA, VERSION, Question, Study, StudyError

# ------------------------------------------------------------------------------------------
# Head summary
# ------------------------------------------------------------------------------------------

#: The first line of a results file names this format.
RESULTS_FORMAT = "cave-study-results"


def head_summary(positions: Iterable[Sequence[float]]) -> dict[str, Any]:
    """Mean head-sensor position (m) and path length (m) of the samples of one showing."""
    pts = [tuple(float(v) for v in p) for p in positions]
    if not pts:
        return {"samples": 0, "mean": None, "path_m": 0.0}
    mean = [sum(p[k] for p in pts) / len(pts) for k in range(3)]
    path = sum(math.dist(a, b) for a, b in zip(pts, pts[1:], strict=False))
    return {"samples": len(pts), "mean": [round(v, 6) for v in mean], "path_m": round(path, 6)}


# ------------------------------------------------------------------------------------------
# Results file
# ------------------------------------------------------------------------------------------


@dataclass
class Results:
    """What a results file holds: its header and its answer and showing lines."""

    header: dict[str, Any]
    answers: list[dict[str, Any]] = field(default_factory=list)
    showings: list[dict[str, Any]] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)  # torn last line (a crash while writing)

    def shown(self, participant: str) -> set[tuple[str, int]]:
        return {(s["condition"], s["repetition"]) for s in self.showings
                if s.get("participant") == participant}  # fmt: skip

    def answered(self, participant: str) -> set[tuple[str, int, str]]:
        return {(a["condition"], a["repetition"], a["question"]) for a in self.answers
                if a["participant"] == participant}  # fmt: skip


_ANSWER_KEYS: dict[str, type] = {"participant": str, "condition": str, "question": str, "factors": dict}
#: The largest repetition number and score a results line may carry (32-bit: far above any
#: study's repetitions or scores).
MAX_RESULT_INT = 2**31 - 1
#: The most bytes of one results line (an answer line is a few hundred).
MAX_RESULTS_LINE = 1 << 20


def _check_trial(rec: dict[str, Any], where: str, keys: Mapping[str, type]) -> None:
    """The keys an answer or a showing line shares: names, the repetition (1, 2, ...)."""
    for key, kind in keys.items():
        if not isinstance(rec.get(key), kind):
            raise StudyError([f"{where}: {key}: expected {_KIND_NAMES[kind]}, got {show(rec.get(key))}"])
    rep = rec.get("repetition")
    if not (_integer(rep) and isinstance(rep, int) and rep >= 1):
        raise StudyError([f"{where}: repetition: expected an integer 1..{MAX_RESULT_INT}, got {show(rec.get('repetition'))}"])


_KIND_NAMES: dict[type, str] = {str: "a string", dict: "an object"}
_SHOWING_KEYS: dict[str, type] = {"participant": str, "condition": str}


def _check_answer(rec: dict[str, Any], where: str) -> None:
    """Every field of an answer line the report reads, bounded: one :class:`StudyError` line."""
    _check_trial(rec, where, _ANSWER_KEYS)
    a = rec.get("answer")
    if not (isinstance(a, bool) or _integer(a)):
        raise StudyError([f"{where}: answer: expected true/false or an integer, got {show(a)}"])
    sc = rec.get("scale")
    if "scale" not in rec:
        pass  # a line written by hand without it: the answer's type says which table it goes to
    elif sc is None:  # a yes/no question
        if not isinstance(a, bool):
            raise StudyError([f"{where}: answer: a yes/no question (scale null) needs true or false, got {show(a)}"])
    elif not (isinstance(sc, list) and len(sc) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in sc) and sc[0] < sc[1]):
        raise StudyError([f"{where}: scale: expected null (yes/no) or [min, max], got {show(sc)}"])
    elif sc[1] - sc[0] + 1 > MAX_SCALE_POINTS:
        raise StudyError([f"{where}: scale: at most {MAX_SCALE_POINTS} scores (as a study file allows), "
                          f"got {show(sc)}"])  # fmt: skip
    elif not _integer(a) or not sc[0] <= a <= sc[1]:
        raise StudyError([f"{where}: answer: expected a score {sc[0]}..{sc[1]}, got {show(a)}"])
    f = rec["factors"]
    refl = f.get("reflectivity")
    if not isinstance(f.get("object"), str) or not _fraction(refl):
        raise StudyError([f"{where}: factors: needs object and reflectivity (a fraction in [0, 1]), "
                          f"got {show(f.get('object'))}, {show(refl)}"])  # fmt: skip
    d = f.get("darkening")
    if d is not None and not _fraction(d):
        raise StudyError([f"{where}: factors.darkening: expected a fraction in [0, 1] or null, got {show(d)}"])
    if not isinstance(f.get("switching", True), bool):
        raise StudyError([f"{where}: factors.switching: expected true or false, got {show(f.get('switching'))}"])
    omega = finite(f.get("threshold_omega", PAPER_OMEGA))
    if omega is None or omega <= 0:
        raise StudyError([f"{where}: factors.threshold_omega: expected a positive number (rad/s), "
                          f"got {show(f.get('threshold_omega'))}"])  # fmt: skip


def _integer(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and -MAX_RESULT_INT <= v <= MAX_RESULT_INT


def _fraction(v: Any) -> bool:
    f = finite(v)
    return f is not None and 0.0 <= f <= 1.0


def read_results(path: str | Path) -> Results:
    """Every line of a results file; a torn last line is dropped (and named in ``dropped``),
    any other bad line is a :class:`StudyError` naming file and line."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise StudyError([f"{path}: cannot read the results: {exc.strerror}"]) from None
    lines = raw.split(b"\n")
    torn = lines[-1] != b""  # no newline at the end: the last write did not finish
    if not torn:
        lines = lines[:-1]
    results: Results | None = None
    for n, line in enumerate(lines, 1):
        where = f"{path}: line {n}"
        if not line.strip():
            continue  # an empty line (an editor's): nothing lost, nothing to read
        try:
            rec = strict_json(line, MAX_RESULTS_LINE)  # no NaN, no nesting beyond the interpreter's
            if not isinstance(rec, dict):
                raise ValueError("not an object")
        except ValueError:  # BadLineError: not UTF-8, not JSON, too long, too deeply nested
            if n == len(lines) and torn:
                if results is not None:
                    results.dropped.append(f"{where}: torn last line dropped (written when it stopped)")
                continue
            if results is None:
                raise StudyError([f"{where}: not a JSON object (not a cave study results file)"]) from None
            raise StudyError([f"{where}: not a JSON object"]) from None
        if results is None:
            if rec.get("format") != RESULTS_FORMAT or rec.get("version") != VERSION:
                raise StudyError([f"{where}: not a cave study results file (format {RESULTS_FORMAT!r}, version {VERSION})"])
            results = Results(rec)
            continue
        kind = rec.get("type")
        if kind == "answer":
            _check_answer(rec, where)
            results.answers.append(rec)
        elif kind == "showing":
            _check_trial(rec, where, _SHOWING_KEYS)
            results.showings.append(rec)
        else:
            raise StudyError([f"{where}: type: expected answer or showing, got {show(kind)}"])
    if results is None:
        what = "empty results file" if not raw.strip() else "no complete header line (the file was cut short)"
        raise StudyError([f"{path}: {what}"])
    return results


class ResultsWriter:
    """Appends lines to a results file, each flushed and fsynced before the call returns.

    Opening an existing file checks that it belongs to this study and design and drops a torn
    last line first (it never finished, so nothing relied on it).
    """

    def __init__(self, path: str | Path, study: Study, display: dict[str, Any] | None = None):
        self.path = Path(path)
        header = {"format": RESULTS_FORMAT, "version": VERSION, "study": study.name, "design": study.digest,
                  "darkening_from": study.darkening_from, "study_file": str(Path(study.path).resolve()) if study.path != "<memory>" else study.path}  # fmt: skip
        if study.procedure is not None:  # what cave study report fits (tools/study_adaptive.py)
            header["procedure"] = study.procedure.describe()
        if display is not None:  # the walls the answers were given on (display_of)
            header["display"] = display
        if self.path.exists() and self.path.stat().st_size > 0:
            old = read_results(self.path)
            if old.header.get("study") != study.name or old.header.get("design") != study.digest:
                raise StudyError([f"{self.path}: written for study {old.header.get('study')!r} "
                                  f"(design {old.header.get('design')}), not this one ({study.name!r}, design "
                                  f"{study.digest}); give another --results"])  # fmt: skip
            raw = self.path.read_bytes()
            if not raw.endswith(b"\n"):
                with self.path.open("r+b") as f:
                    f.truncate(raw.rfind(b"\n") + 1)
            self.results = old
            self._f: IO[str] = self.path.open("a", encoding="utf-8")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = self.path.open("a", encoding="utf-8")
            self.results = Results(header)
            self._write(header)

    def _write(self, rec: dict[str, Any]) -> None:
        self._f.write(json.dumps(rec, separators=(",", ":"), allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def showing(self, rec: dict[str, Any]) -> None:
        rec = {"type": "showing", **rec}
        self._write(rec)
        self.results.showings.append(rec)

    def answer(self, rec: dict[str, Any]) -> None:
        rec = {"type": "answer", **rec}
        _check_answer(rec, f"{self.path}: new answer")
        self._write(rec)
        self.results.answers.append(rec)

    def close(self) -> None:
        self._f.close()


def display_of(config: Any) -> dict[str, Any]:
    """What a results header records of the display: per wall its stereo mode, resolution and
    measured crosstalk, and per output its gamma and, where measured (cave calibrate
    photometric), peak white and black (cd/m²) and their contrast. Gloss and the visibility of
    a highlight's crosstalk both depend on them."""
    walls = {}
    for w in config.walls:
        outputs = {}
        for o in w.outputs or ():
            entry: dict[str, Any] = {"gamma": o.gamma}
            if o.luminance is not None:
                peak, black = o.luminance
                entry |= {"peak_cd_m2": peak, "black_cd_m2": black,
                          "contrast": round(peak / black, 1) if black > 0 else None}  # fmt: skip
            outputs[o.name] = entry
        walls[w.name] = {"stereo": str(w.stereo.value), "resolution": list(w.resolution),
                         "crosstalk": list(w.crosstalk), "outputs": outputs}  # fmt: skip
    return {"walls": walls, "eye_separation": config.viewer.eye_separation}


def remaining(study: Study, participant: str, results: Results) -> list[tuple[Trial, tuple[Question, ...]]]:
    """The participant's trials still to show, each with the questions not yet answered (a
    trial without questions, such as the conventional rendering shown first, until it was shown)."""
    answered, shown = results.answered(participant), results.shown(participant)
    out = []
    for t in design(study, participant):
        asked = study.questions_for(study.condition(t.condition))
        qs = tuple(q for q in asked if (t.condition, t.repetition, q.id) not in answered)
        if qs or (not asked and t.key not in shown):
            out.append((t, qs))
    return out
