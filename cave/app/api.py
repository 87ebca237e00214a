"""What an application author writes: :class:`Application`, and what its callbacks are given.

The callbacks and the processes they run in are described in :mod:`cave.app`. Here: the class to
derive from, the built-in :class:`HighlightViewer`, the master's :class:`MasterContext` and
:class:`Update`, and a wall's :class:`AppFrame`.
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cave.app.events import AppError, Event
from cave.geometry.samples import TrackerSample

#: Seeds are below this (63 bits): a JSON integer every reader keeps exactly as Python does.
SEED_LIMIT = 1 << 63


def frame_seed(session_seed: int, frame: int) -> int:
    """The random seed of FRAME ``frame`` in the session seeded ``session_seed``: a hash of the two
    (BLAKE2b, 63 bits), the same in every process, so every wall draws the same numbers."""
    digest = hashlib.blake2b(struct.pack("<QQ", session_seed % (1 << 64), frame % (1 << 64)), digest_size=8,
                             person=b"cave.frame.seed").digest()  # fmt: skip
    return int.from_bytes(digest, "little") % SEED_LIMIT


def seeded_rng(seed: int, *streams: int) -> np.random.Generator:
    """A numpy Generator (PCG64) seeded by ``seed`` and the optional non-negative integers
    ``streams`` (one independent stream each: ``rng(3)`` for object 3); a new one per call, so
    every call with the same arguments draws the same numbers in every process."""
    for s in streams:
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0:
            raise AppError(f"rng streams are non-negative integers, got {s!r}")
    return np.random.default_rng([int(seed), *(int(s) for s in streams)])


@dataclass
class Update:
    """One frame's input for :meth:`Application.update` (master side)."""

    frame: int  # the FRAME number this update produces
    t: float  # sample time of the newest head sample (s; the master's clock mapped), 0 before any
    dt: float  # s since the previous update's t (0 on the first frame and when time stood still)
    samples: Mapping[str, TrackerSample]  # the newest usable sample per sensor ("head", "wand", ...)
    events: list[Event]  # press / release / axis events since the previous update, oldest first
    seed: int = 0  # this frame's random seed (frame_seed of the session's seed and the frame number)

    def rng(self, *streams: int) -> np.random.Generator:
        """This frame's seeded generator: the same draws as every wall's ``frame.rng(*streams)``."""
        return seeded_rng(self.seed, *streams)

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
    t: float = 0.0  # the master's frame time: its Update.t (the newest head sample's time)
    dt: float = 0.0  # the master's Update.dt for this frame (also after frames this wall skipped)
    seed: int = 0  # this frame's random seed, the master's Update.seed

    def rng(self, *streams: int) -> np.random.Generator:
        """This frame's seeded generator: the same draws on every wall and in the master's update."""
        return seeded_rng(self.seed, *streams)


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


class HighlightViewer(Application):
    """The built-in viewer: the walls.yaml scene with the emphasised highlight, nothing else."""

    def draw(self, wall: Any, eye: Any) -> None:
        eye.draw_scene()
