"""What happens to a wall's eye images between rendering and the output: protector, crosstalk.

:class:`EyePost` runs after the eyes are drawn and before the output shows them:

1. the **screen protector** (``cave.frame.protector``): while the head or the wand is within
   ``viewer.protect_distance`` of this wall's screen, a grid in CAVE metres (the same grid as
   ``cave pattern --kind grid``, ``cave.projectors.patterns.grid_mask``) is drawn over each eye's image,
   in place. Each pixel's screen point comes from ray-casting the corners of the eye's frustum
   onto the wall's plane, so the grid is right for any frustum whose image lies on the screen
   (a whole wall, or one output's region of it), and lines continue across seams;
2. **crosstalk compensation** (``wall_node.gl.crosstalk``) when the wall's ``crosstalk`` is not
   ``[0, 0]`` and the wall shows two eyes.

With both off (the defaults) it hands the targets through untouched and costs nothing.
Changes of the protector's state are logged once each.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping

import moderngl
import numpy as np

from cave.config import Config, StereoMode, Wall
from cave.frame import protector
from cave.projectors import homography
from cave.projectors.patterns import MAJOR_PX
from wall_node.compute import WallFrame
from wall_node.gl.context import uniform
from wall_node.gl.crosstalk import VERTEX, CrosstalkPass
from wall_node.gl.targets import OffscreenTarget

log = logging.getLogger("cave.wall")
GRID_COLOUR = (1.0, 0.45, 0.1)  # display RGB of the protector's lines

GRID_FRAGMENT = """
#version 330
uniform vec3 origin;   // CAVE point of the image's lower-left corner, m
uniform vec3 du;       // the image's bottom edge on the screen, m
uniform vec3 dv;       // the image's left edge on the screen, m
uniform vec2 size;     // image size, pixels
uniform float spacing; // m
uniform float half_width; // pixels
uniform vec3 line_colour;
uniform mat3 to_screen;   // image (u, v, 1) -> (a, b, 1) with the screen point origin + a du + b dv
out vec4 colour;
void main() {
    vec3 ab = to_screen * vec3(gl_FragCoord.xy / size, 1.0);
    vec3 p = origin + (ab.x / ab.z) * du + (ab.y / ab.z) * dv;
    vec3 fw = abs(du) / size.x + abs(dv) / size.y;  // m per pixel along each CAVE axis
    bool line = false;
    for (int k = 0; k < 3; ++k) {
        if (fw[k] < 1e-9) continue;
        float c = p[k] / spacing;
        line = line || abs(c - floor(c + 0.5)) * spacing / fw[k] < half_width;
    }
    if (!line) discard;
    colour = vec4(line_colour, 1.0);
}
"""


def image_on_screen(wall: Wall, projection: np.ndarray, view: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``(origin, du, dv, to_screen)``: where the frustum's image lies on the wall's plane (CAVE frame, m).

    An image point ``(u, v)`` (fractions) is on the screen at ``origin + a du + b dv`` with
    ``(a, b)`` the homography ``to_screen`` of ``(u, v)``: the identity for a glFrustum, a
    keystone for a projection with an output's keystone folded in (central projection of a
    plane is projective, so four corners fix it).
    """
    basis = wall.basis
    inv = np.linalg.inv(np.asarray(projection, np.float64) @ np.asarray(view, np.float64))
    eye = np.linalg.inv(np.asarray(view, np.float64))[:3, 3]

    def hit(x: float, y: float) -> np.ndarray:
        near = inv @ np.array([x, y, -1.0, 1.0])
        d = near[:3] / near[3] - eye
        t = float((basis.pa - eye) @ basis.normal) / float(d @ basis.normal)
        return eye + t * d

    o = hit(-1.0, -1.0)
    du, dv = hit(1.0, -1.0) - o, hit(-1.0, 1.0) - o
    a, b = np.linalg.lstsq(np.c_[du, dv], hit(1.0, 1.0) - o, rcond=None)[0]
    corners = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
    return o, du, dv, homography(corners, [[0.0, 0.0], [1.0, 0.0], [a, b], [0.0, 1.0]])


def protector_switch(config, wall, frame, was_on: bool) -> bool:
    """Whether the screen protector shows this frame (``cave.frame.protector``); a change from
    ``was_on`` is one log line naming what came near and how far."""
    on = protector.protecting(config, wall, frame)
    if on != was_on:
        near = protector.closest(config, wall, frame)
        what = f"{near[0]} {near[1]:.2f} m from the screen" if near else "nothing tracked"
        log.info("wall %s: screen protector %s (%s; limit %.2f m)", wall.name, "on" if on else "off",
                 what, config.viewer.protect_distance)  # fmt: skip
    return on


class EyePost:
    """The protector grid and the crosstalk pass of one wall, between render and output."""

    def __init__(self, ctx: moderngl.Context, config: Config, wall: Wall):
        self.ctx, self.config, self.wall = ctx, config, wall
        self.protect = config.viewer.protect_distance > 0.0
        self.protecting = False  # the state of the last frame
        self.grid: moderngl.Program | None = None
        self._vao: moderngl.VertexArray | None = None
        self._triangle: moderngl.Buffer | None = None
        a, c = wall.crosstalk
        two_eyes = wall.stereo != StereoMode.MONO
        self.crosstalk = CrosstalkPass(ctx, a, c) if (a or c) and two_eyes else None

    def apply(self, wf: WallFrame, shown: Mapping[str, OffscreenTarget], targets: Mapping[str, OffscreenTarget],
              views: Mapping[str, object] | None = None) -> Mapping[str, OffscreenTarget]:  # fmt: skip
        """The images the output shows this frame (``shown``, or compensated copies).

        Targets are keyed by eye, or (several projector outputs) by a key whose ``views[key]``
        has the ``eye``, an ``apply(eye_view)`` giving that output's frustum, and a ``crop``
        naming its region; the two eyes of one region are compensated together.
        """
        eye_of = (lambda k: str(k)) if views is None else (lambda k: str(views[k].eye))  # type: ignore[attr-defined]
        if self.protect:
            self._protector(wf, shown, eye_of, views)
        if self.crosstalk is None:
            return shown

        def partner(key: str) -> str | None:
            want = {"left": "right", "right": "left"}.get(eye_of(key))
            region = getattr(views[key], "output", None) if views is not None else None  # the same output
            for k in targets:
                if eye_of(k) == want and (views is None or getattr(views[k], "output", None) == region):
                    return k
            return None

        return self.crosstalk.apply(shown, targets, eye_of, partner)

    def _protector(self, wf: WallFrame, shown: Mapping[str, OffscreenTarget], eye_of, views) -> None:
        self.protecting = on = protector_switch(self.config, self.wall, wf.frame, self.protecting)
        if not on:
            return
        if self.grid is None:
            self.grid = self.ctx.program(vertex_shader=VERTEX, fragment_shader=GRID_FRAGMENT)
            self._triangle = self.ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
            self._vao = self.ctx.vertex_array(self.grid, [(self._triangle, "2f", "in_pos")])
        assert self._vao is not None  # made with the grid
        by_eye = {str(ev.eye): ev for ev in wf.eyes}
        prog = self.grid
        uniform(prog, "spacing").value = protector.GRID_SPACING_M
        uniform(prog, "half_width").value = MAJOR_PX / 2
        uniform(prog, "line_colour").value = GRID_COLOUR
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        for key, target in shown.items():
            ev = by_eye.get(eye_of(key))
            if ev is None:
                continue
            if views is not None and hasattr(views[key], "apply"):
                ev = views[key].apply(ev)  # this output's frustum of the eye
            origin, du, dv, to_screen = image_on_screen(self.wall, ev.projection, ev.view)
            for name, x in (("origin", origin), ("du", du), ("dv", dv)):
                uniform(prog, name).value = tuple(map(float, x))
            column_major = np.ascontiguousarray(to_screen.T, dtype="f4")
            uniform(prog, "to_screen").write(column_major.tobytes())
            uniform(prog, "size").value = tuple(float(s) for s in target.size)
            target.resolved.use()
            self.ctx.viewport = (0, 0, *target.size)
            self._vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        if self.crosstalk is not None:
            self.crosstalk.release()
        for obj in (self._vao, self._triangle, self.grid):
            if obj is not None:
                obj.release()
