"""The screen protector: which walls show a grid because the head or the wand is too close.

A real CAVE screen is fragile (a stretched rear-projection foil, a floor's coating): a user
immersed in the image walks into it, or hits it with the wand. When any tracked point comes
within ``viewer.protect_distance`` metres of a wall's screen rectangle, that wall shows a grid
(the user sees where the screen really is). The points are the head sensor, both eyes, the
wand sensor and the wand tip (``tracking.wand_to_tip``), all taken from the FRAME, so every wall
decides from the same data with the same function: the walls always agree.

Distances are Euclidean, metres, from the point to the nearest point of the (finite) screen
rectangle, on either side of it (of a curved wall's surface section). The head counts only when the FRAME's head is valid. The FRAME
has no flag for the wand; a wand at exactly the origin with the identity orientation is what the
composer sends before any wand sample arrived (``cave.frame.compose``) and is left out. 0 turns the
protector off.
"""

from __future__ import annotations

import numpy as np

from cave.config import Config, Wall
from cave.geometry.curved import MeshSurface, cached_screen_mesh, distance_to_surface
from cave.geometry.poses import tool_position
from cave.geometry.screens import ScreenBasis
from cave.wire.protocol import Frame

#: Spacing of the protector's grid, metres on the screen.
GRID_SPACING_M = 0.2
NO_WAND = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


def tracked_points(config: Config, frame: Frame) -> dict[str, np.ndarray]:
    """The points the protector watches, by name (CAVE frame, metres)."""
    points: dict[str, np.ndarray] = {}
    if frame.head_valid:
        points["head"] = np.asarray(frame.head_pos, np.float64)
        points["left eye"] = np.asarray(frame.eye_left, np.float64)
        points["right eye"] = np.asarray(frame.eye_right, np.float64)
    if (tuple(frame.wand_pos), tuple(frame.wand_quat)) != NO_WAND:
        points["wand"] = np.asarray(frame.wand_pos, np.float64)
        tip = config.tracking.wand_to_tip
        if any(tip):
            points["wand tip"] = np.asarray(tool_position(frame.wand_pos, frame.wand_quat, tip), np.float64)
    return points


def distance_to_screen(basis: ScreenBasis, point: np.ndarray) -> float:
    """Metres from ``point`` to the nearest point of the screen rectangle."""
    rel = np.asarray(point, np.float64) - basis.pa
    x = float(np.clip(rel @ basis.right, 0.0, basis.width))
    y = float(np.clip(rel @ basis.up, 0.0, basis.height))
    nearest = basis.pa + basis.right * x + basis.up * y
    return float(np.linalg.norm(np.asarray(point, np.float64) - nearest))


def closest(config: Config, wall: Wall, frame: Frame) -> tuple[str, float] | None:
    """The watched point nearest to the wall's screen and its distance, or None (no points).
    A curved wall's screen is its surface (:func:`cave.geometry.curved.distance_to_surface`)."""
    points = tracked_points(config, frame)
    if wall.surface is not None:
        s = wall.surface
        mesh = cached_screen_mesh(s.path) if isinstance(s, MeshSurface) else None
        found = [(name, distance_to_surface(s, p, mesh)) for name, p in points.items()]
        return min(found, key=lambda nd: nd[1]) if found else None
    basis = wall.basis
    found = [(name, distance_to_screen(basis, p)) for name, p in points.items()]
    if not found:
        return None
    return min(found, key=lambda nd: nd[1])


def protecting(config: Config, wall: Wall, frame: Frame) -> bool:
    """Whether ``wall`` shows the protector grid for ``frame``."""
    limit = config.viewer.protect_distance
    if limit <= 0.0:
        return False
    near = closest(config, wall, frame)
    return near is not None and near[1] < limit
