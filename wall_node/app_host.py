"""The application's wall side (``cave.app``): its callbacks, its state and its events per wall.

:class:`WallAppHost` is made once per wall node; it turns each FRAME's payload into an
:class:`cave.app.AppFrame` and calls the application's ``frame`` callback; the GL renderer asks
it to run ``gl_setup``, ``draw`` and ``overlay`` (with :class:`WallContext` and the renderer's
:class:`EyeDraw`). Events of frames the wall skipped are kept (:meth:`WallAppHost.skipped`) and
delivered with the next frame it draws, in order and once each (by their session sequence
number; a restarted master, whose numbers start again, is noticed by its frame numbers going
back).

An application callback that raises is logged once per callback with its traceback and counted
(``errors``); the wall keeps drawing (the built-in scene too, if the failing callback was
``draw``: nothing that was already good is lost). A payload of another application or version,
or a malformed one, is reported once per kind and its state ignored.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from cave.app import (
    AppFrame,
    Application,
    Callbacks,
    Event,
    PayloadError,
    check_schema,
    decode_payload,
    frame_seed,
    load_application,
    payload_clock,
    seeded_rng,
)
from cave.config import Config
from cave.wire.protocol import Frame

log = logging.getLogger("cave.wall.app")


class WallContext:
    """What a wall gives its application: ``name``, ``wall`` (config), ``config``, ``options``,
    ``ctx`` (the moderngl context, set before ``gl_setup``), ``state`` (the newest frame's),
    ``frame`` (its number), ``t``, ``dt``, ``seed`` and ``rng(*streams)`` (that frame's clock and
    seeded generator, the master's: :class:`cave.app.AppFrame`), and GL helpers once the renderer is attached: ``mesh(...)`` makes a
    mesh drawn with the emphasised highlight model (``eye.draw_mesh``), ``set_darkening(object,
    fraction)`` changes a walls.yaml object's neighbour darkening (None: back to walls.yaml's)."""

    def __init__(self, config: Config, name: str, options: dict[str, Any]):
        self.config, self.name, self.options = config, name, options
        self.wall = config.wall(name)
        self.ctx: Any = None
        self.state: dict[str, Any] = {}
        self.frame = -1
        self.t, self.dt, self.seed = 0.0, 0.0, 0
        self.navigation = np.eye(4)
        self._mesh_factory: Callable[..., Any] | None = None
        self._darkening: Callable[[str, float | None], None] | None = None

    def mesh(self, vertices: Any, faces: Any = None, material: Any = None, name: str = "") -> Any:
        """A mesh of the application (vertices N x 3 and faces M x 3, or a path / ``builtin:`` name
        as in walls.yaml), with a walls.yaml-style ``material`` (a ``cave.config.Material`` or a
        mapping of its keys); drawn with ``eye.draw_mesh(mesh, model)``."""
        if self._mesh_factory is None:
            raise RuntimeError("wall.mesh() needs the GL renderer: call it in gl_setup or later")
        return self._mesh_factory(vertices, faces, material, name)

    def rng(self, *streams: int) -> np.random.Generator:
        """The drawn frame's seeded generator (as ``frame.rng(*streams)``): for ``draw``."""
        return seeded_rng(self.seed, *streams)

    def set_darkening(self, object_name: str, fraction: float | None) -> None:
        if self._darkening is None:
            raise RuntimeError("set_darkening needs the GL renderer")
        self._darkening(object_name, fraction)


class WallAppHost:
    """One wall's application: payload -> AppFrame -> callbacks (see the module docstring)."""

    def __init__(self, config: Config, name: str, app: Application | None = None):
        self.config = config
        self.app = app if app is not None else load_application(config.app.name, config.app.options)
        self.context = WallContext(config, name, self.app.options)
        self.callbacks = Callbacks(self.app, log, f"wall {name}: ")
        self.ignored_payloads = 0
        self._said: set[str] = set()
        self._queued: list[Event] = []
        self._last_seq = -1
        self._last_frame = -1
        self.delivered = 0  # events handed to the application (tests)

    # ------------------------------------------------------------------ payload
    def _parse(self, number: int, frame: Frame) -> tuple[dict | None, list[Event], tuple[float, float, int] | None]:
        """(state, events, clock) of the FRAME's payload; (None, [], None) without a usable one."""
        if not frame.app:
            return None, [], None
        try:
            state, events = decode_payload(frame.app_data, self.app.name, self.app.payload_version, number)
            check_schema(state, self.app.state_schema, self.app.name, number)
            return state, events, payload_clock(frame.app_data, number)
        except PayloadError as exc:
            self.ignored_payloads += 1
            kind = str(exc).split(": ", 1)[-1][:60]
            if kind not in self._said:
                self._said.add(kind)
                log.warning("wall %s: application payload ignored: %s", self.context.name, exc)
            return None, [], None

    def _new_events(self, number: int, events: list[Event]) -> list[Event]:
        if number < self._last_frame:  # a restarted master numbers its events from 0 again
            self._last_seq = -1
        self._last_frame = number
        fresh = [e for e in events if e.seq > self._last_seq]
        if fresh:
            self._last_seq = max(e.seq for e in fresh)
        return fresh

    def skipped(self, number: int, frame: Frame) -> None:
        """A FRAME this wall will not draw: keep its events for the next frame it draws."""
        _, events, _ = self._parse(number, frame)
        self._queued.extend(self._new_events(number, events))

    def receive(self, number: int, frame: Frame) -> AppFrame:
        """The AppFrame of a FRAME the wall draws; the application's ``frame`` callback has run."""
        state, events, clock = self._parse(number, frame)
        events = self._queued + self._new_events(number, events)
        self._queued = []
        c = self.context
        if state is not None:
            c.state = state
        c.frame = number
        c.navigation = frame.navigation_matrix
        # the master's clock; without one (the built-in viewer, a payload of an older master, one
        # ignored) the FRAME's sample time, no dt, and the seed of session seed 0: still the same on every wall
        c.t, c.dt, c.seed = clock if clock is not None else (frame.sample_time, 0.0, frame_seed(0, number))
        app_frame = AppFrame(number, c.state, tuple(events), c.navigation, c.t, c.dt, c.seed)
        self.delivered += len(events)
        self.call("frame", app_frame)
        return app_frame

    # ------------------------------------------------------------------ callbacks
    def call(self, callback: str, *args: Any) -> bool:
        """Run ``app.<callback>(context, *args)``; False (logged once, counted) when it raised."""
        return self.callbacks.run(callback, self.context, *args)

    @property
    def errors(self) -> int:
        return self.callbacks.errors
