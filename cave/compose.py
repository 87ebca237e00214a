"""Frame composition: tracker samples -> the FRAME state (pure: no sockets, no clocks).

Used by the master every frame and by ``cave render`` for a single frame.

* :meth:`FrameComposer.update` takes *every* sample, in order: a wand sample applies the grab
  interaction (wand -> tip via ``tracking.wand_to_tip``), a head sample advances omega and the
  eye-switch state of every object (:mod:`cave.switching`) on the sample's own time. So the
  switching depends only on the sample stream, never on when frames happen to be drawn.
* :meth:`FrameComposer.compose` reads the newest state: head pose -> eyes (``viewer``), object
  poses, switch states (the data lock: one consistent state per frame).
"""

from __future__ import annotations

import math

from cave.config import Config
from cave.poses import eye_positions, gaze_direction, tool_position
from cave.protocol import Frame, ObjectState
from cave.samples import TrackerSample
from cave.scene import SceneState
from cave.switching import EyeSwitch

DEFAULT_HEAD = TrackerSample(0.0, "head", (0.0, 1.65, 0.5), (0.0, 0.0, 0.0, 1.0))


class FrameComposer:
    def __init__(self, config: Config):
        self.config = config
        h = config.highlight
        self.scene = SceneState(config.scene)
        self.switches = [
            EyeSwitch(
                h.threshold_omega, h.switch_step, h.omega_min_dt, h.hysteresis, h.whole_steps, h.omega_tau
            )
            for _ in config.scene.objects
        ]
        self.latest: dict[str, TrackerSample] = {}
        self._last_head_t = -math.inf
        self.switch_events: list[dict] = []
        self.interaction_events: list[str] = []

    def update(self, sample: TrackerSample) -> None:
        """Latch the sample and advance the interaction or the eye-switch state with it."""
        self.latest[sample.sensor] = sample
        v, t = self.config.viewer, self.config.tracking
        if sample.sensor == "wand":
            tip = tool_position(sample.pos, sample.quat, t.wand_to_tip)
            self.interaction_events += self.scene.update_wand(tip, sample.pos, sample.quat, sample.buttons)
        elif sample.sensor == "head" and sample.t > self._last_head_t:
            self._last_head_t = sample.t
            centre = eye_positions(sample.pos, sample.quat, v.eye_separation, v.head_to_eyes)["centre"]
            gaze = gaze_direction(sample.quat)
            for pose, switch in zip(self.scene.objects, self.switches):
                before = switch.state.suppressed
                state = switch.update(sample.t, centre, gaze, pose.position)
                if state.suppressed != before:
                    self.switch_events.append(
                        {"t": sample.t, "object": pose.name, "suppressed": state.suppressed}
                    )

    def compose(self, number: int) -> Frame:
        v = self.config.viewer
        head = self.latest.get("head")
        valid = head is not None
        head = head or DEFAULT_HEAD
        eyes = eye_positions(head.pos, head.quat, v.eye_separation, v.head_to_eyes)
        objects = tuple(
            ObjectState(
                tuple(pose.model.ravel().tolist()), st.suppressed, st.switching, pose.grabbed, st.omega
            )
            for pose, st in ((p, sw.state) for p, sw in zip(self.scene.objects, self.switches))
        )
        w = self.latest.get("wand") or TrackerSample(head.t, "wand", (0.0, 0.0, 0.0))
        return Frame(
            head.t, head.pos, head.quat, tuple(eyes["left"].tolist()), tuple(eyes["right"].tolist()),
            w.pos, w.quat, w.buttons, number % 2, valid, objects,
        )  # fmt: skip
