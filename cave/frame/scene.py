"""The master's scene state: object poses and the wand's grab interaction (pure, no I/O).

An object's model matrix maps its (centred) mesh into the **world**:
``M = T(position) @ R(orientation) @ S(scale)`` (walls.yaml's ``position`` is the world
position). The navigation transform ``N`` (:mod:`cave.frame.navigation`, world -> CAVE) puts the world
in the CAVE frame: the object's CAVE pose is ``N @ M``; with no navigation (the identity) the
world is the CAVE frame. A press of wand button 0 while the wand tip is within an object's
``grab_radius`` (CAVE metres) of its centre in the CAVE frame grabs the nearest such object: from
then on its CAVE pose is ``T_wand @ (T_wand_at_grab^-1 @ N_at_grab @ M_at_grab)``, so the grab
offset is kept in the CAVE frame and the object stays on the wand while the world is navigated;
its world pose is that mapped back by the current ``inv(N)`` (its world scale changes when the
navigation's scale does). The release leaves the object where it is in the world.

Extremes: every finite wand pose is defined. Distances are compared without squaring far-away
coordinates (no overflow), and a grabbed object whose new pose would not be finite (a wand
near the largest float64) stays where it was; ``held`` counts such samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cave.config import Scene
from cave.frame.navigation import Similarity
from cave.geometry.poses import pose_matrix, quat_multiply, quat_normalize, quat_to_matrix, rotation_deg_xyz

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
    offset_scale: float = 1.0  # the object's scale in the CAVE frame while grabbed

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

    def update_wand(self, tip, wand_pos, wand_quat, buttons: int, navigation: Similarity | None = None) -> list[str]:
        """Apply the wand (CAVE frame) under ``navigation`` (world -> CAVE, None = the identity);
        returns events like ``"grab metal"`` / ``"release metal"``."""
        events = []
        nav = None if navigation is None or navigation.is_identity else navigation
        pressed = bool(buttons & GRAB_BUTTON)
        wand_pos = np.asarray(wand_pos, float)
        wand_quat = quat_normalize(wand_quat)
        r_wand = quat_to_matrix(wand_quat)
        if pressed and not self._pressed:
            near = [(d, o) for o in self.objects if (d := _distance(_in_cave(o.position, nav), tip)) <= o.grab_radius]
            if near:
                _, o = min(near, key=lambda x: x[0])
                o.grabbed = True
                position, orientation, o.offset_scale = _pose_in_cave(o, nav)
                o.offset_pos = r_wand.T @ (position - wand_pos)
                o.offset_quat = quat_multiply(np.concatenate([-wand_quat[:3], wand_quat[3:]]), orientation)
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
                orientation = quat_normalize(quat_multiply(wand_quat, o.offset_quat))
                if nav is not None:  # back into the world
                    with np.errstate(over="ignore", invalid="ignore"):
                        position = nav.apply_inverse(position)
                    if not np.isfinite(position).all():
                        self.held += 1
                        continue
                    orientation = quat_normalize(quat_multiply(nav.inverse().quat, orientation))
                    o.scale = o.offset_scale / nav.scale
                else:
                    o.scale = o.offset_scale
                o.position = position
                o.orientation = orientation
        return events

    def cave_position(self, index: int, navigation: Similarity | None = None) -> np.ndarray:
        """Object ``index``'s centre in the CAVE frame under ``navigation`` (world -> CAVE)."""
        nav = None if navigation is None or navigation.is_identity else navigation
        return _in_cave(self.objects[index].position, nav)


def _in_cave(position: np.ndarray, nav: Similarity | None) -> np.ndarray:
    if nav is None:
        return position
    with np.errstate(over="ignore", invalid="ignore"):
        return nav.apply(position)


def _pose_in_cave(o: ObjectPose, nav: Similarity | None) -> tuple[np.ndarray, np.ndarray, float]:
    """(position, orientation, scale) of an object in the CAVE frame."""
    if nav is None:
        return o.position, o.orientation, o.scale
    return _in_cave(o.position, nav), quat_normalize(quat_multiply(nav.quat, o.orientation)), nav.scale * o.scale


def _distance(a, b) -> float:
    """|a - b| (m) for any finite points: inf when the difference itself overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        diff = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if not np.isfinite(diff).all():
        return float("inf")
    biggest = float(np.abs(diff).max())
    return 0.0 if biggest == 0 else biggest * float(np.linalg.norm(diff / biggest))
