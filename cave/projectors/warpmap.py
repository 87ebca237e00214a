"""Warp meshes: VESA MPCDI geometry warp maps (PFM files) and the grid of nodes they hold.

A **warp mesh** is a grid of nodes spread evenly over the output's framebuffer (node ``(i, j)``
at ``u = i / (nx - 1)``, ``v = j / (ny - 1)``, row 0 at the bottom), each holding the image
point ``(s, t)`` drawn there; between nodes it is interpolated bilinearly; a NaN node is outside
the image (drawn black). Files are VESA MPCDI geometry warp maps: PFM (Portable Float Map,
3-channel ``PF``), whose rows run bottom to top and whose scale's sign gives the byte order
(negative: little-endian). Each pixel is ``(x, y, 0)`` in MPCDI's 2D normalised coordinates,
origin at the *top*-left, y down, so ``s = x`` and ``t = 1 - y`` (:func:`read_warp_map`,
:func:`write_warp_map`).

Two **layouts** of the nodes in a PFM file (:data:`LAYOUTS`): ``cave``, this project's own (as
above: the first stored row at the bottom, node ``i`` of ``n`` at ``i / (n - 1)``), and
``mpcdi``, VESA's (the first stored row at the *top* of the framebuffer, node ``i`` of ``n`` at
the cell centre ``(i + 0.5) / n``, values held beyond the outer centres). A cell-centred grid
is turned into the exactly equal corner grid of ``2n + 1`` nodes (:func:`corners_from_cell_centres`),
so the renderer draws both layouts one way.
"""


import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from cave.projectors.keystone import WARP_REACH, apply_homography
from cave.projectors.regions import WarpError


@dataclass(frozen=True)
class WarpMap:
    """``outputs[].warp: FILE``: a VESA MPCDI geometry warp map (PFM) file, read once at load by
    :func:`read_warp_map` (a variant of the schema's ``Warp``)."""

    YAML_FORM: ClassVar[str] = "warp map: text (PFM path) or {map: PFM path, layout: cave | mpcdi}"
    path: str  # the file, resolved against the config file's folder
    layout: str = "cave"  # how the file's nodes lie: cave (first row at the bottom, corner nodes) or mpcdi


#: The node layouts of a PFM warp map (see the module's docstring).
LAYOUTS = ("cave", "mpcdi")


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
    Path(path).write_bytes(pfm_bytes(data))


def pfm_bytes(data: np.ndarray) -> bytes:
    """The bytes of :func:`write_pfm`: row 0 of ``data`` stored first."""
    data = np.asarray(data, dtype="<f4")
    if data.ndim != 3 or data.shape[2] != 3:
        raise WarpError(f"a colour PFM holds (rows, columns, 3) floats, got shape {data.shape}")
    h, w, _ = data.shape
    return f"PF\n{w} {h}\n-1.0\n".encode("ascii") + np.ascontiguousarray(data).tobytes()


#: Largest PFM side read (a warp map is a grid of nodes, not a photograph).
MAX_PFM_SIDE = 16384


def read_pfm(path: str | Path) -> np.ndarray:
    """A PFM file as float32 (rows, columns, channels), row 0 the first row stored.

    Reads ``PF`` (3 channels) and ``Pf`` (1 channel), either byte order; raises
    :class:`WarpError` naming the file for anything else (wrong magic, bad header, short data).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise WarpError(f"{path}: cannot read the warp map: {exc.strerror}") from None
    return parse_pfm(raw, str(path))


def parse_pfm(raw: bytes, path: str) -> np.ndarray:
    """:func:`read_pfm` of the bytes ``raw``; errors name ``path``."""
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


def read_warp_map(path: str | Path, layout: str = "cave") -> WarpMesh:
    """An MPCDI geometry warp map (PFM) as a :class:`WarpMesh` (NaN nodes kept: outside);
    ``layout``: how its nodes lie (:data:`LAYOUTS`)."""
    return mesh_from_pfm(read_pfm(path), str(path), layout)


def mesh_from_pfm(data: np.ndarray, path: str, layout: str = "cave") -> WarpMesh:
    """The mesh of a PFM's data (rows as stored) in ``layout``; errors name ``path``."""
    if layout not in LAYOUTS:
        raise WarpError(f"{path}: unknown warp map layout {layout!r} (expected one of {', '.join(LAYOUTS)})")
    if data.shape[2] != 3:
        raise WarpError(f"{path}: a warp map is a 3-channel PFM ('PF'), this one has 1 channel")
    least = 2 if layout == "cave" else 1
    if data.shape[0] < least or data.shape[1] < least:
        raise WarpError(f"{path}: a warp map needs at least {least}x{least} nodes, got {data.shape[1]}x{data.shape[0]}")
    st = np.empty((*data.shape[:2], 2), np.float32)
    st[..., 0], st[..., 1] = data[..., 0], 1.0 - data[..., 1]
    check_mesh(st, str(path))
    if layout == "mpcdi":  # the first stored row is the top: make row 0 the bottom, then corner nodes
        st = corners_from_cell_centres(st[::-1])
    return WarpMesh(st)


def corners_from_cell_centres(st: np.ndarray) -> np.ndarray:
    """The corner grid (node ``k`` of ``2n + 1`` at ``k / (2n)``) equal to a cell-centred grid.

    ``st`` (ny, nx, 2): node ``(i, j)`` at ``((i + 0.5) / nx, (j + 0.5) / ny)``, bilinear between
    centres and held constant beyond the outer ones. That function is bilinear on every cell
    whose corners are cell centres or edges, so its values at the ``2n + 1`` points ``k / (2n)``
    (odd ``k``: the nodes themselves; even ``k``: the midpoints between two nodes, and copies
    of the outer nodes at the edges) hold it exactly, bilinear between them. Built by copies
    and means only, so a NaN node spreads to exactly the points its weight is not zero at.
    """
    st = np.asarray(st, dtype=np.float32)

    def refine(a: np.ndarray, axis: int) -> np.ndarray:
        a = np.moveaxis(a, axis, 0)
        n = a.shape[0]
        out = np.empty((2 * n + 1, *a.shape[1:]), np.float32)
        out[1::2] = a
        out[0], out[-1] = a[0], a[-1]
        out[2:-1:2] = 0.5 * a[:-1] + 0.5 * a[1:]
        return np.moveaxis(out, 0, axis)

    return refine(refine(st, 0), 1)


def cell_centre_grid(size: tuple[int, int]) -> np.ndarray:
    """Output points ``(u, v)`` (ny, nx, 2) of a cell-centred grid of ``size`` nodes, row 0 at the bottom."""
    nx, ny = size
    u, v = np.meshgrid((np.arange(nx) + 0.5) / nx, (np.arange(ny) + 0.5) / ny)
    return np.stack([u, v], axis=-1)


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
