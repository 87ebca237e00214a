"""Frame composition: tracker samples -> the FRAME state (pure: no sockets, no clocks).

Used by the master every frame and by ``cave render`` for a single frame.

* :meth:`FrameComposer.update` takes *every* sample, in order: a wand sample first moves the
  navigation (``navigation``, a :class:`cave.frame.navigation.Navigator`: world -> CAVE, on the
  sample's time), then applies the grab interaction (wand -> tip via ``tracking.wand_to_tip``)
  under it; a head sample advances omega and the eye-switch state of every object
  (:mod:`cave.model.switching`) on the sample's own time, from the objects' CAVE-frame positions (so
  flying past an object changes omega as moving it does). So the switching depends only on the
  sample stream, never on when frames happen to be drawn.
* :meth:`FrameComposer.compose` reads the newest state: head pose -> eyes (``viewer``), object
  poses (``N @ model_world``: the FRAME's model matrices map to the CAVE frame), switch states,
  and ``Frame.navigation`` = ``N`` (the data lock: one consistent state per frame). An
  application moves the world with ``composer.navigation.set(matrix)``.

Extra viewers (``viewers:`` in walls.yaml, docs/viewers.md): each has its own
:class:`~cave.model.switching.EyeSwitch` per object. A tracked one (``sensor: viewer2``) is advanced by
the samples of its sensor, on their own sample time, with its own eyes and line of sight; a
fixed one (``sensor: ""``, an audience head at ``position`` / ``rotate_deg``) on the head
sensor's sample time, so its omega comes from the objects' motion (grab, navigation) relative
to its fixed eye midpoint. Both use the objects' CAVE-frame positions, as the main viewer's does.
:meth:`FrameComposer.compose` fills ``Frame.viewers`` (one :class:`~cave.wire.protocol.ViewerState`
per extra viewer, in the config's order); the FRAME's own eyes and object states stay the
head-tracked viewer's, so a config without ``viewers:`` composes exactly the FRAMEs it did
before. Samples of sensors that no viewer names, other than head and wand, are still dropped.

Every finite sample is defined here, however absurd (a head 1e17 m away, a wand near the
largest float64, a quaternion of length 1e-300 or 1e300, which is normalised): the FRAME
composed from it always encodes and decodes. A sample with a non-finite value or a zero
quaternion is not used and is counted in ``rejected``.

Head outside the CAVE (:mod:`cave.geometry.outside`): a head sample whose head is beyond the walls'
extent by more than ``viewer.outside_margin``, or whose head or eyes are on or behind a wall's
plane, starts an *episode*; its first sample adds one :class:`OutsideEvent` (``kind
"outside"``: which wall, how far, the position), and the first sample back inside (with 1 cm
of hysteresis) adds one more (``kind "back"``, with the episode's length and sample count).
The walls meanwhile keep presenting from their last good frusta. The master takes the new
events with :meth:`FrameComposer.take_outside_events`.

Sample time that jumps back (a log that starts again at 0 s after 1000 s, a tracker restarted):
a head sample more than :data:`cave.model.switching.CLOCK_RESTART_S` older than the newest restarts
the head clock and every eye switch (the main viewer's and the fixed viewers'; a tracked
viewer's on its own sensor's jump) with one warning and counts it in ``clock_restarts``; a
smaller step back is an out-of-order sample and does not move the switches.

Memory is bounded: ``switch_events`` (a list of the newest ``EVENTS_KEPT`` eye-switch
changes), ``interaction_events`` (a deque the master drains every frame: grab and navigation
events) and the outside
events keep at most ``EVENTS_KEPT`` entries each; ``switch_event_count`` counts them all.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import asdict, dataclass, replace

from cave.config import Config, ExtraViewer
from cave.frame.navigation import Navigator
from cave.frame.scene import SceneState
from cave.geometry.outside import Location, constraints, describe, is_outside, locate
from cave.geometry.poses import (
    Vec3,
    eye_positions,
    head_frame,
    quat_normalize,
    rotation_deg_xyz,
    tool_position,
)
from cave.geometry.projection import MIN_EYE_DISTANCE
from cave.geometry.samples import TrackerSample
from cave.model.disparity import suppresses
from cave.model.switching import CLOCK_RESTART_S, EyeSwitch
from cave.wire.protocol import IDENTITY, Frame, ObjectState, ViewerObject, ViewerState

DEFAULT_HEAD = TrackerSample(0.0, "head", (0.0, 1.65, 0.5), (0.0, 0.0, 0.0, 1.0))
#: The most events of each kind the composer holds (the oldest are dropped first).
EVENTS_KEPT = 1000
#: How far (m) a head must come back inside before its episode outside ends.
OUTSIDE_HYSTERESIS_M = 0.01
log = logging.getLogger("cave.compose")


@dataclass(frozen=True)
class OutsideEvent:
    """The head left the usable inside of the CAVE (``kind="outside"``) or came back (``"back"``)."""

    t: float  # sample time, s
    kind: str  # "outside" or "back"
    wall: str  # the wall it was behind / on the plane of / past the edge of
    distance: float  # m beyond that wall's plane or edge when it left (0 for "back")
    position: tuple[float, float, float]  # head position, m (CAVE frame)
    text: str  # one line for the log
    samples: int = 0  # "back": head samples in the episode
    duration: float = 0.0  # "back": sample time from leaving to coming back, s

    def as_dict(self) -> dict:
        return asdict(self)


class ViewerTrack:
    """One extra viewer's eye-switch state: a switch per object, its newest head sample."""

    def __init__(self, spec: ExtraViewer, switches: list[EyeSwitch]):
        self.spec = spec
        self.switches = switches
        self.fixed = not spec.sensor
        # the fixed head (and a tracked viewer's pose until its first sample), a unit quaternion
        qx, qy, qz, qw = (float(v) for v in rotation_deg_xyz(spec.rotate_deg))
        self.rest = TrackerSample(0.0, spec.sensor or spec.name, _vec(spec.position), (qx, qy, qz, qw))
        self.sample: TrackerSample | None = None  # newest sample of its sensor (tracked viewers)
        self.last_t = -math.inf
        self.updates = 0  # samples that advanced its switches

    def head(self) -> TrackerSample:
        return self.sample if self.sample is not None else self.rest

    def advance(self, t: float, head: TrackerSample, positions) -> None:
        """Every object's switch to sample time ``t`` from ``head``'s eyes (``positions``: CAVE frame)."""
        if t < self.last_t - CLOCK_RESTART_S and not self.fixed:  # its sensor's clock restarted
            log.warning("viewer %s: sample time jumped back from %.6g s to %.6g s; its eye switches restart",
                        self.spec.name, self.last_t, t)  # fmt: skip
            self.restart()
        if not t > self.last_t:
            return
        self.last_t = t
        self.updates += 1
        _, _, centre, gaze = head_frame(head.pos, head.quat, self.spec.eye_separation, self.spec.head_to_eyes)
        for switch, position in zip(self.switches, positions):
            switch.update(t, centre, gaze, position)

    def restart(self) -> None:
        """Its switches and its clock start afresh (see :meth:`cave.model.switching.EyeSwitch.restart`)."""
        self.last_t = -math.inf
        for switch in self.switches:
            switch.restart()

    def state(self, objects: int) -> ViewerState:
        head = self.head()
        eyes = eye_positions(head.pos, head.quat, self.spec.eye_separation, self.spec.head_to_eyes)
        states = tuple(ViewerObject(sw.state.suppressed, sw.state.switching, sw.state.omega)
                       for sw in self.switches[:objects])  # fmt: skip
        valid = self.fixed or self.sample is not None
        return ViewerState(self.spec.name, _vec(eyes["left"]), _vec(eyes["right"]), valid, states)


def _vec(v) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


class FrameComposer:
    def __init__(self, config: Config):
        self.config = config
        h = config.highlight
        self.scene = SceneState(config.scene)
        self.navigation = Navigator(config.navigation, config.tracking.wand_to_tip)  # world -> CAVE
        suppress = suppresses(h.mode)  # only the paper's mode draws an eye without the highlight
        self.switches = [
            EyeSwitch(
                h.threshold_omega, h.switch_step, h.omega_min_dt, h.hysteresis, h.whole_steps, h.omega_tau, suppress
            )
            for _ in config.scene.objects
        ]
        # extra viewers (walls.yaml viewers:), each with its own switch per object
        self.viewers = [
            ViewerTrack(spec, [EyeSwitch(h.threshold_omega, h.switch_step, h.omega_min_dt, h.hysteresis,
                                         h.whole_steps, h.omega_tau, suppress) for _ in config.scene.objects])
            for spec in config.viewers
        ]  # fmt: skip
        self._viewer_sensors = {v.spec.sensor for v in self.viewers if v.spec.sensor}
        self.latest: dict[str, TrackerSample] = {}
        self._last_head_t = -math.inf
        self._switch_events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self.switch_event_count = 0
        self.interaction_events: deque[str] = deque(maxlen=EVENTS_KEPT)
        self.rejected = 0  # samples not used: they break an invariant
        self.clock_restarts = 0  # head sample times that jumped back by more than CLOCK_RESTART_S
        self._cave = constraints([(w.name, w.basis) for w in config.walls])
        self._outside_events: deque[OutsideEvent] = deque(maxlen=EVENTS_KEPT)
        self.outside: OutsideEvent | None = None  # the open episode's first event, if any
        self._outside_samples = 0
        self.outside_episodes = 0

    @property
    def switch_events(self) -> list[dict]:
        """The newest ``EVENTS_KEPT`` eye-switch changes, oldest first (``t``, ``object``, ``suppressed``)."""
        return list(self._switch_events)

    def take_outside_events(self) -> list[OutsideEvent]:
        """The outside/back events since the last call (oldest first), and forget them."""
        events = list(self._outside_events)
        self._outside_events.clear()
        return events

    def update(self, sample: TrackerSample) -> bool:
        """Latch the sample and advance the interaction or the eye-switch state with it.

        Returns False (and counts it in ``rejected``) for a non-finite sample or a zero quaternion.
        """
        usable = _usable(sample)
        if usable is None:
            self.rejected += 1
            return False
        sample = usable
        if sample.sensor not in ("head", "wand"):
            if sample.sensor in self._viewer_sensors:  # an extra viewer's head
                self.latest[sample.sensor] = sample
                self._advance_viewers(sample)
            return True  # other stations (markers, props) are not part of the FRAME: not kept
        self.latest[sample.sensor] = sample
        v, t = self.config.viewer, self.config.tracking
        nav = self.navigation
        if sample.sensor == "wand":
            if nav.active:
                self.interaction_events.extend(
                    nav.update_wand(sample.t, sample.pos, sample.quat, sample.buttons, sample.axes)
                )
            if not self.scene.idle(sample.buttons):
                tip = tool_position(sample.pos, sample.quat, t.wand_to_tip)
                self.interaction_events.extend(
                    self.scene.update_wand(tip, sample.pos, sample.quat, sample.buttons, nav.similarity)
                )
        elif sample.sensor == "head" and sample.t < self._last_head_t - CLOCK_RESTART_S:
            log.warning("head sample time jumped back from %.6g s to %.6g s (a log that starts again, a tracker "
                        "restarted): every eye switch restarts its clock", self._last_head_t, sample.t)  # fmt: skip
            self.clock_restarts += 1
            self._last_head_t = -math.inf
            for switch in self.switches:
                switch.restart()
            for viewer in self.viewers:
                if viewer.fixed:  # on head time; a tracked viewer restarts on its own sensor's jump
                    viewer.restart()
        if sample.sensor == "head" and sample.t > self._last_head_t:
            self._last_head_t = sample.t
            if nav.active:
                nav.update_head(sample.pos)
            world = nav.similarity
            left, right, centre, gaze = head_frame(sample.pos, sample.quat, v.eye_separation, v.head_to_eyes)
            self._track_outside(sample, {"left": left, "right": right, "centre": centre})
            for i, (pose, switch) in enumerate(zip(self.scene.objects, self.switches)):
                before = switch.state.suppressed
                state = switch.update(sample.t, centre, gaze, self.scene.cave_position(i, world))
                if state.suppressed != before:
                    self._switch_events.append({"t": sample.t, "object": pose.name, "suppressed": state.suppressed})
                    self.switch_event_count += 1
        if self.viewers and (sample.sensor in self._viewer_sensors or sample.sensor == "head"):
            self._advance_viewers(sample)
        return True

    def _advance_viewers(self, sample: TrackerSample) -> None:
        """The extra viewers this sample moves: those on its sensor, and on a head sample the fixed ones."""
        positions = None
        for viewer in self.viewers:
            if viewer.spec.sensor == sample.sensor:
                viewer.sample = sample
            elif not (viewer.fixed and sample.sensor == "head"):
                continue
            if positions is None:
                world = self.navigation.similarity
                positions = [self.scene.cave_position(i, world) for i in range(len(self.scene.objects))]
            viewer.advance(sample.t, viewer.head(), positions)

    def _where(self, sample: TrackerSample, eyes: dict[str, Vec3], slack: float) -> tuple | None:
        """(wall, text, distance) when the head is out (``slack`` m of hysteresis), else None."""
        margin = max(0.0, self.config.viewer.outside_margin - slack)
        head = locate(sample.pos, self._cave)
        if is_outside(head, margin, MIN_EYE_DISTANCE + slack):
            return describe(head, "head")
        for name in ("left", "right"):
            loc = locate(eyes[name], self._cave)
            if _behind_a_plane(loc, MIN_EYE_DISTANCE + slack):
                return describe(loc, f"{name} eye")
        return None

    def _track_outside(self, sample: TrackerSample, eyes: dict[str, Vec3]) -> None:
        pos = (float(sample.pos[0]), float(sample.pos[1]), float(sample.pos[2]))
        if self.outside is None:
            where = self._where(sample, eyes, 0.0)
            if where is not None:
                wall, text, distance = where
                self.outside = OutsideEvent(sample.t, "outside", wall, distance, pos,
                                            f"{text}; walls keep their last good frusta")  # fmt: skip
                self._outside_events.append(self.outside)
                self._outside_samples = 1
                self.outside_episodes += 1
            return
        if self._where(sample, eyes, OUTSIDE_HYSTERESIS_M) is not None:
            self._outside_samples += 1
            return
        start = self.outside
        duration = sample.t - start.t
        text = (f"head back inside the CAVE at ({', '.join(f'{x:.3g}' for x in pos)}) m after "
                f"{duration:.3g} s and {self._outside_samples} samples outside (left past wall '{start.wall}')")  # fmt: skip
        self._outside_events.append(OutsideEvent(sample.t, "back", start.wall, 0.0, pos, text,
                                                 self._outside_samples, duration))  # fmt: skip
        self.outside = None

    def compose(self, number: int) -> Frame:
        v = self.config.viewer
        head = self.latest.get("head")
        valid = head is not None
        head = head or DEFAULT_HEAD
        eyes = eye_positions(head.pos, head.quat, v.eye_separation, v.head_to_eyes)
        world = self.navigation.similarity
        n = None if world.is_identity else world.matrix()
        objects = tuple(
            ObjectState(
                tuple((pose.model if n is None else n @ pose.model).ravel().tolist()), st.suppressed, st.switching,
                pose.grabbed, st.omega,
            )  # fmt: skip
            for pose, st in ((p, sw.state) for p, sw in zip(self.scene.objects, self.switches))
        )
        w = self.latest.get("wand") or TrackerSample(head.t, "wand", (0.0, 0.0, 0.0))
        return Frame(
            head.t, head.pos, head.quat, tuple(eyes["left"].tolist()), tuple(eyes["right"].tolist()),
            w.pos, w.quat, w.buttons, number % 2, valid, objects,
            navigation=IDENTITY if n is None else tuple(n.ravel().tolist()),
            viewers=tuple(viewer.state(len(objects)) for viewer in self.viewers),
        )  # fmt: skip


def _usable(sample: TrackerSample) -> TrackerSample | None:
    """The sample with a unit quaternion, or None when it has no defined meaning."""
    try:
        values = (sample.t, *sample.pos, *sample.quat, *sample.axes)
        if len(sample.pos) != 3 or len(sample.quat) != 4 or not all(math.isfinite(v) for v in values):
            return None
        norm = math.fsum(float(v) * float(v) for v in sample.quat)
        if abs(norm - 1.0) <= 1e-12:  # unit already (nearly every sample): keep its exact bits
            return sample
        qx, qy, qz, qw = (float(v) for v in quat_normalize(sample.quat))
    except (TypeError, ValueError):  # PoseError: zero or not four numbers
        return None
    return replace(sample, quat=(qx, qy, qz, qw))


def _behind_a_plane(location: Location, min_distance: float) -> bool:
    return location.min_plane_distance() < min_distance
