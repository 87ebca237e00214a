"""Projector outputs of a wall: regions, their frusta, keystone and mesh warps, blend and colour.

Pure numpy maths; :mod:`wall_node.gl.present` runs the same formulas in one shader, and the
tests check the two against each other.

Conventions
-----------
* A **region** is ``(x0, y0, x1, y1)``: a sub-rectangle of a wall's screen as fractions of the
  wall's width and height, origin at the wall's lower-left corner (``pa``), x along the wall's
  right axis, y along its up axis (as seen from inside the CAVE). ``(0, 0, 1, 1)`` is the whole
  wall. Its corners are a sub-screen, so its off-axis frustum is Kooima's frustum of those
  corners (:func:`region_frustum`); since it shares the wall's view matrix it is also the wall's
  projection followed by a 2D crop of clip space (:func:`crop_matrix`), which the renderer uses.
* **Output coordinates** ``(u, v)`` are fractions of an output's framebuffer, origin lower-left,
  v up (OpenGL's window convention); **image coordinates** ``(s, t)`` are fractions of the eye
  image the output shows (its region, rendered), origin lower-left too.
* A **keystone** warp is a 3x3 homography ``H`` (column vectors, homogeneous) with
  ``[u, v, 1] ~ H @ [s, t, 1]``: where each point of the image is drawn in the framebuffer. It is
  made from four measured corners (:func:`homography`, the normalised DLT): the output positions
  of the image's lower-left, lower-right, upper-right and upper-left corners.
* A **warp mesh** is a grid of nodes spread evenly over the output's framebuffer (node ``(i, j)``
  at ``u = i / (nx - 1)``, ``v = j / (ny - 1)``, row 0 at the bottom), each holding the image
  point ``(s, t)`` drawn there; between nodes it is interpolated bilinearly; a NaN node is
  outside the image (drawn black). Files are VESA MPCDI geometry warp maps: PFM (Portable Float
  Map, 3-channel ``PF``), whose rows run bottom to top and whose scale's sign gives the byte order
  (negative: little-endian). Each pixel is ``(x, y, 0)`` in MPCDI's 2D normalised coordinates,
  origin at the *top*-left, y down, so ``s = x`` and ``t = 1 - y`` (:func:`read_warp_map`,
  :func:`write_warp_map`).
* **Mirroring** (rear projection) flips the framebuffer before the warp: mirror-x maps ``u`` to
  ``1 - u``, mirror-y ``v`` to ``1 - v``.
* **Colour** (per output, per pixel; :func:`present_colour`): values are 0..1 as rendered, made
  for a reference display of gamma :data:`REFERENCE_GAMMA` (2.2). The light meant is
  ``L = c ** 2.2``; the output emits ``L' = b + (1 - b) * gain * w * L``, where ``w`` is the
  blend weight (in light, so the weights of overlapping outputs sum to 1) and ``b`` the black
  level, raised only where the output does not overlap another (``w == 1``); the value sent is
  ``L' ** (1 / gamma)`` with ``gamma`` the projector's own. With gain 1, black 0, no blend and
  gamma 2.2 the value is ``c`` unchanged (the GL pass then is a plain copy, bit for bit).
* **Blend masks** are images over the eye image (one weight per image pixel, in light, 0..1).
  Made from the overlap geometry (:func:`blend_weights`): each output's weight at a point is its
  distance to the nearest edge of its region that is not on the wall's border, divided by the
  sum of those distances of every output covering the point, raised to ``exponent`` and
  renormalised (1 = a linear ramp in light). Read from a grey PNG (8 or 16 bit; by
  :func:`wall_node.gl.present.read_blend_image`, the core reads no images), the values are
  weights in light.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cave.errors import CaveError
from cave.geometry.projection import off_axis_basis
from cave.geometry.screens import ScreenBasis, screen_basis

Region = tuple[float, float, float, float]
FULL: Region = (0.0, 0.0, 1.0, 1.0)
#: The display gamma rendered values are meant for.
REFERENCE_GAMMA = 2.2
#: Weights this close to 1 count as "not overlapping" for the black level.
NO_OVERLAP = 1.0 - 1e-4
#: Distance (m) standing in for "no blend edge" (a region edge on the wall's border).
_FAR_M = 1e3
#: Region edges closer than this (fraction) to the wall's border are on it.
EDGE_TOLERANCE = 1e-6


class WarpError(CaveError, ValueError):
    """A region, warp, mesh file or blend mask that cannot be used."""


# --------------------------------------------------------------------------------------------
# Regions and their frusta
# --------------------------------------------------------------------------------------------


def check_region(region: Sequence[float]) -> Region:
    """``region`` as four floats, or :class:`WarpError` unless 0 <= x0 < x1 <= 1 (and y)."""
    try:
        x0, y0, x1, y1 = (float(v) for v in region)
    except (TypeError, ValueError):
        raise WarpError(f"a region is four numbers x0, y0, x1, y1, got {region!r}") from None
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise WarpError(f"region {[x0, y0, x1, y1]} is not finite")
    if not (x0 < x1 and y0 < y1):
        raise WarpError(f"region {[x0, y0, x1, y1]} is empty: need x0 < x1 and y0 < y1")
    return (x0, y0, x1, y1)


def region_corners(basis: ScreenBasis, region: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sub-screen's corners ``pa``, ``pb``, ``pc`` (m, CAVE frame) of ``region`` of a wall."""
    x0, y0, x1, y1 = check_region(region)
    right, up = basis.right * basis.width, basis.up * basis.height
    pa = basis.pa + x0 * right + y0 * up
    return pa, basis.pa + x1 * right + y0 * up, basis.pa + x0 * right + y1 * up


def region_basis(basis: ScreenBasis, region: Sequence[float]) -> ScreenBasis:
    """The screen basis of a region (same axes as the wall, its own size and corners)."""
    return screen_basis(*region_corners(basis, region))


def region_frustum(basis: ScreenBasis, region: Sequence[float], eye, near: float, far: float):
    """Projection and view (4x4 float64) of the off-axis frustum of ``region`` for ``eye``."""
    return off_axis_basis(region_basis(basis, region), eye, near, far)


def crop_matrix(region: Sequence[float]) -> np.ndarray:
    """The clip-space crop ``C`` with ``C @ P_wall`` the projection of ``region`` (same view).

    x_ndc in the region's [-1, 1] is ``(x_ndc_wall - (x0 + x1 - 1)) / (x1 - x0)``; in clip space
    (before the divide by w) that is ``x' = a x + b w``.
    """
    x0, y0, x1, y1 = check_region(region)
    c = np.eye(4)
    c[0, 0], c[0, 3] = 1.0 / (x1 - x0), -(x0 + x1 - 1.0) / (x1 - x0)
    c[1, 1], c[1, 3] = 1.0 / (y1 - y0), -(y0 + y1 - 1.0) / (y1 - y0)
    return c


def region_size(region: Sequence[float], resolution: tuple[int, int]) -> tuple[int, int]:
    """The pixels of ``region`` at the wall's ``resolution`` (rounded, at least 1x1)."""
    x0, y0, x1, y1 = check_region(region)
    return (max(1, round((x1 - x0) * resolution[0])), max(1, round((y1 - y0) * resolution[1])))


def region_from_metres(basis: ScreenBasis, lower_left_m: Sequence[float], size_m: Sequence[float]) -> Region:
    """A region given in metres along the wall (from its lower-left corner) as fractions."""
    return check_region((lower_left_m[0] / basis.width, lower_left_m[1] / basis.height,
                         (lower_left_m[0] + size_m[0]) / basis.width,
                         (lower_left_m[1] + size_m[1]) / basis.height))  # fmt: skip


@dataclass(frozen=True)
class Coverage:
    """How a wall's output regions cover it: area fractions, the parts outside, the overlaps."""

    uncovered: float  # fraction of the wall no region covers
    outside: tuple[int, ...]  # indices of regions that reach beyond the wall
    overlaps: tuple[tuple[int, int, Region], ...]  # (i, j, the intersection) for i < j


def intersect(a: Sequence[float], b: Sequence[float]) -> Region | None:
    """The intersection of two regions, or None when they share no area."""
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[2], b[2]), min(a[3], b[3])
    return (x0, y0, x1, y1) if x0 < x1 and y0 < y1 else None


def coverage(regions: Sequence[Sequence[float]]) -> Coverage:
    """The wall area left uncovered (exact, by the regions' edge grid), outsiders and overlaps."""
    regions = [check_region(r) for r in regions]
    outside = tuple(i for i, r in enumerate(regions)
                    if r[0] < -EDGE_TOLERANCE or r[1] < -EDGE_TOLERANCE or r[2] > 1 + EDGE_TOLERANCE
                    or r[3] > 1 + EDGE_TOLERANCE)  # fmt: skip
    xs = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[0], r[2]))})
    ys = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[1], r[3]))})
    uncovered = 0.0
    for xa, xb in zip(xs, xs[1:]):
        for ya, yb in zip(ys, ys[1:]):
            cx, cy = 0.5 * (xa + xb), 0.5 * (ya + yb)
            if not any(r[0] <= cx <= r[2] and r[1] <= cy <= r[3] for r in regions):
                uncovered += (xb - xa) * (yb - ya)
    overlaps = []
    for i, a in enumerate(regions):
        for j in range(i + 1, len(regions)):
            both = intersect(a, regions[j])
            if both is not None:
                overlaps.append((i, j, both))
    return Coverage(uncovered, outside, tuple(overlaps))


def uncovered_box(regions: Sequence[Sequence[float]]) -> Region:
    """The bounding box (wall fractions) of the parts of the wall no region covers (FULL if none)."""
    regions = [check_region(r) for r in regions]
    xs = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[0], r[2]))})
    ys = sorted({0.0, 1.0, *(min(max(v, 0.0), 1.0) for r in regions for v in (r[1], r[3]))})
    cells = [(xa, ya, xb, yb) for xa, xb in zip(xs, xs[1:]) for ya, yb in zip(ys, ys[1:])
             if not any(r[0] <= 0.5 * (xa + xb) <= r[2] and r[1] <= 0.5 * (ya + yb) <= r[3] for r in regions)]  # fmt: skip
    if not cells:
        return FULL
    return (min(c[0] for c in cells), min(c[1] for c in cells), max(c[2] for c in cells), max(c[3] for c in cells))


# --------------------------------------------------------------------------------------------
# Keystone: a homography from four corners
# --------------------------------------------------------------------------------------------

#: The image corners the four measured output corners belong to, in order.
UNIT_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])


def _normaliser(points: np.ndarray) -> np.ndarray:
    """Hartley's similarity: centroid to the origin, mean distance sqrt(2)."""
    centre = points.mean(axis=0)
    spread = np.sqrt(((points - centre) ** 2).sum(axis=1)).mean()
    s = math.sqrt(2.0) / spread
    return np.array([[s, 0.0, -s * centre[0]], [0.0, s, -s * centre[1]], [0.0, 0.0, 1.0]])


def homography(src: Sequence[Sequence[float]] | np.ndarray, dst: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    """The 3x3 ``H`` with ``dst ~ H @ src`` for four point pairs (normalised DLT, ``H[2, 2] = 1``).

    Raises :class:`WarpError` for non-finite points, or three of either four on one line.
    """
    src_a = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    dst_a = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    if src_a.shape != (4, 2) or dst_a.shape != (4, 2):
        raise WarpError(f"a homography needs four point pairs, got {len(src_a)} and {len(dst_a)}")
    if not (np.isfinite(src_a).all() and np.isfinite(dst_a).all()):
        raise WarpError("the corners of a homography are not finite")
    for name, pts in (("source", src_a), ("warp", dst_a)):
        _check_quad(pts, name)
    ts, td = _normaliser(src_a), _normaliser(dst_a)
    hs = np.c_[src_a, np.ones(4)] @ ts.T
    hd = np.c_[dst_a, np.ones(4)] @ td.T
    rows = []
    for (x, y, _), (u, v, _) in zip(hs, hd):
        rows.append([-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u])
        rows.append([0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v])
    _, _, vt = np.linalg.svd(np.array(rows))
    hn = vt[-1].reshape(3, 3)
    h = np.linalg.inv(td) @ hn @ ts
    if abs(h[2, 2]) < 1e-12:
        raise WarpError("the corners give a homography that sends the image's origin to infinity")
    return h / h[2, 2]


def _check_quad(pts: np.ndarray, name: str) -> None:
    scale = max(float(np.abs(pts).max()), 1e-12)
    for k in range(4):
        a, b, c = pts[k], pts[(k + 1) % 4], pts[(k + 2) % 4]
        cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if abs(cross) < 1e-9 * scale * scale:
            raise WarpError(f"three of the four {name} corners lie on one line: {pts.tolist()}")


def apply_homography(h: np.ndarray, points) -> np.ndarray:
    """``points`` (..., 2) mapped through ``h``; points sent to infinity become NaN."""
    p = np.asarray(points, dtype=np.float64)
    q = p @ h[:, :2].T + h[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = q[..., :2] / q[..., 2:3]
    out[~np.isfinite(out).all(axis=-1)] = np.nan
    return out


#: Keystone corners and warp-map nodes may lie at most this far (fractions) outside [0, 1].
WARP_REACH = 1.0


def keystone(corners: Sequence[Sequence[float]]) -> np.ndarray:
    """The homography image -> output from the measured output corners (LL, LR, UR, UL).

    Raises :class:`WarpError` unless the corners are finite, within :data:`WARP_REACH` of the
    framebuffer, and make a convex quadrilateral in that order (either winding: a mirrored
    image is convex too). A crossed or concave quad has no projective warp that keeps the
    image in one piece: the image's line at infinity would cross it.
    """
    pts = np.asarray(corners, dtype=np.float64).reshape(-1, 2)
    if pts.shape == (4, 2) and np.isfinite(pts).all():
        if (pts < -WARP_REACH).any() or (pts > 1.0 + WARP_REACH).any():
            raise WarpError(f"keystone corners {pts.tolist()} reach more than {WARP_REACH:g} framebuffer outside "
                            f"[0, 1]; they are fractions of the output's framebuffer")  # fmt: skip
        _check_quad(pts, "warp")
        d = np.roll(pts, -1, axis=0) - pts  # edge k: corner k -> corner k + 1
        turns = d[:, 0] * np.roll(d, -1, axis=0)[:, 1] - d[:, 1] * np.roll(d, -1, axis=0)[:, 0]
        if not (all(t > 0 for t in turns) or all(t < 0 for t in turns)):
            raise WarpError(f"keystone corners {pts.tolist()} do not make a convex quadrilateral in the order "
                            "lower-left, lower-right, upper-right, upper-left (crossed or concave)")  # fmt: skip
    return homography(UNIT_CORNERS, corners)


def mirror_matrix(mirror_x: bool, mirror_y: bool) -> np.ndarray:
    """The 3x3 flip of output coordinates applied before the warp."""
    m = np.eye(3)
    if mirror_x:
        m[0, 0], m[0, 2] = -1.0, 1.0
    if mirror_y:
        m[1, 1], m[1, 2] = -1.0, 1.0
    return m


def output_to_image(h: np.ndarray | None, mirror_x: bool = False, mirror_y: bool = False) -> np.ndarray:
    """The 3x3 that maps output coordinates to image coordinates: ``H^-1 @ mirror``."""
    inv = np.eye(3) if h is None else np.linalg.inv(h)
    m = inv @ mirror_matrix(mirror_x, mirror_y)
    return m / m[2, 2] if abs(m[2, 2]) > 1e-12 else m


# --------------------------------------------------------------------------------------------
# Warp meshes: MPCDI geometry warp maps (PFM)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WarpMesh:
    """Image coordinates ``(s, t)`` at each node, shape (ny, nx, 2), row 0 at the bottom."""

    st: np.ndarray

    def __post_init__(self) -> None:
        st = np.asarray(self.st, dtype=np.float32)
        if st.ndim != 3 or st.shape[2] != 2 or st.shape[0] < 2 or st.shape[1] < 2:
            raise WarpError(f"a warp mesh is at least 2x2 nodes of (s, t), got shape {st.shape}")
        object.__setattr__(self, "st", st)

    @property
    def size(self) -> tuple[int, int]:
        """(nx, ny): nodes across and up."""
        return (self.st.shape[1], self.st.shape[0])

    def sample(self, uv) -> np.ndarray:
        """Image coordinates at output points ``uv`` (..., 2), bilinear between nodes; NaN outside."""
        uv = np.asarray(uv, dtype=np.float64)
        nx, ny = self.size
        gx = np.clip(uv[..., 0], 0.0, 1.0) * (nx - 1)
        gy = np.clip(uv[..., 1], 0.0, 1.0) * (ny - 1)
        i0 = np.clip(np.floor(gx).astype(int), 0, nx - 2)
        j0 = np.clip(np.floor(gy).astype(int), 0, ny - 2)
        fx, fy = (gx - i0)[..., None], (gy - j0)[..., None]
        st = self.st.astype(np.float64)
        a, b = st[j0, i0], st[j0, i0 + 1]
        c, d = st[j0 + 1, i0], st[j0 + 1, i0 + 1]
        out = (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy
        inside = (uv[..., 0] >= 0) & (uv[..., 0] <= 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= 1)
        out[~inside] = np.nan
        return out


def mesh_from_homography(h: np.ndarray, nodes: tuple[int, int] = (33, 33)) -> WarpMesh:
    """The mesh of a keystone: each node holds ``H^-1`` of its output position."""
    nx, ny = nodes
    u, v = np.meshgrid(np.linspace(0.0, 1.0, nx), np.linspace(0.0, 1.0, ny))
    return WarpMesh(apply_homography(np.linalg.inv(h), np.stack([u, v], axis=-1)))


def write_pfm(path: str | Path, data: np.ndarray) -> None:
    """A 3-channel float32 PFM (``PF``), rows bottom to top, little-endian (scale -1)."""
    data = np.asarray(data, dtype="<f4")
    if data.ndim != 3 or data.shape[2] != 3:
        raise WarpError(f"a colour PFM holds (rows, columns, 3) floats, got shape {data.shape}")
    h, w, _ = data.shape
    with open(path, "wb") as f:
        f.write(f"PF\n{w} {h}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(data).tobytes())  # row 0 of data is the bottom row, as stored


#: Largest PFM side read (a warp map is a grid of nodes, not a photograph).
MAX_PFM_SIDE = 16384


def read_pfm(path: str | Path) -> np.ndarray:
    """A PFM file as float32 (rows, columns, channels), row 0 the bottom row as stored.

    Reads ``PF`` (3 channels) and ``Pf`` (1 channel), either byte order; raises
    :class:`WarpError` naming the file for anything else (wrong magic, bad header, short data).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise WarpError(f"{path}: cannot read the warp map: {exc.strerror}") from None
    fields: list[bytes] = []
    pos = 0
    while len(fields) < 4:  # magic, width, height, scale: separated by white space
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        end = pos
        while end < len(raw) and not raw[end : end + 1].isspace():
            end += 1
        if end == pos:
            raise WarpError(f"{path}: not a PFM file (the header ends early)")
        fields.append(raw[pos:end])
        pos = end
        if len(fields) == 1 and fields[0] not in (b"PF", b"Pf"):
            raise WarpError(f"{path}: not a PFM file (starts {raw[:8]!r}, expected 'PF' or 'Pf')")
    pos += 1  # the single white-space character before the data
    try:
        w, h, scale = int(fields[1]), int(fields[2]), float(fields[3])
    except ValueError:
        raise WarpError(f"{path}: bad PFM header {b' '.join(fields)!r}") from None
    if not (0 < w <= MAX_PFM_SIDE and 0 < h <= MAX_PFM_SIDE) or scale == 0 or not math.isfinite(scale):
        raise WarpError(f"{path}: bad PFM header: {w}x{h}, scale {scale}")
    channels = 3 if fields[0] == b"PF" else 1
    need = w * h * channels * 4
    if len(raw) - pos < need:
        raise WarpError(f"{path}: PFM data too short: {len(raw) - pos} bytes for {w}x{h}x{channels} floats")
    if len(raw) - pos > need:
        raise WarpError(f"{path}: PFM data too long: {len(raw) - pos} bytes for {w}x{h}x{channels} floats "
                        f"({need} bytes); is the header's size right?")  # fmt: skip
    dtype = "<f4" if scale < 0 else ">f4"
    data = np.frombuffer(raw, dtype=dtype, count=w * h * channels, offset=pos)
    return data.astype(np.float32).reshape(h, w, channels)


def write_warp_map(path: str | Path, mesh: WarpMesh) -> None:
    """``mesh`` as an MPCDI geometry warp map (PFM, ``(s, 1 - t, 0)`` per node)."""
    st = mesh.st
    out = np.zeros((*st.shape[:2], 3), np.float32)
    out[..., 0], out[..., 1] = st[..., 0], 1.0 - st[..., 1]
    write_pfm(path, out)


def read_warp_map(path: str | Path) -> WarpMesh:
    """An MPCDI geometry warp map (PFM) as a :class:`WarpMesh` (NaN nodes kept: outside)."""
    data = read_pfm(path)
    if data.shape[2] != 3:
        raise WarpError(f"{path}: a warp map is a 3-channel PFM ('PF'), this one has 1 channel")
    if data.shape[0] < 2 or data.shape[1] < 2:
        raise WarpError(f"{path}: a warp map needs at least 2x2 nodes, got {data.shape[1]}x{data.shape[0]}")
    st = np.empty((*data.shape[:2], 2), np.float32)
    st[..., 0], st[..., 1] = data[..., 0], 1.0 - data[..., 1]
    check_mesh(st, str(path))
    return WarpMesh(st)


def check_mesh(st: np.ndarray, where: str) -> None:
    """Refuse a warp mesh that cannot show an image: :class:`WarpError` naming ``where``.

    NaN nodes are outside the image (MPCDI's "no mapping") and allowed; infinite nodes, nodes
    further than :data:`WARP_REACH` outside the image, a map of NaN only, a map with no node
    on the image, and one whose nodes all show a single point are refused.
    """
    st = np.asarray(st, dtype=np.float64)
    if np.isinf(st).any():
        raise WarpError(f"{where}: the warp map has infinite nodes (NaN marks a node outside the image)")
    ok = np.isfinite(st).all(axis=-1)
    if not ok.any():
        raise WarpError(f"{where}: every node of the warp map is NaN: the output would be black")
    good = st[ok]
    if (good < -WARP_REACH).any() or (good > 1.0 + WARP_REACH).any():
        lo, hi = float(good.min()), float(good.max())
        raise WarpError(f"{where}: warp map nodes reach {lo:.4g}..{hi:.4g}; they are image fractions in [0, 1] "
                        f"(at most {WARP_REACH:g} outside; NaN for no mapping)")  # fmt: skip
    if not ((good >= 0.0) & (good <= 1.0)).all(axis=-1).any():
        raise WarpError(f"{where}: no node of the warp map lies on the image: the output would be black")
    if float(np.ptp(good[:, 0])) <= 1e-6 or float(np.ptp(good[:, 1])) <= 1e-6:
        raise WarpError(f"{where}: the warp map's nodes all lie on one line or point of the image "
                        "(a map of zeros?)")  # fmt: skip


# --------------------------------------------------------------------------------------------
# Blend masks and colour
# --------------------------------------------------------------------------------------------


def _edge_distance(region: Sequence[float], x: np.ndarray, y: np.ndarray, size_m: tuple[float, float]) -> np.ndarray:
    """Distance (m) from (x, y) (wall fractions) to the nearest blend edge of ``region``; 0 outside."""
    x0, y0, x1, y1 = region
    w, h = size_m
    d = np.full(np.broadcast(x, y).shape, _FAR_M)
    for edge, dist in ((x0, (x - x0) * w), (1.0 - x1, (x1 - x) * w), (y0, (y - y0) * h), (1.0 - y1, (y1 - y) * h)):
        if edge > EDGE_TOLERANCE:  # an edge on the wall's border blends with nothing
            d = np.minimum(d, dist)
    inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return np.where(inside, np.maximum(d, 0.0), 0.0)


def blend_weights(regions: Sequence[Sequence[float]], index: int, size: tuple[int, int],
                  wall_size_m: tuple[float, float] = (1.0, 1.0), exponent: float = 1.0) -> np.ndarray:  # fmt: skip
    """Output ``index``'s blend weights (in light) over its eye image of ``size`` (w, h) pixels.

    float64 (h, w), rows bottom to top (GL's texture rows), sampled at pixel centres. Where
    outputs overlap, the weights of all of them sum to 1 (see the module docstring).
    """
    regions = [check_region(r) for r in regions]
    if not 0 <= index < len(regions):
        raise WarpError(f"no output {index} among {len(regions)}")
    if not (math.isfinite(exponent) and exponent > 0):
        raise WarpError(f"the blend exponent must be positive, got {exponent}")
    x0, y0, x1, y1 = regions[index]
    w, h = size
    s = (np.arange(w) + 0.5) / w
    t = (np.arange(h) + 0.5) / h
    x, y = np.meshgrid(x0 + s * (x1 - x0), y0 + t * (y1 - y0))
    raw = np.array([_edge_distance(r, x, y, wall_size_m) for r in regions])
    top = raw.max(axis=0)  # per point: the ratios, hence the weights, do not change; no overflow
    with np.errstate(divide="ignore", invalid="ignore", under="ignore"):
        dists = np.where(top > 0, raw / np.where(top > 0, top, 1.0), 0.0) ** exponent
        total = dists.sum(axis=0)
        out = np.where(total > 0, dists[index] / np.where(total > 0, total, 1.0), 1.0)
    return out


#: The PNG file signature.
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: PNG colour types by number (the IHDR chunk's byte 9).
PNG_COLOUR_TYPES = {0: "grey", 2: "RGB", 3: "palette", 4: "grey with alpha", 6: "RGBA"}


def png_header(path: str | Path) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` from a PNG's IHDR chunk (no pixels decoded).

    Raises :class:`WarpError` naming the file when it cannot be read or is not a PNG.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(33)
    except OSError as exc:
        raise WarpError(f"{path}: cannot read the blend mask: {exc.strerror}") from None
    if not head.startswith(PNG_SIGNATURE):
        what = "an empty file" if not head else f"starts {head[:8]!r}"
        raise WarpError(f"{path}: the blend mask is not a PNG image ({what})")
    if len(head) < 33 or head[12:16] != b"IHDR":
        raise WarpError(f"{path}: the blend mask is a broken PNG (no IHDR header chunk)")
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    return width, height, head[24], head[25]


def check_blend_mask(path: str | Path, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """A blend mask's pixels ``(w, h)``; :class:`WarpError` unless it is an 8- or 16-bit grey PNG
    of the shape (aspect ratio within 1 %) of an output of ``size`` pixels.

    Only the header is read (the core decodes no images); the wall decodes the pixels.
    """
    width, height, depth, colour = png_header(path)
    if width < 1 or height < 1:
        raise WarpError(f"{path}: the blend mask is {width}x{height} pixels")
    if colour != 0 or depth not in (8, 16):
        kind = PNG_COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise WarpError(f"{path}: a blend mask is a grey PNG of 8 or 16 bits, this one is {kind}, {depth} bit")
    if size is not None:
        w, h = size
        if abs((width / height) / (w / h) - 1.0) > 0.01:
            raise WarpError(f"{path}: the blend mask is {width}x{height} pixels, not the shape of its output "
                            f"({w}x{h}); it is stretched over the output's image, so make it {w}x{h}")  # fmt: skip
    return width, height


def present_colour(c, weight=1.0, gain=(1.0, 1.0, 1.0), gamma: float = REFERENCE_GAMMA,
                   black: float = 0.0) -> np.ndarray:  # fmt: skip
    """The value an output sends for rendered value(s) ``c`` (..., 3) at blend ``weight``."""
    c = np.asarray(c, dtype=np.float64)
    w = np.asarray(weight, dtype=np.float64)[..., None] if np.ndim(weight) else float(weight)
    b_arr = np.where(np.asarray(weight) >= NO_OVERLAP, black, 0.0)
    b = b_arr[..., None] if np.ndim(b_arr) else float(b_arr)
    light = np.clip(c, 0.0, 1.0) ** REFERENCE_GAMMA
    out = b + (1.0 - b) * np.asarray(gain, dtype=np.float64) * w * light
    return np.clip(out, 0.0, 1.0) ** (1.0 / gamma)


def to_light(value, gamma: float = REFERENCE_GAMMA) -> np.ndarray:
    """The light a projector of ``gamma`` emits for ``value`` (0..1)."""
    return np.clip(np.asarray(value, dtype=np.float64), 0.0, 1.0) ** gamma


def from_light(light, gamma: float = REFERENCE_GAMMA) -> np.ndarray:
    """The value that makes a projector of ``gamma`` emit ``light`` (0..1)."""
    return np.clip(np.asarray(light, dtype=np.float64), 0.0, 1.0) ** (1.0 / gamma)



# --------------------------------------------------------------------------------------------
# A wall's outputs, resolved into numbers
# --------------------------------------------------------------------------------------------

#: The name of the one output a wall without ``outputs`` has.
WHOLE_WALL = "main"
#: A keystone this close to the identity (in every entry) is the identity.
IDENTITY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class OutputPlan:
    """One output of a wall in numbers: what :mod:`wall_node.gl.present` draws."""

    name: str
    index: int
    region: Region
    size: tuple[int, int]  # the output's framebuffer (or window viewport), pixels
    window: tuple[int, int, int, int] | None  # x, y, w, h inside the wall's window, from its top-left
    to_image: np.ndarray | None  # 3x3 output (u, v) -> image (s, t), keystone and mirror; None: identity
    mesh: WarpMesh | None  # a warp map (mirror applied to (u, v) before it); None: no mesh
    mirror: tuple[bool, bool]
    blend: str  # "auto", "none" or a mask image path
    regions: tuple[Region, ...]  # every output's region of the wall (for auto blending)
    wall_size_m: tuple[float, float]
    exponent: float = 1.0
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gamma: float = REFERENCE_GAMMA
    black: float = 0.0

    @property
    def plain_geometry(self) -> bool:
        """No keystone, mesh or mirror: each output pixel is the image pixel under it."""
        return self.to_image is None and self.mesh is None

    def weights(self, image_size: tuple[int, int], read_image=None) -> np.ndarray | None:
        """Blend weights over an eye image of ``image_size`` (rows bottom up), or None: all 1.

        A mask image is read by ``read_image(path, size)`` (the core reads no images:
        :func:`wall_node.gl.present.read_blend_image`).
        """
        if self.blend == "none":
            return None
        if self.blend == "auto":
            w = blend_weights(self.regions, self.index, image_size, self.wall_size_m, self.exponent)
        elif read_image is None:
            raise WarpError(f"output {self.name}: a blend mask image needs an image reader")
        else:
            w = np.asarray(read_image(self.blend, image_size), dtype=np.float64)
        return None if bool((w >= 1.0).all()) else w

    def plain_colour(self, weights: np.ndarray | None) -> bool:
        """Gain 1, black 0, no blend and gamma 2.2: the values pass unchanged."""
        return (weights is None and self.black == 0.0 and tuple(self.gain) == (1.0, 1.0, 1.0)
                and self.gamma == REFERENCE_GAMMA)  # fmt: skip


def plan_outputs(wall, scale: tuple[float, float] = (1.0, 1.0)) -> tuple[OutputPlan, ...]:
    """Every output of ``wall`` (a :class:`cave.config.Wall`), sizes scaled by ``scale``.

    A wall without ``outputs`` has one, :data:`WHOLE_WALL`, of the wall's resolution, covering it.
    Raises :class:`WarpError` for a warp map that cannot be read.
    """
    basis = wall.basis
    size_m = (basis.width, basis.height)
    sx, sy = scale

    def scaled(size: tuple[int, int]) -> tuple[int, int]:
        return (max(1, round(size[0] * sx)), max(1, round(size[1] * sy)))

    if not wall.outputs:
        return (OutputPlan(WHOLE_WALL, 0, FULL, scaled(tuple(wall.resolution)), None, None, None, (False, False),
                           "none", (FULL,), size_m),)  # fmt: skip
    regions = tuple(check_region(o.region) for o in wall.outputs)
    plans = []
    for i, o in enumerate(wall.outputs):
        if o.resolution is not None:
            size = scaled(tuple(o.resolution))
        elif o.window is not None:
            size = scaled(tuple(o.window[2:]))
        else:
            size = scaled(region_size(o.region, tuple(wall.resolution)))
        mirror = ("x" in o.mirror, "y" in o.mirror)
        mesh, h = None, None
        if isinstance(o.warp, str) and o.warp:
            mesh = read_warp_map(o.warp)
        elif o.warp:
            h = keystone(o.warp)
        to_image = None
        if mesh is None and (h is not None or any(mirror)):
            to_image = output_to_image(h, *mirror)
            if np.abs(to_image - np.eye(3)).max() <= IDENTITY_TOLERANCE:
                to_image = None
        plans.append(OutputPlan(o.name, i, regions[i], size, o.window, to_image, mesh, mirror, o.blend, regions,
                                size_m, o.blend_exponent, tuple(o.gain), o.gamma, o.black_level))  # fmt: skip
    return tuple(plans)
