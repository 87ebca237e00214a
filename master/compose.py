"""Frame composition: newest samples -> the FRAME state (pure: no sockets, no clocks).

Used by the master every frame and by ``cave render`` for a single frame. Head pose -> eyes
(``viewer``); wand -> tip (``tracking.wand_to_tip``) -> grab interaction; omega and the
eye-switch state of every object (:mod:`cave.switching`), advanced only by new head samples
(on their own time stamps).
"""

from __future__ import annotations

import math

from cave.config import Config
from cave.poses import eye_positions, gaze_direction
from cave.protocol import Frame, ObjectState
from cave.samples import TrackerSample
from cave.switching import EyeSwitch
from master.scene import SceneState
from tracking.calibration import tool_position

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
        """Latch the newest sample of its sensor (the data lock)."""
        self.latest[sample.sensor] = sample

    def compose(self, number: int) -> Frame:
        v, t = self.config.viewer, self.config.tracking
        head = self.latest.get("head")
        valid = head is not None
        head = head or DEFAULT_HEAD
        eyes = eye_positions(head.pos, head.quat, v.eye_separation, v.head_to_eyes)
        wand = self.latest.get("wand")
        if wand is not None:
            tip = tool_position(wand, t.wand_to_tip)
            self.interaction_events += self.scene.update_wand(tip, wand.pos, wand.quat, wand.buttons)
        fresh = valid and head.t > self._last_head_t
        gaze = gaze_direction(head.quat)
        objects = []
        for pose, switch in zip(self.scene.objects, self.switches):
            before = switch.state
            state = switch.update(head.t, eyes["centre"], gaze, pose.position) if fresh else before
            if state.suppressed != before.suppressed:
                self.switch_events.append(
                    {"t": head.t, "frame": number, "object": pose.name, "suppressed": state.suppressed}
                )
            objects.append(
                ObjectState(
                    tuple(pose.model.ravel().tolist()),
                    state.suppressed,
                    state.switching,
                    pose.grabbed,
                    state.omega,
                )
            )
        if fresh:
            self._last_head_t = head.t
        w = wand or TrackerSample(head.t, "wand", (0.0, 0.0, 0.0))
        return Frame(
            head.t, head.pos, head.quat, tuple(eyes["left"].tolist()), tuple(eyes["right"].tolist()),
            w.pos, w.quat, w.buttons, number % 2, valid, tuple(objects),
        )  # fmt: skip
