"""An output's final pass: the eye image through the warp, times the blend mask, in the output's colour.

One shader (:data:`PRESENT_FRAGMENT`) draws one eye image of one output into the viewport of
the framebuffer in use, following the formulas of :mod:`cave.warp` (its conventions: output
``(u, v)`` and image ``(s, t)`` fractions, lower-left origin):

* geometry: *plain* (each output pixel is the image pixel under it, ``texelFetch``), a
  *homography* (``(s, t) = to_image @ (u, v, 1)``, keystone and mirror in one 3x3), or a *mesh*
  (an RG32F texture of the warp map's nodes, sampled bilinearly between nodes after the mirror);
  warped image points are sampled bilinearly, and points outside the image, or NaN nodes, are
  black;
* blend: the weights of :meth:`cave.warp.OutputPlan.weights` (R32F over the eye image);
* colour: ``L = c^2.2``, ``L' = b + (1 - b) gain w L`` (``b`` only where ``w`` is 1), value
  ``L'^(1/gamma)``; skipped entirely for a plain colour, so a plain output with plain colour is
  the copy of the image, bit for bit.

Pixels are (x, y) window pixels with the origin at the lower left (GL's convention).
"""

from __future__ import annotations

from pathlib import Path

import moderngl
import numpy as np

from cave.warp import NO_OVERLAP, REFERENCE_GAMMA, OutputPlan, WarpError

PRESENT_VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

PRESENT_FRAGMENT = f"""
#version 330
uniform sampler2D image;      // the eye image (its region of the wall, rendered)
uniform sampler2D mask;       // blend weights in light over the image (R32F)
uniform sampler2D mesh;       // warp map nodes: image (s, t) per node (RG32F)
uniform ivec2 origin;         // the viewport's lower-left corner, window pixels
uniform vec2 out_size;        // the viewport's size, pixels
uniform vec2 mesh_nodes;      // nodes across and up
uniform int geometry;         // 0 plain, 1 homography, 2 mesh
uniform mat3 to_image;        // output (u, v, 1) -> image (s, t, 1), homogeneous
uniform bvec2 mirror;         // mesh only: flip u / v first
uniform bool use_mask;
uniform bool colour;          // false: values pass unchanged
uniform vec3 gain;
uniform float inv_gamma;      // 1 / the projector's gamma
uniform float black;
out vec4 frag_color;

void main() {{
    ivec2 px = ivec2(gl_FragCoord.xy) - origin;
    vec4 c;
    float w = 1.0;
    if (geometry == 0) {{
        c = texelFetch(image, px, 0);
        if (use_mask) w = texelFetch(mask, px, 0).r;
    }} else {{
        vec2 uv = (vec2(px) + 0.5) / out_size;
        vec2 st;
        if (geometry == 1) {{
            vec3 h = to_image * vec3(uv, 1.0);
            if (h.z <= 0.0) {{ frag_color = vec4(0.0, 0.0, 0.0, 1.0); return; }}
            st = h.xy / h.z;
        }} else {{
            if (mirror.x) uv.x = 1.0 - uv.x;
            if (mirror.y) uv.y = 1.0 - uv.y;
            st = texture(mesh, (uv * (mesh_nodes - 1.0) + 0.5) / mesh_nodes).rg;
        }}
        if (isnan(st.x) || isnan(st.y) || any(lessThan(st, vec2(0.0))) || any(greaterThan(st, vec2(1.0)))) {{
            frag_color = vec4(0.0, 0.0, 0.0, 1.0);
            return;
        }}
        c = texture(image, st);
        if (use_mask) w = texture(mask, st).r;
    }}
    if (colour) {{
        vec3 light = pow(clamp(c.rgb, 0.0, 1.0), vec3({REFERENCE_GAMMA!r}));
        float b = w >= {NO_OVERLAP!r} ? black : 0.0;
        vec3 o = b + (1.0 - b) * gain * w * light;
        c.rgb = pow(clamp(o, 0.0, 1.0), vec3(inv_gamma));
    }}
    frag_color = vec4(c.rgb, 1.0);
}}
"""


def read_blend_image(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """A grey PNG blend mask as weights in light (h, w) float64, rows bottom to top, resized."""
    from PIL import Image  # Pillow: a dependency of the renderer's PNG output already

    try:
        with Image.open(path) as img:
            img.load()
            grey = img if img.mode in ("I;16", "I", "F", "L") else img.convert("L")
            if grey.size != tuple(size):
                grey = grey.convert("F").resize(tuple(size), Image.BILINEAR)
            a = np.asarray(grey, dtype=np.float64)
            top = 65535.0 if img.mode in ("I;16", "I") else (1.0 if img.mode == "F" else 255.0)
    except (OSError, ValueError) as exc:
        raise WarpError(f"{path}: cannot read the blend mask: {exc}") from None
    return np.clip(a / top, 0.0, 1.0)[::-1].copy()


class OutputPass:
    """The final pass of one output, for eye images of one size; draws into the framebuffer in use."""

    def __init__(self, ctx: moderngl.Context, plan: OutputPlan, image_size: tuple[int, int]):
        self.ctx, self.plan, self.image_size = ctx, plan, (int(image_size[0]), int(image_size[1]))
        self.program = ctx.program(vertex_shader=PRESENT_VERTEX, fragment_shader=PRESENT_FRAGMENT)
        self._triangle = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes())
        self._vao = ctx.vertex_array(self.program, [(self._triangle, "2f", "in_pos")])
        self._linear = ctx.sampler(filter=(moderngl.LINEAR, moderngl.LINEAR), repeat_x=False, repeat_y=False)
        weights = plan.weights(self.image_size, read_blend_image)
        self.colour = not plan.plain_colour(weights)
        self._mask = self._mesh = None
        if weights is not None:
            self._mask = ctx.texture(self.image_size, 1, np.ascontiguousarray(weights, "f4").tobytes(), dtype="f4")
            self._mask.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._mask.repeat_x = self._mask.repeat_y = False
        if plan.mesh is not None:
            nx, ny = plan.mesh.size
            self._mesh = ctx.texture((nx, ny), 2, np.ascontiguousarray(plan.mesh.st, "f4").tobytes(), dtype="f4")
            self._mesh.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._mesh.repeat_x = self._mesh.repeat_y = False
        geometry = 0 if plan.plain_geometry else (2 if plan.mesh is not None else 1)
        self.geometry = geometry
        p = self.program
        values = {"image": 0, "mask": 1, "mesh": 2, "geometry": geometry, "use_mask": weights is not None,
                  "colour": self.colour, "gain": tuple(plan.gain), "inv_gamma": 1.0 / plan.gamma,
                  "black": plan.black, "mirror": plan.mirror,
                  "mesh_nodes": plan.mesh.size if plan.mesh is not None else (2, 2)}  # fmt: skip
        for key, value in values.items():
            if key in p:
                p[key].value = value
        if "to_image" in p:
            m = plan.to_image if plan.to_image is not None else np.eye(3)
            p["to_image"].write(np.ascontiguousarray(m.T, dtype="f4").tobytes())  # column-major

    @property
    def plain(self) -> bool:
        """Whether this pass is the plain copy (plain geometry, plain colour)."""
        return self.geometry == 0 and not self.colour

    def draw(self, image: moderngl.Texture, viewport: tuple[int, int, int, int]) -> None:
        """Draw ``image`` through this output's warp, blend and colour into ``viewport``."""
        ctx, p = self.ctx, self.program
        ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        ctx.viewport = viewport
        if "origin" in p:
            p["origin"].value = tuple(viewport[:2])
        if "out_size" in p:
            p["out_size"].value = (float(viewport[2]), float(viewport[3]))
        image.use(0)
        if self.geometry != 0:
            self._linear.use(0)
        if self._mask is not None:
            self._mask.use(1)
        if self._mesh is not None:
            self._mesh.use(2)
        self._vao.render(moderngl.TRIANGLES, vertices=3)
        if self.geometry != 0:
            self._linear.clear(0)

    def release(self) -> None:
        for obj in (self._vao, self._triangle, self.program, self._linear, self._mask, self._mesh):
            if obj is not None:
                obj.release()
