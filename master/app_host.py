"""The application's master side (``cave.app``): start, one update per frame, stop, the payload.

Per frame the master calls :meth:`MasterAppHost.update` *before* it composes the FRAME (so what
the application moved, or where it navigated, is in that same frame), then :meth:`payload` for
the FRAME's application payload: the application's ``state`` and this frame's events (the input
events from every tracker sample since the last frame, then the application's messages), each
numbered in session order (``seq``), and the frame's clock: the ``t`` and ``dt`` its update saw
and the frame's random seed (:func:`cave.app.frame_seed` of the session's seed, ``app.seed`` or
a new one per session, and the frame number), so every wall's ``frame.t``, ``frame.dt`` and
``frame.rng()`` are the master's.

Errors never stop the frame clock: an ``update`` that raises is logged (its exception type and
where it was raised in the line, the traceback once, then counted in ``failed_updates``) and
publishes nothing new: what it changed in ``state`` before the error, and the messages it sent,
do not reach the walls; the frame carries the last good state with this frame's input events
(the messages are dropped and counted), and the navigation and object poses it set are put
back as they were before the update (the walls would see those in the FRAME itself). A payload that is not strict JSON or exceeds ``app.max_payload_bytes`` is one line
(:class:`cave.app.PayloadError`: application, frame, size, limit, largest parts), and the frame
carries the last state that fitted with this frame's input events; the messages of that frame
are dropped and counted (``dropped_messages``).
"""

from __future__ import annotations

import logging
import math
import secrets
from typing import Any

from cave.app import (
    Application,
    Callbacks,
    Event,
    HighlightViewer,
    InputEvents,
    MasterContext,
    PayloadError,
    Update,
    check_schema,
    dump_state,
    encode_parts,
    frame_seed,
    not_json,
)
from cave.config import Config
from cave.geometry.poses import head_frame
from cave.geometry.samples import TrackerSample

log = logging.getLogger("cave.master.app")


class MasterAppHost:
    def __init__(self, config: Config, app: Application, composer: Any, seed: int | None = None):
        """``seed``: the session's random seed (default: walls.yaml's ``app.seed``; a new random
        one when that is -1, logged at start so that a session can be run again with it)."""
        self.config, self.app = config, app
        if seed is None:
            seed = int(getattr(config.app, "seed", -1))
        self.session_seed = seed if seed >= 0 else secrets.randbits(63)
        self._clock: tuple[float, float, int] = (0.0, 0.0, frame_seed(self.session_seed, 0))
        self.context = MasterContext(config, composer, app.options)
        self.composer = composer
        self.inputs = InputEvents()
        self.seq = 0
        self.callbacks = Callbacks(app, log, "")
        self.payload_errors = 0
        self.failed_updates = 0  # updates that raised: their frames carried the last good state
        self._failed = False  # this frame's update raised
        self.dropped_messages = 0
        self._said_payload: set[str] = set()
        self._last_state = "{}"  # JSON text of the last state that fitted
        self._last_t: float | None = None
        self._events: list[Event] = []
        self.latest: dict[str, TrackerSample] = {}
        self.started = False
        # the built-in viewer has no master side and no state: its frames carry no payload
        self.silent = type(app) in (Application, HighlightViewer)

    def _call(self, callback: str, *args: Any) -> bool:
        return self.callbacks.run(callback, self.context, *args)

    @property
    def errors(self) -> int:
        return self.callbacks.errors

    def start(self) -> None:
        if not self.started:
            self.started = True
            if not self.silent:
                log.info("application %s: session seed %d (app.seed)", self.app.name, self.session_seed)
            self._call("start")

    def stop(self) -> None:
        if self.started:
            self.started = False
            self._call("stop")

    def sample(self, s: TrackerSample) -> None:
        """Every usable tracker sample, in order (press/release/axis events; the newest per sensor,
        props and extra viewers included, for ``Update.samples``)."""
        if self.silent:  # the built-in viewer: no update to feed, no payload to fill
            return
        self.inputs.sample(s)
        self.latest[s.sensor] = s
        if s.sensor == "head" and self.context._switches:  # the application's own eye switches
            v = self.config.viewer
            _, _, centre, gaze = head_frame(s.pos, s.quat, v.eye_separation, v.head_to_eyes)
            self.context.head_sample(float(s.t), centre, gaze)

    def _number(self, events: list[Event], frame: int) -> list[Event]:
        out = []
        for e in events:
            out.append(Event(e.kind, e.t, e.sensor, e.button, e.axis, e.value, e.data, self.seq, frame))
            self.seq += 1
        return out

    def update(self, frame: int, samples: dict[str, TrackerSample]) -> None:
        """The application's update for FRAME ``frame`` (before it is composed)."""
        if self.silent:
            return
        head = samples.get("head")
        t = float(head.t) if head is not None else 0.0
        dt = 0.0 if self._last_t is None or not math.isfinite(t - self._last_t) else max(0.0, t - self._last_t)
        self._last_t = t
        self._clock = (t, dt, frame_seed(self.session_seed, frame))
        inputs = self._number(self.inputs.take(), frame)
        self._events = inputs
        newest = {**self.latest, **samples}  # the composer's (normalised) head and wand win
        before = self._poses()
        self._failed = not self._call("update", Update(frame, t, dt, newest, list(inputs), self._clock[2]))
        if self._failed:
            self.failed_updates += 1
            self._put_back(before)

    def _poses(self) -> tuple[Any, list[tuple[Any, Any, Any, float]]]:
        """What an update may change in the FRAME itself: the navigation and every object's pose."""
        nav = getattr(self.composer, "navigation", None)
        objects = getattr(getattr(self.composer, "scene", None), "objects", ())
        return (None if nav is None else nav.similarity,
                [(o, o.position.copy(), o.orientation.copy(), o.scale) for o in objects])  # fmt: skip

    def _put_back(self, before: tuple[Any, list[tuple[Any, Any, Any, float]]]) -> None:
        nav, objects = before
        if nav is not None and self.composer.navigation.similarity is not nav:
            self.composer.navigation.restore(nav)
        for o, position, orientation, scale in objects:
            o.position, o.orientation, o.scale = position, orientation, scale

    def payload(self, frame: int, t: float) -> bytes:
        """This frame's payload bytes (b"" for the built-in viewer: it has nothing to say)."""
        if self.silent:
            return b""
        inputs = self._events
        messages = self.context.take_messages()
        self._events = []
        name, version = self.app.name, self.app.payload_version
        limit = self.config.app.max_payload_bytes
        if self._failed:  # a failed update publishes nothing new: the last good state, the input events
            self._failed = False
            self.dropped_messages += len(messages)
            return self._last_good(name, version, inputs, limit, frame)
        good = []
        for m in messages:  # a message that is not JSON is dropped alone: the state and the others go on
            where = not_json(m.data, "master.send(...)")
            if where is None:
                good.append(m)
                continue
            self.dropped_messages += 1
            self._error("message", f"application {name!r}, frame {frame}: {where} is not strict JSON; that message "
                                   "is dropped")  # fmt: skip
        messages = self._number([Event("message", t, data=m.data) for m in good], frame)
        state = self.context.state
        try:
            check_schema(state, self.app.state_schema, name, frame)
            text = dump_state(state, name, frame)
            raw = encode_parts(name, version, text, inputs + messages, limit, frame, state, self._clock)
            self._last_state = text  # the JSON text is its own copy: the application may change state in place
            return raw
        except PayloadError as exc:
            self.payload_errors += 1
            self.dropped_messages += len(messages)
            self._error(exc.kind, f"{exc}; sending the last state that fitted")
        return self._last_good(name, version, inputs, limit, frame)

    def _last_good(self, name: str, version: int, inputs: list[Event], limit: int, frame: int) -> bytes:
        """The last state that was published whole, with this frame's input events if they fit."""
        try:
            return encode_parts(name, version, self._last_state, inputs, limit, frame, clock=self._clock)
        except PayloadError as exc:  # even the input events do not fit: the state alone
            self._error("inputs", f"{exc}; sending the last state without this frame's input events")
        try:
            return encode_parts(name, version, self._last_state, [], limit, frame, clock=self._clock)
        except PayloadError:
            return b""  # nothing fits: the walls keep the state they have

    def _error(self, kind: str, text: str) -> None:
        """One error line per kind of payload problem (the first time); every one is counted."""
        if kind in self._said_payload:
            return
        self._said_payload.add(kind)
        log.error("%s (reported once; repeats are counted in summary.json: app_payload_errors)", text)
