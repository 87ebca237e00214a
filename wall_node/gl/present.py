"""An output's final pass: the eye image through the warp, times the blend mask, in the output's colour.

:class:`OutputPass` draws one eye image of one output into the viewport of the framebuffer in
use, following the formulas of :mod:`cave.projectors` (its conventions: output ``(u, v)`` and image
``(s, t)`` fractions, lower-left origin). Pixels are (x, y) window pixels with the origin at the
lower left (GL's convention).

* geometry: *plain* (each output pixel is the image pixel under it), a *homography*
  (``(s, t) = to_image @ (u, v, 1)``, keystone and mirror in one 3x3), or a *mesh* (an RG32F
  texture of the warp map's nodes, sampled bilinearly between nodes after the mirror); warped
  image points are sampled bilinearly, and points outside the image, or NaN nodes, are black.
  A keystone without mirror may be **folded** into the output's projection
  (:func:`fold_matrix`): the eye is then rendered straight in output pixels and the pass is
  plain geometry, plus black over the part of the output outside the image's quad;
* blend: the weights of :meth:`cave.projectors.OutputPlan.weights` (in light, over the eye image;
  over the output for a folded keystone, warped on the CPU), or an MPCDI package's alpha map
  (:meth:`~cave.projectors.OutputPlan.output_maps`: over the output's pixels, ``MASK_OUT``);
  a package's beta map is the black level per output pixel (``BETA``);
* colour: ``L = c^2.2``, ``L' = b + (1 - b) gain w L`` (``b`` only where ``w >= NO_OVERLAP``),
  value ``L'^(1/gamma)``. With black level 0 (the common case) it is separable and computed as
  ``min(1, w^(1/gamma) * gain^(1/gamma) * c^(2.2/gamma))`` (the same number, up to float
  rounding): the texture holds ``w^(1/gamma)``, and ``pow`` is skipped when ``gamma`` is 2.2.

Speed on a software rasteriser (Mesa llvmpipe) is per pixel, and uniform branches are paid in
full there, so every output gets its own shader specialised by ``#define`` (geometry, mask,
colour kind), compiled once; and the work per pixel is cut to what the output needs:

* plain geometry and plain colour: ``glBlitFramebuffer`` of the resolved image into the viewport
  (no shader; a bit-for-bit copy), through a raw GL entry point (moderngl's ``copy_framebuffer``
  cannot place the copy at a viewport offset); a shader copy where no GL library is found;
* plain geometry with a blend mask and black level 0: the blit (or a colour pass when gain or
  gamma change the values), then the masked pass only over the rectangles where a weight is
  below 1 (:func:`below_one_rects`: the overlaps); elsewhere the weight is 1 and the blit is the
  answer already;
* a folded keystone: that, plus four black half-planes outside the quad (a few triangles).
"""

from __future__ import annotations

import ctypes
import ctypes.util
from pathlib import Path
from typing import Literal

import moderngl
import numpy as np

from cave.projectors import NO_OVERLAP, REFERENCE_GAMMA, OutputPlan, WarpError, apply_homography, png_header

PRESENT_VERTEX = """
#version 330
in vec2 in_pos;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); }
"""

#: The fragment shader's body; :func:`fragment_source` prepends ``#define``s:
#: ``GEOMETRY`` 0 plain / 1 homography / 2 mesh, ``MASK`` 0/1, ``COLOUR`` 0 none / 1 separable
#: (black 0) / 2 the full formula, ``POW`` 0/1 (separable colour: gamma is not 2.2), ``MASK_OUT``
#: 0/1 (the mask is over the output's pixels, not the image), ``BETA`` 0/1 (black per output pixel).
PRESENT_BODY = f"""
uniform sampler2D image;      // the eye image (its region of the wall, rendered)
uniform sampler2D mask;       // R32F: COLOUR 1: w^(1/gamma); else the weight w in light
uniform sampler2D mesh;       // warp map nodes: image (s, t) per node (RG32F)
uniform sampler2D beta;       // BETA: the black level (light) per output pixel (R32F)
uniform ivec2 origin;         // the viewport's lower-left corner, window pixels
uniform vec2 out_size;        // the viewport's size, pixels
uniform vec2 mesh_nodes;      // nodes across and up
uniform mat3 to_image;        // output (u, v, 1) -> image (s, t, 1), homogeneous
uniform bvec2 mirror;         // mesh only: flip u / v first
uniform vec3 gain;            // COLOUR 1: gain^(1/gamma); COLOUR 2: gain
uniform float exponent;       // COLOUR 1: 2.2 / gamma
uniform float inv_gamma;      // 1 / the projector's gamma
uniform float black;
out vec4 frag_color;

void main() {{
    ivec2 px = ivec2(gl_FragCoord.xy) - origin;
#if GEOMETRY == 0
    vec3 c = texelFetch(image, px, 0).rgb;
#if MASK
    float w = texelFetch(mask, px, 0).r;
#endif
#else
    vec2 uv = (vec2(px) + 0.5) / out_size;
    vec2 fb = uv;  // the output pixel, before any mirror
#if GEOMETRY == 1
    vec3 h = to_image * vec3(uv, 1.0);
    vec2 st = h.xy / h.z;
    bool inside = h.z > 0.0 && all(greaterThanEqual(st, vec2(0.0))) && all(lessThanEqual(st, vec2(1.0)));
#else
    if (mirror.x) uv.x = 1.0 - uv.x;
    if (mirror.y) uv.y = 1.0 - uv.y;
    vec2 st = texture(mesh, (uv * (mesh_nodes - 1.0) + 0.5) / mesh_nodes).rg;
    bool inside = !(isnan(st.x) || isnan(st.y)) && all(greaterThanEqual(st, vec2(0.0)))
                  && all(lessThanEqual(st, vec2(1.0)));
#endif
    if (!inside) {{ frag_color = vec4(0.0, 0.0, 0.0, 1.0); return; }}
    vec3 c = texture(image, st).rgb;
#if MASK && MASK_OUT
    float w = texture(mask, fb).r;
#elif MASK
    float w = texture(mask, st).r;
#endif
#endif
#if COLOUR == 1
#if POW
    c = pow(clamp(c, 0.0, 1.0), vec3(exponent));
#endif
    c *= gain;
#if MASK
    c *= w;
#endif
    c = min(c, vec3(1.0));
#elif COLOUR == 2
#if !MASK
    float w = 1.0;
#endif
    vec3 light = pow(clamp(c, 0.0, 1.0), vec3({REFERENCE_GAMMA!r}));
#if BETA
    float b = texture(beta, fb).r;
#else
    float b = w >= {NO_OVERLAP!r} ? black : 0.0;
#endif
    vec3 o = b + (1.0 - b) * gain * w * light;
    c = pow(clamp(o, 0.0, 1.0), vec3(inv_gamma));
#elif MASK
    c *= w;
#endif
    frag_color = vec4(c, 1.0);
}}
"""

BLACK_FRAGMENT = """
#version 330
out vec4 frag_color;
void main() { frag_color = vec4(0.0, 0.0, 0.0, 1.0); }
"""


def fragment_source(geometry: int, mask: bool, colour: int, use_pow: bool, mask_out: bool = False,
                    beta: bool = False) -> str:  # fmt: skip
    """The fragment shader of one output's pass, specialised by ``#define`` (see :data:`PRESENT_BODY`)."""
    head = (f"#version 330\n#define GEOMETRY {geometry}\n#define MASK {int(mask)}\n"
            f"#define COLOUR {colour}\n#define POW {int(use_pow)}\n#define MASK_OUT {int(mask_out)}\n"
            f"#define BETA {int(beta)}\n")  # fmt: skip
    return head + PRESENT_BODY


#: The most pixels of a blend mask image that is decoded (an 8K output is 33 Mpx; a header that
#: claims more is refused before any pixel is decoded, so a small file cannot claim gigabytes).
MAX_BLEND_PIXELS = 64 * 1024 * 1024


def read_blend_image(path: str | Path, size: tuple[int, int]) -> np.ndarray:
    """A grey PNG blend mask as weights in light (h, w) float64, rows bottom to top, resized.

    :class:`WarpError` naming the file for anything that is not a readable image: Pillow's
    ``OSError`` and ``ValueError``, its ``SyntaxError`` for a broken chunk, its
    ``DecompressionBombError`` and a header of more than :data:`MAX_BLEND_PIXELS` pixels.
    """
    w, h, _, _ = png_header(path)  # WarpError unless a PNG; its size before Pillow opens it
    return _decode_grey(path, str(path), (w, h), size)


def read_png_map(data: bytes, name: str, size: tuple[int, int]) -> np.ndarray:
    """An MPCDI package's grey PNG map (its bytes) as values in [0, 1] (h, w), rows bottom to top,
    resized to ``size``; :class:`WarpError` naming ``name`` as :func:`read_blend_image` does."""
    import io

    from cave.projectors.mpcdi import png_bytes_header

    w, h, _, _ = png_bytes_header(data, name, "map")
    return _decode_grey(io.BytesIO(data), name, (w, h), size)


def _decode_grey(source, path: str, header_size: tuple[int, int], size: tuple[int, int]) -> np.ndarray:
    from PIL import Image  # Pillow: a dependency of the renderer's PNG output already

    width, height = size
    w, h = header_size
    if w * h > MAX_BLEND_PIXELS:
        raise WarpError(f"{path}: the blend mask is {w}x{h} pixels, more than {MAX_BLEND_PIXELS} "
                        "(it is stretched over its output: make it the output's size)")  # fmt: skip
    try:
        with Image.open(source) as img:
            img.load()
            grey = img if img.mode in ("I;16", "I", "F", "L") else img.convert("L")
            if grey.size != (width, height):
                grey = grey.convert("F").resize((width, height), Image.Resampling.BILINEAR)
            a = np.asarray(grey, dtype=np.float64)
            top = 65535.0 if img.mode in ("I;16", "I") else (1.0 if img.mode == "F" else 255.0)
    except Image.DecompressionBombError as exc:  # before ours: Pillow's own limit, at open
        raise WarpError(f"{path}: the blend mask is too large: {str(exc)[:80]}") from None
    except (OSError, ValueError, SyntaxError) as exc:  # SyntaxError: Pillow's "broken PNG file"
        raise WarpError(f"{path}: cannot read the blend mask: {str(exc)[:120]}") from None
    return np.clip(a / top, 0.0, 1.0)[::-1].copy()


# --------------------------------------------------------------------------------------------
# Keystone folding: the homography in the output's projection
# --------------------------------------------------------------------------------------------

#: Fractions (s, t) or (u, v) -> NDC: ``2 x - 1``.
_TO_NDC = np.array([[2.0, 0.0, -1.0], [0.0, 2.0, -1.0], [0.0, 0.0, 1.0]])


def foldable_keystone(plan: OutputPlan) -> np.ndarray | None:
    """The keystone ``H`` (image -> output fractions) of ``plan`` if it can be folded, else None.

    Foldable: a homography without mirror or mesh whose image quad is convex, counter-clockwise
    (orientation kept, so back-face culling stays right) and in front (positive denominators
    at the four corners, hence everywhere on the image).
    """
    if plan.to_image is None or plan.mesh is not None or any(plan.mirror):
        return None
    h = np.linalg.inv(np.asarray(plan.to_image, dtype=np.float64))
    unit = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
    den = unit @ h[2]
    if not (den > 0).all():
        return None
    q = apply_homography(h, unit[:, :2])
    for k in range(4):
        a, b, c = q[k], q[(k + 1) % 4], q[(k + 2) % 4]
        if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 0:
            return None
    return h


def fold_matrix(h: np.ndarray) -> np.ndarray:
    """The 4x4 clip-space warp ``F`` with ``F @ P`` drawing what ``P`` draws, moved by ``h``.

    ``h`` maps image fractions to output fractions. In NDC it is ``Hn = T h T^-1``; ``F`` applies
    ``Hn`` to clip ``(x, y, w)`` (so NDC ``(x/w, y/w)`` goes to ``Hn`` of it, projectively) and
    scales ``z`` by ``s = min(w'/w)`` over the image's corners: the new NDC depth is ``z/w`` times
    ``s w/w'`` <= 1, a factor that depends only on the pre-warp NDC position (one per output
    pixel), so depth order per pixel is kept and nothing in the old depth range is clipped.
    ``F`` is projective (4x4, invertible), so depth and varyings interpolate correctly.
    """
    hn = _TO_NDC @ np.asarray(h, dtype=np.float64) @ np.linalg.inv(_TO_NDC)
    corners = np.array([[-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]])
    den = corners @ hn[2]
    hn = hn / den.max()  # scale-free: w'/w <= 1 at the corners, so s = min(den) / max(den)
    s = float((corners @ hn[2]).min())
    f = np.zeros((4, 4))
    xyw = np.array([0, 1, 3])
    f[np.ix_(xyw, xyw)] = hn
    f[2, 2] = s
    return f


def fold_quad_triangles(h: np.ndarray) -> np.ndarray:
    """Triangles (NDC, float32 (n, 2)) covering the output outside the image's quad ``h(unit)``.

    The outside of a convex quad is the union of the outer half-planes of its four edges; each
    is drawn as a large quad (GL clips it to the viewport).
    """
    q = _TO_NDC[:2, :2] @ apply_homography(h, [[0, 0], [1, 0], [1, 1], [0, 1]]).T + _TO_NDC[:2, 2:3]
    q = q.T
    far = 16.0  # NDC units: far beyond the viewport's [-1, 1]
    tris = []
    for k in range(4):
        a, b = q[k], q[(k + 1) % 4]
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([d[1], -d[0]])  # right of a -> b: outside a counter-clockwise quad
        p0, p1 = a - far * d, b + far * d
        p2, p3 = p1 + far * n, p0 + far * n
        tris += [p0, p1, p2, p0, p2, p3]
    return np.array(tris, dtype="f4")


def warp_weights(weights: np.ndarray, to_image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Image weights (h, w; rows bottom up) resampled bilinearly at ``to_image`` of each output pixel."""
    ow, oh = size
    u, v = np.meshgrid((np.arange(ow) + 0.5) / ow, (np.arange(oh) + 0.5) / oh)
    st = apply_homography(to_image, np.stack([u, v], axis=-1))
    ih, iw = weights.shape
    x = np.clip(np.nan_to_num(st[..., 0], nan=-1.0) * iw - 0.5, 0.0, iw - 1.0)
    y = np.clip(np.nan_to_num(st[..., 1], nan=-1.0) * ih - 0.5, 0.0, ih - 1.0)
    x0, y0 = np.minimum(x.astype(int), iw - 2 if iw > 1 else 0), np.minimum(y.astype(int), ih - 2 if ih > 1 else 0)
    x1, y1 = np.minimum(x0 + 1, iw - 1), np.minimum(y0 + 1, ih - 1)
    fx, fy = x - x0, y - y0
    out = ((weights[y0, x0] * (1 - fx) + weights[y0, x1] * fx) * (1 - fy)
           + (weights[y1, x0] * (1 - fx) + weights[y1, x1] * fx) * fy)  # fmt: skip
    return out


# --------------------------------------------------------------------------------------------
# The overlap: where a weight is below 1
# --------------------------------------------------------------------------------------------


def below_one_rects(weights: np.ndarray, plan: OutputPlan | None = None, margin: int = 1
                    ) -> list[tuple[int, int, int, int]]:  # fmt: skip
    """Pixel rectangles (x, y, w, h; rows bottom up) that together hold every weight below 1.

    From the overlaps of ``plan``'s region with the others (each as image pixels, widened by
    ``margin``) when those hold every such pixel (``blend: auto``), else the bounding box of
    those pixels (a mask image). Empty when no weight is below 1.
    """
    h, w = weights.shape
    need = weights < 1.0
    if not need.any():
        return []
    rects = []
    if plan is not None:
        x0, y0, x1, y1 = plan.region
        for other in plan.regions:
            if other == plan.region:
                continue
            ax, ay = max(other[0], x0), max(other[1], y0)
            bx, by = min(other[2], x1), min(other[3], y1)
            if ax >= bx or ay >= by:
                continue
            left = max(0, int(np.floor((ax - x0) / (x1 - x0) * w)) - margin)
            right = min(w, int(np.ceil((bx - x0) / (x1 - x0) * w)) + margin)
            bottom = max(0, int(np.floor((ay - y0) / (y1 - y0) * h)) - margin)
            top = min(h, int(np.ceil((by - y0) / (y1 - y0) * h)) + margin)
            rects.append((left, bottom, right - left, top - bottom))
        covered = np.zeros_like(need)
        for x, y, rw, rh in rects:
            covered[y : y + rh, x : x + rw] = True
        if not (need & ~covered).any():
            return rects
    rows, cols = np.nonzero(need.any(axis=1))[0], np.nonzero(need.any(axis=0))[0]
    return [(int(cols[0]), int(rows[0]), int(cols[-1] - cols[0] + 1), int(rows[-1] - rows[0] + 1))]


# --------------------------------------------------------------------------------------------
# glBlitFramebuffer through a raw entry point
# --------------------------------------------------------------------------------------------

GL_READ_FRAMEBUFFER, GL_DRAW_FRAMEBUFFER, GL_FRAMEBUFFER = 0x8CA8, 0x8CA9, 0x8D40
GL_DRAW_FRAMEBUFFER_BINDING, GL_COLOR_BUFFER_BIT, GL_NEAREST = 0x8CA6, 0x4000, 0x2600
_GL: ctypes.CDLL | None | Literal[False] = False  # False: not looked for yet


def raw_gl() -> ctypes.CDLL | None:
    """The GL library whose entry points dispatch to the current context (glvnd's libOpenGL), or None."""
    global _GL
    if _GL is False:
        _GL = None
        for name in ("libOpenGL.so.0", "libGL.so.1", ctypes.util.find_library("OpenGL"), ctypes.util.find_library("GL")):
            if not name:
                continue
            try:
                lib = ctypes.CDLL(name)
                lib.glBlitFramebuffer.argtypes = [ctypes.c_int] * 8 + [ctypes.c_uint, ctypes.c_uint]
                lib.glBindFramebuffer.argtypes = [ctypes.c_uint, ctypes.c_uint]
                lib.glGetIntegerv.argtypes = [ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
            except (OSError, AttributeError):
                continue
            _GL = lib
            break
    return _GL or None


def blit(source: moderngl.Framebuffer, viewport: tuple[int, int, int, int]) -> bool:
    """Copy ``source`` (all of it) into ``viewport`` of the draw framebuffer in use; False: no GL library."""
    gl = raw_gl()
    if gl is None:
        return False
    bound = ctypes.c_int(0)
    gl.glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, ctypes.byref(bound))
    x, y, w, h = viewport
    sw, sh = source.size
    gl.glBindFramebuffer(GL_READ_FRAMEBUFFER, source.glo)
    gl.glBlitFramebuffer(0, 0, sw, sh, x, y, x + w, y + h, GL_COLOR_BUFFER_BIT, GL_NEAREST)
    gl.glBindFramebuffer(GL_FRAMEBUFFER, bound.value)  # read and draw back to the framebuffer in use
    return True


# --------------------------------------------------------------------------------------------
# The pass
# --------------------------------------------------------------------------------------------


class OutputPass:
    """The final pass of one output, for eye images of one size; draws into the framebuffer in use.

    ``folded``: the eye image was rendered with :func:`fold_matrix` of the plan's keystone in its
    projection (:func:`foldable_keystone` must have given it), so it is already in output pixels.
    """

    def __init__(self, ctx: moderngl.Context, plan: OutputPlan, image_size: tuple[int, int], folded: bool = False):
        self.ctx, self.plan, self.image_size = ctx, plan, (int(image_size[0]), int(image_size[1]))
        self.folded = bool(folded)
        self._fold_h = foldable_keystone(plan) if folded else None
        if folded and self._fold_h is None:
            raise WarpError(f"output {plan.name}: its warp cannot be folded into the projection")
        self._objects: list = []
        self._triangle = self._keep(ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype="f4").tobytes()))
        weights = plan.weights(self.image_size, read_blend_image)
        out_alpha, out_beta = plan.output_maps(read_png_map)  # an MPCDI package's maps, over the output
        mask_out = out_alpha is not None
        if mask_out:
            weights = out_alpha
        if self.folded and weights is not None and not mask_out:
            assert plan.to_image is not None  # a foldable plan has a keystone
            weights = warp_weights(weights, plan.to_image, self.image_size)
            weights[weights >= 1.0 - 1e-12] = 1.0
        self.geometry = 0 if (plan.plain_geometry or self.folded) else (2 if plan.mesh is not None else 1)
        if (mask_out or out_beta is not None) and self.geometry == 0:
            raise WarpError(f"output {plan.name}: MPCDI alpha and beta maps need a warp mesh")
        gamma, gain, black = float(plan.gamma), np.asarray(plan.gain, dtype=np.float64), float(plan.black)
        values_change = black != 0.0 or gamma != REFERENCE_GAMMA or tuple(gain) != (1.0, 1.0, 1.0)
        # colour: 0 none (values unchanged but for the mask), 1 separable (black 0), 2 the full formula
        self.colour_kind = 2 if (black != 0.0 or out_beta is not None) else (1 if values_change else 0)
        self.colour = not plan.plain_colour(weights)
        self._mask = self._mesh = self._beta = None
        if weights is not None:
            stored = weights if self.colour_kind == 2 else weights ** (1.0 / gamma)
            self._mask = self._keep(ctx.texture(stored.shape[::-1], 1, np.ascontiguousarray(stored, "f4").tobytes(),
                                                dtype="f4"))  # fmt: skip
            self._mask.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._mask.repeat_x = self._mask.repeat_y = False
        if out_beta is not None:
            self._beta = self._keep(ctx.texture(out_beta.shape[::-1], 1, np.ascontiguousarray(out_beta, "f4").tobytes(),
                                                dtype="f4"))  # fmt: skip
            self._beta.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._beta.repeat_x = self._beta.repeat_y = False
        if plan.mesh is not None:
            nx, ny = plan.mesh.size
            self._mesh = self._keep(ctx.texture((nx, ny), 2, np.ascontiguousarray(plan.mesh.st, "f4").tobytes(),
                                                dtype="f4"))  # fmt: skip
            self._mesh.filter = (moderngl.LINEAR, moderngl.LINEAR)
            self._mesh.repeat_x = self._mesh.repeat_y = False
        self._linear = self._keep(ctx.sampler(filter=(moderngl.LINEAR, moderngl.LINEAR), repeat_x=False,
                                              repeat_y=False))  # fmt: skip
        gain_uniform = gain if self.colour_kind == 2 else gain ** (1.0 / gamma)
        uniforms = {"image": 0, "mask": 1, "mesh": 2, "beta": 3, "gain": tuple(float(g) for g in gain_uniform),
                    "exponent": REFERENCE_GAMMA / gamma, "inv_gamma": 1.0 / gamma, "black": black,
                    "mirror": plan.mirror, "mesh_nodes": plan.mesh.size if plan.mesh is not None else (2, 2)}  # fmt: skip
        use_pow = self.colour_kind == 1 and gamma != REFERENCE_GAMMA

        def program(mask: bool, colour: int) -> tuple[moderngl.Program, moderngl.VertexArray]:
            p = self._keep(ctx.program(vertex_shader=PRESENT_VERTEX,
                                       fragment_shader=fragment_source(self.geometry, mask, colour, use_pow,
                                                                       mask and mask_out, self._beta is not None)))  # fmt: skip
            for key, value in uniforms.items():
                if key in p:
                    p[key].value = value
            if "to_image" in p:
                m = plan.to_image if plan.to_image is not None else np.eye(3)
                p["to_image"].write(np.ascontiguousarray(np.asarray(m).T, dtype="f4").tobytes())  # column-major
            return p, self._keep(ctx.vertex_array(p, [(self._triangle, "2f", "in_pos")]))

        # what draw() does, decided once: a list of steps
        masked = self._mask is not None
        self.rects: list[tuple[int, int, int, int]] = []  # the masked pass's rectangles ("mask rects")
        self.steps: list[str] = []
        self._base = self._over = None
        if self.geometry == 0 and self.colour_kind == 0:
            self.steps.append("blit")  # the values pass unchanged where the weight is 1
            if masked:
                assert weights is not None  # the mask holds them
                self.rects = below_one_rects(weights, None if self.folded else plan)
                self._over = program(True, 0)
                self.steps.append("mask rects")
        else:  # warped, or values that change everywhere: one pass over the viewport
            self._base = program(masked, self.colour_kind)
            self.steps.append("pass")
        self._copy = program(False, 0) if "blit" in self.steps else None  # the blit's fallback
        self._black: tuple[moderngl.VertexArray, int] | None = None
        if self.folded:
            assert self._fold_h is not None  # checked above
            bp = self._keep(ctx.program(vertex_shader=PRESENT_VERTEX, fragment_shader=BLACK_FRAGMENT))
            tris = self._keep(ctx.buffer(fold_quad_triangles(self._fold_h).tobytes()))
            self._black = (self._keep(ctx.vertex_array(bp, [(tris, "2f", "in_pos")])), 24)
            self.steps.append("black outside")

    def _keep(self, obj):
        self._objects.append(obj)
        return obj

    @property
    def plain(self) -> bool:
        """Whether this pass is the plain copy (plain geometry, plain colour): a blit."""
        return self.steps == ["blit"]

    def draw(self, image: moderngl.Texture, viewport: tuple[int, int, int, int],
             source: moderngl.Framebuffer | None = None) -> None:  # fmt: skip
        """Draw ``image`` through this output's warp, blend and colour into ``viewport``.

        ``source``: a framebuffer whose colour is ``image`` (an eye target's ``resolved``) lets a
        plain copy be a blit.
        """
        ctx = self.ctx
        ctx.disable(moderngl.DEPTH_TEST | moderngl.BLEND)
        ctx.viewport = viewport
        x0, y0, vw, vh = viewport
        for step in self.steps:
            if step == "blit":
                if not (source is not None and tuple(source.size) == (vw, vh) and blit(source, viewport)):
                    self._run(self._copy, image, viewport)
            elif step == "pass":
                self._run(self._base, image, viewport)
            elif step == "mask rects":
                for rx, ry, rw, rh in self.rects:
                    self._run(self._over, image, viewport, (x0 + rx, y0 + ry, rw, rh))
            else:  # black outside the folded keystone's quad
                assert self._black is not None  # a step only where it was made
                vao, n = self._black
                ctx.viewport = viewport
                vao.render(moderngl.TRIANGLES, vertices=n)
        ctx.viewport = viewport

    def _run(self, pv, image: moderngl.Texture, viewport, cover=None) -> None:
        """One shader pass over ``cover`` (default: the viewport); pixel coordinates from ``viewport``."""
        p, vao = pv
        if "origin" in p:
            p["origin"].value = tuple(viewport[:2])
        if "out_size" in p:
            p["out_size"].value = (float(viewport[2]), float(viewport[3]))
        self.ctx.viewport = cover or viewport
        image.use(0)
        warped = self.geometry != 0
        if warped:
            self._linear.use(0)
        if self._mask is not None:
            self._mask.use(1)
        if self._mesh is not None:
            self._mesh.use(2)
        if self._beta is not None:
            self._beta.use(3)
        vao.render(moderngl.TRIANGLES, vertices=3)
        if warped:
            self._linear.clear(0)

    def release(self) -> None:
        for obj in reversed(self._objects):
            obj.release()
        self._objects = []
