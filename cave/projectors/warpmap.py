"""Warp meshes: VESA MPCDI geometry warp maps (PFM files) and the grid of nodes they hold.

A **warp mesh** is a grid of nodes spread evenly over the output's framebuffer (node ``(i, j)``
at ``u = i / (nx - 1)``, ``v = j / (ny - 1)``, row 0 at the bottom), each holding the image
point ``(s, t)`` drawn there; between nodes it is interpolated bilinearly; a NaN node is outside
the image (drawn black). Files are VESA MPCDI geometry warp maps: PFM (Portable Float Map,
3-channel ``PF``), whose rows run bottom to top and whose scale's sign gives the byte order
(negative: little-endian). Each pixel is ``(x, y, 0)`` in MPCDI's 2D normalised coordinates,
origin at the *top*-left, y down, so ``s = x`` and ``t = 1 - y`` (:func:`read_warp_map`,
:func:`write_warp_map`).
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

    YAML_FORM: ClassVar[str] = "warp map: text (PFM path)"
    path: str  # the file, resolved against the config file's folder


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
