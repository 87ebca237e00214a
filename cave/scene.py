"""The master's scene state: object poses and the wand's grab interaction (pure, no I/O).

An object's model matrix maps its (centred) mesh into the CAVE frame:
``M = T(position) @ R(orientation) @ S(scale)``. A press of wand button 0 while the wand tip is
within an object's ``grab_radius`` of its centre grabs the nearest such object: from then on
``T_object = T_wand @ (T_wand_at_grab^-1 @ T_object_at_grab)``, so the grab offset is kept; the
release leaves the object where it is.

Extremes: every finite wand pose is defined. Distances are compared without squaring far-away
coordinates (no overflow), and a grabbed object whose new pose would not be finite (a wand
near the largest float64) stays where it was; ``held`` counts such samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.config import Scene
from cave.poses import pose_matrix, quat_multiply, quat_normalize, quat_to_matrix, rotation_deg_xyz

GRAB_BUTTON = 1  # bitmask of wand button 0


@dataclass
class ObjectPose:
    name: str
    position: np.ndarray
    orientation: np.ndarray  # quaternion x, y, z, w
    scale: float
    grab_radius: float
    grabbed: bool = False
    offset_pos: np.ndarray | None = None  # object pose in the wand's frame while grabbed
    offset_quat: np.ndarray | None = None

    @property
    def model(self) -> np.ndarray:
        return pose_matrix(self.position, self.orientation, self.scale)


class SceneState:
    def __init__(self, scene: Scene):
        self.objects = [
            ObjectPose(
                o.name, np.array(o.position, float), rotation_deg_xyz(o.rotate_deg), o.scale, o.grab_radius
            )
            for o in scene.objects
        ]
        self._pressed = False
        self.held = 0  # wand samples that would have moved a grabbed object to a non-finite pose

    def idle(self, buttons: int) -> bool:
        """Whether a wand sample with these buttons would change nothing (no press, no release,
        nothing grabbed): the composer then skips the pose maths."""
        return not (buttons & GRAB_BUTTON) and not self._pressed and not any(o.grabbed for o in self.objects)

    def update_wand(self, tip, wand_pos, wand_quat, buttons: int) -> list[str]:
        """Apply the wand; returns events like ``"grab metal"`` / ``"release metal"``."""
        events = []
        pressed = bool(buttons & GRAB_BUTTON)
        wand_pos = np.asarray(wand_pos, float)
        wand_quat = quat_normalize(wand_quat)
        r_wand = quat_to_matrix(wand_quat)
        if pressed and not self._pressed:
            near = [(d, o) for o in self.objects if (d := _distance(o.position, tip)) <= o.grab_radius]
            if near:
                _, o = min(near, key=lambda x: x[0])
                o.grabbed = True
                o.offset_pos = r_wand.T @ (o.position - wand_pos)
                o.offset_quat = quat_multiply(np.concatenate([-wand_quat[:3], wand_quat[3:]]), o.orientation)
                events.append(f"grab {o.name}")
        elif not pressed and self._pressed:
            for o in self.objects:
                if o.grabbed:
                    o.grabbed = False
                    events.append(f"release {o.name}")
        self._pressed = pressed
        for o in self.objects:
            if o.grabbed:
                with np.errstate(over="ignore", invalid="ignore"):
                    position = wand_pos + r_wand @ o.offset_pos
                if not np.isfinite(position).all():
                    self.held += 1
                    continue
                o.position = position
                o.orientation = quat_normalize(quat_multiply(wand_quat, o.offset_quat))
        return events


def _distance(a, b) -> float:
    """|a - b| (m) for any finite points: inf when the difference itself overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if not np.isfinite(diff).all():
        return float("inf")
    biggest = float(np.abs(diff).max())
    return 0.0 if biggest == 0 else biggest * float(np.linalg.norm(diff / biggest))
