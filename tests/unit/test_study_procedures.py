"""Adaptive procedures, the simulated observer and the psychometric fit (cave.study.procedures,
cave.study.psychometric), without walls."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from cave.config.reader import Reader
from cave.study import StudyError, parse_study
from cave.study.procedures import Procedure, next_track, quest_grid, read_procedure, state
from cave.study.psychometric import Observer, bootstrap, fit, function_value, psi


def test_the_functions_meet_their_definitions():
    assert function_value(0.12, 0.12, 3.0) == pytest.approx(1 - math.exp(-1))
    assert function_value(0.12, 0.12, 3.0, "logistic") == pytest.approx(0.5)
    assert function_value([0.0, -1.0], 0.12, 3.0).tolist() == [0.0, 0.0]  # no darkening, no emphasis
    assert psi(0.0, 0.12, 3.0, guess=0.5) == pytest.approx(0.5)
    assert psi(10.0, 0.12, 3.0, guess=0.5, lapse=0.02) == pytest.approx(0.98)
    with pytest.raises(ValueError, match="unknown psychometric function 'probit'"):
        function_value(0.1, 0.1, 2.0, "probit")


def test_the_observer_parses_its_spec_and_answers_the_same_for_the_same_key():
    o = Observer.parse("threshold=0.12,slope=3,lapse=0.02,seed=7")
    assert o == Observer(0.12, 3.0, 0.02, 7)
    assert [o.answer(0.1, 0.0, f"P/t/{k}") for k in range(50)] == [o.answer(0.1, 0.0, f"P/t/{k}") for k in range(50)]
    rate = np.mean([o.answer(0.12, 0.0, f"P/t/{k}") for k in range(4000)])
    assert rate == pytest.approx(float(psi(0.12, 0.12, 3.0)), abs=0.03)
    for bad, why in (("slope=3", "missing threshold"), ("threshold=0.1,slope=x", "slope: expected a number"),
                     ("threshold=0.1,slope=3,lapse=0.6", "lapse < 0.5"), ("threshold=0.1,slope=3,gain=2", "KEY=VALUE"),
                     ("threshold=nan,slope=3", "finite")):  # fmt: skip
        with pytest.raises(ValueError, match=why):
            Observer.parse(bad)


def test_the_fit_recovers_a_known_function_and_its_interval_holds_it():
    rng = np.random.default_rng(3)
    levels = np.repeat(np.linspace(0.02, 0.3, 8), 150)
    yes = rng.random(len(levels)) < psi(levels, 0.12, 3.0)
    best = fit(levels, yes, 0.0, 0.4)
    assert best.threshold == pytest.approx(0.12, abs=0.006)
    assert best.slope == pytest.approx(3.0, rel=0.35)
    lo, hi = bootstrap(levels, best, 0.0, 0.4, seed=1)
    assert lo < 0.12 < hi and hi - lo < 0.03
    two = rng.random(len(levels)) < psi(levels, 0.12, 3.0, guess=0.5)
    assert fit(levels, two, 0.0, 0.4, guess=0.5).threshold == pytest.approx(0.12, abs=0.01)
    with pytest.raises(ValueError, match="as many answers as levels"):
        fit([0.1, 0.2], [True], 0.0, 0.4)


def staircase(**kw) -> Procedure:
    base = dict(kind="staircase", factor="darkening", question="q", start=0.3, down=2, steps=(0.1, 0.05),
                reversals=3, max_trials=50, range=(0.0, 0.4))  # fmt: skip
    return Procedure(**{**base, **kw})


def test_a_1_up_2_down_staircase_moves_and_counts_reversals_as_levitt_says():
    p = staircase()
    h: list[tuple[float, bool]] = []
    seen = []
    for yes in (True, True, True, False, True, True, False, True):
        s = state(p, h)
        seen.append((s.level, s.reversals))
        h.append((s.level, yes))
    # two yes: down 0.1; one yes: stay; no: up, a reversal, steps halve; two yes: down, a reversal ...
    assert seen == [(0.3, 0), (0.3, 0), (0.2, 0), (0.2, 0), (0.25, 1), (0.25, 1), (0.2, 2), (0.25, 3)]
    assert state(p, h).done and state(p, h[:5]).done is False
    assert state(staircase(start=0.05, steps=(0.1,)), [(0.05, True)] * 4).level == 0.0  # clamped to the range
    assert state(staircase(max_trials=4, reversals=99), [(0.3, True)] * 4).done


def test_quest_plus_asks_within_the_grid_and_follows_the_answers():
    p = Procedure("quest_plus", "darkening", "q", range=(0.0, 0.4), trials=5, stimuli=41)
    stimuli, _, _ = quest_grid(p)
    first = state(p, [])
    assert first.level in stimuli and not first.done
    low = state(p, [(first.level, True)] * 4)  # yes at that level: the threshold is lower
    high = state(p, [(first.level, False)] * 4)
    assert low.level < first.level < high.level
    assert state(p, [(first.level, True)] * 5).done
    assert state(p, [(0.1, True), (0.3, False)]) == state(p, [(0.1, True), (0.3, False)])  # deterministic


def test_tracks_take_turns_in_the_design_order():
    s = {t: state(staircase(), []) for t in ("A", "B", "C")}
    assert next_track(["A", "B", "C"], s, None) == "A"
    assert next_track(["A", "B", "C"], s, "A") == "B" and next_track(["A", "B", "C"], s, "C") == "A"
    s["B"] = state(staircase(max_trials=1), [(0.3, True)])
    assert next_track(["A", "B", "C"], s, "A") == "C"
    assert next_track(["A"], {"A": s["B"]}, "A") is None


STUDY = {"kind": "cave study", "version": 1, "name": "t", "objects": {"C": {"mesh": "builtin:torus"}},
         "conditions": {"object": ["C"]},
         "questions": [{"id": "emph", "text": "Emphasized?", "scale": "yes_no"},
                       {"id": "which", "text": "Which?", "scale": {"min": 1, "max": 2}}],
         "procedure": {"kind": "staircase", "question": "emph"}}  # fmt: skip


@pytest.mark.parametrize("change, message", [
    ({"kind": "bisection"}, "procedure.kind: expected one of staircase, quest_plus"),
    ({"kind": None}, "procedure.kind: missing value"),
    ({"rule": "2-up-1-down"}, "procedure.rule: expected 1-up-N-down"),
    ({"question": "nope"}, "procedure.question: no question 'nope'"),
    ({"question": "which"}, "question 'which' must be yes_no for task yes_no"),
    ({"task": "2afc"}, "question 'emph' must have scale {min: 1, max: 2}"),
    ({"range": [0.4, 0.1]}, "procedure.range: expected [lo, hi]"),
    ({"steps": [0.0]}, "procedure.steps: expected a non-empty list"),
    ({"factor": "switching"}, "procedure.factor: expected one of darkening"),
    ({"lapse": 0.5}, "procedure.lapse: must be within"),
    ({"speed": 2}, "procedure.speed"),
])  # fmt: skip
def test_a_bad_procedure_is_one_line_naming_the_key(change, message):
    data = {**STUDY, "procedure": {**STUDY["procedure"], **change}}
    data["procedure"] = {k: v for k, v in data["procedure"].items() if v is not None}
    with pytest.raises(StudyError) as err:
        parse_study(data, "s.yaml")
    assert len(err.value.errors) == 1 and message in err.value.errors[0] and err.value.errors[0].startswith("s.yaml: ")


def test_the_varied_factor_is_not_also_a_condition_and_a_procedure_changes_the_design():
    with pytest.raises(StudyError, match="darkening is varied by the procedure: leave it out of conditions"):
        parse_study({**STUDY, "conditions": {"object": ["C"], "darkening": [0.1]}}, "s.yaml")
    plain = {k: v for k, v in STUDY.items() if k != "procedure"}
    assert parse_study(plain).procedure is None
    assert parse_study(plain).digest != parse_study(STUDY).digest  # results of one never resume the other
    p = parse_study(STUDY).procedure
    assert Procedure.from_header(p.describe()) == p  # what a results header records reads back equal
    assert Procedure.from_header({"kind": "staircase"}) is None and Procedure.from_header("x") is None
    assert read_procedure(Reader(), None, {}) is None


def test_an_adjustment_moves_by_the_answered_steps_and_counts_matches():
    from cave.study.procedures import RANDOM_START, adjustment_start

    p = Procedure("adjustment", "darkening", "q", task="adjust", start=0.2, steps=(0.05,), trials=2, max_trials=9,
                  range=(0.0, 0.4))  # fmt: skip
    h: list = []
    seen = []
    for steps in (2, -1, 0, 5, 0):
        st = state(p, h)
        seen.append((round(st.level, 6), st.reversals, st.done))
        h.append((st.level, steps))
    # 0.2 +2 steps -> 0.3, -1 -> 0.25, a match; the next setting starts at 0.2 again, +5 is clamped at 0.4
    assert seen == [(0.2, 0, False), (0.3, 0, False), (0.25, 0, False), (0.2, 1, False), (0.4, 1, False)]
    assert state(p, h).done and state(p, h).reversals == 2
    assert state(replace(p, max_trials=3), h[:3]).done  # the cycle cap
    r = replace(p, start=RANDOM_START)
    starts = [adjustment_start(r, 7, k) for k in range(50)]
    assert starts == [adjustment_start(r, 7, k) for k in range(50)] and len(set(starts)) > 5
    assert all(0.0 <= v <= 0.4 and abs(v / 0.05 - round(v / 0.05)) < 1e-9 for v in starts)  # on the step grid


@pytest.mark.parametrize("change, message", [
    ({"kind": "adjustment"}, "kind adjustment goes with task adjust"),
    ({"kind": "adjustment", "task": "adjust", "question": "which"}, "must have a scale from -K to K"),
])  # fmt: skip
def test_a_bad_adjustment_is_one_line(change, message):
    data = {**STUDY, "procedure": {**STUDY["procedure"], **change}}
    with pytest.raises(StudyError) as err:
        parse_study(data, "s.yaml")
    assert message in "\n".join(err.value.errors)
