"""Navigation: where the world sits in the CAVE, and the wand tools that move it (pure numpy, no I/O).

The scene lives in **world** coordinates; the walls show the **CAVE frame** (metres, +y up,
origin on the floor at the centre, front wall toward -z). The navigation transform ``N`` maps
world -> CAVE, ``p_cave = N @ p_world``, and is always a rigid motion with a uniform scale:
``N = T(t) @ R(q) @ S(s)``, ``s > 0`` CAVE metres per world unit (no mirror, no shear). It is
kept as its parts (:class:`Similarity`: scale, unit quaternion, translation) and rebuilt from
them, so no amount of rounding lets it drift away from that form; every product renormalises
the quaternion. With the identity (the default) world == CAVE.

The wand tools (:class:`Navigator`, configured by walls.yaml's ``navigation`` section,
:class:`cave.config.Navigation`), driven by the wand's samples in **sample time**:

* **fly** (``mode: fly``): joystick axis 1 (-1 .. 1, +1 = pushed forward) moves the user along
  the wand's pointing direction (the wand sensor's -z axis, CAVE frame) at ``speed`` m/s at full
  deflection: the world moves the other way, ``N <- T(-speed * a1 * dt * d) @ N``. Speeds are
  CAVE metres per second, whatever the scale (at scale ``s`` the user crosses ``1/s`` world
  units per CAVE metre).
* **walk** (``mode: walk``): the same speed along the pointing direction projected onto the
  floor plane (no vertical motion; a wand pointing straight up or down does not move), and
  axis 0 (+1 = right) turns the user right at ``turn_rate`` degrees/s about the vertical axis
  through the head (the wand when no head sample came yet): the world turns the other way.
* **dead zone**: a deflection ``|a| <= dead_zone`` counts as 0; beyond it the deflection is
  rescaled to ``(|a| - dead_zone) / (1 - dead_zone)`` (continuous, full speed at 1). Axes are
  clipped to -1 .. 1; a sample without an axis reads 0.
* **grab the world** (``grab_world_button`` held): the world follows the wand rigidly,
  ``N = T_wand_now @ inv(T_wand_at_press) @ N_at_press``.
* **scale** (``scale_button`` held): raising the wand tip by ``dy`` m (CAVE frame) since the
  press multiplies the scale by ``exp(scale_rate * dy)`` about the tip's point at the press
  (that point of the world stays where it is), bounded to ``scale_min .. scale_max`` (widened
  to include the scale at the press, so nothing jumps). Grabbing the world wins over scaling.
* **reset** (a press of ``reset_button``): back to the initial transform (walls.yaml
  ``navigation.translate``, ``rotate_deg``, ``scale``); a grab or scale in progress restarts
  from there.

Buttons are bits of the samples' bitmask (bit i = button i; -1 = off); button 0 stays the object
grab (:mod:`cave.frame.scene`). The joystick travels only while neither grab nor scale is held.

Time: ``dt`` is the difference of consecutive wand sample times, clamped to ``0 .. MAX_DT`` s:
the first sample, a repeated or an older time (which never moves the clock back) give 0, a gap
in the tracking (a dropout) at most ``MAX_DT`` of travel, so nothing jumps. Extremes: every
finite input is defined; a non-finite one (which the composer never passes) is ignored and
counted in ``rejected``; a step whose result would leave the bounds (scale outside
``SCALE_BOUNDS``, a translation beyond ``MAX_TRANSLATION`` m, anything not finite) is not
applied and counted in ``held``.

Events (returned by :meth:`Navigator.update_wand`, one short line each): ``"navigation grab"``,
``"navigation release"``, ``"navigation scale 2.5"`` (at the release, the new scale),
``"navigation reset"``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from cave.config import Navigation
from cave.errors import CaveError
from cave.geometry.poses import quat_from_matrix, quat_normalize, rotation_deg_xyz
from cave.model.switching import CLOCK_RESTART_S

#: The longest sample interval (s) one step of travel uses: a longer gap travels this long.
MAX_DT = 0.1
#: The scales (CAVE metres per world unit) any navigation may have.
SCALE_BOUNDS = (1e-6, 1e6)
#: The farthest (m, each coordinate) the world's origin may be put from the CAVE's.
MAX_TRANSLATION = 1e9
#: How far (each entry) a matrix handed to :meth:`Navigator.set` may be from exactly rigid + uniform scale.
RIGID_TOLERANCE = 1e-6
UNIT_QUAT = (0.0, 0.0, 0.0, 1.0)
Vec3 = tuple[float, float, float]
Floats = Sequence[float] | np.ndarray  # three or four numbers


class NavigationError(CaveError, ValueError):
    """A navigation transform that is not finite, not rigid with a uniform scale, or out of bounds."""


class Similarity:
    """``T(trans) @ R(quat) @ S(scale)``: a rigid motion with a uniform scale > 0 (immutable).

    The parts are plain floats (``quat`` and ``trans`` are returned as arrays): the master
    updates the navigation for every wand sample, where small-array numpy calls would cost ten
    times as much.
    """

    __slots__ = ("scale", "_q", "_t", "_r")

    def __init__(self, scale: float = 1.0, quat: Floats = UNIT_QUAT, trans: Floats = (0.0, 0.0, 0.0)):
        x, y, z, w = quat
        x, y, z, w = float(x), float(y), float(z), float(w)
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if not (math.isfinite(n) and abs(n - 1.0) <= 1e-15):
            if math.isfinite(n) and 1e-150 < n < 1e150:  # not unit: divide by its length
                x, y, z, w = x / n, y / n, z / n, w / n
            else:  # tiny, huge, zero or not finite: PoseError for the last two
                x, y, z, w = (float(v) for v in quat_normalize((x, y, z, w)))
        self.scale = float(scale)
        self._q = (x, y, z, w)
        tx, ty, tz = trans
        self._t = (float(tx), float(ty), float(tz))
        self._r = (
            (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
        )

    @classmethod
    def identity(cls) -> Similarity:
        return cls()

    @classmethod
    def from_config(cls, nav: Navigation) -> Similarity:
        """The initial transform of walls.yaml's ``navigation`` section."""
        return cls(nav.scale, rotation_deg_xyz(nav.rotate_deg), nav.translate)

    @classmethod
    def from_matrix(cls, matrix) -> Similarity:
        """The similarity of a 4x4 matrix; :class:`NavigationError` says what is wrong with any other."""
        try:
            m = np.array(matrix, dtype=np.float64)
        except (TypeError, ValueError):
            raise NavigationError(f"navigation matrix: expected a 4x4 array of numbers, got {matrix!r:.80}") from None
        if m.shape == (16,):
            m = m.reshape(4, 4)
        if m.shape != (4, 4):
            raise NavigationError(f"navigation matrix: expected 4x4 (or 16 values), got shape {m.shape}")
        if not np.isfinite(m).all():
            raise NavigationError("navigation matrix: not every value is finite")
        if np.abs(m[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOLERANCE:
            raise NavigationError(f"navigation matrix: last row must be [0, 0, 0, 1], got {m[3].tolist()}")
        if np.abs(m[:3, 3]).max() > MAX_TRANSLATION:
            raise NavigationError(f"navigation matrix: translation {m[:3, 3].tolist()} beyond {MAX_TRANSLATION:g} m")
        a = m[:3, :3]
        if np.abs(a).max() > 2 * SCALE_BOUNDS[1]:
            raise NavigationError(f"navigation matrix: scale beyond {SCALE_BOUNDS[1]:g}")
        det = float(np.linalg.det(a))
        if not det > 0.0:
            raise NavigationError(f"navigation matrix: determinant {det:.3g}: mirrored or singular, not a rotation and scale")
        s = det ** (1.0 / 3.0)
        if not SCALE_BOUNDS[0] <= s <= SCALE_BOUNDS[1]:
            raise NavigationError(f"navigation matrix: scale {s:.3g} outside {SCALE_BOUNDS[0]:g} .. {SCALE_BOUNDS[1]:g}")
        r = a / s
        off = float(np.abs(r.T @ r - np.eye(3)).max())
        if off > RIGID_TOLERANCE:
            raise NavigationError(f"navigation matrix: not a rotation with a uniform scale (R^T R differs from I by {off:.3g})")
        u, _, vt = np.linalg.svd(r)  # the nearest rotation: the small error left is rounding
        return cls(s, quat_from_matrix(u @ vt), m[:3, 3])

    @property
    def quat(self) -> np.ndarray:
        """Unit quaternion ``(x, y, z, w)``."""
        return np.array(self._q)

    @property
    def trans(self) -> np.ndarray:
        """Translation, m (CAVE frame for world -> CAVE)."""
        return np.array(self._t)

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix."""
        return np.array(self._r)

    @property
    def is_identity(self) -> bool:
        return self.scale == 1.0 and self._t == (0.0, 0.0, 0.0) and self._q[:3] == (0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        s, r, t = self.scale, self._r, self._t
        return np.array([[s * r[0][0], s * r[0][1], s * r[0][2], t[0]], [s * r[1][0], s * r[1][1], s * r[1][2], t[1]],
                         [s * r[2][0], s * r[2][1], s * r[2][2], t[2]], [0.0, 0.0, 0.0, 1.0]])  # fmt: skip

    def inverse(self) -> Similarity:
        x, y, z, w = self._q
        k = -1.0 / self.scale
        rt = _transposed(self._r)
        return Similarity(1.0 / self.scale, (-x, -y, -z, w), [k * c for c in _mv(rt, self._t)])

    def __matmul__(self, other: Similarity) -> Similarity:
        """``self @ other``: apply ``other`` first."""
        s, t = self.scale, self._t
        rt = _mv(self._r, other._t)
        return Similarity(
            s * other.scale, _qmul(self._q, other._q), (t[0] + s * rt[0], t[1] + s * rt[1], t[2] + s * rt[2])
        )

    def apply(self, p: Floats) -> np.ndarray:
        """A point mapped by the transform: ``s R p + t``."""
        s, t = self.scale, self._t
        r = _mv(self._r, [float(v) for v in p])
        return np.array([s * r[0] + t[0], s * r[1] + t[1], s * r[2] + t[2]])

    def apply_inverse(self, p: Floats) -> np.ndarray:
        """A point mapped back: ``R^T (p - t) / s``."""
        t = self._t
        d = [float(p[0]) - t[0], float(p[1]) - t[1], float(p[2]) - t[2]]
        return np.array(_mv(_transposed(self._r), d)) / self.scale

    def bounded(self) -> bool:
        """Finite, scale within ``SCALE_BOUNDS`` and translation within ``MAX_TRANSLATION``."""
        return SCALE_BOUNDS[0] <= self.scale <= SCALE_BOUNDS[1] and all(
            abs(v) <= MAX_TRANSLATION for v in self._t
        ) and all(math.isfinite(v) for v in self._q)  # fmt: skip

    def __repr__(self) -> str:
        return f"Similarity(scale={self.scale!r}, quat={list(self._q)!r}, trans={list(self._t)!r})"


def _qmul(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)  # fmt: skip


def _mv(r: Sequence[Sequence[float]], v: Sequence[float]) -> tuple[float, float, float]:
    return (r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2], r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
            r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2])  # fmt: skip


def _transposed(r: Sequence[Sequence[float]]) -> tuple[tuple[float, float, float], ...]:
    return ((r[0][0], r[1][0], r[2][0]), (r[0][1], r[1][1], r[2][1]), (r[0][2], r[1][2], r[2][2]))


def dead_zone(value: float, zone: float) -> float:
    """A joystick deflection with the dead zone taken out: 0 inside ``zone``, -1 .. 1 beyond."""
    a = min(1.0, max(-1.0, float(value)))
    if abs(a) <= zone:
        return 0.0
    return math.copysign((abs(a) - zone) / (1.0 - zone), a)


def _bit(button: int) -> int:
    return 1 << button if 0 <= button < 32 else 0


class Navigator:
    """The navigation transform and the wand tools that change it (see the module docstring).

    ``tip_offset`` is the wand tip in the wand sensor's frame (m, ``tracking.wand_to_tip``): the
    point the scale tool scales about.
    """

    def __init__(self, config: Navigation | None = None, tip_offset: Sequence[float] = (0.0, 0.0, 0.0)):
        self.config = config or Navigation()
        c = self.config
        ox, oy, oz = (float(v) for v in tip_offset)
        self._tip_offset: Vec3 = (ox, oy, oz)
        self._initial = Similarity.from_config(c)
        self._nav = self._initial
        self._grab_bit, self._scale_bit, self._reset_bit = (
            _bit(c.grab_world_button), _bit(c.scale_button), _bit(c.reset_button)
        )  # fmt: skip
        self.active = c.mode != "none" or bool(self._grab_bit | self._scale_bit | self._reset_bit)
        self._last_t: float | None = None
        self._buttons = 0
        self._wand: Similarity | None = None  # the last wand pose (rigid, CAVE frame)
        self._tip: Vec3 | None = None  # the last wand tip, CAVE frame
        self._head: Vec3 | None = None  # the last head position, CAVE frame: walk turns about it
        self._grab: tuple[Similarity, Similarity] | None = None  # inv(T_wand_at_press), N_at_press
        self._scaling: tuple[Vec3, Similarity] | None = None  # tip at press, N_at_press
        self.rejected = 0  # non-finite inputs ignored
        self.held = 0  # steps not applied: their result would leave the bounds

    # -- the transform ----------------------------------------------------------------------
    @property
    def similarity(self) -> Similarity:
        """The navigation as its parts (world -> CAVE)."""
        return self._nav

    @property
    def matrix(self) -> np.ndarray:
        """4x4 world -> CAVE (a new array each time)."""
        return self._nav.matrix()

    @property
    def inverse(self) -> np.ndarray:
        """4x4 CAVE -> world."""
        return self._nav.inverse().matrix()

    @property
    def scale(self) -> float:
        """CAVE metres per world unit."""
        return self._nav.scale

    @property
    def initial(self) -> Similarity:
        return self._initial

    def as_tuple(self) -> tuple[float, ...]:
        """The matrix row-major, as ``Frame.navigation`` carries it."""
        return tuple(self._nav.matrix().ravel().tolist())

    def set(self, matrix) -> None:
        """Put the world where an application says (a 4x4 world -> CAVE matrix or its 16 values, row-major).

        Raises :class:`NavigationError` (and changes nothing) for a matrix that is not finite, not
        a rotation with a uniform positive scale (within ``RIGID_TOLERANCE``), or out of bounds. A
        grab or scale in progress goes on from the new transform.
        """
        self._put(Similarity.from_matrix(matrix))

    def reset(self) -> None:
        """Back to the initial transform."""
        self._put(self._initial)

    def restore(self, nav: Similarity) -> None:
        """Put back, exactly, a transform read from :attr:`similarity` (a grab goes on from it)."""
        self._put(nav)

    def _put(self, nav: Similarity) -> None:
        self._nav = nav
        if self._grab is not None and self._wand is not None:
            self._grab = (self._wand.inverse(), nav)
        if self._scaling is not None and self._tip is not None:
            self._scaling = (self._tip, nav)

    # -- the samples ------------------------------------------------------------------------
    def update_head(self, pos: Floats) -> None:
        """The head's position (CAVE frame, m): the walk tool turns about the vertical through it."""
        try:
            x, y, z = (float(v) for v in pos)
        except (TypeError, ValueError):
            self.rejected += 1
            return
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            self._head = (x, y, z)
        else:
            self.rejected += 1

    def update_wand(
        self, t: float, pos: Floats, quat: Floats, buttons: int = 0, axes: Floats = ()
    ) -> list[str]:
        """Apply one wand sample (CAVE frame; ``t`` in s); returns the navigation events it caused."""
        try:
            t = float(t)
            px, py, pz = (float(v) for v in pos)
            a = tuple(float(v) for v in axes)
            if not all(math.isfinite(v) for v in (t, px, py, pz, *a)):
                raise ValueError("not finite")
            wand = Similarity(1.0, quat, (px, py, pz))  # PoseError (a ValueError) for a zero or non-finite quat
        except (TypeError, ValueError):
            self.rejected += 1
            return []
        dt = self._advance(t)
        tip = _add(wand._t, _mv(wand._r, self._tip_offset))
        return self._apply(wand, tip, int(buttons), a, dt)

    def _advance(self, t: float) -> float:
        last = self._last_t
        if last is not None and t < last - CLOCK_RESTART_S:  # the clock restarted (a log that starts again)
            last = None  # this sample starts it afresh (the composer warns on the head's jump)
        if last is None or not t > last:
            self._last_t = t if last is None else last
            return 0.0
        self._last_t = t
        return min(t - last, MAX_DT)  # (t - last may overflow to inf: still MAX_DT)

    def _apply(self, wand: Similarity, tip: Vec3, buttons: int, axes: tuple[float, ...], dt: float) -> list[str]:
        events: list[str] = []
        pressed = buttons & ~self._buttons
        self._buttons = buttons
        self._wand, self._tip = wand, tip
        if pressed & self._reset_bit:
            self.reset()
            events.append("navigation reset")
        nav = self._nav
        new = nav
        if buttons & self._grab_bit:
            if self._grab is None:
                self._grab = (wand.inverse(), nav)
                events.append("navigation grab")
            else:
                new = wand @ (self._grab[0] @ self._grab[1])
        elif self._grab is not None:
            self._grab = None
            events.append("navigation release")
        if self._grab is None and buttons & self._scale_bit:
            if self._scaling is None:
                self._scaling = (tip, nav)
            else:
                new = self._scaled(tip)
        elif self._scaling is not None:
            self._scaling = None
            events.append(f"navigation scale {nav.scale:.4g}")
        if self._grab is None and self._scaling is None and dt > 0.0 and self.config.mode != "none":
            new = self._travel(nav, wand, axes, dt)
        if new is not nav:
            if new.bounded():
                self._nav = new
            else:
                self.held += 1
        return events

    def _scaled(self, tip: Vec3) -> Similarity:
        assert self._scaling is not None
        anchor, start = self._scaling
        c = self.config
        s0 = start.scale
        lo, hi = math.log(min(c.scale_min, s0)), math.log(max(c.scale_max, s0))
        dy = tip[1] - anchor[1]  # finite: both are bounded by the float range ... or inf
        target = min(hi, max(lo, math.log(s0) + c.scale_rate * dy)) if not math.isnan(dy) else math.log(s0)
        f = math.exp(target - math.log(s0))
        return Similarity(f, UNIT_QUAT, [(1.0 - f) * v for v in anchor]) @ start

    def _travel(self, nav: Similarity, wand: Similarity, axes: tuple[float, ...], dt: float) -> Similarity:
        c = self.config
        forward = dead_zone(axes[1], c.dead_zone) if len(axes) > 1 else 0.0
        r = wand._r
        d = (-r[0][2], -r[1][2], -r[2][2])  # the wand's -z axis: where it points
        new = nav
        if c.mode == "walk":
            turn = dead_zone(axes[0], c.dead_zone) if axes else 0.0
            if turn:
                cx, cy, cz = self._head if self._head is not None else wand._t
                angle = math.radians(c.turn_rate) * turn * dt  # the world turns left as the user turns right
                sin, cos = math.sin(angle), math.cos(angle)
                turned = (cos * cx + sin * cz, -sin * cx + cos * cz)  # Ry(angle) @ centre (x, z)
                about = (0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle))
                new = Similarity(1.0, about, (cx - turned[0], 0.0, cz - turned[1])) @ new
            length = math.hypot(d[0], d[2])
            if length < 1e-6:  # pointing straight up or down: nowhere to walk
                return new
            d = (d[0] / length, 0.0, d[2] / length)
        if forward:
            step = -c.speed * forward * dt
            new = Similarity(1.0, UNIT_QUAT, (step * d[0], step * d[1], step * d[2])) @ new
        return new


def _add(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])
