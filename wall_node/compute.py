"""What a wall computes from a FRAME before drawing: frusta, visibility, classification.

For each eye the wall renders (two, or the centre eye for a mono wall): the off-axis frustum of
its screen (the last good one is kept when the eye is unusable, see
:class:`cave.projection.FrustumTracker`) and its clip planes. For each object and eye: whether
its bounding sphere touches the frustum (objects that do not are neither drawn nor classified),
and, for specular objects only, the highlight classification for that eye.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from cave.config import Config, SceneObject, Wall
from cave.highlight import Classification, PreparedMesh, classify, prepare, table2_darkening
from cave.meshes import Mesh, load_mesh
from cave.projection import FrustumTracker, frustum_planes, sphere_visible
from cave.protocol import EYE_CODES, Frame


@dataclass(frozen=True)
class SceneItem:
    """One object of the scene as the wall holds it: mesh, prepared data, material."""

    index: int
    spec: SceneObject
    mesh: Mesh
    prepared: PreparedMesh
    radius: float  # bounding-sphere radius of the mesh, object units
    darkening: float  # fraction of HLS lightness removed on neighbour faces
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)  # bounding-sphere centre, object frame

    @property
    def specular(self) -> bool:
        return self.spec.material.has_specular


def load_scene(config: Config) -> list[SceneItem]:
    """Meshes loaded, centred and prepared once (raises MeshError naming the object)."""
    items = []
    for i, o in enumerate(config.scene.objects):
        mesh = load_mesh(o.mesh)
        prepared = prepare(mesh)
        if o.material.has_specular:
            prepared.warm(config.highlight.sample_points)
        _, radius = mesh.bounding_sphere
        dark = config.highlight.darkening
        items.append(
            SceneItem(
                i, o, mesh, prepared, radius, table2_darkening(o.material.diffuse) if dark is None else dark
            )
        )
    return items


@dataclass
class EyeView:
    eye: str
    position: np.ndarray
    projection: np.ndarray
    view: np.ndarray
    fresh: bool
    visible: list[bool]  # per object
    classes: list[Classification | None]  # per object; None: not specular or not visible


@dataclass
class WallFrame:
    number: int
    frame: Frame
    eyes: list[EyeView]
    received_t: float = 0.0  # when the wall received the FRAME (its monotonic clock)
    sent_t: float = 0.0  # when the master sent it (the master's monotonic clock)

    @property
    def entries(self) -> tuple[tuple[int, int, int], ...]:
        """(object, eye code, classification digest) for every classification made."""
        out = []
        for ev in self.eyes:
            for i, c in enumerate(ev.classes):
                if c is not None:
                    out.append((i, EYE_CODES[ev.eye], c.digest()))
        return tuple(out)

    @property
    def digest(self) -> int:
        return zlib.crc32(repr(self.entries).encode())

    @property
    def kept_frustum(self) -> bool:
        return not all(ev.fresh for ev in self.eyes)


class WallComputer:
    def __init__(self, config: Config, wall: Wall, scene: list[SceneItem]):
        self.config, self.wall, self.scene = config, wall, scene
        b = wall.basis
        r = config.render
        self.trackers = {eye: FrustumTracker(b.pa, b.pb, b.pc, r.near, r.far) for eye in wall.eyes}

    def compute(self, number: int, frame: Frame) -> WallFrame:
        h = self.config.highlight
        lights = self.config.scene.lights
        if len(frame.objects) != len(self.scene):
            raise ValueError(
                f"FRAME has {len(frame.objects)} objects, this wall's scene has {len(self.scene)}"
            )
        bounds = []  # (model, bounding-sphere centre, radius) in the CAVE frame, once per frame
        for item, state in zip(self.scene, frame.objects):
            model = state.matrix
            centre = model[:3, :3] @ np.asarray(item.centre) + model[:3, 3]
            scale = float(np.linalg.norm(model[:3, :3], axis=0).max())  # the largest axis scale
            bounds.append((model, centre, item.radius * scale))
        eyes = []
        for eye in self.wall.eyes:
            position = frame.eye(eye)
            result = self.trackers[eye].update(position)
            planes = frustum_planes(result.projection, result.view)
            visible, classes = [], []
            for item, (model, centre, radius) in zip(self.scene, bounds):
                seen = sphere_visible(planes, centre, radius)
                visible.append(seen)
                if seen and item.specular:
                    classes.append(classify(item.prepared, model, item.spec.material, lights, position,
                                            h.neighbour_rings, h.sample_points))  # fmt: skip
                else:
                    classes.append(None)
            eyes.append(
                EyeView(eye, position, result.projection, result.view, result.fresh, visible, classes)
            )
        return WallFrame(number, frame, eyes)
