"""Answers from the wand: button press edges, joystick steps, the selection of one question.

Pure (no sockets, no clocks): ``tools/study_wand.py`` feeds the wand's tracker samples
(:class:`cave.geometry.samples.TrackerSample`, sensor ``"wand"``) in the order they came, and this
module says what they mean for the question being asked.

Conventions:

* **Buttons** are numbered as in the samples' bitmask: bit ``i`` = button ``i`` (button 0 is
  the grab button of the scene). A *press* is a 0 -> 1 edge of the button's bit: a button held
  down is one press, however many samples it is held for. The first sample seen is only a
  baseline: a button already down then counts only once it was released and pressed again
  (so the confirm of one question, still held, never answers the next one).
* **Joystick**: axis ``axis`` (default 0, x; -1 .. 1, right positive). One step per push: the
  value must go past ``push`` (0.5) in either direction, and it steps again only after it came
  back inside ``release`` (0.3), the dead zone. A stick held over, or hovering between 0.3 and
  0.5, gives one step; a stick already over at the first sample gives none until it came back.
  A sample without that axis reads 0 (centred).
* **Yes/no questions**: a press of ``yes`` answers yes, of ``no`` answers no; both pressed in
  the same sample is ambiguous and ignored.
* **Score questions** (``lo`` .. ``hi``): the selection starts in the middle (``(lo + hi) // 2``,
  4 on 1-7, "no preference"), a push right adds 1, left subtracts 1 (held at the ends), the
  optional ``up`` / ``down`` buttons do the same for wands without a joystick, and a press of
  ``confirm`` answers the selection. Steps of a sample are applied before its confirm.

The edge state (buttons and stick) lives in :class:`WandAnswering` across questions; each
:meth:`WandAnswering.start` only resets the selection.
"""

from __future__ import annotations

from dataclasses import dataclass

from cave.errors import CaveError
from cave.geometry.samples import TrackerSample

WAND = "wand"
#: joystick thresholds (axis units, -1 .. 1): a step past PUSH, re-armed back inside RELEASE
PUSH = 0.5
RELEASE = 0.3
MAX_BUTTON = 31


class AnsweringError(CaveError, ValueError):
    """Answer buttons that cannot work (out of range, yes and no the same button)."""


@dataclass(frozen=True)
class AnswerButtons:
    """Which wand buttons (bit numbers) and axis answer; ``up``/``down`` None = not used."""

    yes: int = 1
    no: int = 2
    confirm: int = 1
    up: int | None = None
    down: int | None = None
    axis: int = 0  # joystick axis that moves a score (0 = x)

    def problems(self) -> list[str]:
        """One line per problem (key: what is wrong); empty when usable."""
        out = []
        for key in ("yes", "no", "confirm", "up", "down"):
            v = getattr(self, key)
            if v is None and key in ("up", "down"):
                continue
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= MAX_BUTTON:
                out.append(f"{key}: expected a button number 0..{MAX_BUTTON}, got {v!r}")
        if not isinstance(self.axis, int) or isinstance(self.axis, bool) or not 0 <= self.axis < 16:
            out.append(f"axis: expected a joystick axis number 0..15, got {self.axis!r}")
        if not out and self.yes == self.no:
            out.append(f"yes and no are both button {self.yes}")
        if not out and self.up is not None and self.up in (self.down, self.confirm):
            out.append(f"up is button {self.up}, also used for {'down' if self.up == self.down else 'confirm'}")
        if not out and self.down is not None and self.down == self.confirm:
            out.append(f"down is button {self.down}, also used for confirm")
        return out

    def checked(self) -> AnswerButtons:
        problems = self.problems()
        if problems:
            raise AnsweringError("answer_buttons: " + "; ".join(problems))
        return self


class ButtonEdges:
    """Press edges of a stream of button bitmasks; the first mask is the baseline."""

    def __init__(self) -> None:
        self.last: int | None = None

    def feed(self, mask: int) -> int:
        """The bits pressed in this mask that were up in the previous one."""
        if self.last is None:
            self.last = mask
            return 0
        pressed = mask & ~self.last
        self.last = mask
        return pressed


class AxisSteps:
    """One step per push of a joystick axis past ``push``, re-armed inside ``release``."""

    def __init__(self, push: float = PUSH, release: float = RELEASE):
        if not 0.0 < release < push <= 1.0:
            raise AnsweringError(f"joystick thresholds: need 0 < release < push <= 1, got release {release}, push {push}")
        self.push, self.release = push, release
        self.armed: bool | None = None  # None: no value seen yet

    def feed(self, value: float) -> int:
        """+1 (pushed right), -1 (left) or 0."""
        if self.armed is None:
            self.armed = abs(value) < self.release
            return 0
        if self.armed and abs(value) > self.push:
            self.armed = False
            return 1 if value > 0 else -1
        if not self.armed and abs(value) < self.release:
            self.armed = True
        return 0


@dataclass(frozen=True)
class Update:
    """What one sample did: ``answer`` (None: not answered yet) and whether the selection moved."""

    answer: bool | int | None = None
    moved: bool = False
    ignored: str = ""  # why a press was ignored ("" = none)


class WandAnswering:
    """The selection of the question being asked, moved and confirmed by wand samples."""

    def __init__(self, buttons: AnswerButtons | None = None, push: float = PUSH, release: float = RELEASE,
                 sensor: str = WAND):  # fmt: skip
        self.buttons = (buttons or AnswerButtons()).checked()
        self.sensor = sensor
        self.edges = ButtonEdges()
        self.stick = AxisSteps(push, release)
        self.kind = ""  # "yes_no" or "score"; "" before start
        self.lo = self.hi = 0
        self.selection: int | None = None  # score questions: the score shown

    def start(self, kind: str, lo: int = 0, hi: int = 1) -> None:
        """Begin a question: ``kind`` "yes_no", or "score" from ``lo`` to ``hi``."""
        if kind not in ("yes_no", "score") or (kind == "score" and hi <= lo):
            raise AnsweringError(f"cannot answer a {kind!r} question from {lo} to {hi}")
        self.kind, self.lo, self.hi = kind, lo, hi
        self.selection = (lo + hi) // 2 if kind == "score" else None

    def feed(self, sample: TrackerSample) -> Update:
        """Take one sample (samples of other sensors change nothing)."""
        if sample.sensor != self.sensor:
            return Update()
        b = self.buttons
        pressed = self.edges.feed(sample.buttons)
        value = sample.axes[b.axis] if b.axis < len(sample.axes) else 0.0
        step = self.stick.feed(value)
        if self.kind == "yes_no":
            yes, no = bool(pressed >> b.yes & 1), bool(pressed >> b.no & 1)
            if yes and no:
                return Update(ignored=f"buttons {b.yes} (yes) and {b.no} (no) pressed together")
            return Update(True) if yes else Update(False) if no else Update()
        if self.kind != "score" or self.selection is None:
            return Update()
        if b.up is not None and pressed >> b.up & 1:
            step += 1
        if b.down is not None and pressed >> b.down & 1:
            step -= 1
        before = self.selection
        self.selection = max(self.lo, min(self.hi, self.selection + step))
        moved = self.selection != before
        if pressed >> b.confirm & 1:
            return Update(self.selection, moved)
        return Update(None, moved)

    def hint(self) -> str:
        """How to answer the current question with the wand, for the operator's terminal."""
        b = self.buttons
        if self.kind == "yes_no":
            return f"wand: button {b.yes} = yes, button {b.no} = no"
        extra = f", buttons {b.up}/{b.down} +1/-1" if b.up is not None and b.down is not None else ""
        return f"wand: joystick right/left moves the score{extra}, button {b.confirm} confirms"

    def selection_text(self) -> str:
        """The selection as the operator sees it: ``1 2 3 [4] 5 6 7``."""
        if self.kind != "score" or self.selection is None:
            return ""
        return " ".join(f"[{v}]" if v == self.selection else str(v) for v in range(self.lo, self.hi + 1))
