"""Events an application sees (press, release, axis, its own messages) and the API's errors.

:class:`Event` is one thing that happened in a frame, delivered to the master's ``update`` and to
every wall; :class:`InputEvents` makes the press, release and axis events from the stream of
tracker samples (master side). :class:`AppError` is every error of the API;
:class:`PayloadError` one of the payload.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cave.errors import CaveError
from cave.files.numbers import brief, finite, integer
from cave.geometry.samples import TrackerSample

#: Joystick moves smaller than this (per axis, absolute) are not reported as axis events.
AXIS_STEP = 0.05
#: The largest button index (bit of a 32-bit mask), axis index and event number an event may carry.
MAX_BUTTON, MAX_AXIS, MAX_SEQ = 31, 255, 2**63 - 1


class AppError(CaveError, ValueError):
    """An application that cannot be loaded or that broke the API's rules (the text says which)."""


class PayloadError(AppError):
    """An application payload that is not strict JSON or does not fit ``app.max_payload_bytes``;
    ``kind`` says which ("size", or the path of the part that is not JSON)."""

    def __init__(self, text: str, kind: str = ""):
        super().__init__(text)
        self.kind = kind


@dataclass(frozen=True)
class Event:
    """Something that happened in a frame, delivered to the master's update and to every wall.

    ``kind``: ``"press"`` / ``"release"`` (``button`` index, ``sensor``), ``"axis"`` (``axis``
    index, ``value`` in -1..1), or ``"message"`` (``data``: what the application sent).
    ``t`` is the sample time (s) of the input, or the frame's sample time for a message;
    ``seq`` numbers every event of a session (0, 1, 2, ...), ``frame`` the FRAME that carried it.
    """

    kind: str
    t: float = 0.0
    sensor: str = ""
    button: int = -1
    axis: int = -1
    value: float = 0.0
    data: Any = None
    seq: int = -1
    frame: int = -1

    def as_json(self) -> dict:
        out: dict[str, Any] = {"kind": self.kind, "t": self.t, "seq": self.seq}
        if self.sensor:
            out["sensor"] = self.sensor
        if self.button >= 0:
            out["button"] = self.button
        if self.axis >= 0:
            out["axis"], out["value"] = self.axis, self.value
        if self.data is not None:
            out["data"] = self.data
        return out

    @classmethod
    def from_json(cls, obj: Any, frame: int) -> Event:
        """An event from its payload form; :class:`PayloadError` for anything else."""
        if not isinstance(obj, dict) or not isinstance(obj.get("kind"), str):
            raise PayloadError(f"frame {frame}: an event must be an object with a 'kind', got {obj!r:.80}")

        def number(key: str, default: float) -> float:
            v = finite(obj.get(key, default))
            if v is None:
                raise PayloadError(f"frame {frame}: event {key} must be a finite number, got {brief(obj.get(key))}")
            return v

        def index(key: str, hi: int) -> int:
            v = integer(obj.get(key, -1), -1, hi)
            if v is None:
                raise PayloadError(f"frame {frame}: event {key} must be an integer -1..{hi}, got {brief(obj.get(key))}")
            return v

        return cls(obj["kind"], number("t", 0.0), str(obj.get("sensor", "")), index("button", MAX_BUTTON),
                   index("axis", MAX_AXIS), number("value", 0.0), obj.get("data"), index("seq", MAX_SEQ),
                   frame)  # fmt: skip


class InputEvents:
    """Press, release and joystick events from the stream of tracker samples (master side).

    Every sample is seen (not only the newest per frame), so a press and release between two
    frames are both reported. An axis event is reported when an axis moved by ``AXIS_STEP`` or
    more since its last report, or came back to 0.
    """

    def __init__(self, step: float = AXIS_STEP):
        self.step = step
        self._buttons: dict[str, int] = {}
        self._axes: dict[str, list[float]] = {}
        self.pending: list[Event] = []

    def sample(self, s: TrackerSample) -> None:
        if s.sensor == "head":
            return
        before = self._buttons.get(s.sensor, 0)
        now = int(s.buttons)
        changed = before ^ now
        bit = 0
        while changed >> bit:
            if changed >> bit & 1:
                kind = "press" if now >> bit & 1 else "release"
                self.pending.append(Event(kind, float(s.t), s.sensor, button=bit))
            bit += 1
        self._buttons[s.sensor] = now
        last = self._axes.setdefault(s.sensor, [])
        for k, v in enumerate(s.axes):
            v = float(v)
            if not math.isfinite(v):
                continue
            while len(last) <= k:
                last.append(0.0)
            if abs(v - last[k]) >= self.step or (v == 0.0 and last[k] != 0.0):
                self.pending.append(Event("axis", float(s.t), s.sensor, axis=k, value=max(-1.0, min(1.0, v))))
                last[k] = v

    def take(self) -> list[Event]:
        events, self.pending = self.pending, []
        return events
