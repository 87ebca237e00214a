"""What a wall computes from a FRAME before drawing: frusta, visibility, classification.

For each eye the wall renders (two, or the centre eye for a mono wall): the off-axis frustum of
its screen (the last good one is kept when the eye is unusable, see
:class:`cave.geometry.projection.FrustumTracker`) and its clip planes. For each object and eye: whether
its bounding sphere touches the frustum (objects that do not are neither drawn nor classified),
and, for specular objects only, the highlight classification for that eye.

Culling has no far plane (the sides and a near plane at ``MIN_NEAR_M``, 1 mm), so nothing in
view is culled for its distance; ``EyeView.near`` / ``far`` / ``fixed_near`` are the depth range
fitted to the eye's visible bounding spheres (:func:`cave.geometry.projection.fit_depth_range`), which the
GL renderer draws with (``wall_node.gl.depth``). An object whose bounding sphere reaches within
``MIN_NEAR_M`` of an eye may be clipped there: logged once when that starts and once when it ends
(``clipped`` counts the frames per object), never per frame.

Every FRAME the decoder accepts is defined here (see :mod:`wall_node.fuzz`); ``compute``
raises nothing but :class:`SceneMismatchError` (a FRAME for another scene):

* An eye on or behind this wall's plane, non-finite, or more than ``MAX_EYE_DISTANCE`` (1e7 m)
  from the CAVE origin gets no new frustum: the wall keeps presenting from its last good one.
  Such an *episode* is logged once when it starts (which eye, why) and once when it ends (how
  many frames it lasted), never per frame; ``kept_frames`` and ``kept_episodes`` count them.
  An eye behind the plane is still classified with (every wall classifies the same eye, so
  their digests agree); an eye that is unusable for every wall (non-finite, too far) is drawn
  from the last good eye and not classified.
* An object whose model matrix is not drawable (non-finite; a 3x3 block whose stretches, its
  singular values, are not all within ``MODEL_SCALE_RANGE``: zero, rank-deficient, 1e300;
  a translation beyond ``MAX_MODEL_OFFSET_M``) is neither drawn nor classified in that FRAME
  (every wall decides the same from the FRAME alone). Logged once per episode per object.

Where the classification runs (``highlight.classify``):

* ``cpu``: here, at ``highlight.sample_points`` of every face; ``EyeView.classes`` is complete
  when ``compute`` returns, and equal on every wall for the same eye (same FRAME, same code).
  With ``compute(..., defer=True)`` the classifications wait in ``EyeView.pending`` until
  :meth:`EyeView.resolve` (the GL renderer calls it after an object's main pass, so that the
  classification runs while the rasteriser draws that pass; :attr:`WallFrame.entries` resolves
  what is left): the same classes, computed later.
* ``gpu``: the GL renderer classifies while it draws (``wall_node.gl.classify``, before READY):
  ``compute`` marks the objects it must classify in ``EyeView.gpu``. With ``coverage: visible``
  their ``classes`` stay None until the renderer drew that eye; with ``coverage: all`` compute
  fills them with the cpu pass (``EyeView.base``) and the renderer adds the faces the GPU saw
  saturate. An eye a renderer never draws (the other eye of a frame-sequential frame, the null
  renderer) keeps what compute gave.

The READY digest (:attr:`WallFrame.entries`) compares only what every wall computes alike: the
cpu classification (``cpu``), the cpu pass (``gpu`` + ``all``); a ``gpu`` + ``visible`` object has
no entry, since each wall classifies the fragments it shows (its own pixels of the face), so two
walls may differ on a face they both show near the threshold and must not be reported for it.
"""

from __future__ import annotations

import logging
import math
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from cave.config import Config, SceneObject, Wall
from cave.errors import CaveError
from cave.geometry.meshes import Mesh, load_mesh, part_spheres
from cave.geometry.projection import (
    FIXED_POINT_RATIO,
    MIN_NEAR_M,
    DepthRange,
    EyeBehindScreenError,
    EyeOnScreenError,
    FrustumResult,
    FrustumTracker,
    update_frusta,
)
from cave.model.disparity import MOVED, specular_viewpoint
from cave.model.highlight import Classification, PreparedMesh, classify, object_darkening, prepare
from cave.wire.protocol import EYE_CODES, Frame, ObjectState

log = logging.getLogger(__name__)

#: Smallest and largest stretch (singular value of the 3x3 block) of a drawable model matrix.
MODEL_SCALE_RANGE = (1e-6, 1e6)
#: A model translated farther than this (metres) from the CAVE origin along an axis is not drawn.
MAX_MODEL_OFFSET_M = 1e6


class SceneMismatchError(CaveError, ValueError):
    """A FRAME whose objects do not match this wall's scene (another config's master)."""


def model_problem(state: ObjectState) -> tuple[np.ndarray | None, float, str]:
    """(model, largest stretch, "") for a drawable model matrix, else (None, 0, why not)."""
    try:
        model = np.asarray(state.model, dtype=np.float64).reshape(4, 4)
    except (TypeError, ValueError):
        return None, 0.0, "the model is not 16 numbers"
    if not np.isfinite(model).all():
        return None, 0.0, "the model matrix is not finite"
    block, offset = model[:3, :3], model[:3, 3]
    low, high = MODEL_SCALE_RANGE
    if float(np.abs(offset).max()) > MAX_MODEL_OFFSET_M:
        return None, 0.0, f"it is {float(np.abs(offset).max()):.3g} m away (at most {MAX_MODEL_OFFSET_M:g} m)"
    if float(np.abs(block).max()) > high:
        return None, 0.0, f"its scale is beyond {high:g}"
    stretches = np.linalg.svd(block, compute_uv=False)
    if not (low <= stretches.min() and stretches.max() <= high):
        return None, 0.0, f"its scales {', '.join(f'{v:.3g}' for v in stretches)} are not all within {low:g}..{high:g}"
    return model, float(stretches.max()), ""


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
        dark = object_darkening(config.highlight.darkening, o.material.diffuse)
        items.append(SceneItem(i, o, mesh, prepared, radius, dark))
    return items


_MODEL = struct.Struct("<16d")


class Placement:
    """What follows from one object's model matrix alone, kept while the matrix stays the same
    (``key``: its 16 float64 bytes): the model check (:func:`model_problem`, with its SVD), the
    bounding sphere in the CAVE frame (centre, radius) and, once asked for, its parts' spheres."""

    def __init__(self, key: bytes | None, model: np.ndarray | None, why: str, item: SceneItem, stretch: float):
        self.key, self.model, self.why, self.item = key, model, why, item
        self.centre = np.zeros(3)
        self.centre_floats = (0.0, 0.0, 0.0)
        self.radius = 0.0
        self.finite = False  # the sphere is finite (sphere_visible: else never visible)
        self._parts: tuple[np.ndarray, np.ndarray] | None = None
        if model is not None:
            self.centre = model[:3, :3] @ np.asarray(item.centre) + model[:3, 3]
            self.centre_floats = tuple(self.centre.tolist())
            self.radius = item.radius * stretch
            self.finite = bool(np.isfinite(self.centre).all()) and math.isfinite(self.radius)

    def parts(self, found: dict[int, tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """The spheres (centres (K, 3), radii (K,)) of the mesh's connected parts, placed by the model
        (``found``: per object index, the mesh's own, found once)."""
        if self._parts is None:
            item, model = self.item, self.model
            assert model is not None
            if item.index not in found:
                found[item.index] = part_spheres(item.mesh.vertices, item.mesh.faces)
            centres, radii = found[item.index]
            self._parts = centres @ model[:3, :3].T + model[:3, 3], radii * (self.radius / item.radius)
        return self._parts


def _sphere(found: tuple[list[float], list[float], list[int]], index: int, front: float, back: float) -> None:
    """Add object ``index``'s sphere (its front and back along the view axis) unless it is behind
    the eye or undefined (fit_depth_range's rule)."""
    if math.isfinite(front) and math.isfinite(back) and back > 0.0:
        found[0].append(front)
        found[1].append(back)
        found[2].append(index)


def _depth_range(fronts: list[float], backs: list[float], seen_index: list[int], near: float, far: float,
                 min_near: float = MIN_NEAR_M) -> DepthRange:  # fmt: skip
    """The end of :func:`cave.geometry.projection.fit_depth_range`: from the seen spheres' fronts and backs."""
    if not seen_index:
        return DepthRange(near, far, (), near)
    clipped = tuple(i for i, f in zip(seen_index, fronts) if f < min_near)
    nearest, farthest = max(min(fronts), min_near), max(backs)
    lo, hi = min(near, nearest), max(far, farthest * (1.0 + 1e-3))
    return DepthRange(lo, hi, clipped, max(lo, min(nearest, farthest / FIXED_POINT_RATIO)))


@dataclass
class EyeView:
    eye: str
    position: np.ndarray
    projection: np.ndarray
    view: np.ndarray
    fresh: bool
    visible: list[bool]  # per object
    classes: list[Classification | None]  # per object; None: not specular or not visible (or not yet: gpu)
    gpu: list[bool] = field(default_factory=list)  # per object: the renderer classifies it (classify: gpu)
    base: list[Classification | None] = field(default_factory=list)  # per object: the cpu pass (gpu + all)
    pending: dict[int, Callable[[], Classification]] = field(default_factory=dict)  # deferred cpu classes
    near: float = 0.05  # m: the depth range fitted to the visible objects (cave.geometry.projection.fit_depth_range)
    far: float = 100.0  # m: (the renderer draws with no far plane where its GL reverses depth)
    fixed_near: float = 0.05  # m: the near plane where the GL's depth is fixed-point (DepthRange.fixed_near)
    specular: np.ndarray | None = None  # where the specular term is seen from, when not the eye (highlight.mode)

    def resolve(self, index: int | None = None) -> None:
        """Compute the deferred classification of object ``index`` (None: of every object) into ``classes``."""
        for i in list(self.pending) if index is None else [index]:
            make = self.pending.pop(i, None)
            if make is not None:
                self.classes[i] = make()


def entries_digest(entries: tuple[tuple[int, int, int], ...]) -> int:
    """The READY digest of :attr:`WallFrame.entries` (the CRC-32 of their repr)."""
    return zlib.crc32(repr(entries).encode())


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
            ev.resolve()
            for i, c in enumerate(ev.classes):
                if ev.gpu and ev.gpu[i]:  # only the deterministic cpu pass is compared (module docstring)
                    c = ev.base[i]
                if c is not None:
                    out.append((i, EYE_CODES[ev.eye], c.digest()))
        return tuple(out)

    @property
    def digest(self) -> int:
        return entries_digest(self.entries)

    @property
    def kept_frustum(self) -> bool:
        return not all(ev.fresh for ev in self.eyes)


class WallComputer:
    def __init__(self, config: Config, wall: Wall, scene: list[SceneItem]):
        self.config, self.wall, self.scene = config, wall, scene
        b = wall.basis
        r = config.render
        self.trackers = {eye: FrustumTracker(b.pa, b.pb, b.pc, r.near, r.far) for eye in wall.eyes}
        self.kept_frames = 0  # frames in which some eye kept its last good frustum
        self.kept_episodes = 0
        self._kept_from: int | None = None  # first frame of the open episode
        self._kept_run = 0
        self.undrawn = [0] * len(scene)  # per object: frames in which its model was not drawable
        self._undrawn_run = [0] * len(scene)
        self.clipped = [0] * len(scene)  # per object: frames in which it reached nearer than MIN_NEAR_M to an eye
        self._clipped_run = [0] * len(scene)
        self._parts: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # per object: its parts' spheres, once needed
        self._placements: list[Placement | None] = [None] * len(scene)  # per object: while its model is unchanged

    def compute(self, number: int, frame: Frame, defer: bool = False) -> WallFrame:
        """Frusta, visibility and classes for one FRAME (see the module docstring).

        ``defer``: the cpu classifications (``classify: cpu``) wait in ``EyeView.pending``.

        Per object, what follows from its model matrix alone (the model check with its SVD, the
        bounding sphere in the CAVE frame, its parts' spheres) is kept while the matrix stays
        the same, bit for bit (:class:`Placement`); both eyes' frusta and clip planes come from
        one pass (:func:`cave.geometry.projection.update_frusta`), visibility and depth ranges
        in plain floats where numpy would round alike (a 3-vector dot product), numpy where
        its BLAS rounds otherwise (products with more than one row). The results are those of
        the per-eye numpy path (``tests/unit/wall_reference.py``), bit for bit."""
        h = self.config.highlight
        lights = self.config.scene.lights
        gpu = h.classify == "gpu"
        if len(frame.objects) != len(self.scene):
            raise SceneMismatchError(
                f"FRAME has {len(frame.objects)} objects, this wall's scene has {len(self.scene)}"
            )
        bounds = [self._place(item, state, number) for item, state in zip(self.scene, frame.objects)]
        names = self.wall.eyes
        trackers = [self.trackers[eye] for eye in names]
        wanted = [_eye(frame, eye) for eye in names]
        results, planes = update_frusta(trackers, wanted)
        # per object, per eye: its bounding sphere touches the frustum (sphere_visible, all eyes at once)
        seen_by: list[list[bool]] = []
        for bound in bounds:
            if bound is None or not bound.finite:
                seen_by.append([False] * len(names))
                continue
            d = planes[:, :, :3] @ bound.centre + planes[:, :, 3]
            seen_by.append(((d >= -bound.radius).all(axis=1) & ~np.isnan(d).any(axis=1)).tolist())
        depths = self._depths(results, planes, bounds, seen_by, trackers)
        eyes, reasons = [], []
        clipped: set[int] = set()
        for k, eye in enumerate(names):
            result = results[k]
            classify_ok = result.fresh or isinstance(result.error, EyeOnScreenError | EyeBehindScreenError)
            position = wanted[k] if classify_ok else result.eye
            assert position is not None  # FrustumTracker.update always gives the eye it kept
            spec = (specular_viewpoint(h.mode, position, _eye(frame, "left"), _eye(frame, "right"), h.microdisparity)
                    if h.mode in MOVED else None)  # fmt: skip
            if not result.fresh:
                reasons.append(f"{eye} eye: {result.reason}")
            classes: list[Classification | None] = []
            pending: dict[int, Callable[[], Classification]] = {}
            visible, on_gpu, base = [], [], []
            for item, bound, seen_k in zip(self.scene, bounds, seen_by):
                seen = seen_k[k]
                visible.append(seen)
                wanted_class = seen and item.specular and classify_ok
                on_gpu.append(wanted_class and gpu)
                c = None
                if wanted_class and not (gpu and h.coverage == "visible"):
                    assert bound is not None  # wanted_class implies seen
                    make = partial(classify, item.prepared, bound.model, item.spec.material, lights,
                                   position if spec is None else spec, h.neighbour_rings, h.sample_points)  # fmt: skip
                    if defer and not gpu:
                        pending[len(classes)] = make
                    else:
                        c = make()
                classes.append(c)
                base.append(c if gpu else None)
            depth = depths[k]
            clipped.update(depth.clipped)
            eyes.append(EyeView(eye, position, result.projection, result.view, result.fresh, visible, classes,
                                on_gpu, base, pending, depth.near, depth.far, depth.fixed_near, spec))  # fmt: skip
        self._note_frusta(number, reasons)
        self._note_clipped(number, clipped)
        return WallFrame(number, frame, eyes)

    def _place(self, item: SceneItem, state: ObjectState, number: int) -> Placement | None:
        """The object's :class:`Placement` in this FRAME (the cached one while its model matrix is
        unchanged, bit for bit, and the scene item the same: an application may replace it), or
        None where the model is not drawable (logged per episode)."""
        try:
            key = _MODEL.pack(*state.model)
        except (struct.error, TypeError):
            key = None  # not 16 numbers: model_problem says why
        cached = self._placements[item.index]
        if key is None or cached is None or cached.key != key or cached.item is not item:  # moved, or replaced
            model, stretch, why = model_problem(state)
            cached = Placement(key, model, why, item, stretch)
            if key is not None:
                self._placements[item.index] = cached
        self._note_object(item, number, cached.why)
        return cached if cached.model is not None else None

    def _depths(self, results: list[FrustumResult], planes: np.ndarray, bounds: list[Placement | None],
                seen_by: list[list[bool]], trackers: list[FrustumTracker]) -> list[DepthRange]:  # fmt: skip
        """Per eye, ``fit_depth_range`` of the spheres of the objects it sees (``planes``: the eyes'
        clip planes): each object's bounding sphere, or where that reaches nearer than ``near``
        (ten beads on a circle around the viewer), the spheres of its connected parts in view
        (:func:`cave.geometry.meshes.part_spheres`, found once a mesh, placed once a model), for
        all the eyes that need them in one product. A 3-vector dot product in plain floats
        (numpy sums it left to right), several rows in numpy (its BLAS rounds them otherwise)."""
        n = len(results)
        axes = [r.view[2, :3].tolist() for r in results]
        eyes = [r.eye.tolist() for r in results if r.eye is not None]
        assert len(eyes) == n  # FrustumTracker.update always gives the eye
        found: list[tuple[list[float], list[float], list[int]]] = [([], [], []) for _ in range(n)]
        for i, (bound, seen) in enumerate(zip(bounds, seen_by)):
            if bound is None or not any(seen):
                continue
            c0, c1, c2 = bound.centre_floats
            radius = bound.radius
            need: list[int] = []  # the eyes that take the parts' spheres
            for k in range(n):
                if seen[k]:
                    (a0, a1, a2), (e0, e1, e2) = axes[k], eyes[k]
                    ahead = -((c0 - e0) * a0 + (c1 - e1) * a1 + (c2 - e2) * a2)
                    if ahead - radius < trackers[k].near and bound.item.radius > 0.0:
                        need.append(k)
                    else:
                        _sphere(found[k], i, ahead - radius, ahead + radius)
            if not need:
                continue
            centres, radii = bound.parts(self._parts)
            sel = planes[need]
            inside = ((centres @ sel[:, :, :3].transpose(0, 2, 1) + sel[:, None, :, 3]) >= -radii[:, None]).all(axis=2)
            diffs = centres[None, :, :] - np.array([eyes[k] for k in need])[:, None, :]
            if all(axes[k] == axes[need[0]] for k in need):
                aheads = (-(diffs @ np.array(axes[need[0]]))).tolist()
            else:
                aheads = [(-(diffs[j] @ np.array(axes[k]))).tolist() for j, k in enumerate(need)]
            rows, radii_l = centres.tolist(), radii.tolist()
            for j, (k, ins) in enumerate(zip(need, inside.tolist())):
                picked = [q for q, v in enumerate(ins) if v]
                if len(picked) == 1:  # one row: numpy's product is the plain dot product
                    (r0, r1, r2), (a0, a1, a2), (e0, e1, e2) = rows[picked[0]], axes[k], eyes[k]
                    ahead = -((r0 - e0) * a0 + (r1 - e1) * a1 + (r2 - e2) * a2)
                    _sphere(found[k], i, ahead - radii_l[picked[0]], ahead + radii_l[picked[0]])
                    continue
                fronts, backs = [], []
                for q in picked:
                    front, back = aheads[j][q] - radii_l[q], aheads[j][q] + radii_l[q]
                    if math.isfinite(front) and math.isfinite(back) and back > 0.0:
                        fronts.append(front)
                        backs.append(back)
                if fronts:
                    found[k][0].append(min(fronts))
                    found[k][1].append(max(backs))
                    found[k][2].append(i)
        return [_depth_range(*f, t.near, t.far) for f, t in zip(found, trackers)]

    def _note_frusta(self, number: int, reasons: list[str]) -> None:
        """Log a kept-frustum episode once when it starts and once when it ends."""
        name = self.wall.name
        if reasons:
            self.kept_frames += 1
            self._kept_run += 1
            if self._kept_from is None:
                self._kept_from = number
                self.kept_episodes += 1
                log.warning("wall %s: from frame %d, %s; keeping the last good frustum", name, number,
                            "; ".join(reasons))  # fmt: skip
        elif self._kept_from is not None:
            log.info("wall %s: new frusta again at frame %d after %d frames on the last good one",
                     name, number, self._kept_run)  # fmt: skip
            self._kept_from, self._kept_run = None, 0

    def _note_clipped(self, number: int, clipped: set[int]) -> None:
        """Log once when an object starts reaching nearer than ``MIN_NEAR_M`` to an eye, once when it stops."""
        for item in self.scene:
            i = item.index
            if i in clipped:
                self.clipped[i] += 1
                self._clipped_run[i] += 1
                if self._clipped_run[i] == 1:
                    log.warning("wall %s: from frame %d, object '%s' reaches within %g m of an eye (the nearest "
                                "the near plane comes); its nearest part may be clipped", self.wall.name, number,
                                item.spec.name, MIN_NEAR_M)  # fmt: skip
            elif self._clipped_run[i]:
                log.info("wall %s: object '%s' clear of the near plane again at frame %d after %d frames",
                         self.wall.name, item.spec.name, number, self._clipped_run[i])  # fmt: skip
                self._clipped_run[i] = 0

    def _note_object(self, item: SceneItem, number: int, why: str) -> None:
        i = item.index
        if why:
            self.undrawn[i] += 1
            self._undrawn_run[i] += 1
            if self._undrawn_run[i] == 1:
                log.warning("wall %s: from frame %d, object '%s' is not drawn: %s", self.wall.name, number,
                            item.spec.name, why)  # fmt: skip
        elif self._undrawn_run[i]:
            log.info("wall %s: object '%s' drawn again at frame %d after %d frames", self.wall.name,
                     item.spec.name, number, self._undrawn_run[i])  # fmt: skip
            self._undrawn_run[i] = 0


def _eye(frame: Frame, which: str) -> np.ndarray:
    """The FRAME's eye position (the centre eye halfway, computed so that it cannot overflow)."""
    left = np.asarray(frame.eye_left, dtype=np.float64)
    right = np.asarray(frame.eye_right, dtype=np.float64)
    if which == "left":
        return left
    if which == "right":
        return right
    return 0.5 * left + 0.5 * right
