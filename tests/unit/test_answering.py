"""cave.study.answering: press edges, joystick steps with a dead zone, yes/no and score selection."""

from __future__ import annotations

import pytest

from cave.geometry.samples import make_sample
from cave.study import StudyError, parse_study
from cave.study.answering import (
    PUSH,
    RELEASE,
    AnswerButtons,
    AnsweringError,
    AxisSteps,
    ButtonEdges,
    WandAnswering,
)


def wand(buttons: int = 0, x: float = 0.0, sensor: str = "wand"):
    return make_sample(0.0, sensor, (0.0, 1.0, 0.0), buttons=buttons, axes=(x, 0.0))


def test_a_held_button_is_one_press_and_the_first_mask_is_a_baseline():
    e = ButtonEdges()
    assert e.feed(0b10) == 0  # down at the first sample: not a press
    assert e.feed(0b10) == 0 and e.feed(0b00) == 0  # still held, then released
    assert e.feed(0b10) == 0b10  # pressed again
    assert [e.feed(m) for m in (0b10, 0b10, 0b110, 0b100, 0b101)] == [0, 0, 0b100, 0, 0b1]


def test_joystick_steps_once_per_push_past_push_and_back_inside_release():
    s = AxisSteps()
    values = [0.0, 0.6, 0.9, 0.4, 0.6, 0.2, 0.7, 0.0, -0.8, -0.31, -0.9, -0.29, -0.51, 0.49, 0.5]
    steps = [s.feed(v) for v in values]
    # right once (0.6; 0.9 held, 0.4 and 0.6 in the band do nothing), right after 0.2, left at
    # -0.8 (-0.31 is not back inside), left again after -0.29; 0.49 and exactly 0.5 are not past
    assert steps == [0, 1, 0, 0, 0, 0, 1, 0, -1, 0, 0, 0, -1, 0, 0]
    held = AxisSteps()
    assert [held.feed(v) for v in (0.9, 0.9, 0.1, 0.9)] == [0, 0, 0, 1]  # over at the start: no step
    band = AxisSteps()
    assert [band.feed(v) for v in (0.4, 0.6, 0.2, 0.6)] == [0, 0, 0, 1]  # inside the band at the start: not armed
    with pytest.raises(AnsweringError):
        AxisSteps(push=0.3, release=0.5)
    assert 0 < RELEASE < PUSH <= 1


def test_yes_no_by_buttons_other_sensors_and_both_at_once_ignored():
    a = WandAnswering(AnswerButtons(yes=1, no=2))
    a.start("yes_no")
    assert a.feed(wand(0)).answer is None  # baseline
    assert a.feed(wand(0b10, sensor="head")).answer is None  # not the wand
    both = a.feed(wand(0b110))
    assert both.answer is None and "pressed together" in both.ignored
    assert a.feed(wand(0)).answer is None
    assert a.feed(wand(0b100)).answer is False
    a.start("yes_no")  # the next question: no still held is no new press
    assert a.feed(wand(0b100)).answer is None and a.feed(wand(0b101)).answer is None  # button 0 is not yes
    assert a.feed(wand(0b111)).answer is True  # button 1 pressed (2 held)


def test_score_moves_with_the_stick_clamps_and_confirms():
    a = WandAnswering(AnswerButtons(confirm=1))
    a.start("score", 1, 7)
    assert a.selection == 4 and a.selection_text() == "1 2 3 [4] 5 6 7"
    seq = [(0, 0.0), (0, 0.6), (0, 0.9), (0, 0.0), (0, 0.7), (0, 0.1), (0, 0.8), (0, 0.0), (0, 0.8), (0, 0.0)]
    updates = [a.feed(wand(b, x)) for b, x in seq]
    assert [u.moved for u in updates] == [False, True, False, False, True, False, True, False, False, False]
    assert a.selection == 7  # 4 + 3, the fourth push is held at the end
    for _ in range(9):  # far left: held at 1
        a.feed(wand(0, -0.9))
        a.feed(wand(0, 0.0))
    assert a.selection == 1
    a.feed(wand(0, 0.9))
    u = a.feed(wand(0b10, 0.0))  # confirm
    assert u.answer == 2


def test_step_and_confirm_in_one_sample_and_up_down_buttons():
    a = WandAnswering(AnswerButtons(confirm=1, up=3, down=4))
    a.start("score", 0, 10)
    assert a.selection == 5
    a.feed(wand(0))
    assert a.feed(wand(0b1000)).moved and a.selection == 6
    a.feed(wand(0))
    assert a.feed(wand(0b10000)).moved and a.selection == 5
    a.feed(wand(0))
    u = a.feed(wand(0b10, 0.9))  # pushed and confirmed in the same sample: the step counts
    assert u.answer == 6 and u.moved
    assert "joystick" in a.hint() and "3/4" in a.hint()
    a.start("yes_no")
    assert "button 1 = yes" in a.hint() and a.selection_text() == ""


def test_a_wand_without_axes_reads_a_centred_stick():
    a = WandAnswering()
    a.start("score", 1, 7)
    no_axes = make_sample(0.0, "wand", (0, 1, 0), buttons=0)
    assert a.feed(no_axes).answer is None and a.selection == 4
    assert a.feed(make_sample(0.0, "wand", (0, 1, 0), buttons=0b10)).answer == 4


@pytest.mark.parametrize("buttons, text", [
    (AnswerButtons(yes=2, no=2), "yes and no are both button 2"),
    (AnswerButtons(yes=32), "yes: expected a button number 0..31, got 32"),
    (AnswerButtons(up=1, down=5), "up is button 1, also used for confirm"),
    (AnswerButtons(up=3, down=3), "up is button 3, also used for down"),
])  # fmt: skip
def test_bad_buttons_are_refused(buttons, text):
    assert text in buttons.problems()
    with pytest.raises(AnsweringError, match="answer_buttons"):
        WandAnswering(buttons)
    with pytest.raises(AnsweringError):
        WandAnswering().start("score", 3, 3)


def test_study_file_answer_buttons_and_timeout():
    d = {"kind": "cave study", "version": 1, "name": "s", "objects": {"A": {"mesh": "builtin:sphere"}},
         "conditions": {"object": ["A"]}, "questions": [{"id": "q", "text": "?", "scale": "yes_no"}]}  # fmt: skip
    s = parse_study(d)
    assert s.answer_buttons == AnswerButtons(1, 2, 1) and s.answer_timeout_s is None
    s = parse_study({**d, "answer_buttons": {"yes": 4, "no": 5, "confirm": 6, "axis": 1}, "answer_timeout_s": 2.5})
    assert s.answer_buttons == AnswerButtons(4, 5, 6, axis=1) and s.answer_timeout_s == 2.5
    with pytest.raises(StudyError) as e:
        parse_study({**d, "answer_buttons": {"yes": 3, "no": 3, "confirm": "a", "knob": 1}, "answer_timeout_s": 0})
    lines = e.value.errors
    assert "<memory>: answer_buttons.confirm: expected a button number 0..31, got str 'a'" in lines
    assert "<memory>: answer_buttons: yes and no are both button 3" in lines
    assert any(line.startswith("<memory>: answer_buttons") and "knob" in line for line in lines)
    assert any("answer_timeout_s" in line and "positive" in line for line in lines)
