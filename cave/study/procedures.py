"""Adaptive procedures: a study's ``procedure:`` varies one factor trial by trial (docs/study.md).

::

    procedure:
      kind: staircase            # staircase | quest_plus (leave the section out: fixed levels)
      factor: darkening          # the factor varied (a fraction of HLS lightness); leave it out of conditions
      question: emphasized       # yes_no task: a yes_no question; 2afc: a question with scale {min: 1, max: 2}
      task: yes_no               # yes_no | 2afc (two intervals: the level and the reference; which one?)
      reference: 0.0             # 2afc: the other interval's level
      range: [0.0, 0.4]          # the levels the procedure may show
      function: weibull          # weibull | logistic: the psychometric function of the fit (and of QUEST+)
      lapse: 0.02                # the lapse rate the fit (and QUEST+) assumes
      # staircase: a transformed up/down staircase (Levitt 1971)
      start: 0.3
      rule: 1-up-2-down          # 1-up-N-down, N = 1..4: down after N yes (correct) in a row, up after a no
      steps: [0.08, 0.04, 0.02]  # step after 0, 1, 2, ... reversals (the last one repeats)
      reversals: 20              # stop after this many reversals ...
      max_trials: 100            # ... or this many trials
      # quest_plus: QUEST+ (Watson 2017) over a grid of thresholds and slopes
      trials: 40
      stimuli: 41                # levels the range is split into
      # adjustment (task adjust): the method of adjustment in show-and-adjust cycles: the question's
      # scale is -K..K steps to move the level (steps[0] each), 0 = it matches; start: random gives
      # each setting a seeded random start; trials: settings per track; max_trials: cycles at most

Each condition of the study (without the varied factor) is one **track**; a participant's
tracks are interleaved (:func:`next_track`: the next unfinished one in the design's order, round
robin), so the procedure's state is a function of the answers alone: :func:`state` replays a
track's history (level, yes) and gives the next level, and a resumed session continues exactly
where it stopped. Everything here is deterministic (QUEST+ takes the first best stimulus).

QUEST+ is written here (a uniform prior on the grid, the next stimulus the one of least expected
posterior entropy) rather than taken from the ``questplus`` package: that package is GPL-3.0
(this project is MIT) and brings xarray and pandas for a 30-line numpy loop.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from cave.config.reader import Reader, show
from cave.files.numbers import finite
from cave.study.psychometric import FUNCTIONS, psi

KINDS = ("staircase", "quest_plus", "adjustment")
TASKS = ("yes_no", "2afc", "adjust")
#: ``start: random``: each adjustment setting starts at a seeded random level of the range
RANDOM_START = -1.0
#: the factors a procedure may vary
VARIED = ("darkening",)
_KEYS = ("kind", "factor", "question", "task", "reference", "range", "function", "lapse", "start", "rule",
         "steps", "reversals", "max_trials", "trials", "stimuli")  # fmt: skip
#: QUEST+ parameter grid: thresholds (log-spaced over the range) x slopes
QUEST_THRESHOLDS = 41
QUEST_SLOPES = np.geomspace(1.0, 10.0, 10)


@dataclass(frozen=True)
class Procedure:
    kind: str
    factor: str
    question: str
    task: str = "yes_no"
    reference: float = 0.0
    range: tuple[float, float] = (0.0, 0.4)
    function: str = "weibull"
    lapse: float = 0.02
    start: float = 0.3
    down: int = 2  # 1-up-N-down
    steps: tuple[float, ...] = (0.08, 0.04, 0.02)
    reversals: int = 20
    max_trials: int = 100
    trials: int = 40
    stimuli: int = 41

    @property
    def guess(self) -> float:
        """The guess rate of the task: 0 yes/no, 0.5 2AFC."""
        return 0.5 if self.task == "2afc" else 0.0

    def describe(self) -> dict[str, Any]:
        """What a results header records of the procedure: every parameter (the report re-runs it)."""
        out = dataclasses.asdict(self)
        out["range"], out["steps"] = list(self.range), list(self.steps)
        return {**out, "guess": self.guess}

    @classmethod
    def from_header(cls, raw: Any) -> Procedure | None:
        """The procedure a results header records (:meth:`describe`), or None when it is not one."""
        if not isinstance(raw, dict):
            return None
        r = Reader()
        p = read_procedure(r, {k: v for k, v in raw.items() if k not in ("guess", "down")} | {
            "rule": f"1-up-{raw.get('down')}-down"}, None)  # fmt: skip
        return None if r.errors or p is None else p


@dataclass(frozen=True)
class TrackState:
    """Where a track stands: its next level, whether it is done, and its reversals so far."""

    level: float
    done: bool
    trials: int
    reversals: int = 0


def state(p: Procedure, history: list[tuple[float, Any]], seed: int = 0) -> TrackState:
    """The track's state after ``history`` in order: (level, yes-or-correct) for a staircase and
    QUEST+, (level, steps) for an adjustment (``seed``: its random starts)."""
    if p.kind == "staircase":
        return _staircase(p, history)
    if p.kind == "adjustment":
        return _adjustment(p, history, seed)
    return _quest_plus(p, history)


def adjustment_start(p: Procedure, seed: int, setting: int) -> float:
    """Where adjustment setting ``setting`` starts: ``start``, or a seeded random level of the range."""
    if p.start != RANDOM_START:
        return p.start
    lo, hi = p.range
    step = p.steps[0]
    k = np.random.default_rng([seed, setting]).integers(0, int(round((hi - lo) / step)) + 1)
    return round(lo + float(k) * step, 12)


def _adjustment(p: Procedure, history: list[tuple[float, Any]], seed: int) -> TrackState:
    """The method of adjustment in show-and-adjust cycles: each answer moves the level by that many
    steps (``steps[0]`` each), 0 says it matches; after a match the next setting starts afresh;
    done after ``trials`` matches or ``max_trials`` cycles. ``reversals`` counts the matches."""
    lo, hi = p.range
    setting, matches = 0, 0
    level = adjustment_start(p, seed, 0)
    for _, steps in history:
        if int(steps) == 0:
            matches += 1
            setting += 1
            level = adjustment_start(p, seed, setting)
        else:
            level = min(max(round(level + int(steps) * p.steps[0], 12), lo), hi)
    return TrackState(level, matches >= p.trials or len(history) >= p.max_trials, len(history), matches)


def _staircase(p: Procedure, history: list[tuple[float, bool]]) -> TrackState:
    lo, hi = p.range
    level, step_i, run, direction, reversals = p.start, 0, 0, 0, 0
    for _, yes in history:
        move = 0
        if yes:
            run += 1
            if run >= p.down:
                move, run = -1, 0
        else:
            move, run = 1, 0
        if move:
            if direction and move != direction:
                reversals += 1
                step_i = min(step_i + 1, len(p.steps) - 1)
            direction = move
            level = min(max(round(level + move * p.steps[step_i], 12), lo), hi)
    done = reversals >= p.reversals or len(history) >= p.max_trials
    return TrackState(level, done, len(history), reversals)


def quest_grid(p: Procedure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stimuli, thresholds, slopes) of QUEST+ for ``p``."""
    lo, hi = p.range
    stimuli = np.linspace(lo, hi, p.stimuli)
    thresholds = np.geomspace(max(lo, hi / 100.0), hi, QUEST_THRESHOLDS)
    return stimuli, thresholds, QUEST_SLOPES


def _quest_plus(p: Procedure, history: list[tuple[float, bool]]) -> TrackState:
    stimuli, thresholds, slopes = quest_grid(p)
    # likelihood of a yes: (stimulus, threshold, slope)
    like = psi(stimuli[:, None, None], thresholds[None, :, None], slopes[None, None, :], p.guess, p.lapse, p.function)
    log_post = np.zeros((len(thresholds), len(slopes)))
    for level, yes in history:
        k = int(np.argmin(np.abs(stimuli - level)))
        log_post += np.log(np.clip(like[k] if yes else 1.0 - like[k], 1e-300, 1.0))
    post = np.exp(log_post - log_post.max())
    post /= post.sum()
    p_yes = (like * post[None]).sum(axis=(1, 2))  # (stimulus,)
    entropy = np.empty(len(stimuli))
    for k in range(len(stimuli)):
        h = 0.0
        for outcome, prob in ((like[k], p_yes[k]), (1.0 - like[k], 1.0 - p_yes[k])):
            if prob <= 0:
                continue
            q = post * outcome / prob
            q = q[q > 0]
            h += prob * float(-(q * np.log(q)).sum())
        entropy[k] = h
    best = int(np.argmin(entropy))
    return TrackState(float(stimuli[best]), len(history) >= p.trials, len(history))


def next_track(tracks: list[str], states: dict[str, TrackState], last: str | None) -> str | None:
    """The track to run next: round robin over the unfinished ones, in the design's order, after ``last``."""
    open_ = [t for t in tracks if not states[t].done]
    if not open_:
        return None
    if last is None or last not in tracks:
        return open_[0]
    start = tracks.index(last) + 1
    for t in tracks[start:] + tracks[:start]:
        if not states[t].done:
            return t
    return None  # unreachable: open_ is not empty


def read_procedure(r: Reader, raw: Any, questions: dict[str, Any] | None) -> Procedure | None:
    """The ``procedure:`` section (None when there is none); every problem reported on ``r``."""
    if raw is None:
        return None
    where = "procedure"
    m = r.mapping(raw, where, _KEYS)
    kind = r.string(m, "kind", where, choices=KINDS)
    if kind not in KINDS:
        return None  # reported
    factor = r.string(m, "factor", where, "darkening", VARIED)
    task = r.string(m, "task", where, "yes_no", TASKS)
    qid = r.string(m, "question", where, "")
    q = questions.get(qid) if questions is not None else None
    if questions is None:
        pass  # read back from a results header: the study checked the question
    elif not qid:
        r.error(f"{where}.question", "missing value: the question whose answers drive the procedure")
    elif q is None:
        r.error(f"{where}.question", f"no question {qid!r} ({', '.join(questions) or 'none'})")
    elif task == "yes_no" and q.scale.kind != "yes_no":
        r.error(f"{where}.question", f"question {qid!r} must be yes_no for task yes_no")
    elif task == "2afc" and (q.scale.kind, q.scale.lo, q.scale.hi) != ("score", 1, 2):
        r.error(f"{where}.question", f"question {qid!r} must have scale {{min: 1, max: 2}} (which interval) for task 2afc")
    elif task == "adjust" and not (q.scale.kind == "score" and q.scale.lo < 0 < q.scale.hi):
        r.error(f"{where}.question", f"question {qid!r} must have a scale from -K to K (steps to move; 0: it matches) "
                                     "for task adjust")  # fmt: skip
    if (kind == "adjustment") != (task == "adjust"):
        r.error(f"{where}.task", f"kind adjustment goes with task adjust (and only it), got kind {kind}, task {task}")
    rng = m.get("range", [0.0, 0.4])
    ends = [finite(v) for v in rng] if isinstance(rng, list) and len(rng) == 2 else [None, None]
    lo, hi = 0.0, 0.4
    if ends[0] is None or ends[1] is None or not 0.0 <= ends[0] < ends[1] <= 1.0:
        r.error(f"{where}.range", f"expected [lo, hi] fractions with 0 <= lo < hi <= 1, got {show(rng)}")
    else:
        lo, hi = float(ends[0]), float(ends[1])
    d = Procedure(kind, factor, qid)
    function = r.string(m, "function", where, d.function, FUNCTIONS)
    lapse = r.number(m, "lapse", where, d.lapse, lo=0.0, hi=0.2)
    reference = r.number(m, "reference", where, d.reference, lo=0.0, hi=1.0)
    if m.get("start") in ("random", RANDOM_START):  # adjustment: every setting from a seeded random level
        start = RANDOM_START
    else:
        start = r.number(m, "start", where, min(max(d.start, lo), hi), lo=lo, hi=hi)
    down = _rule(r, m.get("rule", "1-up-2-down"), f"{where}.rule")
    steps = m.get("steps", list(d.steps))
    if not (isinstance(steps, list) and steps and all((f := finite(s)) is not None and 0 < f <= hi - lo for s in steps)):
        r.error(f"{where}.steps", f"expected a non-empty list of steps in (0, {hi - lo:g}], got {show(steps)}")
        steps = list(d.steps)
    reversals = r.integer(m, "reversals", where, d.reversals, lo=1)
    max_trials = r.integer(m, "max_trials", where, d.max_trials, lo=1, hi=10_000)
    trials = r.integer(m, "trials", where, d.trials, lo=1, hi=10_000)
    stimuli = r.integer(m, "stimuli", where, d.stimuli, lo=2, hi=1001)
    return Procedure(kind, factor, qid, task, reference, (lo, hi), function, lapse, start, down,
                     tuple(float(s) for s in steps), reversals, max_trials, trials, stimuli)  # fmt: skip


def _rule(r: Reader, raw: Any, where: str) -> int:
    text = str(raw)
    parts = text.split("-")
    if len(parts) == 4 and parts[0] == "1" and parts[1] == "up" and parts[3] == "down" and parts[2] in "1234":
        return int(parts[2])
    r.error(where, f"expected 1-up-N-down with N 1..4, got {show(raw)}")
    return 2

