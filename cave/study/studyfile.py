"""The study file (YAML, docs/study.md): what the paper's experiment (§3.3) shows and asks::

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
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cave.config.model import BUILTIN_MESHES
from cave.config.reader import Reader, show
from cave.errors import CaveError
from cave.files.numbers import finite
from cave.files.yamlfile import YamlFileError, read_yaml
from cave.model.disparity import MODES as HIGHLIGHT_MODES
from cave.study.answering import AnswerButtons
from cave.study.procedures import read_procedure

KIND = "cave study"
VERSION = 1
ORDERS = ("fixed", "random", "latin_square")
FACTORS = ("object", "darkening", "switching", "threshold_omega", "mode")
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
    mode: str = "switch"  # highlight.mode: the paper's switching or a rival model (cave.model.disparity)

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
    answer_buttons: AnswerButtons = AnswerButtons()  # wand buttons that answer (cave.study.answering)
    answer_timeout_s: float | None = None  # s a wand question waits for its answer; None = no limit
    procedure: Any = None  # cave.study.procedures.Procedure: an adaptive procedure varies a factor; None: fixed levels
    between: tuple[str, int] | None = None  # (factor, cap): each participant sees one level of it, at most cap per level

    def condition(self, cid: str) -> Condition:
        return next(c for c in self.conditions if c.id == cid)

    def questions_for(self, condition: Condition) -> tuple[Question, ...]:
        return tuple(q for q in self.questions if q.asked_for(condition))


_TOP_KEYS = ("kind", "version", "name", "duration_s", "repetitions", "order", "seed", "participants",
             "objects", "conditions", "questions", "report", "answer_buttons", "answer_timeout_s",
             "procedure", "between")  # fmt: skip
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
    if name == "mode":
        if value not in HIGHLIGHT_MODES:
            r.error(where, f"expected one of {', '.join(HIGHLIGHT_MODES)}, got {show(value)}")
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
    return str(value)  # object labels and highlight modes as they are


def _read_conditions(r: Reader, raw: Any, where: str, objects: Mapping[str, StudyObject]) -> list[Condition]:
    default_obj = next(iter(objects), "")
    defaults: dict[str, Any] = {"object": default_obj, "darkening": "auto", "switching": True,
                                "threshold_omega": PAPER_OMEGA, "mode": "switch"}  # fmt: skip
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
        out.append(Condition(label, c["object"], dark, c["switching"], c["threshold_omega"], c["mode"]))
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
    procedure = read_procedure(r, top.get("procedure"), {q.id: q for q in questions})
    if procedure is not None and _lists_factor(top.get("conditions"), procedure.factor):
        r.error("conditions", f"{procedure.factor} is varied by the procedure: leave it out of conditions")
    between = _read_between(r, top.get("between"), conditions)
    buttons = _read_buttons(r, top.get("answer_buttons"))
    timeout = None if top.get("answer_timeout_s") is None else r.number(top, "answer_timeout_s", "study", positive=True)
    if r.errors:
        raise StudyError([f"{path}: {e}" for e in r.errors])
    # a condition of the paper's mode is hashed as before the mode existed: its results files resume
    design_parts: list[Any] = [repetitions, [dataclasses.astuple(c)[: None if c.mode != "switch" else -1] for c in conditions],
                               [(q.id, q.scale.kind, q.scale.lo, q.scale.hi) for q in questions]]  # fmt: skip
    if procedure is not None:  # a study without one keeps the digest its results files name
        design_parts.append(dataclasses.astuple(procedure))
    if between is not None:
        design_parts.append(["between", *between])
    digest_src = json.dumps(design_parts)
    return Study(name, path, duration, repetitions, order, seed, participants, objects, tuple(conditions),
                 tuple(questions), darkening_from, hashlib.sha256(digest_src.encode()).hexdigest()[:16],
                 buttons, timeout, procedure, between)  # fmt: skip


def _read_between(r: Reader, raw: Any, conditions: list[Condition]) -> tuple[str, int] | None:
    """``between: {factor: NAME, cap: N}``: a factor the conditions vary, shown between subjects."""
    if raw is None:
        return None
    m = r.mapping(raw, "between", ("factor", "cap"))
    factor = r.string(m, "factor", "between", choices=FACTORS)
    cap = r.integer(m, "cap", "between", lo=1, hi=1_000_000)
    if factor in FACTORS and conditions and len({c.factor(factor) for c in conditions}) < 2:
        r.error("between.factor", f"the conditions do not vary {factor}: nothing to counterbalance between participants")
    return (factor, cap) if factor in FACTORS else None


def _lists_factor(raw: Any, factor: str) -> bool:
    """Whether the ``conditions`` section names ``factor`` (as a factor or in a listed condition)."""
    if isinstance(raw, dict):
        return factor in raw
    return isinstance(raw, list) and any(isinstance(c, dict) and factor in c for c in raw)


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
