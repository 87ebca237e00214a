"""The application API: what an author writes to put their own scene and logic on the walls.

An application is a Python class derived from :class:`Application`, named in walls.yaml
(``app: {name: "mymodule:MyApp"}`` or ``"path/to/file.py:MyApp"``, ``options: {...}``) or on the
command line (``--app``). The same class runs in every process of the CAVE, in the style of SGCT
and Vrui: one instance in the master, one in every wall.

On the master only (the place for application logic; ``master`` is a :class:`MasterContext`):

* ``start(master)`` once, before the first frame;
* ``update(master, update)`` once per frame with the frame's newest tracker samples, the button
  and joystick events since the last frame (:class:`Event`), the sample time and ``dt``;
* ``stop(master)`` once, after the last frame.

Whatever the master side puts in ``master.state`` (JSON values; checked against the class's
optional ``state_schema``) travels to every wall in the frame's application payload;
``master.send(data)`` adds an application event to this frame; ``master.eye_switch(name,
centre)`` runs the paper's eye switch for an object of the application's own.

On every wall (``wall`` is a :class:`WallContext` made by the wall node, holding its moderngl
context and its name):

* ``gl_setup(wall)`` once, with the wall's GL context current;
* ``frame(wall, app_frame)`` once per frame the wall draws, before its eyes, with the frame's
  state and its events (:class:`AppFrame`); events of frames the wall skipped (a slow wall
  draws only the newest frame) are delivered too, in order, so every wall sees every event;
* ``draw(wall, eye)`` per eye (an :class:`EyeDraw`: the eye's projection and view, the
  navigation, ``eye.draw_scene()`` for the walls.yaml scene and ``eye.draw_mesh(mesh, model)`` for
  the application's own meshes, both shaded with the emphasised highlight model);
* ``overlay(wall, overlay)`` per eye after ``draw``: 2-D drawing in pixels of the eye's image;
* ``gl_cleanup(wall)`` once at the end.

The built-in emphasised-highlight viewer is :class:`HighlightViewer`: its ``draw`` is
``eye.draw_scene()``. An application that also wants the walls.yaml scene derives from it and
calls ``super().draw(wall, eye)``.

The payload (wire: ``cave.wire.protocol`` FRAME extension) is one strict JSON object
``{"app": NAME, "v": payload_version, "state": {...}, "events": [...]}`` of at most
``app.max_payload_bytes``; never pickle. A payload that does not fit is a :class:`PayloadError`
naming the application, the frame, the size, the limit and the largest parts of the state; the
master then sends the last state that fitted with this frame's input events (application
messages of that frame are dropped and counted), so the walls lose nothing that was already good.
A wall that receives a payload of another application or version ignores its state and says so
once.

This module is pure (no GL, no sockets): the wall node supplies the GL parts of
:class:`WallContext` and :class:`EyeDraw`.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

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


@dataclass
class Update:
    """One frame's input for :meth:`Application.update` (master side)."""

    frame: int  # the FRAME number this update produces
    t: float  # sample time of the newest head sample (s; the master's clock mapped), 0 before any
    dt: float  # s since the previous update's t (0 on the first frame and when time stood still)
    samples: Mapping[str, TrackerSample]  # the newest usable sample per sensor ("head", "wand", ...)
    events: list[Event]  # press / release / axis events since the previous update, oldest first

    @property
    def head(self) -> TrackerSample | None:
        return self.samples.get("head")

    @property
    def wand(self) -> TrackerSample | None:
        return self.samples.get("wand")

    def pressed(self, button: int, sensor: str = "wand") -> bool:
        """Whether this update saw ``button`` of ``sensor`` go down."""
        return any(e.kind == "press" and e.button == button and e.sensor == sensor for e in self.events)


class MasterContext:
    """What the master side of an application may use and change.

    ``state`` (a dict of JSON values) is sent to every wall with every frame; ``send(data)``
    adds an application event to this frame; ``navigation`` reads and ``navigate(matrix)`` sets
    the world -> CAVE transform (when walls.yaml's navigation tools are on they move it too);
    ``move_object(name, ...)`` places an object of the walls.yaml scene in the world.
    """

    def __init__(self, config, composer=None, options: Mapping[str, Any] | None = None):
        self.config = config
        self.options: dict[str, Any] = dict(options if options is not None else config.app.options)
        self.state: dict[str, Any] = {}
        self._composer = composer
        self._messages: list[Event] = []
        self._switches: dict[str, list[Any]] = {}  # name -> [EyeSwitch, CAVE position]

    def send(self, data: Any) -> None:
        """Deliver ``data`` (JSON values) to every wall as a ``"message"`` event of this frame."""
        self._messages.append(Event("message", data=data))

    def take_messages(self) -> list[Event]:
        messages, self._messages = self._messages, []
        return messages

    @property
    def navigation(self) -> np.ndarray:
        """World -> CAVE (4x4, a copy)."""
        nav = getattr(self._composer, "navigation", None)
        return np.eye(4) if nav is None else np.array(nav.matrix, dtype=np.float64)

    def navigate(self, matrix: Any) -> None:
        """Set world -> CAVE (rigid with a uniform scale; anything else is refused, naming why)."""
        nav = getattr(self._composer, "navigation", None)
        if nav is None:
            raise AppError("this master has no navigation transform")
        nav.set(np.asarray(matrix, dtype=np.float64))

    def eye_switch(self, name: str, position: Iterable[float], world: bool = True) -> Any:
        """The paper's eye switch (§2.3, :mod:`cave.model.switching`) for an object of the application's own:
        call it every update with the object's centre (world, or CAVE frame with ``world=False``).
        Every head sample advances it, with walls.yaml's ``highlight`` settings, exactly as the
        walls.yaml objects' switches; returns its :class:`cave.model.switching.SwitchState` and puts
        the suppressed eye into ``state["eye_switch"][name]``, which ``eye.draw_mesh(...,
        switch=name)`` reads on every wall."""
        from cave.model.switching import EyeSwitch

        p = np.asarray(list(position), dtype=np.float64).reshape(3)
        if not np.isfinite(p).all():
            raise AppError(f"eye_switch {name!r}: non-finite position")
        if world:
            p = (self.navigation @ np.array([*p, 1.0]))[:3]
        entry = self._switches.get(name)
        if entry is None:
            h = self.config.highlight
            entry = [EyeSwitch(h.threshold_omega, h.switch_step, h.omega_min_dt, h.hysteresis, h.whole_steps,
                               h.omega_tau), p]  # fmt: skip
            self._switches[name] = entry
        entry[1] = p
        state = entry[0].state
        self.state.setdefault("eye_switch", {})[name] = state.suppressed
        return state

    def head_sample(self, t: float, centre: Any, gaze: Any) -> None:
        """Advance every :meth:`eye_switch` with one head sample (the master calls it)."""
        for name, (switch, position) in self._switches.items():
            switch.update(t, centre, gaze, position)
            if "eye_switch" in self.state:
                self.state["eye_switch"][name] = switch.state.suppressed

    @property
    def object_names(self) -> list[str]:
        return [o.name for o in self.config.scene.objects]

    def move_object(self, name: str, position: Iterable[float] | None = None,
                    orientation: Iterable[float] | None = None, scale: float | None = None) -> None:  # fmt: skip
        """Place a walls.yaml object: world position (m), orientation (x, y, z, w), uniform scale."""
        scene = getattr(self._composer, "scene", None)
        pose = next((o for o in getattr(scene, "objects", ()) if o.name == name), None)
        if pose is None:
            raise AppError(f"no scene object named {name!r} (objects: {', '.join(self.object_names) or 'none'})")
        values = [*(position or ()), *(orientation or ()), *([] if scale is None else [scale])]
        if not all(math.isfinite(float(v)) for v in values):
            raise AppError(f"move_object {name!r}: non-finite pose")
        if position is not None:
            pose.position = np.asarray(list(position), dtype=np.float64).reshape(3)
        if orientation is not None:
            q = np.asarray(list(orientation), dtype=np.float64).reshape(4)
            n = float(np.linalg.norm(q))
            if n == 0:
                raise AppError(f"move_object {name!r}: zero quaternion")
            pose.orientation = q / n
        if scale is not None:
            if not float(scale) > 0:
                raise AppError(f"move_object {name!r}: scale must be positive, got {scale}")
            pose.scale = float(scale)


@dataclass(frozen=True)
class AppFrame:
    """One frame as a wall's application sees it (from the FRAME's payload)."""

    number: int  # the FRAME number
    state: Mapping[str, Any]  # the master's ``state`` for this frame ({} when none)
    events: tuple[Event, ...]  # this frame's events, and those of frames the wall skipped
    navigation: np.ndarray = field(default_factory=lambda: np.eye(4))  # world -> CAVE
    t: float = 0.0  # the frame's sample time


class Application:
    """Derive from this; override what you need (every callback does nothing by default)."""

    #: Bump when the shape of ``state`` changes: walls ignore payloads of another version.
    payload_version: int = 1
    #: Optional schema of ``state``: key -> JSON type (``int``, ``float``, ``str``, ``bool``,
    #: ``list``, ``dict``; a tuple of them for a choice; ``None`` allows null). With one, the master
    #: refuses a state with a missing, unknown or mistyped key (one line naming it; the walls keep
    #: the last good state) and each wall checks what it receives the same way.
    state_schema: Mapping[str, Any] | None = None

    def __init__(self, options: Mapping[str, Any] | None = None):
        self.options: dict[str, Any] = dict(options or {})

    @property
    def name(self) -> str:
        return type(self).__name__

    # master side
    def start(self, master: MasterContext) -> None:
        pass

    def update(self, master: MasterContext, update: Update) -> None:
        pass

    def stop(self, master: MasterContext) -> None:
        pass

    # wall side
    def gl_setup(self, wall: Any) -> None:
        pass

    def frame(self, wall: Any, frame: AppFrame) -> None:
        pass

    def draw(self, wall: Any, eye: Any) -> None:
        pass

    def overlay(self, wall: Any, overlay: Any) -> None:
        pass

    def gl_cleanup(self, wall: Any) -> None:
        pass


class Callbacks:
    """Runs an application's callbacks for one process: ``run(name, context, *args)`` is False when
    the callback raised; each failing callback is logged once with its traceback (``where`` says
    which process and what keeps going), every failure counted in ``errors``."""

    #: distinct failures (callback, exception type, where it was raised) logged in full per callback
    DISTINCT = 5

    def __init__(self, app: Application, logger: Any, where: str):
        self.app, self.log, self.where = app, logger, where
        self.errors = 0
        self.by_callback: dict[str, int] = {}
        self._said: dict[str, set[tuple[str, str]]] = {}
        self._file = getattr(sys.modules.get(type(app).__module__), "__file__", None)

    def run(self, callback: str, context: Any, *args: Any) -> bool:
        try:
            getattr(self.app, callback)(context, *args)
            return True
        except Exception as exc:
            self.errors += 1
            self.by_callback[callback] = self.by_callback.get(callback, 0) + 1
            said = self._said.setdefault(callback, set())
            key = (type(exc).__name__, raised_at(exc, self._file))
            if key not in said and len(said) < self.DISTINCT:  # each different bug once, not each frame
                said.add(key)
                more = "" if len(said) < self.DISTINCT else f"; further different failures of {callback} are only counted"
                text = str(exc).strip().splitlines()
                self.log.exception("%sapplication %s.%s failed: %s%s (%s, reported once; %s%s)", self.where,
                                   self.app.name, callback, key[0], f": {text[0]}" if text else "", key[1],
                                   "the wall keeps drawing" if self.where else "the CAVE keeps running", more)  # fmt: skip
            return False


def raised_at(exc: BaseException, prefer: str | None = None) -> str:
    """``file:line`` where the exception was raised, for one-line reports: the innermost frame in
    the file ``prefer`` (the application's own) when there is one, else the innermost frame."""
    import traceback

    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return "?"
    own = [f for f in frames if prefer and Path(f.filename) == Path(prefer)]
    last = (own or frames)[-1]
    return f"{Path(last.filename).name}:{last.lineno}"


class HighlightViewer(Application):
    """The built-in viewer: the walls.yaml scene with the emphasised highlight, nothing else."""

    def draw(self, wall: Any, eye: Any) -> None:
        eye.draw_scene()


# ------------------------------------------------------------------------------- loading
def load_application(spec: str, options: Mapping[str, Any] | None = None) -> Application:
    """An instance of the application ``spec`` names: ``""`` (the built-in viewer),
    ``"package.module:Class"`` or ``"/path/file.py:Class"``; :class:`AppError` naming what failed."""
    if not spec:
        return HighlightViewer(options)
    target, sep, cls_name = spec.rpartition(":")
    if not sep or not target or not cls_name.isidentifier():
        raise AppError(f"app {spec!r}: expected MODULE:CLASS or FILE.py:CLASS")
    try:
        if target.endswith(".py"):
            path = Path(target)
            if not path.is_file():
                raise AppError(f"app {spec!r}: no file {str(path)!r}")
            folder = str(path.resolve().parent)
            if folder not in sys.path:  # as when the file runs as a script: it may import its neighbours
                sys.path.insert(0, folder)
            name = f"cave_app_{path.stem}_{abs(hash(str(path.resolve()))):x}"
            module_spec = importlib.util.spec_from_file_location(name, path)
            if module_spec is None or module_spec.loader is None:
                raise AppError(f"app {spec!r}: {str(path)!r} cannot be imported")
            module = importlib.util.module_from_spec(module_spec)
            sys.modules[name] = module  # dataclasses and pickling-free introspection need it
            module_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(target)
    except AppError:
        raise
    except Exception as exc:  # the author's module failed to import: say where, in one line
        where = "" if isinstance(exc, SyntaxError) else f" at {raised_at(exc, target if target.endswith('.py') else None)}"
        raise AppError(f"app {spec!r}: importing it failed{where}: {type(exc).__name__}: {exc}") from exc
    cls = getattr(module, cls_name, None)
    if cls is None:
        raise AppError(f"app {spec!r}: {target} has no {cls_name}")
    if not (isinstance(cls, type) and issubclass(cls, Application)):
        raise AppError(f"app {spec!r}: {cls_name} is not a cave.app.Application")
    try:
        app = cls(options)
    except Exception as exc:
        raise AppError(f"app {spec!r}: {cls_name}(options) failed: {type(exc).__name__}: {exc}") from exc
    if not isinstance(app.payload_version, int) or isinstance(app.payload_version, bool):
        raise AppError(f"app {spec!r}: payload_version must be an int")
    return app


# ------------------------------------------------------------------------------- payload
def encode_payload(app_name: str, version: int, state: Mapping[str, Any], events: list[Event],
                   limit: int, frame: int = -1) -> bytes:  # fmt: skip
    """The payload bytes; :class:`PayloadError` when not strict JSON or longer than ``limit``."""
    return encode_parts(app_name, version, dump_state(state, app_name, frame), events, limit, frame, state)


def dump_state(state: Mapping[str, Any], app_name: str = "", frame: int = -1) -> str:
    """The state as strict JSON text; :class:`PayloadError` when it is not JSON."""
    try:
        return json.dumps(state, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    except (TypeError, ValueError) as exc:
        where = not_json(state, "state") or "state"
        raise PayloadError(f"application {app_name!r}, frame {frame}: {where} is not strict JSON: {exc}", where) from None


def not_json(value: Any, path: str) -> str | None:
    """The path (``state.pos``, ``state.items[3]``) of the first part of ``value`` that is not
    strict JSON (a numpy array, NaN, a set, a non-string key...), or None when all of it is."""
    if value is None or isinstance(value, bool | str):
        return None
    if isinstance(value, int | float):
        return None if math.isfinite(value) else path
    if isinstance(value, list | tuple):
        return next((p for k, v in enumerate(value) if (p := not_json(v, f"{path}[{k}]"))), None)
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str | int | float | bool) or k is None:
                return f"{path} (key {k!r})"
            if p := not_json(v, f"{path}.{k}"):
                return p
        return None
    return f"{path} ({type(value).__name__})"


def encode_parts(app_name: str, version: int, state_json: str, events: list[Event], limit: int, frame: int = -1,
                 state: Mapping[str, Any] | None = None) -> bytes:  # fmt: skip
    """The payload from the state's JSON text (:func:`dump_state`) and the events."""
    try:
        events_json = json.dumps([e.as_json() for e in events], allow_nan=False, separators=(",", ":"),
                                 ensure_ascii=False)  # fmt: skip
    except (TypeError, ValueError) as exc:
        raise PayloadError(f"application {app_name!r}, frame {frame}: a message is not strict JSON: {exc}") from None
    head = json.dumps({"app": app_name, "v": version}, ensure_ascii=False, separators=(",", ":"))[:-1]
    raw = f'{head},"state":{state_json},"events":{events_json}}}'.encode()
    if len(raw) > limit:
        state = state if state is not None else json.loads(state_json)
        raise PayloadError(
            f"application {app_name!r}, frame {frame}: payload of {len(raw)} bytes exceeds "
            f"app.max_payload_bytes {limit}{_largest(state, events)}", "size"
        )
    return raw


def _largest(state: Mapping[str, Any], events: list[Event]) -> str:
    def size(v: Any) -> int:  # as the payload writes it
        return len(json.dumps(v, default=str, separators=(",", ":"), ensure_ascii=False).encode("utf-8"))

    sizes = [(size(v), f"state.{k}") for k, v in state.items()]
    sizes += [(size(e.as_json()), f"event {e.kind}") for e in events]
    top = sorted(sizes, reverse=True)[:3]
    return ("; largest: " + ", ".join(f"{name} {n} B" for n, name in top)) if top else ""


_JSON_TYPES = {int: "an integer", float: "a number", str: "a string", bool: "true or false", list: "a list",
               dict: "an object", None: "null"}  # fmt: skip


def check_schema(state: Mapping[str, Any], schema: Mapping[str, Any] | None, app_name: str, frame: int) -> None:
    """:class:`PayloadError` naming the first key of ``state`` that ``schema`` does not allow."""
    if not schema:
        return
    for key in state:
        if key not in schema and key != "eye_switch":
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} is not in the application's "
                               f"state_schema ({', '.join(schema)})", f"schema {key}")  # fmt: skip
    for key, allowed in schema.items():
        if key not in state:
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} is missing (state_schema)",
                               f"schema {key}")  # fmt: skip
        kinds = allowed if isinstance(allowed, tuple) else (allowed,)
        value = state[key]
        ok = any((value is None) if k is None else
                 (isinstance(value, int | float) and not isinstance(value, bool)) if k is float else
                 (isinstance(value, int) and not isinstance(value, bool)) if k is int else
                 isinstance(value, k) for k in kinds)  # fmt: skip
        if not ok:
            want = " or ".join(_JSON_TYPES.get(k, str(k)) for k in kinds)
            raise PayloadError(f"application {app_name!r}, frame {frame}: state.{key} must be {want} "
                               f"(state_schema), got {type(value).__name__}", f"schema {key}")  # fmt: skip


def decode_payload(data: Any, app_name: str, version: int, frame: int) -> tuple[dict, list[Event]]:
    """(state, events) from a parsed payload; :class:`PayloadError` for another app or version."""
    if not isinstance(data, dict):
        raise PayloadError(f"frame {frame}: payload is not a JSON object")
    if data.get("app") != app_name or data.get("v") != version:
        raise PayloadError(
            f"frame {frame}: payload of application {data.get('app')!r} version {data.get('v')!r}, "
            f"this wall runs {app_name!r} version {version}"
        )
    state = data.get("state", {})
    events = data.get("events", [])
    if not isinstance(state, dict) or not isinstance(events, list):
        raise PayloadError(f"frame {frame}: payload state must be an object and events a list")
    return state, [Event.from_json(e, frame) for e in events]


def configured(config: Any, spec: str | None, options: Iterable[tuple[str, Any]] = ()) -> tuple[Any, Application]:
    """(``config`` with ``--app spec`` and ``--app-option`` pairs applied, the application it
    names, loaded): what every command does first; :class:`AppError` naming what failed."""
    config = with_app(config, spec, options)
    return config, load_application(config.app.name, config.app.options)


def with_app(config: Any, spec: str | None, options: Iterable[tuple[str, Any]] = ()) -> Any:
    """``config`` running the application ``spec`` (a command line's ``--app``; a ``FILE.py``
    path is read relative to the current folder), checked as walls.yaml's ``app.name`` is, with
    ``options`` (``--app-option KEY=VALUE`` pairs, :func:`cave.options.app_option`) set over
    ``app.options``: the application gets them as it gets walls.yaml's, in ``self.options``
    (every process: ``cave run`` writes them into the run's config)."""
    from dataclasses import replace

    pairs = list(options or ())
    if pairs:
        config = replace(config, app=replace(config.app, options={**config.app.options, **dict(pairs)}))
    if spec is None:
        return config

    target, sep, cls_name = spec.rpartition(":")
    if spec and (not sep or not target or not cls_name.isidentifier()):
        raise AppError(f"--app {spec!r}: expected MODULE:CLASS or FILE.py:CLASS")
    if target.endswith(".py"):
        path = Path(target).resolve()
        if not path.is_file():
            raise AppError(f"--app {spec!r}: no file {str(path)!r}")
        spec = f"{path}:{cls_name}"
    return replace(config, app=replace(config.app, name=spec))
