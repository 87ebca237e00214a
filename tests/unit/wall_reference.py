"""The wall's per-frame path as it was before the fast path (issue 23): the reference the tests hold it to.

:class:`ReferenceComputer` is :class:`wall_node.compute.WallComputer` with ``compute`` as it was:
per eye, ``FrustumTracker.update`` (numpy's :func:`cave.geometry.projection.off_axis_basis`),
``frustum_planes``, ``sphere_visible`` per object, the model check (an SVD) per object every
frame, and ``fit_depth_range`` over the spheres ``_depth_spheres`` gives. Tests only: the wall
runs :meth:`WallComputer.compute`, which must give the same results, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from cave.geometry.meshes import part_spheres
from cave.geometry.projection import (
    MIN_NEAR_M,
    EyeBehindScreenError,
    EyeOnScreenError,
    FrustumResult,
    fit_depth_range,
    frustum_planes,
    reversed_infinite,
    sphere_visible,
)
from cave.model.highlight import Classification, classify
from cave.wire.protocol import Frame
from wall_node.compute import EyeView, SceneMismatchError, WallComputer, WallFrame, _eye, model_problem


class ReferenceComputer(WallComputer):
    def compute(self, number: int, frame: Frame, defer: bool = False) -> WallFrame:
        """Frusta, visibility and classes for one FRAME (see the module docstring).

        ``defer``: the cpu classifications (``classify: cpu``) wait in ``EyeView.pending``."""
        h = self.config.highlight
        lights = self.config.scene.lights
        gpu = h.classify == "gpu"
        if len(frame.objects) != len(self.scene):
            raise SceneMismatchError(
                f"FRAME has {len(frame.objects)} objects, this wall's scene has {len(self.scene)}"
            )
        # (model, bounding-sphere centre, radius) in the CAVE frame, or None
        bounds: list[tuple[np.ndarray, np.ndarray, float] | None] = []
        for item, state in zip(self.scene, frame.objects):
            model, stretch, why = model_problem(state)
            self._note_object(item, number, why)
            if model is None:
                bounds.append(None)
                continue
            centre = model[:3, :3] @ np.asarray(item.centre) + model[:3, 3]
            bounds.append((model, centre, item.radius * stretch))
        eyes, reasons = [], []
        clipped: set[int] = set()
        for eye in self.wall.eyes:
            wanted = _eye(frame, eye)
            result = self.trackers[eye].update(wanted)
            classify_ok = result.fresh or isinstance(result.error, EyeOnScreenError | EyeBehindScreenError)
            position = wanted if classify_ok else result.eye
            assert position is not None  # FrustumTracker.update always gives the eye it kept
            if not result.fresh:
                reasons.append(f"{eye} eye: {result.reason}")
            # the sides and the nearest near plane, no far plane: nothing in view is culled for its distance
            planes = frustum_planes(reversed_infinite(result.projection, MIN_NEAR_M), result.view)
            classes: list[Classification | None] = []
            pending: dict[int, Callable[[], Classification]] = {}
            visible, on_gpu, base = [], [], []
            for item, bound in zip(self.scene, bounds):
                seen = bound is not None and sphere_visible(planes, bound[1], bound[2])
                visible.append(seen)
                wanted_class = seen and item.specular and classify_ok
                on_gpu.append(wanted_class and gpu)
                c = None
                if wanted_class and not (gpu and h.coverage == "visible"):
                    assert bound is not None  # wanted_class implies seen
                    make = partial(classify, item.prepared, bound[0], item.spec.material, lights, position,
                                   h.neighbour_rings, h.sample_points)  # fmt: skip
                    if defer and not gpu:
                        pending[len(classes)] = make
                    else:
                        c = make()
                classes.append(c)
                base.append(c if gpu else None)
            seen_bounds = [b if v else None for b, v in zip(bounds, visible)]
            near = self.trackers[eye].near
            depth = fit_depth_range(result.view, result.eye, self._depth_spheres(seen_bounds, result, planes, near), near,
                                    self.trackers[eye].far)  # fmt: skip
            clipped.update(depth.clipped)
            eyes.append(EyeView(eye, position, result.projection, result.view, result.fresh, visible, classes,
                                on_gpu, base, pending, depth.near, depth.far, depth.fixed_near))  # fmt: skip
        self._note_frusta(number, reasons)
        self._note_clipped(number, clipped)
        return WallFrame(number, frame, eyes)

    def _depth_spheres(self, bounds: list, result: FrustumResult, planes: np.ndarray, near: float) -> list:
        """Each seen object's bounding sphere for the depth range, or, where that one sphere reaches
        nearer than ``near`` (ten beads on a circle around the viewer), the spheres of those
        connected parts of its mesh that are in view (:func:`cave.geometry.meshes.part_spheres`,
        found once a mesh; ``planes``: the eye's frustum, :func:`frustum_planes`)."""
        axis = np.asarray(result.view, dtype=np.float64)[2, :3]
        eye = np.asarray(result.eye, dtype=np.float64).reshape(3)
        out: list = []
        for item, bound in zip(self.scene, bounds):
            if bound is None:
                out.append(None)
                continue
            model, centre, radius = bound
            with np.errstate(over="ignore", invalid="ignore"):
                front = -float((centre - eye) @ axis) - radius
            if not front < near or item.radius <= 0.0:
                out.append((centre, radius))
                continue
            if item.index not in self._parts:
                self._parts[item.index] = part_spheres(item.mesh.vertices, item.mesh.faces)
            centres, radii = self._parts[item.index]
            centres, radii = centres @ model[:3, :3].T + model[:3, 3], radii * (radius / item.radius)
            with np.errstate(over="ignore", invalid="ignore"):
                inside = ((centres @ planes[:, :3].T + planes[:, 3]) >= -radii[:, None]).all(axis=1)
            out.append((centres[inside], radii[inside]) if inside.any() else None)
        return out
