"""CurvedRenderer: a curved wall (``walls[].surface``) drawn through planar facets, then resampled.

Per frame and eye (docs/curved-screens.md):

1. each facet of the wall (:func:`cave.geometry.curved.facets`; computed as a planar wall by
   :class:`wall_node.curved.CurvedComputer`: its own off-axis frustum, visibility and highlight
   classification) is drawn by the planar wall's :class:`~wall_node.gl.eye.EyeRenderer` into
   its place in the eye's *atlas* (one target, MSAA resolved there, the facets side by side in
   their own viewports), with the same depth and emphasis passes;
2. each output image of the eye is then one pass over its pixels: a pixel's point on the surface
   and its *home facet* (an RGBA32F texture made once: :func:`cave.geometry.curved.point_map`
   through the output's region, and keystone where one is folded into its view;
   :func:`cave.geometry.curved.home_facets`, the facet that sees it best from where the wall is
   meant to be seen) is projected by that facet's projection and view of this eye and sampled
   bilinearly there (clamped to the facet's own texels). A screen mesh's pixels that their home
   facet does not see from this eye take the facet that sees them nearest its centre. Pixels
   on no surface (a mesh's holes) are the background.

The output images go to the wall's output as a planar wall's do (offscreen, PNG files, the
projector outputs with their warp, blend and colour, a window). An application's wall side draws
once per facet (:meth:`CurvedRenderer.attach_app`); crosstalk compensation (``wall_node.gl.post``)
works on the output images; the screen protector draws its grid in the surface's coordinates;
an application's overlay draws over each output image; a window joins the swap group as a
planar wall's does.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Any

import moderngl
import numpy as np

from cave.config import Config, Wall
from cave.errors import CaveError
from cave.geometry.curved import (
    MAX_FACETS,
    CylinderSurface,
    MeshSurface,
    SphereSurface,
    coordinate_lines,
    facet_splits,
    facets,
    home_facets,
    mesh_point_map,
    surface_coordinates,
    surface_points,
    viewpoint,
)
from cave.geometry.projection import reversed_infinite, with_depth_range
from cave.projectors.surface_points import points_from_nodes, read_point_nodes
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.curved import CurvedFrame, screen_mesh
from wall_node.gl import swapgroup
from wall_node.gl.app_draw import release_app_host
from wall_node.gl.context import largest_image, standalone_context, uniform
from wall_node.gl.depth import depth_mode
from wall_node.gl.eye import EyeRenderer
from wall_node.gl.outputs import OffscreenOutput, Output, View, views_of
from wall_node.gl.post import EyePost
from wall_node.gl.scene import GLScene
from wall_node.gl.targets import OffscreenTarget, decode_face_ids
from wall_node.host import configured_msaa

log = logging.getLogger("cave.wall")


class CurvedSetupError(CaveError, ValueError):
    """A curved wall cannot be drawn as configured."""


VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""


def fragment_source(n: int, fallback: bool) -> str:
    """The resampling pass over ``n`` facets, all in one atlas texture (one sample per pixel).

    Each pixel's home facet (the one that sees it best from where the wall is meant to be seen:
    :func:`cave.geometry.curved.home_facets`) sees it from every eye inside the facets' polygon
    (the module docstring of :mod:`cave.geometry.curved`); with ``fallback`` (a mesh's box
    faces) a pixel its home facet does not see from this eye takes the facet that sees it
    nearest its centre (a loop that costs about 40 % of the pass on llvmpipe even when no pixel
    takes it, so the parametric surfaces go without it).
    """
    return f"""
#version 330
#define FALLBACK {int(fallback)}
uniform sampler2D points;     // RGBA32F: the pixel's surface point (CAVE m), a = 1 + its home facet (0: none)
uniform sampler2D atlas;      // this eye's facets side by side
uniform mat4 vp[{n}];          // each facet's projection @ view, this eye
uniform vec4 rect[{n}];        // each facet's place in the atlas: x0, y0, width, height (texture coordinates)
uniform vec2 texel[{n}];       // half a texel of each facet, in its own (s, t)
uniform vec4 empty;           // a pixel on no surface
out vec4 frag_color;

void main() {{
    vec4 p = texelFetch(points, ivec2(gl_FragCoord.xy), 0);
    if (p.a < 0.5) {{
        frag_color = empty;
        return;
    }}
    int best = int(p.a + 0.5) - 1;  // the facet that sees it best from where the wall is meant to be seen
    vec4 c = vp[best] * vec4(p.xyz, 1.0);
    vec2 ndc = c.xy / max(c.w, 1e-30);
    vec2 st = 0.5 * ndc + 0.5;
#if FALLBACK
    if (c.w <= 0.0 || max(abs(ndc.x), abs(ndc.y)) > 0.999) {{  // not in it from this eye: the most central
        float score = 3.0e38;
        for (int k = 0; k < {n}; ++k) {{
            c = vp[k] * vec4(p.xyz, 1.0);
            if (c.w <= 0.0) continue;
            ndc = c.xy / c.w;
            float s = max(abs(ndc.x), abs(ndc.y));
            if (s < score) {{
                score = s;
                best = k;
                st = 0.5 * ndc + 0.5;
            }}
        }}
    }}
#endif
    st = clamp(st, texel[best], 1.0 - texel[best]);  // bilinear taps stay on the facet's own texels
    frag_color = texture(atlas, rect[best].xy + st * rect[best].zw);
}}
"""


def grid_vertex_source(n: int) -> str:
    """The grid path's vertex shader: each vertex's facet coordinates from its surface point."""
    return f"""
#version 330
in vec3 in_pos;      // the vertex in the view's clip space: x, y, w (its crop applied)
in vec3 in_point;    // its surface point (CAVE m)
in float in_facet;   // its cell's home facet
uniform mat4 vp[{n}];
noperspective out vec2 st;
flat out int facet;
void main() {{
    int k = int(in_facet + 0.5);
    vec4 c = vp[k] * vec4(in_point, 1.0);
    st = 0.5 * c.xy / c.w + 0.5;
    facet = k;
    gl_Position = vec4(in_pos.xy, 0.0, in_pos.z);
}}
"""


def grid_fragment_source(n: int) -> str:
    """The grid path's fragment shader: one bilinear sample of the cell's facet, clamped to it."""
    return f"""
#version 330
noperspective in vec2 st;
flat in int facet;
uniform sampler2D atlas;
uniform vec4 rect[{n}];
uniform vec2 texel[{n}];
out vec4 frag_color;
void main() {{
    vec2 s = clamp(st, texel[facet], 1.0 - texel[facet]);
    frag_color = texture(atlas, rect[facet].xy + s * rect[facet].zw);
}}
"""


PROTECT_FRAGMENT = """
#version 330
uniform sampler2D mask;    // R8: 1 on the protector's lines (the view's pixels)
uniform vec3 line_colour;
out vec4 colour;
void main() {
    if (texelFetch(mask, ivec2(gl_FragCoord.xy), 0).r < 0.5) discard;
    colour = vec4(line_colour, 1.0);
}
"""


#: The grid path's cells, output pixels on a side (the facet coordinates are linear across a cell
#: within 0.01 px: tests/integration/test_curved_gl.py holds 1 px).
GRID_CELL_PX = 8


def pack(sizes: list[tuple[int, int]], limit: int, gutter: int = 2) -> tuple[tuple[int, int], list[tuple[int, int, int, int]]]:
    """Rectangles of ``sizes`` in rows no wider than ``limit``: (atlas size, (x, y, w, h) each), pixels."""
    x = y = row_h = width = 0
    rects = []
    for w, h in sizes:
        if x and x + w > limit:
            x, y, row_h = 0, y + row_h + gutter, 0
        rects.append((x, y, w, h))
        x, row_h = x + w + gutter, max(row_h, h)
        width = max(width, x - gutter)
    return (max(1, width), max(1, y + row_h)), rects


def view_uv(view: View) -> tuple[np.ndarray, np.ndarray]:
    """The wall's (u, v) at each pixel centre (rows from the bottom) of a view: its crop (the
    output's region, and a keystone folded into it) inverted in the plane."""
    w, h = view.size
    x, y = np.meshgrid((np.arange(w) + 0.5) / w * 2.0 - 1.0, (np.arange(h) + 0.5) / h * 2.0 - 1.0)
    if view.crop is None:
        return 0.5 * (x + 1.0), 0.5 * (y + 1.0)
    c = np.asarray(view.crop, dtype=np.float64)
    rows = [0, 1, 3]
    if np.abs(c[np.ix_(rows, [2])]).max() > 1e-12:
        raise CurvedSetupError("a view's crop mixes depth into x, y or w; cannot map its pixels to the surface")
    inv = np.linalg.inv(c[np.ix_(rows, rows)])
    q = np.einsum("ij,jhw->ihw", inv, np.stack([x, y, np.ones_like(x)]))
    return 0.5 * (q[0] / q[2] + 1.0), 0.5 * (q[1] / q[2] + 1.0)


class CurvedRenderer:
    """Draws a curved wall's eyes: its facets, then each output image resampled from them.

    Arguments as :class:`wall_node.gl.renderer.GLRenderer`'s (``output`` or ``size``, ``ctx``,
    ``msaa`` of the facet targets); ``oversample`` scales the facets' pixels (1: about the
    output's density at the surface); ``grid`` False resamples a parametric surface per pixel as
    a mesh's (to compare; the grid of cells is the default).
    """

    def __init__(self, config: Config, wall: Wall, items: list[SceneItem], ctx: moderngl.Context | None = None,
                 size: tuple[int, int] | None = None, msaa: int | None = None, output: Output | None = None,
                 oversample: float = 1.0, grid: bool | None = None):  # fmt: skip
        if wall.surface is None:
            raise CurvedSetupError(f"wall {wall.name}: not a curved wall (no surface)")
        if output is not None and size is not None:
            raise CurvedSetupError(f"wall {wall.name}: give the image size to the output, not to the renderer")
        self.config, self.wall, self.items = config, wall, items
        self.output: Output = output if output is not None else OffscreenOutput(size or wall.resolution)
        own = self.output.ctx
        if ctx is not None and own is not None and ctx is not own:
            raise CurvedSetupError(f"wall {wall.name}: the output draws in its own GL context, not in ctx")
        self.ctx = ctx or own or standalone_context()
        self.msaa = configured_msaa(config.render.msaa) if msaa is None else msaa
        self.depth = depth_mode(self.ctx)
        self.scene = GLScene(self.ctx, items)
        self.eye_renderer = EyeRenderer(config, self.scene, items)
        self.eyes: tuple[str, ...] = tuple(wall.eyes)
        self.views = views_of(self.output, self.eyes)
        self.targets = {key: OffscreenTarget(self.ctx, v.size, 0) for key, v in self.views.items()}
        self.mesh = screen_mesh(wall)
        self.facets = facets(wall.surface, self._density_size(), self.mesh, oversample)
        if len(self.facets) > MAX_FACETS:
            raise CurvedSetupError(f"wall {wall.name}: {len(self.facets)} facets, more than {MAX_FACETS}")
        self.atlas_size, self.rects = pack([f.size for f in self.facets], min(8192, largest_image(self.ctx)))
        if max(self.atlas_size) > largest_image(self.ctx):
            raise CurvedSetupError(f"wall {wall.name}: its facets need a {self.atlas_size[0]}x{self.atlas_size[1]} "
                                   f"image, more than this OpenGL renders")  # fmt: skip
        self.atlases = {eye: self._atlas(self.msaa) for eye in self.eyes}  # each eye's facets, side by side
        n = len(self.facets)
        # per view: a grid of cells in (u, v) (a cylinder or sphere), or per pixel (a mesh, or an
        # output with a calibration's surface points)
        self.nodes = {o.name: read_point_nodes(o.surface_points) for o in wall.outputs if o.surface_points}
        self.per_pixel = {key: self.mesh is not None or v.output in self.nodes or grid is False
                          for key, v in self.views.items()}  # fmt: skip
        self.grid = not any(self.per_pixel.values())
        self.programs: dict[bool, moderngl.Program] = {}  # per_pixel -> its program
        for per_pixel in sorted(set(self.per_pixel.values())):
            self.programs[per_pixel] = self._program(n, per_pixel)
        self.program = self.programs[next(iter(self.per_pixel.values()))]  # the first view's
        quad = np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4")
        self.vbo = self.ctx.buffer(quad.tobytes())
        self.points: dict[str, moderngl.Texture] = {}
        self.vaos: dict[str, tuple[moderngl.VertexArray, moderngl.Buffer, moderngl.Buffer]] = {}
        for key, v in self.views.items():
            if self.per_pixel[key]:
                self.points[key] = self._points_texture(v)
            else:
                self.vaos[key] = self._grid_vao(v)
        self.vao = self.ctx.vertex_array(self.programs[True], [(self.vbo, "2f", "in_pos")]) if True in self.programs else None
        self.last: CurvedFrame | None = None
        self.eye_passes = 0
        self.app_host: Any = None  # the application's wall side (attach_app); None: the built-in scene only
        self.app_meshes: Any = None
        self.overlay: Any = None
        self._scene_drawn = False
        # crosstalk compensation of the output images; the screen protector's grid is drawn here, on the surface
        self.post = EyePost(self.ctx, replace(config, viewer=replace(config.viewer, protect_distance=0.0)), wall)
        self.swap_lock = swapgroup.attach(self.output, wall.name, config.cluster.swap_group, config.cluster.swap_barrier)
        self.protecting = False  # the screen protector's state of the last frame
        self._protect: tuple[moderngl.Program, moderngl.VertexArray] | None = None
        self._protect_masks: dict[str, moderngl.Texture] = {}
        self.classifier = None
        if config.highlight.classify == "gpu":
            from wall_node.gl.classify import EyeClassifier

            self.classifier = EyeClassifier(self.ctx, config, items, wall.name, False, samples=self.msaa)

    # ------------------------------------------------------------------ the application
    def attach_app(self, host: Any) -> None:
        """Run an application's wall side here (as :meth:`wall_node.gl.renderer.GLRenderer.attach_app`):
        its ``gl_setup`` now, its ``draw`` once per facet of each eye (each with the facet's
        projection, view and size), its ``overlay`` over each output image (in the output's
        pixels), its ``gl_cleanup`` at close."""
        from wall_node.gl.app_draw import attach_app_host

        attach_app_host(self, host, False, True, True)

    def set_darkening(self, name: str, fraction: float | None) -> None:
        """Change a walls.yaml object's neighbour darkening (None: walls.yaml's own)."""
        from wall_node.gl.app_draw import set_item_darkening

        set_item_darkening(self.items, self.config, self.wall.name, name, fraction, CurvedSetupError)
    def _draw_facet(self, fwf: WallFrame, ev: EyeView, size: tuple[int, int], face_ids: bool) -> None:
        host = self.app_host
        if host is None or face_ids:
            self.eye_renderer.draw(fwf, ev, face_ids=face_ids)
            return
        from wall_node.gl.app_draw import EyeDraw

        eye = EyeDraw(fwf, ev, size, lambda: self.eye_renderer.draw(fwf, ev), self.app_meshes, host.context.state)
        if not host.call("draw", eye) and not eye.scene_drawn:
            self.eye_renderer.draw(fwf, ev)  # the application's draw failed: the scene is still shown
            eye.scene_drawn = True
        self._scene_drawn = self._scene_drawn or eye.scene_drawn

    # ------------------------------------------------------------------ set-up
    def _program(self, n: int, per_pixel: bool) -> moderngl.Program:
        if per_pixel:
            prog = self.ctx.program(vertex_shader=VERTEX, fragment_shader=fragment_source(n, True))
        else:
            prog = self.ctx.program(vertex_shader=grid_vertex_source(n), fragment_shader=grid_fragment_source(n))
        for name, unit in (("points", 0), ("atlas", 1)):
            if name in prog:
                prog[name] = unit
        aw, ah = self.atlas_size
        rect = np.array([(x / aw, y / ah, w / aw, h / ah) for x, y, w, h in self.rects], dtype="f4")
        texel = np.array([(0.5 / w, 0.5 / h) for _x, _y, w, h in self.rects], dtype="f4")
        for name, value in (("rect", rect), ("texel", texel)):
            if name in prog:
                uniform(prog, name).write(value.tobytes())
        return prog

    def _atlas(self, samples: int, linear: bool = True) -> OffscreenTarget:
        t = OffscreenTarget(self.ctx, self.atlas_size, samples)
        t.texture.filter = (moderngl.LINEAR, moderngl.LINEAR) if linear else (moderngl.NEAREST, moderngl.NEAREST)
        t.texture.repeat_x = t.texture.repeat_y = False
        return t

    def _density_size(self) -> tuple[int, int]:
        """The wall's pixels at the finest of its output images (an output's size over its region's share)."""
        w, h = 1, 1
        for v in self.views.values():
            u, t = view_uv(v)
            du, dv = max(float(u.max() - u.min()), 1e-6), max(float(t.max() - t.min()), 1e-6)
            w, h = max(w, round(v.size[0] / du)), max(h, round(v.size[1] / dv))
        return w, h

    def _grid_vao(self, view: View) -> tuple[moderngl.VertexArray, moderngl.Buffer, moderngl.Buffer]:
        """The view's cells: rows of cells in (u, v) over its part of the wall, broken at the
        facets' boundaries (each cell in one home facet), every cell's four vertices its own.

        Cells are GRID_CELL_PX output pixels on a side; on a sphere they shrink with the cosine
        of the elevation beyond 45 degrees (to 1 px near a pole, where a row of pixels closes
        into a small circle and the facet coordinates bend within a few pixels)."""
        s = self.wall.surface
        assert isinstance(s, CylinderSurface | SphereSurface)
        nu, nv = facet_splits(s)
        w, h = self._density_size()
        u, v = view_uv(view)
        (u_lo, u_hi), (v_lo, v_hi) = ((max(0.0, float(a.min()) - 1.0 / px), min(1.0, float(a.max()) + 1.0 / px))
                                      for a, px in ((u, w), (v, h)))  # fmt: skip

        def cell_px(vv: float) -> float:
            if not isinstance(s, SphereSurface):
                return float(GRID_CELL_PX)
            e0, e1 = s.elevation_range_deg
            el = math.radians(e0 + vv * (e1 - e0))
            return float(np.clip(GRID_CELL_PX * math.cos(el) / math.cos(math.pi / 4), 1.0, GRID_CELL_PX))

        def steps(lo: float, hi: float, step: float, count: int) -> np.ndarray:
            breaks = np.arange(count + 1) / count
            return np.unique(np.concatenate([np.arange(lo, hi, step), [hi], breaks[(breaks > lo) & (breaks < hi)]]))

        vs = [v_lo]
        while vs[-1] < v_hi - 1e-12:  # rows as tall as the cells at their nearer-the-pole edge
            step = min(cell_px(vs[-1]), cell_px(min(v_hi, vs[-1] + GRID_CELL_PX / h))) / h
            vs.append(min(v_hi, vs[-1] + step))
        v_breaks = np.arange(nv + 1) / nv
        vs_arr = np.unique(np.concatenate([vs, v_breaks[(v_breaks > v_lo) & (v_breaks < v_hi)]]))
        cells = []
        c = None if view.crop is None else np.asarray(view.crop, dtype=np.float64)[np.ix_([0, 1, 3], [0, 1, 3])]
        for v0, v1 in zip(vs_arr[:-1], vs_arr[1:]):
            us = steps(u_lo, u_hi, min(cell_px(v0), cell_px(v1)) / w, nu)
            uu, vv = np.meshgrid(us, [v0, v1])
            pts = surface_points(s, uu, vv)
            clip = np.stack([2.0 * uu - 1.0, 2.0 * vv - 1.0, np.ones_like(uu)], axis=-1)  # x, y, w
            if c is not None:
                clip = clip @ c.T
            uc, vc = 0.5 * (us[1:] + us[:-1]), 0.5 * (v0 + v1)
            home = min(int(vc * nv), nv - 1) * nu + np.minimum((uc * nu).astype(np.int64), nu - 1)
            n = len(us) - 1
            row = np.empty((n, 4, 7), dtype="f4")
            for q, (dj, di) in enumerate([(0, 0), (0, 1), (1, 1), (1, 0)]):  # (dj, di) around each cell
                row[:, q, 0:3] = clip[dj, di:di + n]
                row[:, q, 3:6] = pts[dj, di:di + n]
                row[:, q, 6] = home
            cells.append(row)
        verts = np.concatenate(cells)
        base = (np.arange(len(verts), dtype="i4") * 4)[:, None]
        index = (base + np.array([0, 1, 2, 0, 2, 3], dtype="i4")).ravel()
        vbo, ibo = self.ctx.buffer(verts.tobytes()), self.ctx.buffer(index.tobytes())
        vao = self.ctx.vertex_array(self.programs[False], [(vbo, "3f 3f 1f", "in_pos", "in_point", "in_facet")],
                                    index_buffer=ibo, index_element_size=4)  # fmt: skip
        return vao, vbo, ibo

    def _view_points(self, view: View) -> np.ndarray:
        """The surface point (H, W, 3; rows from the bottom; NaN on none) of each pixel of a view."""
        u, v = view_uv(view)
        if view.output in self.nodes:  # a calibration: the point each node over the output's image shows
            x0, y0, x1, y1 = next(o.region for o in self.wall.outputs if o.name == view.output)
            return points_from_nodes(self.nodes[view.output], (u - x0) / (x1 - x0), (v - y0) / (y1 - y0))
        surface = self.wall.surface
        if isinstance(surface, MeshSurface):
            assert self.mesh is not None
            w, h = self._density_size()
            grid = mesh_point_map(self.mesh, (2 * w, 2 * h))  # nearest of a map at twice the density
            cols = np.clip((u * 2 * w).astype(np.int64), 0, 2 * w - 1)
            rows = np.clip((v * 2 * h).astype(np.int64), 0, 2 * h - 1)
            pts = grid[rows, cols]
            pts[(u < 0) | (u > 1) | (v < 0) | (v > 1)] = np.nan
        else:
            assert surface is not None
            pts = surface_points(surface, u, v)
        return pts

    def _points_texture(self, view: View) -> moderngl.Texture:
        surface = self.wall.surface
        assert surface is not None
        pts = self._view_points(view)
        valid = np.isfinite(pts).all(axis=-1)
        home = home_facets(pts, self.facets, viewpoint(surface))
        valid &= home >= 0
        data = np.zeros((*pts.shape[:2], 4), dtype="f4")
        data[valid, :3] = pts[valid]
        data[valid, 3] = 1.0 + home[valid]
        tex = self.ctx.texture(view.size, 4, data.tobytes(), dtype="f4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    # ------------------------------------------------------------------ the screen protector
    def _protect_mask(self, key: str) -> moderngl.Texture:
        """The protector's lines in a view's pixels: every GRID_SPACING_M metres of the surface
        (a sphere's degrees of that much arc), as ``cave.geometry.curved.surface_line_mask``."""
        from cave.frame.protector import GRID_SPACING_M
        from cave.projectors.patterns import MAJOR_PX

        view, s = self.views[key], self.wall.surface
        if isinstance(s, CylinderSurface | SphereSurface):
            spacing = math.degrees(GRID_SPACING_M / s.radius) if isinstance(s, SphereSurface) else GRID_SPACING_M
            coords = list(surface_coordinates(s, *view_uv(view)))
        else:
            pts = self._view_points(view)
            coords, spacing = [pts[..., k] for k in range(3)], GRID_SPACING_M
        mask = coordinate_lines(coords, spacing, MAJOR_PX).astype("u1") * 255
        tex = self.ctx.texture(view.size, 1, np.ascontiguousarray(mask).tobytes())
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    def _protector(self, wf: WallFrame, shown: dict[str, OffscreenTarget]) -> None:
        """While a tracked point is within ``viewer.protect_distance`` of the surface, its grid
        over the output images (``cave.frame.protector``; the planar walls' ``wall_node.gl.post``)."""
        from wall_node.gl.post import GRID_COLOUR, protector_switch

        self.protecting = on = protector_switch(self.config, self.wall, wf.frame, self.protecting)
        if not on:
            return
        if self._protect is None:
            prog = self.ctx.program(vertex_shader=VERTEX, fragment_shader=PROTECT_FRAGMENT)
            self._protect = prog, self.ctx.vertex_array(prog, [(self.vbo, "2f", "in_pos")])
        prog, vao = self._protect
        prog["mask"] = 0
        prog["line_colour"] = GRID_COLOUR
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        for key, target in shown.items():
            if key not in self._protect_masks:
                self._protect_masks[key] = self._protect_mask(key)
            target.resolved.use()
            self.ctx.viewport = (0, 0, *target.size)
            self._protect_masks[key].use(0)
            vao.render(moderngl.TRIANGLE_STRIP)

    # ------------------------------------------------------------------ per frame
    def depth_view(self, ev: EyeView) -> EyeView:
        """As :meth:`wall_node.gl.renderer.GLRenderer.depth_view`."""
        if self.depth.reversed:
            return replace(ev, projection=reversed_infinite(ev.projection, ev.near))
        return replace(ev, projection=with_depth_range(ev.projection, ev.fixed_near, ev.far))

    def _facets(self, wf: CurvedFrame, eye: str, into: OffscreenTarget, face_ids: bool = False) -> list[np.ndarray]:
        """Draw every facet of ``eye`` into its place in the atlas ``into``; projection @ view per facet."""
        views = [self.depth_view(next(e for e in fwf.eyes if e.eye == eye)) for fwf in wf.facets]
        if self.classifier is not None and not face_ids:
            for k, (fwf, ev) in enumerate(zip(wf.facets, views)):
                self.classifier.fill(fwf, ev, self.facets[k].size)
        into.begin((0.0, 0.0, 0.0) if face_ids else self.config.scene.background, self.depth.clear_depth)
        for k, (fwf, ev) in enumerate(zip(wf.facets, views)):
            self.ctx.viewport = self.rects[k]
            self._draw_facet(fwf, ev, self.facets[k].size, face_ids)
            self.ctx.viewport = self.rects[k]  # (an application's draw may have moved it)
            self.eye_passes += 0 if face_ids else 1
        into.finish()
        return [np.asarray(ev.projection, dtype=np.float64) @ np.asarray(ev.view, dtype=np.float64) for ev in views]

    def _resample(self, key: str, vps: list[np.ndarray], atlas: OffscreenTarget, empty: tuple[float, ...],
                  into: OffscreenTarget) -> None:  # fmt: skip
        into.resolved.use()
        self.ctx.viewport = (0, 0, *into.size)
        self.ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND | moderngl.CULL_FACE)
        atlas.texture.use(1)
        prog = self.programs[self.per_pixel[key]]
        uniform(prog, "vp").write(np.concatenate([m.T.ravel() for m in vps]).astype("f4").tobytes())
        if not self.per_pixel[key]:
            r, g, b, a = empty
            into.resolved.clear(r, g, b, a)  # outside the wall's (u, v) square: a keystone's corners
            self.vaos[key][0].render(moderngl.TRIANGLES)
            return
        assert self.vao is not None
        self.points[key].use(0)
        prog["empty"] = empty
        self.vao.render(moderngl.TRIANGLE_STRIP)

    def render(self, wf: WallFrame) -> None:
        """Draw the eyes this frame shows: their facets, then each output image; hand them to the output."""
        if not isinstance(wf, CurvedFrame):
            raise CurvedSetupError(f"wall {self.wall.name}: a curved wall draws a CurvedFrame (wall_node.curved)")
        bg = self.config.scene.background
        parity = self.swap_lock.parity(wf.frame.parity)  # the hardware frame counter's, where one exists
        shown = self.output.eyes_shown(self.eyes, parity)
        self._scene_drawn = False
        for eye in self.eyes:
            if eye not in shown:
                continue
            vps = self._facets(wf, eye, self.atlases[eye])
            for key, v in self.views.items():
                if v.eye == eye:
                    self._resample(key, vps, self.atlases[eye], (*bg, 1.0), self.targets[key])
                    if self.overlay is not None:  # the application's 2-D drawing, in the output's pixels
                        self.overlay.size, self.overlay.eye = self.targets[key].size, eye
                        self.app_host.call("overlay", self.overlay)
        if self.app_host is not None and not self._scene_drawn:
            for fwf in wf.facets:  # an application that draws no walls.yaml scene: its classification is not needed
                for ev in fwf.eyes:
                    ev.pending.clear()
        shown_targets = {k: t for k, t in self.targets.items() if self.views[k].eye in shown}
        if self.config.viewer.protect_distance > 0.0:
            self._protector(wf, shown_targets)
        self.output.show(self.post.apply(wf, shown_targets, self.targets, self.views), parity)
        self.last = wf

    def present(self, number: int) -> None:
        self.output.present(number)

    def waiting(self, text: str) -> None:
        self.output.waiting(text)

    def image(self, eye: str) -> np.ndarray:
        """The last image of an eye (the wall's one output), rows top to bottom, RGB uint8."""
        return self.targets[eye].read()

    def view_image(self, key: str) -> np.ndarray:
        """The last image of one view (``<output>/<eye>`` for projector outputs), before its output pass."""
        return self.targets[key].read()

    def facet_image(self, eye: str, k: int) -> np.ndarray:
        """The last image of facet ``k`` of ``eye``, rows top to bottom."""
        x, y, w, h = self.rects[k]
        img = self.atlases[eye].read()
        top = self.atlas_size[1] - y - h
        return img[top:top + h, x:x + w].copy()

    def face_ids(self, wf: WallFrame, eye: str, key: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(object, face) index images of an eye in output pixels (nearest facet texel): -1 where no object."""
        assert isinstance(wf, CurvedFrame)
        key = key or eye
        atlas = self._atlas(0, linear=False)
        vps = self._facets(wf, eye, atlas, face_ids=True)
        into = OffscreenTarget(self.ctx, self.views[key].size, 0)
        self._resample(key, vps, atlas, (0.0, 0.0, 0.0, 0.0), into)
        rgba = into.read(4)
        for t in (atlas, into):
            t.release()
        return decode_face_ids(rgba)

    def close(self) -> None:
        release_app_host(self)
        for t in (*self.targets.values(), *self.atlases.values()):
            t.release()
        for tex in self.points.values():
            tex.release()
        for vao, vbo, ibo in self.vaos.values():
            vao.release()
            vbo.release()
            ibo.release()
        if self.vao is not None:
            self.vao.release()
        self.vbo.release()
        for prog in self.programs.values():
            prog.release()
        if self.classifier is not None:
            self.classifier.release()
        self.post.release()
        for tex in self._protect_masks.values():
            tex.release()
        if self._protect is not None:
            self._protect[1].release()
            self._protect[0].release()
        self.scene.release()
        self.swap_lock.leave()
        self.output.close()

