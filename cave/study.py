"""The paper's experiment (Watanabe & Makino §3.3) as data: study files, designs, results, tables.

Pure (no processes, no GL): ``tools/study.py`` (``cave study run`` / ``cave study report``) runs
the conditions on the walls and asks the questions; this module says what to run, in which
order, what an answer looks like on disk and what the paper's tables are made of.

**Study file** (YAML, docs/study.md)::

    kind: cave study
    version: 1
    name: table2
    duration_s: 20                # s each condition is shown
    repetitions: 1
    order: fixed                  # fixed | random (seed per participant) | latin_square
    seed: 1
    objects:                      # what a condition shows (the paper: cows A, B, C one by one)
      A: {mesh: cow.obj, scale: 0.06, diffuse: [0.7, 0.7, 0.7]}
    conditions:                   # a mapping of factor -> values (every combination) or a list
      object: [A]
      darkening: [0.05, 0.10]     # fraction of HLS lightness removed on the neighbours, or auto
      switching: [true]           # false: no eye ever loses its highlight
      threshold_omega: [6.283185307]   # rad/s where switching is on
    questions:
      - {id: emphasized, text: Do you feel the highlight emphasized?, scale: yes_no}
      - {id: metallic, text: ..., scale: 1-7, when: {darkening: [0.1]}}
    report: {darkening_from: emphasized}
    answer_buttons: {yes: 1, no: 2, confirm: 1}   # wand buttons (bit i = button i); up, down, axis
    answer_timeout_s: 30          # s per question answered with the wand (default: none)

Relative mesh paths are read relative to the study file. Validation collects every problem;
:class:`StudyError` holds one line per problem, each naming the file and the key.

**Conditions** are identified by a text id (``A-d10``: the factors that vary, darkening in %,
or the condition's ``label``) and a repetition number (1, 2, ...). :func:`design` orders them
per participant: ``fixed`` as listed, ``random`` shuffled with ``seed`` and the participant id
(reproducible, so a resumed session continues the same order), ``latin_square`` by a balanced
(Williams) Latin square whose row is the participant's position in ``participants``.

**Results** (JSON Lines, :class:`ResultsWriter`): a header line, then one line per shown
condition and per answer, each flushed and fsynced, so a crash loses at most the line being
written (a torn last line is dropped when the file is opened again). An answer line carries
participant, condition, repetition, the factors (object, reflectivity, darkening, switching,
threshold), the question, the answer (true/false or an integer), the times (s since the epoch:
shown from/to, asked, answered) and a head summary (mean head-sensor position, m, CAVE frame;
path length, m; sample count). :func:`read_results` checks every field the report reads, bounded
(a scale of at most :data:`MAX_SCALE_POINTS` scores, integers within 32 bits, fractions in
[0, 1], a positive threshold, strict JSON): a bad line is one :class:`StudyError` naming
file and line, never a report that crashes or does not end.

**Report** (:func:`report`): Table 2 layout per yes/no question: for each object and the other
factors, the number of participants (per repetition) whose *first* "yes", i.e. at the lowest
darkening level, falls on each level, and the mean of those levels in % (the paper's "average
of the above result": its counts give 11.33, 13.33 and 16.67 %); Table 3 layout per scale
question: the histogram from the highest score down, the mean and the count; Pearson
correlations between scale questions paired by participant, condition and repetition; and a
darkening table (:mod:`cave.model.darkening`) from the question ``report.darkening_from`` names.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import random
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from cave.answering import AnswerButtons
from cave.config import Config, Material, SceneObject
from cave.config.model import BUILTIN_MESHES
from cave.config.reader import Reader, show
from cave.errors import CaveError
from cave.files.jsonlines import strict_json
from cave.files.numbers import finite
from cave.files.yamlfile import YamlFileError, read_yaml

KIND = "cave study"
VERSION = 1
RESULTS_FORMAT = "cave-study-results"
ORDERS = ("fixed", "random", "latin_square")
FACTORS = ("object", "darkening", "switching", "threshold_omega")
#: threshold_omega (rad/s) of a condition without switching: far above any head or object motion
NO_SWITCHING_OMEGA = 1.0e9
PAPER_OMEGA = 2.0 * math.pi


class StudyError(CaveError, ValueError):
    """A study or results file could not be used; ``errors`` holds one line per problem."""

    def __init__(self, errors: Sequence[str]):
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


# ------------------------------------------------------------------------------------------
# The study file
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StudyObject:
    label: str
    mesh: str  # builtin:NAME or an absolute path
    diffuse: tuple[float, float, float] = (0.7, 0.7, 0.7)  # linear RGB
    specular: tuple[float, float, float] = (1.0, 1.0, 1.0)
    shininess: float = 60.0
    ambient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scale: float = 1.0
    position: tuple[float, float, float] = (0.0, 1.2, -0.5)  # m, CAVE frame
    rotate_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def reflectivity(self) -> float:
        """The diffuse reflectivity as Table 2 names it: the mean of r, g, b."""
        return round(sum(self.diffuse) / 3.0, 6)


@dataclass(frozen=True)
class Scale:
    kind: str  # "yes_no" or "score"
    lo: int = 0
    hi: int = 1
    labels: tuple[tuple[int, str], ...] = ()

    def parse(self, text: str) -> bool | int | None:
        """A typed or scripted answer, or None when it is not one of this scale's answers."""
        t = str(text).strip().lower()
        if self.kind == "yes_no":
            return True if t in ("y", "yes", "true", "1") else False if t in ("n", "no", "false", "0") else None
        try:
            value = int(t)
        except ValueError:
            return None
        return value if self.lo <= value <= self.hi else None

    def hint(self) -> str:
        if self.kind == "yes_no":
            return "y/n"
        names = dict(self.labels)
        ends = [f"{v}={names[v]}" for v in (self.hi, self.lo) if v in names]
        return f"{self.lo}-{self.hi}" + (f" ({', '.join(ends)})" if ends else "")


YES_NO = Scale("yes_no")
LIKERT7 = Scale("score", 1, 7, ((7, "Definitely yes"), (4, "No preference"), (1, "Definitely no")))


@dataclass(frozen=True)
class Question:
    id: str
    text: str
    scale: Scale
    when: tuple[tuple[str, tuple[Any, ...]], ...] = ()  # factor -> allowed values; () = always

    def asked_for(self, condition: Condition) -> bool:
        return all(condition.factor(k) in values for k, values in self.when)


@dataclass(frozen=True)
class Condition:
    id: str
    object: str
    darkening: float | None  # None = auto (Table 2, or the base config's table)
    switching: bool
    threshold_omega: float  # rad/s; used where switching is on

    def factor(self, name: str) -> Any:
        return getattr(self, name)


@dataclass(frozen=True)
class Study:
    name: str
    path: str
    duration_s: float
    repetitions: int
    order: str
    seed: int
    participants: tuple[str, ...]
    objects: dict[str, StudyObject]
    conditions: tuple[Condition, ...]
    questions: tuple[Question, ...]
    darkening_from: str = ""
    digest: str = ""  # sha256 of the design (conditions, questions, repetitions): results name it
    answer_buttons: AnswerButtons = AnswerButtons()  # wand buttons that answer (cave.answering)
    answer_timeout_s: float | None = None  # s a wand question waits for its answer; None = no limit

    def condition(self, cid: str) -> Condition:
        return next(c for c in self.conditions if c.id == cid)

    def questions_for(self, condition: Condition) -> tuple[Question, ...]:
        return tuple(q for q in self.questions if q.asked_for(condition))


_TOP_KEYS = ("kind", "version", "name", "duration_s", "repetitions", "order", "seed", "participants",
             "objects", "conditions", "questions", "report", "answer_buttons", "answer_timeout_s")  # fmt: skip
_OBJECT_KEYS = tuple(f.name for f in dataclasses.fields(StudyObject) if f.name != "label")
_CONDITION_KEYS = ("label", *FACTORS)
_QUESTION_KEYS = ("id", "text", "scale", "when")
ID_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")


def _ident(r: Reader, value: Any, where: str) -> str:
    text = value if isinstance(value, str) else str(value) if isinstance(value, int) and not isinstance(value, bool) else None
    if not text or not set(text) <= ID_CHARS:
        r.error(where, f"expected a name of letters, digits, '_', '.', '-', got {show(value)}")
        return ""
    return text


def _read_object(r: Reader, label: str, raw: Any, where: str, base: Path) -> StudyObject:
    m = r.mapping(raw, where, _OBJECT_KEYS)
    mesh = r.string(m, "mesh", where)
    if mesh.startswith("builtin:"):
        if mesh not in BUILTIN_MESHES:
            r.error(f"{where}.mesh", f"unknown builtin mesh {mesh!r} ({', '.join(BUILTIN_MESHES)})")
    elif mesh:
        path = Path(mesh) if Path(mesh).is_absolute() else (base / mesh).resolve()
        if path.is_dir():
            r.error(f"{where}.mesh", f"mesh file {str(path)!r} is a folder, not a file")
        elif not path.is_file():
            r.error(f"{where}.mesh", f"mesh file {str(path)!r} does not exist")
        mesh = str(path)
    d = StudyObject(label, "")
    return StudyObject(
        label, mesh,
        diffuse=r.vector(m, "diffuse", where, d.diffuse, 3, 0.0, 1.0),
        specular=r.vector(m, "specular", where, d.specular, 3, 0.0, 1.0),
        shininess=r.number(m, "shininess", where, d.shininess, lo=0.0),
        ambient=r.vector(m, "ambient", where, d.ambient, 3, 0.0, 1.0),
        scale=r.number(m, "scale", where, d.scale, positive=True),
        position=r.vector(m, "position", where, d.position),
        rotate_deg=r.vector(m, "rotate_deg", where, d.rotate_deg),
    )  # fmt: skip


def _factor_value(r: Reader, name: str, value: Any, where: str, objects: Mapping[str, StudyObject]) -> Any:
    """One value of a factor, checked; None after an error."""
    if name == "object":
        label = _ident(r, value, where)
        if label and label not in objects:
            r.error(where, f"no object {label!r} in objects ({', '.join(objects) or 'none defined'})")
            return None
        return label or None
    if name == "darkening":
        if value == "auto" or value is None:
            return "auto"
        f = finite(value)
        if f is None or not 0.0 <= f <= 1.0:
            r.error(where, f"expected a fraction in [0, 1] or auto, got {show(value)}")
            return None
        return f
    if name == "switching":
        if not isinstance(value, bool):
            r.error(where, f"expected true or false, got {show(value)}")
            return None
        return value
    f = finite(value)
    if f is None or f <= 0:
        r.error(where, f"expected a positive number (rad/s), got {show(value)}")
        return None
    return f


def _text(name: str, value: Any) -> str:
    if name == "darkening":
        return "dauto" if value == "auto" else f"d{value * 100:g}"
    if name == "switching":
        return "switch" if value else "noswitch"
    if name == "threshold_omega":
        return f"w{value:g}"
    return str(value)


def _read_conditions(r: Reader, raw: Any, where: str, objects: Mapping[str, StudyObject]) -> list[Condition]:
    default_obj = next(iter(objects), "")
    defaults: dict[str, Any] = {"object": default_obj, "darkening": "auto", "switching": True,
                                "threshold_omega": PAPER_OMEGA}  # fmt: skip
    rows: list[tuple[str, dict[str, Any]]] = []  # (label, factors)
    if isinstance(raw, dict) and not raw:
        r.error(where, f"expected at least one factor ({', '.join(FACTORS)}) with its values, got an empty mapping")
    elif isinstance(raw, dict):
        m = r.mapping(raw, where, FACTORS)
        levels: dict[str, list[Any]] = {}
        for name in FACTORS:
            values = m.get(name, [defaults[name]])
            if not isinstance(values, list) or not values:
                r.error(f"{where}.{name}", f"expected a non-empty list of values, got {show(values)}")
                values = []
            levels[name] = [_factor_value(r, name, v, f"{where}.{name}[{i}]", objects) for i, v in enumerate(values)]
            for i, v in enumerate(levels[name]):
                if v is not None and v in levels[name][:i]:
                    r.error(f"{where}.{name}[{i}]", f"{show(values[i])} is listed twice (every value once)")
                    levels[name][i] = None  # reported; no combination with it
        combos: list[dict[str, Any]] = [{}]
        for name in FACTORS:
            combos = [{**c, name: v} for c in combos for v in levels[name]]
        varying = [n for n in FACTORS if len(levels[n]) > 1]
        for c in combos:
            if any(v is None for v in c.values()):
                continue  # reported
            rows.append(("-".join(_text(n, c[n]) for n in varying) or "only", c))
    elif isinstance(raw, list) and raw:
        for i, item in enumerate(raw):
            w = f"{where}[{i}]"
            m = r.mapping(item, w, _CONDITION_KEYS)
            c = {n: _factor_value(r, n, m[n], f"{w}.{n}", objects) if n in m else defaults[n] for n in FACTORS}
            if any(v is None for v in c.values()):
                continue  # reported
            label = _ident(r, m["label"], f"{w}.label") if "label" in m else "-".join(_text(n, c[n]) for n in FACTORS)
            rows.append((label, c))
    else:
        r.error(where, f"expected a mapping of factor to values or a non-empty list of conditions, got {show(raw)}")
    out: list[Condition] = []
    seen: dict[str, int] = {}
    for i, (label, c) in enumerate(rows):
        if any(v is None for v in c.values()) or not label:
            continue  # reported
        if label in seen:
            r.error(f"{where}", f"two conditions with the id {label!r} (give each a distinct label)")
            continue
        seen[label] = i
        dark = None if c["darkening"] == "auto" else c["darkening"]
        out.append(Condition(label, c["object"], dark, c["switching"], c["threshold_omega"]))
    return out


#: the most points a score scale may have (a histogram column and a wand step each)
MAX_SCALE_POINTS = 101


def _read_scale(r: Reader, m: dict, where: str) -> Scale:
    if "scale" not in m:  # no silent default: a 1-7 question asked as yes/no would waste the session
        r.error(f"{where}.scale", "missing value (yes_no, 1-7 or {min, max, labels})")
        return YES_NO
    raw = m["scale"]
    if raw == "yes_no":
        return YES_NO
    if raw in ("1-7", "likert7"):
        return LIKERT7
    if isinstance(raw, dict):
        s = r.mapping(raw, f"{where}.scale", ("min", "max", "labels"))
        before = len(r.errors)
        lo, hi = r.integer(s, "min", f"{where}.scale"), r.integer(s, "max", f"{where}.scale")
        if len(r.errors) > before:
            pass  # min or max is not an integer (reported): no second line about their order
        elif hi <= lo:
            r.error(f"{where}.scale", f"max must exceed min, got min {lo}, max {hi}")
        elif hi - lo + 1 > MAX_SCALE_POINTS:
            r.error(f"{where}.scale", f"at most {MAX_SCALE_POINTS} scores, got min {lo}, max {hi}")
        labels = s.get("labels") or {}
        if not isinstance(labels, dict) or not all(isinstance(k, int) and not isinstance(k, bool)
                                                   and isinstance(v, str) for k, v in labels.items()):  # fmt: skip
            r.error(f"{where}.scale.labels", f"expected a mapping of score to text, got {show(labels)}")
            labels = {}
        outside = [k for k in labels if hi > lo and not lo <= k <= hi]
        if outside:
            r.error(f"{where}.scale.labels", f"score {outside[0]} is outside min {lo} .. max {hi}")
            labels = {}
        return Scale("score", lo, hi, tuple(sorted(labels.items())))
    r.error(f"{where}.scale", f"expected yes_no, 1-7 or a mapping {{min, max, labels}}, got {show(raw)}")
    return YES_NO


def _read_questions(r: Reader, raw: Any, where: str, objects: Mapping[str, StudyObject]) -> list[Question]:
    if not isinstance(raw, list) or not raw:
        r.error(where, f"expected a non-empty list of questions, got {show(raw)}")
        return []
    out: list[Question] = []
    for i, item in enumerate(raw):
        w = f"{where}[{i}]"
        m = r.mapping(item, w, _QUESTION_KEYS)
        qid = _ident(r, m.get("id"), f"{w}.id")
        text = r.string(m, "text", w)
        scale = _read_scale(r, m, w)
        when: list[tuple[str, tuple[Any, ...]]] = []
        raw_when = m.get("when") or {}
        for name, values in (r.mapping(raw_when, f"{w}.when", FACTORS) or {}).items():
            if name not in FACTORS:
                continue  # reported as an unknown key
            vals = values if isinstance(values, list) else [values]
            parsed = [_factor_value(r, str(name), v, f"{w}.when.{name}", objects) for v in vals]
            when.append((str(name), tuple(None if v == "auto" else v for v in parsed)))
        if qid in {q.id for q in out}:
            r.error(f"{w}.id", f"duplicate question id {qid!r}")
        elif qid:
            out.append(Question(qid, text, scale, tuple(when)))
    return out


def parse_study(data: Any, path: str = "<memory>", base: Path | str = ".") -> Study:
    """Validate an already-parsed study document; raises :class:`StudyError` listing every problem."""
    base = Path(base)
    if not isinstance(data, dict):
        what = "the file is empty" if data is None else f"expected a mapping (kind: cave study, ...), got {show(data)}"
        raise StudyError([f"{path}: {what}"])
    r = Reader()
    top = r.mapping(data, "study", _TOP_KEYS)
    if top.get("kind") != KIND:
        r.error("kind", f"expected {KIND!r}, got {show(top.get('kind'))}")
    if top.get("version") != VERSION:
        r.error("version", f"this cave reads study version {VERSION}, got {show(top.get('version'))}")
    name = _ident(r, top.get("name"), "name")
    duration = r.number(top, "duration_s", "study", 20.0, positive=True)
    repetitions = r.integer(top, "repetitions", "study", 1, lo=1)
    order = r.string(top, "order", "study", "fixed", ORDERS)
    seed = r.integer(top, "seed", "study", 0)
    raw_participants = r.items(top, "participants", "study")
    participants = tuple(_ident(r, p, f"participants[{i}]") for i, p in enumerate(raw_participants))
    if len(set(participants)) != len(participants):
        r.error("participants", "a participant is listed twice")
    raw_objects = top.get("objects")
    objects: dict[str, StudyObject] = {}
    if not isinstance(raw_objects, dict) or not raw_objects:
        r.error("objects", f"expected a mapping of label to object (mesh, diffuse, ...), got {show(raw_objects)}")
    else:
        for label, raw in raw_objects.items():
            key = _ident(r, label, f"objects.{label}")
            if key:
                objects[key] = _read_object(r, key, raw, f"objects.{key}", base)
    conditions = _read_conditions(r, top.get("conditions"), "conditions", objects)
    questions = _read_questions(r, top.get("questions"), "questions", objects)
    rep = r.mapping(top.get("report"), "report", ("darkening_from",))
    darkening_from = r.string(rep, "darkening_from", "report", "")
    if darkening_from:
        q = next((q for q in questions if q.id == darkening_from), None)
        if q is None:
            r.error("report.darkening_from", f"no question {darkening_from!r}")
        elif q.scale.kind != "yes_no":
            r.error("report.darkening_from", f"question {darkening_from!r} must be yes_no (Table 2 layout)")
    for q in questions:
        if conditions and not any(q.asked_for(c) for c in conditions):
            r.error(f"questions.{q.id}.when", "matches no condition")
    buttons = _read_buttons(r, top.get("answer_buttons"))
    timeout = None if top.get("answer_timeout_s") is None else r.number(top, "answer_timeout_s", "study", positive=True)
    if r.errors:
        raise StudyError([f"{path}: {e}" for e in r.errors])
    digest_src = json.dumps([repetitions, [dataclasses.astuple(c) for c in conditions],
                             [(q.id, q.scale.kind, q.scale.lo, q.scale.hi) for q in questions]])  # fmt: skip
    return Study(name, path, duration, repetitions, order, seed, participants, objects, tuple(conditions),
                 tuple(questions), darkening_from, hashlib.sha256(digest_src.encode()).hexdigest()[:16],
                 buttons, timeout)  # fmt: skip


_BUTTON_KEYS = ("yes", "no", "confirm", "up", "down", "axis")


def _read_buttons(r: Reader, raw: Any) -> AnswerButtons:
    """``answer_buttons``: the wand buttons (and joystick axis) that answer; defaults for the rest."""
    m = r.mapping(raw, "answer_buttons", _BUTTON_KEYS)
    d = AnswerButtons()
    values: dict[str, Any] = {}
    for key in _BUTTON_KEYS:
        value = m.get(key, getattr(d, key))
        if key in ("up", "down") and value is None:
            values[key] = None
            continue
        top = 15 if key == "axis" else 31
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= top:
            r.error(f"answer_buttons.{key}", f"expected a {'joystick axis' if key == 'axis' else 'button'} "
                    f"number 0..{top}, got {show(value)}")  # fmt: skip
            value = getattr(d, key)
        values[key] = value
    buttons = AnswerButtons(**values)
    for problem in buttons.problems():
        r.error("answer_buttons", problem)
    return buttons


def load_study(path: str | Path) -> Study:
    """Read and validate a study file (one :class:`StudyError` line per problem)."""
    path = Path(path)
    try:
        data = read_yaml(path, "the study")
    except YamlFileError as exc:
        raise StudyError([str(exc)]) from None
    return parse_study(data, str(path), path.resolve().parent)


# ------------------------------------------------------------------------------------------
# Designs: the order of conditions per participant
# ------------------------------------------------------------------------------------------


def williams_rows(n: int) -> list[list[int]]:
    """A balanced Latin square (Williams 1949): every condition once per row and per column and,
    for even ``n``, every ordered pair adjacent exactly once; odd ``n`` needs 2n rows (the
    square and its mirror)."""
    if n < 1:
        return []
    first, lo, hi = [0], 1, n - 1
    for j in range(1, n):
        if j % 2:
            first.append(lo)
            lo += 1
        else:
            first.append(hi)
            hi -= 1
    rows = [[(v + r) % n for v in first] for r in range(n)]
    if n % 2:
        rows += [list(reversed(row)) for row in rows]
    return rows


@dataclass(frozen=True)
class Trial:
    """One showing: a condition and its repetition (1, 2, ...)."""

    condition: str
    repetition: int

    @property
    def key(self) -> tuple[str, int]:
        return (self.condition, self.repetition)


def design(study: Study, participant: str) -> list[Trial]:
    """The trials of ``participant`` in the order they are shown (deterministic; see module doc)."""
    ids = [c.id for c in study.conditions]
    trials: list[Trial] = []
    if study.order == "latin_square":
        if participant not in study.participants:
            raise StudyError([f"{study.path}: participants: {participant!r} is not listed; a Latin square "
                              "takes each participant's row from their position in that list"])  # fmt: skip
        rows = williams_rows(len(ids))
        index = study.participants.index(participant)
        for rep in range(1, study.repetitions + 1):
            row = rows[(index + rep - 1) % len(rows)]
            trials += [Trial(ids[k], rep) for k in row]
        return trials
    for rep in range(1, study.repetitions + 1):
        block = list(ids)
        if study.order == "random":
            seed = (study.seed * 1_000_003 + zlib.crc32(participant.encode())) * 101 + rep
            random.Random(seed).shuffle(block)
        trials += [Trial(cid, rep) for cid in block]
    return trials


def condition_config(base: Config, study: Study, condition: Condition) -> Config:
    """The configuration one condition runs with: the study object alone in the scene, the
    condition's darkening (auto keeps the base config's own), and switching on at the
    condition's threshold or off (:data:`NO_SWITCHING_OMEGA`)."""
    o = study.objects[condition.object]
    material = Material(diffuse=o.diffuse, specular=o.specular, shininess=o.shininess, ambient=o.ambient)
    obj = SceneObject(name=o.label, mesh=o.mesh, position=o.position, rotate_deg=o.rotate_deg, scale=o.scale,
                      material=material)  # fmt: skip
    h = base.highlight
    dark = h.darkening if condition.darkening is None else condition.darkening
    omega = condition.threshold_omega if condition.switching else NO_SWITCHING_OMEGA
    highlight = dataclasses.replace(h, darkening=dark, threshold_omega=omega)
    return dataclasses.replace(base, scene=dataclasses.replace(base.scene, objects=(obj,)), highlight=highlight)


def factors_of(study: Study, condition: Condition) -> dict[str, Any]:
    """What an answer line records about its condition (enough for the report alone)."""
    return {"object": condition.object, "reflectivity": study.objects[condition.object].reflectivity,
            "darkening": condition.darkening, "switching": condition.switching,
            "threshold_omega": condition.threshold_omega}  # fmt: skip


# ------------------------------------------------------------------------------------------
# Head summary
# ------------------------------------------------------------------------------------------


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

    def __init__(self, path: str | Path, study: Study):
        self.path = Path(path)
        header = {"format": RESULTS_FORMAT, "version": VERSION, "study": study.name, "design": study.digest,
                  "darkening_from": study.darkening_from, "study_file": str(Path(study.path).resolve()) if study.path != "<memory>" else study.path}  # fmt: skip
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


# ------------------------------------------------------------------------------------------
# Report maths
# ------------------------------------------------------------------------------------------


def pearson(xs: Sequence[float], ys: Sequence[float]) -> float:
    """Pearson's r of paired values; nan with fewer than two pairs or no spread in either."""
    n = len(xs)
    if n != len(ys) or n < 2:
        return math.nan
    mx, my = sum(xs) / n, sum(ys) / n
    sxy = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True))
    sxx, syy = sum((x - mx) ** 2 for x in xs), sum((y - my) ** 2 for y in ys)
    return sxy / math.sqrt(sxx * syy) if sxx > 0 and syy > 0 else math.nan


@dataclass(frozen=True)
class Table2Row:
    """One row of the Table 2 layout: a yes/no question for one object (and other factors)."""

    question: str
    object: str
    reflectivity: float
    rest: str  # the other factors ("switch w6.28"), "" where they do not vary
    counts: dict[float, int]  # darkening level -> participants whose first yes is at it
    never: int  # participants (per repetition) who never said yes

    @property
    def mean_level(self) -> float:
        """The count-weighted mean of the levels (the paper's "average"), a fraction; nan if none."""
        total = sum(self.counts.values())
        return sum(k * v for k, v in self.counts.items()) / total if total else math.nan


def table2(answers: Iterable[dict[str, Any]]) -> list[Table2Row]:
    """Table 2 layout of every yes/no question asked at more than one darkening level."""
    groups: dict[tuple, dict[tuple[str, int], list[tuple[float, bool]]]] = {}
    levels: dict[tuple, set[float]] = {}
    for a in answers:
        f = a["factors"]
        if not isinstance(a["answer"], bool) or f.get("darkening") is None:
            continue
        rest = (f.get("switching", True), f.get("threshold_omega", PAPER_OMEGA))
        key = (a["question"], f["object"], float(f["reflectivity"]), rest)
        unit = (a["participant"], a["repetition"])
        groups.setdefault(key, {}).setdefault(unit, []).append((float(f["darkening"]), a["answer"]))
        levels.setdefault(key, set()).add(float(f["darkening"]))
    rests = {k[3] for k in groups}
    rows = []
    for key in sorted(groups, key=lambda k: (k[0], -k[2], k[1], k[3])):
        if len(levels[key]) < 2:
            continue
        counts = {lv: 0 for lv in sorted(levels[key])}
        never = 0
        for said in groups[key].values():
            yes = sorted(lv for lv, ans in said if ans)
            if yes:
                counts[yes[0]] += 1
            else:
                never += 1
        sw, omega = key[3]
        others = "" if len(rests) == 1 else ("switch" if sw else "noswitch") + (f" w{omega:g}" if sw else "")
        rows.append(Table2Row(key[0], key[1], key[2], others, counts, never))
    return rows


@dataclass(frozen=True)
class Table3Row:
    question: str
    lo: int
    hi: int
    counts: dict[int, int]  # score -> answers

    @property
    def n(self) -> int:
        return sum(self.counts.values())

    @property
    def mean(self) -> float:
        return sum(k * v for k, v in self.counts.items()) / self.n if self.n else math.nan


def table3(answers: Iterable[dict[str, Any]], scales: Mapping[str, tuple[int, int]] | None = None) -> list[Table3Row]:
    """Table 3 layout (score histograms) of every question answered with scores."""
    scores: dict[str, list[int]] = {}
    bounds = dict(scales or {})
    for a in answers:
        if not isinstance(a["answer"], bool):
            scores.setdefault(a["question"], []).append(int(a["answer"]))
            sc = a.get("scale")
            if isinstance(sc, list) and len(sc) == 2 and all(isinstance(v, int) for v in sc):
                bounds.setdefault(a["question"], (sc[0], sc[1]))
    rows = []
    for q, vals in scores.items():
        lo, hi = bounds.get(q, (min(min(vals), 1), max(max(vals), 7)))
        lo, hi = min(lo, min(vals)), max(hi, max(vals))
        # every score of the scale a column, the highest first; lines of one question with scales
        # far apart (each bounded by its own line) get the scores given alone, not a column per integer
        dense = hi - lo + 1 <= MAX_SCALE_POINTS
        counts = {s: 0 for s in (range(hi, lo - 1, -1) if dense else sorted(set(vals), reverse=True))}
        for v in vals:
            counts[v] = counts.get(v, 0) + 1
        rows.append(Table3Row(q, lo, hi, counts))
    return rows


def correlations(answers: Iterable[dict[str, Any]]) -> list[tuple[str, str, float, int]]:
    """Pearson's r between every two score questions, paired by participant, condition and
    repetition: (question a, question b, r, pairs)."""
    by: dict[str, dict[tuple[str, str, int], int]] = {}
    for a in answers:
        if not isinstance(a["answer"], bool):
            by.setdefault(a["question"], {})[(a["participant"], a["condition"], a["repetition"])] = int(a["answer"])
    names = list(by)
    out = []
    for i, qa in enumerate(names):
        for qb in names[i + 1:]:
            common = sorted(set(by[qa]) & set(by[qb]))
            xs, ys = [by[qa][k] for k in common], [by[qb][k] for k in common]
            out.append((qa, qb, pearson(xs, ys), len(common)))
    return out


def darkening_points(answers: Iterable[dict[str, Any]], question: str) -> tuple[tuple[float, float], ...]:
    """(reflectivity, mean first-yes level) for ``question``: the study's own Table 2 result.

    Reflectivities shown with several factor settings (switching on and off) are averaged over
    all their participants' first yes."""
    rows = [r for r in table2(answers) if r.question == question]
    acc: dict[float, list[float]] = {}
    for r in rows:
        for lv, n in r.counts.items():
            acc.setdefault(r.reflectivity, []).extend([lv] * n)
    return tuple(sorted((x, sum(v) / len(v)) for x, v in acc.items() if v))


def answers_from_table2(rows: Mapping[str, Mapping[str, Sequence[int]]], levels: Sequence[float],
                        reflectivity: Mapping[str, float]) -> list[dict[str, Any]]:  # fmt: skip
    """Synthetic answer lines that a Table 2 of counts stands for: for each question and object,
    ``counts[k]`` participants answer no below level k and yes from level k up (the paper's
    "at first"). Used to check the report against the paper's own table."""
    out: list[dict[str, Any]] = []
    for question, per_object in rows.items():
        for obj, counts in per_object.items():
            p = 0
            for k, count in enumerate(counts):
                for _ in range(count):
                    p += 1
                    for j, lv in enumerate(levels):
                        out.append({"type": "answer", "participant": f"P{p:02d}", "condition": f"{obj}-d{lv * 100:g}",
                                    "repetition": 1, "question": question, "answer": j >= k,
                                    "factors": {"object": obj, "reflectivity": reflectivity[obj], "darkening": lv,
                                                "switching": True, "threshold_omega": PAPER_OMEGA}})  # fmt: skip
    return out


def format_report(results: Results) -> str:
    """The tables as plain text (what ``cave study report`` prints and writes to report.md)."""
    lines = [f"# Study {results.header.get('study')!r} (design {results.header.get('design')})", ""]
    parts = sorted({a["participant"] for a in results.answers})
    lines.append(f"{len(results.answers)} answer(s) from {len(parts)} participant(s): {', '.join(parts)}")
    for d in results.dropped:
        lines.append(f"note: {d}")
    t2 = table2(results.answers)
    if t2:
        lv = sorted({k for r in t2 for k in r.counts})
        lines += ["", "## Table 2 layout: participants whose first yes is at each darkening level", "",
                  "| question | object | " + " | ".join(f"{v * 100:g} %" for v in lv) + " | never | mean |",
                  "|---|---|" + "---|" * (len(lv) + 2)]  # fmt: skip
        for r in t2:
            who = f"{r.object} ({r.reflectivity:g})" + (f" {r.rest}" if r.rest else "")
            cells = " | ".join(str(r.counts.get(v, "")) for v in lv)
            mean = "n/a" if math.isnan(r.mean_level) else f"{r.mean_level * 100:.2f} %"
            lines.append(f"| {r.question} | {who} | {cells} | {r.never} | {mean} |")
    t3 = table3(results.answers)
    if t3:
        for h in t3:
            lines += ["", f"## Table 3 layout: {h.question} (n {h.n}, mean {h.mean:.3f})", "",
                      "| " + " | ".join(str(s) for s in h.counts) + " |", "|" + "---|" * len(h.counts),
                      "| " + " | ".join(str(v) for v in h.counts.values()) + " |"]  # fmt: skip
    cs = correlations(results.answers)
    if cs:
        lines += ["", "## Correlations (Pearson, paired by participant, condition, repetition)", "",
                  "| a | b | r | pairs |", "|---|---|---|---|"]  # fmt: skip
        lines += [f"| {a} | {b} | {'n/a' if math.isnan(r) else f'{r:.3f}'} | {n} |" for a, b, r, n in cs]
    return "\n".join(lines) + "\n"
