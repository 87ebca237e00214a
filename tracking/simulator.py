"""The desktop simulator: keyboard and mouse drive the head and the wand, a tracker source like any other.

Two parts, in the style of Vrui's and VR Juggler's desktop simulators:

* :class:`SimulatorInput`, pure (no glfw): a state machine that turns key, mouse-button,
  cursor and wheel events into a head pose and a wand pose in the CAVE frame, wand buttons and
  two joystick axes. Events are plain method calls with glfw-independent names
  (:meth:`~SimulatorInput.key`, :meth:`~SimulatorInput.mouse_button`,
  :meth:`~SimulatorInput.cursor`, :meth:`~SimulatorInput.scroll`), so tests drive it without
  a window; :meth:`~SimulatorInput.samples` gives the ``head`` and ``wand`` samples at a time.
* :class:`SimulatorSource`, a :class:`tracking.sources.TrackerSource` over a glfw window: its
  own small window ("cave simulator": a top view of the walls with the head and the wand) or a
  window it is given (``cave sim`` passes its own; the callbacks already installed there keep
  being called). ``read`` processes the window's events and gives samples at ``rate`` Hz,
  stamped with ``time.monotonic()``; it can record them as a tracking log (``frame: cave``).
  Closing the window finishes the source. Registered as ``tracking.source: simulator``.

Key map (:data:`HELP` says the same to the user):

=====================================  ==================================================
W / A / S / D                          head forward / left / back / right on the floor
                                       plane, relative to the head's heading (``speed`` m/s)
Q / E, PageDown / PageUp               head down / up (``vertical_speed`` m/s)
right-mouse drag                       turn the head (yaw; pitch clamped to +-89 deg); in
                                       wand mode (Tab) it turns the wand instead
Shift + left-mouse drag                move the wand in the view plane (right / up)
mouse wheel                            wand farther (wheel up) / nearer (wheel down)
Ctrl + mouse drag                      turn the wand (yaw; pitch clamped to +-89 deg)
left / middle mouse button             wand button 0 / 1 (held while held)
1 / 2 / 3 / 4                          wand buttons 0 / 1 / 2 / 3 (held while held)
arrow keys, or J / L and I / K         joystick axis 0 (x: left -1, right +1) and axis 1
                                       (y: forward +1, back -1), +-1 while held
R                                      reset the head and the wand to the start pose
Tab                                    switch the mouse between head and wand mode
Esc                                    close the simulator's own window (own window only)
=====================================  ==================================================

Conventions: CAVE frame (metres, +y up, the front wall toward -z); quaternions ``(x, y, z, w)``;
the head and the wand look / point along their sensor's -z. The head's orientation is
``Ry(yaw) @ Rx(pitch)`` (yaw about +y, positive turns left; pitch about the head's x,
positive looks up). The wand is held in the hand: its position is an offset in the body frame
(the head's position turned by the head's yaw only, not its pitch), so it walks and turns with
the head; its orientation is ``Ry(head yaw + wand yaw) @ Rx(wand pitch)``.

Start pose: the head sensor stands where the eye midpoint (``viewer.head_to_eyes``) is at
(0, 1.65, 0) m looking toward -z; the wand is 0.2 m right, 0.5 m below and 0.4 m in front of
the head sensor, pointing toward -z. Mouse angles are ``turn_deg_per_px`` degrees per pixel,
wand drags ``wand_m_per_px`` metres per pixel, one wheel step ``wheel_m`` metres.

Time: poses integrate the held keys' velocities over sample time, so the head walks at
``speed`` m/s at any update rate (2 fps as 60); a time step ``dt <= 0`` (or not finite) does
nothing and a step above :data:`MAX_DT` (1 s) counts as ``MAX_DT``, so a stalled window never
teleports the head. A key, a button or a joystick direction pressed and released between two
samples still shows in the next one (it moves the head for that interval, at most
:data:`MAX_TAP_S`, sets its bit, or its axis), so no click is lost.

Walls: made for a CAVE (:meth:`SimulatorInput.from_config`), the head stops
:data:`WALL_MARGIN` in front of each vertical wall it walks into (within the wall's width) and
slides along it; an open side (the back of a three-wall CAVE) lets it walk out. Positions stay within bounds (head: +-100 m
across, 0.1 .. 5 m up; wand: +-2 m from the head in each body axis), so poses are always
finite and quaternions unit.
"""

from __future__ import annotations

import logging
import math
import re
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cave.config import Config, Viewer
from cave.errors import CaveError
from cave.files.problems import Problems
from cave.geometry.poses import Vec3
from cave.geometry.samples import TrackerSample, make_sample
from cave.wire.tracklog import TrackLogWriter

log = logging.getLogger("cave.tracking")

HELP = """cave simulator: the keyboard and the mouse drive the head and the wand
  W A S D          walk forward / left / back / right (relative to the head's heading, 1 m/s;
                   the walls stop the head 0.2 m before them)
  Q E, PgDn PgUp   head down / up
  right drag       turn the head (in wand mode, Tab: turn the wand)
  Shift+left drag  move the wand right / up in the view plane; wheel: farther / nearer
  Ctrl+drag        turn the wand
  left, middle     wand buttons 0, 1 (keys 1 2 3 4: buttons 0 1 2 3), held while held
  arrows, I J K L  joystick: axis 0 left/right, axis 1 forward/back (+-1 while held)
  R reset   Tab head/wand mouse mode   Esc close (the simulator's own window)"""

SHIFT, CONTROL, ALT = 1, 2, 4  # modifier bits (glfw's values)
PRESS, RELEASE, REPEAT = "press", "release", "repeat"
ACTIONS = (PRESS, RELEASE, REPEAT)
MOUSE_BUTTONS = ("left", "right", "middle")
MODES = ("head", "wand")

EYE_HEIGHT = 1.65  # m; the eye midpoint's height at the start pose
WAND_START: Vec3 = (0.2, -0.5, -0.4)  # m; wand offset from the head sensor in the body frame
PITCH_LIMIT = math.radians(89.0)  # rad
HEAD_ACROSS = 100.0  # m; |x|, |z| of the head at most
HEAD_LOW, HEAD_HIGH = 0.1, 5.0  # m; head sensor height bounds
WAND_REACH = 2.0  # m; |offset| per body axis at most
MAX_DT = 1.0  # s; a longer step counts as this (a stalled window moves the head 1 s worth at most)
MAX_TAP_S = 0.1  # s; a key pressed and released between two samples moves the head this long at most
WALL_MARGIN = 0.2  # m; the head sensor stops this far in front of a wall it walks into

#: key name -> (forward, right, up) unit velocity
MOVE_KEYS: dict[str, tuple[int, int, int]] = {
    "w": (1, 0, 0), "s": (-1, 0, 0), "d": (0, 1, 0), "a": (0, -1, 0),
    "e": (0, 0, 1), "page_up": (0, 0, 1), "q": (0, 0, -1), "page_down": (0, 0, -1),
}  # fmt: skip
#: key name -> (axis, value)
AXIS_KEYS: dict[str, tuple[int, int]] = {
    "left": (0, -1), "right": (0, 1), "j": (0, -1), "l": (0, 1),
    "up": (1, 1), "down": (1, -1), "i": (1, 1), "k": (1, -1),
}  # fmt: skip
BUTTON_KEYS = {"1": 0, "2": 1, "3": 2, "4": 3}  # key name -> wand button
MOUSE_BUTTON_BITS = {"left": 0, "middle": 1}  # mouse button -> wand button (a plain press)


class SimulatorError(CaveError, ValueError):
    """A simulator setting that cannot work (a rate or speed that is not a positive number)."""


class SimulatorDisplayError(CaveError, RuntimeError):
    """The simulator's window cannot be opened (no display, no OpenGL window)."""


def _positive(name: str, value: float, hi: float = 1e6) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (0 < value <= hi):
        raise SimulatorError(f"simulator {name} must be a number in (0, {hi:g}], got {value!r}")
    return float(value)


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def _yaw_pitch_quat(yaw: float, pitch: float) -> tuple[float, float, float, float]:
    """``Ry(yaw) @ Rx(pitch)`` as a unit quaternion (x, y, z, w)."""
    sy, cy = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    sp, cp = math.sin(0.5 * pitch), math.cos(0.5 * pitch)
    # (0, sy, 0, cy) * (sp, 0, 0, cp)
    return (cy * sp, sy * cp, 0.0 - sy * sp, cy * cp)


def _wrap(angle: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    return (a + 2.0 * math.pi if a <= 0 else a) - math.pi


@dataclass(frozen=True)
class WallStop:
    """A vertical wall the simulated head cannot walk through, on the floor plane (x, z), metres:
    the wall's lower-left corner ``origin``, its unit ``normal`` into the CAVE, its unit
    ``along`` axis (lower-left to lower-right) and its ``width``."""

    origin: tuple[float, float]
    normal: tuple[float, float]
    along: tuple[float, float]
    width: float


def wall_stops(config: Config) -> tuple[WallStop, ...]:
    """The CAVE's vertical walls (a floor or a ceiling stops nothing) as :class:`WallStop`."""
    out = []
    for w in config.walls:
        b = w.basis
        n = np.asarray(b.normal, dtype=np.float64)
        if abs(n[1]) > 0.5:
            continue  # a floor (or a ceiling)
        flat = math.hypot(n[0], n[2])
        r = np.asarray(b.right, dtype=np.float64)
        rf = math.hypot(r[0], r[2])
        if flat < 1e-9 or rf < 1e-9:
            continue
        out.append(WallStop((float(b.pa[0]), float(b.pa[2])), (float(n[0] / flat), float(n[2] / flat)),
                            (float(r[0] / rf), float(r[2] / rf)), float(b.width * rf)))  # fmt: skip
    return tuple(out)


class SimulatorInput:
    """Keyboard and mouse events -> head and wand poses, wand buttons and joystick axes (pure).

    ``head_to_eyes`` (m, the head sensor's frame) places the start pose (the eye midpoint at
    (0, :data:`EYE_HEIGHT`, 0)); ``speed`` (m/s) is the walking speed, ``vertical_speed``
    (m/s) the up/down speed. See the module docstring for the key map and the conventions.
    """

    def __init__(self, head_to_eyes: Sequence[float] = Viewer().head_to_eyes, speed: float = 1.0,
                 vertical_speed: float = 0.5, turn_deg_per_px: float = 0.25, wand_m_per_px: float = 0.002,
                 wheel_m: float = 0.05, head: str = "head", wand: str = "wand",
                 walls: Sequence[WallStop] = ()):  # fmt: skip
        hte = [float(v) for v in head_to_eyes]
        if len(hte) != 3 or not all(math.isfinite(v) and abs(v) < 1.0 for v in hte):
            raise SimulatorError(f"simulator head_to_eyes must be three numbers within 1 m, got {head_to_eyes!r}")
        self.speed = _positive("speed", speed, 100.0)
        self.vertical_speed = _positive("vertical_speed", vertical_speed, 100.0)
        self.turn = math.radians(_positive("turn_deg_per_px", turn_deg_per_px, 90.0))  # rad/px
        self.wand_step = _positive("wand_m_per_px", wand_m_per_px, 1.0)  # m/px
        self.wheel_m = _positive("wheel_m", wheel_m, 1.0)  # m per wheel step
        self.head_sensor, self.wand_sensor = str(head), str(wand)
        self.walls = tuple(walls)  # the head walks up to these and no further
        # the start pose: the eye midpoint at (0, EYE_HEIGHT, 0), looking toward -z (identity)
        self.start_head: Vec3 = (0.0 - hte[0], EYE_HEIGHT - hte[1], 0.0 - hte[2])
        self.mode = "head"  # what a right drag turns
        self._held: set[str] = set()  # keys held now
        self._since_advance: set[str] = set()  # keys pressed since the last time step
        self._since_sample: set[str] = set()  # keys pressed since the last samples()
        self._mouse_bits = 0  # wand buttons held by mouse buttons
        self._latched = 0  # wand buttons pressed since the last samples()
        self._drags: dict[str, str] = {}  # mouse button -> "turn_head" | "turn_wand" | "move_wand"
        self._cursor: tuple[float, float] | None = None
        self._t: float | None = None
        self.reset()

    @classmethod
    def from_config(cls, config: Config | None, **kwargs: Any) -> SimulatorInput:
        """The simulator for a CAVE: its viewer's ``head_to_eyes`` (the default viewer's without
        one); the head stops at its vertical walls (:func:`wall_stops`)."""
        if config is None:
            return cls(Viewer().head_to_eyes, **kwargs)
        kwargs.setdefault("walls", wall_stops(config))
        return cls(config.viewer.head_to_eyes, **kwargs)

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """The head and the wand back to the start pose (held keys and buttons stay held)."""
        self.head_pos = list(self.start_head)
        self.yaw = self.pitch = 0.0  # rad
        self.wand_offset = list(WAND_START)  # m, body frame
        self.wand_yaw = self.wand_pitch = 0.0  # rad, relative to the body

    @property
    def head_quat(self) -> tuple[float, float, float, float]:
        return _yaw_pitch_quat(self.yaw, self.pitch)

    @property
    def wand_pos(self) -> Vec3:
        ox, oy, oz = self.wand_offset
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy, hz = self.head_pos
        return (hx + c * ox + s * oz, hy + oy, hz - s * ox + c * oz)  # head + Ry(yaw) @ offset

    @property
    def wand_quat(self) -> tuple[float, float, float, float]:
        return _yaw_pitch_quat(_wrap(self.yaw + self.wand_yaw), self.wand_pitch)

    @property
    def buttons(self) -> int:
        """Wand buttons held now, or pressed since the last :meth:`samples` (bit i = button i)."""
        keys = self._held | self._since_sample
        bits = self._mouse_bits | self._latched
        for name, bit in BUTTON_KEYS.items():
            if name in keys:
                bits |= 1 << bit
        return bits

    @property
    def axes(self) -> tuple[float, float]:
        """Joystick (x, y): -1, 0 or +1 each, from the keys held or pressed since the last sample."""
        keys = self._held | self._since_sample
        out = [0.0, 0.0]
        for name, (axis, value) in AXIS_KEYS.items():
            if name in keys:
                out[axis] += value
        return (float(_clamp(out[0], -1.0, 1.0)), float(_clamp(out[1], -1.0, 1.0)))

    # ------------------------------------------------------------------ events
    def key(self, name: str, action: str, mods: int = 0) -> None:
        """A key event: ``name`` a lower-case key name ("w", "1", "tab", "page_up", "left", ...),
        ``action`` "press", "release" or "repeat"; unknown names are ignored."""
        if action not in ACTIONS:
            return
        name = str(name).lower()
        if action == PRESS:
            if name == "tab":
                self.mode = "wand" if self.mode == "head" else "head"
            elif name == "r":
                self.reset()
            self._held.add(name)
            self._since_advance.add(name)
            self._since_sample.add(name)
        elif action == RELEASE:
            self._held.discard(name)

    def mouse_button(self, button: str, action: str, mods: int = 0) -> None:
        """A mouse button ("left", "right", "middle") pressed or released, with the modifier bits
        (:data:`SHIFT`, :data:`CONTROL`) at that moment: they choose what the drag does."""
        if button not in MOUSE_BUTTONS or action not in (PRESS, RELEASE):
            return
        if action == RELEASE:
            self._drags.pop(button, None)
            if button in MOUSE_BUTTON_BITS:
                self._mouse_bits &= ~(1 << MOUSE_BUTTON_BITS[button])
            return
        if mods & CONTROL:
            self._drags[button] = "turn_wand"
        elif button == "left" and mods & SHIFT:
            self._drags[button] = "move_wand"
        elif button == "right":
            self._drags[button] = "turn_head" if self.mode == "head" else "turn_wand"
        else:  # a plain left or middle press is a wand button
            bit = 1 << MOUSE_BUTTON_BITS[button]
            self._mouse_bits |= bit
            self._latched |= bit

    def cursor(self, x: float, y: float) -> None:
        """The cursor at (x, y) window pixels (y down); a drag acts on the motion since the last one."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return
        last, self._cursor = self._cursor, (float(x), float(y))
        if last is None:
            return
        dx, dy = _clamp(x - last[0], -1e4, 1e4), _clamp(y - last[1], -1e4, 1e4)
        for what in set(self._drags.values()):
            if what == "turn_head":
                self.yaw = _wrap(self.yaw - dx * self.turn)
                self.pitch = _clamp(self.pitch - dy * self.turn, -PITCH_LIMIT, PITCH_LIMIT)
            elif what == "turn_wand":
                self.wand_yaw = _wrap(self.wand_yaw - dx * self.turn)
                self.wand_pitch = _clamp(self.wand_pitch - dy * self.turn, -PITCH_LIMIT, PITCH_LIMIT)
            elif what == "move_wand":
                o = self.wand_offset
                o[0] = _clamp(o[0] + dx * self.wand_step, -WAND_REACH, WAND_REACH)
                o[1] = _clamp(o[1] - dy * self.wand_step, -WAND_REACH, WAND_REACH)

    def scroll(self, dx: float, dy: float) -> None:
        """Wheel steps: ``dy > 0`` (wheel up) moves the wand farther, ``dy < 0`` nearer."""
        if math.isfinite(dy):
            o = self.wand_offset
            o[2] = _clamp(o[2] - _clamp(dy, -1e3, 1e3) * self.wheel_m, -WAND_REACH, WAND_REACH)

    def release_all(self) -> None:
        """Every key and mouse button up (the window lost the focus: no key stays stuck)."""
        self._held.clear()
        self._drags.clear()
        self._mouse_bits = 0

    # ------------------------------------------------------------------ time
    def advance(self, t: float) -> None:
        """Integrate the held keys' velocities up to sample time ``t`` (s)."""
        if not math.isfinite(t):
            return
        if self._t is None:
            self._t = t
            self._since_advance.clear()
            return
        dt = t - self._t
        if dt <= 0:
            return
        self._t = t
        dt = min(dt, MAX_DT)
        tapped = self._since_advance - self._held  # pressed and released since the last step
        self._since_advance.clear()
        self._move(self._held, dt)  # speeds are per second, whatever the update rate
        self._move(tapped, min(dt, MAX_TAP_S))

    def _move(self, keys: set[str], dt: float) -> None:
        """Walk (and rise) for ``dt`` seconds as the movement keys ``keys`` say; stop at the walls."""
        fwd = right = up = 0
        for name, (f, r, u) in MOVE_KEYS.items():
            if name in keys:
                fwd, right, up = fwd + f, right + r, up + u
        fwd, right, up = (int(_clamp(v, -1, 1)) for v in (fwd, right, up))
        if fwd or right:
            n = math.hypot(fwd, right)
            step = self.speed * dt / n
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            before = (self.head_pos[0], self.head_pos[2])
            # forward = Ry(yaw) @ (0, 0, -1) = (-s, 0, -c); right = Ry(yaw) @ (1, 0, 0) = (c, 0, -s)
            self.head_pos[0] = _clamp(self.head_pos[0] + step * (-s * fwd + c * right), -HEAD_ACROSS, HEAD_ACROSS)
            self.head_pos[2] = _clamp(self.head_pos[2] + step * (-c * fwd - s * right), -HEAD_ACROSS, HEAD_ACROSS)
            self._stop_at_walls(before)
        if up:
            self.head_pos[1] = _clamp(self.head_pos[1] + up * self.vertical_speed * dt, HEAD_LOW, HEAD_HIGH)

    def _stop_at_walls(self, before: tuple[float, float]) -> None:
        """Keep the head :data:`WALL_MARGIN` in front of every wall it was in front of at
        ``before`` (x, z) and walks into within the wall's width: it slides along the wall."""
        for _ in range(3):  # a corner: each push may bring the other wall's plane back in
            pushed = False
            for w in self.walls:
                was = (before[0] - w.origin[0]) * w.normal[0] + (before[1] - w.origin[1]) * w.normal[1]
                dx, dz = self.head_pos[0] - w.origin[0], self.head_pos[2] - w.origin[1]
                d = dx * w.normal[0] + dz * w.normal[1]
                along = dx * w.along[0] + dz * w.along[1]
                if was >= WALL_MARGIN - 1e-9 and d < WALL_MARGIN and -WALL_MARGIN <= along <= w.width + WALL_MARGIN:
                    self.head_pos[0] += (WALL_MARGIN - d) * w.normal[0]
                    self.head_pos[2] += (WALL_MARGIN - d) * w.normal[1]
                    pushed = True
            if not pushed:
                return

    def samples(self, t: float) -> list[TrackerSample]:
        """Advance to ``t`` and give the head and the wand samples at ``t`` (s); the wand carries
        the buttons (bitmask) and the two joystick axes."""
        self.advance(t)
        head = make_sample(t, self.head_sensor, self.head_pos, self.head_quat)
        wand = make_sample(t, self.wand_sensor, self.wand_pos, self.wand_quat, self.buttons, self.axes)
        self._since_sample.clear()
        self._latched = 0
        return [head, wand]


# ---------------------------------------------------------------------------------- the window
VERTEX_SHADER = """
#version 330
in vec2 pos;
in vec3 colour;
out vec3 v_colour;
void main() { gl_Position = vec4(pos, 0.0, 1.0); v_colour = colour; }
"""
FRAGMENT_SHADER = """
#version 330
in vec3 v_colour;
out vec4 f_colour;
void main() { f_colour = vec4(v_colour, 1.0); }
"""
CLEAR_COLOUR = (0.08, 0.08, 0.1)
WALL_COLOUR, HEAD_COLOUR, WAND_COLOUR, PRESSED_COLOUR = (0.6, 0.6, 0.65), (0.3, 0.9, 0.4), (1.0, 0.6, 0.2), (1.0, 1.0, 1.0)


def wall_outlines(config: Config | None) -> list[tuple[Vec3, Vec3]]:
    """The edges of every wall's screen rectangle (CAVE frame), for the top view."""
    out: list[tuple[Vec3, Vec3]] = []
    for w in config.walls if config is not None else ():
        pa, pb, pc = (np.asarray(v, dtype=np.float64) for v in (w.corners.lower_left, w.corners.lower_right,
                                                                   w.corners.upper_left))  # fmt: skip
        pd = pb + pc - pa
        ring = [pa, pb, pd, pc, pa]
        out += [(tuple(map(float, a)), tuple(map(float, b))) for a, b in zip(ring, ring[1:])]  # type: ignore[misc]
    return out


class TopView:
    """A top view (looking down -y, the front wall at the top): walls, head and wand as lines."""

    def __init__(self, ctx: Any, config: Config | None):
        self.ctx = ctx
        self.program = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        self.walls = wall_outlines(config)
        xs = [p[0] for e in self.walls for p in e] or [-1.5, 1.5]
        zs = [p[2] for e in self.walls for p in e] or [-1.5, 1.5]
        self.centre = (0.5 * (min(xs) + max(xs)), 0.5 * (min(zs) + max(zs)))
        self.half = 0.5 * max(max(xs) - min(xs), max(zs) - min(zs)) + 0.5  # m shown from the centre
        self.buffer = ctx.buffer(reserve=4096 * 5 * 4, dynamic=True)
        self.vao = ctx.vertex_array(self.program, [(self.buffer, "2f 3f", "pos", "colour")])

    def draw(self, size: tuple[int, int], head: TrackerSample, wand: TrackerSample) -> None:
        w, h = max(1, size[0]), max(1, size[1])
        sx, sy = min(1.0, h / w) / self.half, min(1.0, w / h) / self.half
        cx, cz = self.centre

        def at(p: Sequence[float]) -> tuple[float, float]:
            return ((p[0] - cx) * sx, -(p[2] - cz) * sy)

        lines: list[tuple[Any, Any, tuple[float, float, float]]] = [  # (point, point, colour)
            (a, b, WALL_COLOUR) for a, b in self.walls
        ]
        hp, hq = np.asarray(head.pos), head.quat
        gaze = _floor_dir(hq)
        side = np.array([-gaze[2], 0.0, gaze[0]])
        tip, left, right = hp + 0.25 * gaze, hp - 0.1 * side, hp + 0.1 * side
        lines += [(left, tip, HEAD_COLOUR), (tip, right, HEAD_COLOUR), (right, left, HEAD_COLOUR)]
        wp = np.asarray(wand.pos)
        colour = PRESSED_COLOUR if wand.buttons else WAND_COLOUR
        lines += [(wp, wp + 0.3 * _floor_dir(wand.quat, flat=False), colour),
                  (wp - (0.04, 0, 0), wp + (0.04, 0, 0), colour), (wp - (0, 0, 0.04), wp + (0, 0, 0.04), colour)]
        data = np.array([[*at(p), *c] for a, b, c in lines for p in (a, b)], dtype="f4")[:4096]
        self.ctx.clear(*CLEAR_COLOUR)
        self.ctx.viewport = (0, 0, w, h)
        self.buffer.write(data.tobytes())
        self.vao.render(self.ctx.LINES, vertices=len(data))

    def release(self) -> None:
        for thing in (self.vao, self.buffer, self.program):
            thing.release()


def _floor_dir(q: Sequence[float], flat: bool = True) -> np.ndarray:
    """A sensor's -z axis (CAVE frame); ``flat``: on the floor plane, unit (the heading)."""
    x, y, z, w = q
    d = np.array([-2 * (x * z + y * w), -2 * (y * z - x * w), -(1 - 2 * (x * x + y * y))])
    if flat:
        d[1] = 0.0
        n = float(np.linalg.norm(d))
        d = d / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])
    return d


class SimulatorSource:
    """A tracker source whose head and wand are driven by the keyboard and the mouse of a window.

    ``window``: a glfw window to attach to (its existing callbacks are chained; nothing is drawn
    in it); None opens the simulator's own window of ``size`` pixels with a top view of the walls
    of ``config``. ``poll``: ``read`` processes the glfw events (waiting for them until the next
    sample is due); False when the window's owner processes them itself (``read`` then waits out
    the time). ``record``: a tracking log path to write every sample to (``frame: cave``).
    Raises :class:`SimulatorDisplayError` when no window can be opened and :class:`SimulatorError`
    for a bad rate; OSError when the log cannot be written.
    """

    status = "running"

    def __init__(self, config: Config | None = None, rate: float = 60.0, window: Any = None,
                 record: str | None = None, poll: bool = True, size: tuple[int, int] = (480, 480),
                 sim: SimulatorInput | None = None, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):  # fmt: skip
        import glfw

        self.glfw, self.clock, self.sleep, self.poll = glfw, clock, sleep, poll
        self.period = 1.0 / _positive("rate", rate, 10000.0)  # s
        self.sim = sim or SimulatorInput.from_config(config)
        self.problems = Problems(logger=log, name="simulator")
        self.finished = False
        self.count = 0
        self.own = window is None
        self.view: TopView | None = None
        self.ctx: Any = None
        self.writer: TrackLogWriter | None = None
        self._previous: dict[str, Any] = {}
        self.keys = _glfw_keys(glfw)
        if self.own:
            window = self._open_window(config, size)
        self.window = window
        try:
            if record:
                self.writer = TrackLogWriter(record, frame="cave", source="simulator", calibrated=True,
                                             filter="none", predict_s=0.0)  # fmt: skip
        except BaseException:
            self._close_window()
            raise
        self._install()
        self._due = clock()

    def _open_window(self, config: Config | None, size: tuple[int, int]) -> Any:
        glfw = self.glfw
        ok, why = _glfw_call(glfw.init)
        if not ok:
            raise SimulatorDisplayError(f"cannot initialise GLFW for the simulator window: no display (set DISPLAY){why}")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.STEREO, False)
        glfw.window_hint(glfw.SAMPLES, 0)
        w, h = int(size[0]), int(size[1])
        window, why = _glfw_call(glfw.create_window, w, h, "cave simulator", None, None)
        if not window:
            raise SimulatorDisplayError(f"cave simulator: the display refused an OpenGL 3.3 window of {w}x{h}{why}")
        glfw.make_context_current(window)
        glfw.swap_interval(0)  # the sample clock paces the window, not the vertical blank
        try:
            import moderngl

            self.ctx = moderngl.create_context(require=330)
            self.view = TopView(self.ctx, config)
        except Exception as exc:  # no drawing, still the input
            self.problems.add(f"simulator: no top view ({str(exc)[:80]})")
            self.view = None
        return window

    # ------------------------------------------------------------------ callbacks
    def _install(self) -> None:
        glfw, w = self.glfw, self.window
        setters = {"key": glfw.set_key_callback, "mouse_button": glfw.set_mouse_button_callback,
                   "cursor": glfw.set_cursor_pos_callback, "scroll": glfw.set_scroll_callback,
                   "focus": glfw.set_window_focus_callback}  # fmt: skip
        handlers: dict[str, Callable[..., None]] = {
            "key": self._on_key, "mouse_button": self._on_mouse_button, "cursor": self._on_cursor,
            "scroll": self._on_scroll, "focus": self._on_focus,
        }  # fmt: skip
        for name, setter in setters.items():
            self._previous[name] = setter(w, self._chain(name, handlers[name]))
        self._setters = setters

    def _chain(self, name: str, handler: Callable[..., None]) -> Callable[..., None]:
        def callback(*args: Any) -> None:
            try:
                handler(*args)
            except Exception as exc:  # an event must never break the window's loop
                self.problems.add(f"simulator: {name} event failed ({type(exc).__name__}: {str(exc)[:80]})")
            previous = self._previous.get(name)
            if previous is not None:
                previous(*args)

        return callback

    def _on_key(self, window: Any, key: int, scancode: int, action: int, mods: int) -> None:
        name = self.keys.get(key)
        if name is None:
            return
        act = _glfw_action(self.glfw, action)
        if self.own and name == "escape" and act == PRESS:
            self.glfw.set_window_should_close(window, True)
        self.sim.key(name, act, mods)

    def _on_mouse_button(self, window: Any, button: int, action: int, mods: int) -> None:
        glfw = self.glfw
        name = {glfw.MOUSE_BUTTON_LEFT: "left", glfw.MOUSE_BUTTON_RIGHT: "right",
                glfw.MOUSE_BUTTON_MIDDLE: "middle"}.get(button)  # fmt: skip
        if name is not None:
            self.sim.mouse_button(name, _glfw_action(glfw, action), mods)

    def _on_cursor(self, window: Any, x: float, y: float) -> None:
        self.sim.cursor(x, y)

    def _on_scroll(self, window: Any, dx: float, dy: float) -> None:
        self.sim.scroll(dx, dy)

    def _on_focus(self, window: Any, focused: int) -> None:
        if not focused:
            self.sim.release_all()

    # ------------------------------------------------------------------ the source protocol
    def restart_clock(self) -> None:
        """Live input: nothing to restart."""

    def _pump(self, wait: float) -> None:
        if not self.poll:
            if wait > 0:
                self.sleep(wait)
            return
        if wait > 0:
            self.glfw.wait_events_timeout(wait)
        else:
            self.glfw.poll_events()

    def read(self, timeout: float) -> list[TrackerSample]:
        """The head and wand samples once the next is due within ``timeout`` s, else nothing."""
        if self.finished:
            return []
        deadline = self.clock() + max(0.0, timeout)
        self._pump(0.0)
        while True:
            if self.glfw.window_should_close(self.window):
                self.finished = True
                return []
            now = self.clock()
            if now >= self._due:
                return self._produce(now)
            wait = min(self._due, deadline) - now
            if wait <= 0:
                return []
            self._pump(wait)

    def _produce(self, now: float) -> list[TrackerSample]:
        out = self.sim.samples(now)
        self._due += self.period
        if self._due <= now:  # late (a stalled loop): the next one a period from now, no burst
            self._due = now + self.period
        self.count += len(out)
        if self.writer is not None:
            try:
                for s in out:
                    self.writer.write(s)
            except OSError as exc:
                self.problems.add(f"simulator: recording stopped ({exc})")
                self.writer.close()
                self.writer = None
        if self.view is not None:
            try:
                self.glfw.make_context_current(self.window)
                self.view.draw(self.glfw.get_framebuffer_size(self.window), out[0], out[1])
                self.glfw.swap_buffers(self.window)
            except Exception as exc:
                self.problems.add(f"simulator: top view stopped ({type(exc).__name__}: {str(exc)[:80]})")
                self.view = None
        return out

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.window is not None and not self.own:  # give the window its own callbacks back
            for name, setter in getattr(self, "_setters", {}).items():
                setter(self.window, self._previous.get(name))
        self._close_window()
        self.finished = True

    def _close_window(self) -> None:
        if not self.own or getattr(self, "window", None) is None:
            return
        if self.view is not None:
            self.view.release()
            self.view = None
        if self.ctx is not None:
            self.ctx.release()
            self.ctx = None
        self.glfw.destroy_window(self.window)
        self.window = None


_GLFW_MESSAGE = re.compile(r"^\(\d+\) b['\"](.*)['\"]$")  # pyGLFW's "(65550) b'X11: ...'"


def _glfw_call(call: Callable[..., Any], *args: Any) -> tuple[Any, str]:
    """``call(*args)`` and what glfw said about it (its warnings or error) as " (...)", one line."""
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        try:
            result = call(*args)
        except Exception as exc:  # glfw set to raise its errors
            return None, f" ({str(exc)[:160]})"
    text = "; ".join(_GLFW_MESSAGE.sub(r"\1", str(w.message)) for w in said).replace("\n", " ")[:160]
    return result, f" ({text})" if text and not result else ""


def _glfw_action(glfw: Any, action: int) -> str:
    return {glfw.PRESS: PRESS, glfw.RELEASE: RELEASE, glfw.REPEAT: REPEAT}.get(action, "")


def _glfw_keys(glfw: Any) -> dict[int, str]:
    """glfw key codes -> the key names of :class:`SimulatorInput`."""
    keys = {getattr(glfw, f"KEY_{c}"): c.lower() for c in "ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789"}
    named = ("TAB", "PAGE_UP", "PAGE_DOWN", "LEFT", "RIGHT", "UP", "DOWN", "ESCAPE", "SPACE", "ENTER")
    keys.update({getattr(glfw, f"KEY_{n}"): n.lower() for n in named})
    return keys
