"""A curved wall's output calibrated to the screen: the CAVE point each output pixel shows.

Projector calibration tools measure, per output, which point of the screen each pixel lights
(e.g. an MPCDI 3D profile's geometry warp: x, y, z per node). ``walls[].outputs[].surface_points``
names such a grid as a 3-channel PFM (``cave.projectors.warpmap``'s reader): node (i, j) of an
nx x ny grid at (s, t) = (i / (nx - 1), j / (ny - 1)) of the output's image (its pixels; before
its warp where it has one, usually none), the first stored row at the bottom (this project's
warp-map layout), bilinear between nodes; a NaN node shows no screen. A curved wall's renderer (``wall_node.gl.curved``) then takes each pixel's
point from it instead of from the surface and the output's region. Pure numpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cave.geometry.curved import SurfaceError
from cave.projectors.regions import WarpError
from cave.projectors.warpmap import read_pfm, write_pfm


def read_point_nodes(path: str | Path) -> np.ndarray:
    """A calibration's surface points: a 3-channel PFM of nodes (rows, columns, 3), CAVE metres.

    Node (i, j) of an nx x ny grid sits at output (u, v) = (i / (nx - 1), j / (ny - 1)) of the
    output's pixels, row 0 (the first stored) at the bottom, as this project's warp maps
    (``cave.projectors.warpmap``, layout ``cave``); a NaN node shows no screen. Raises
    :class:`SurfaceError` (a file that is not such a grid)."""
    try:
        data = read_pfm(path)
    except WarpError as exc:
        raise SurfaceError(str(exc)) from None
    if data.shape[2] != 3:
        raise SurfaceError(f"{path}: a grid of surface points holds x, y, z per node (a 3-channel PF file), got 1 channel")
    if data.shape[0] < 2 or data.shape[1] < 2:
        raise SurfaceError(f"{path}: {data.shape[1]}x{data.shape[0]} nodes; at least 2x2 are needed")
    finite = np.isfinite(data).all(axis=-1)
    if np.isinf(data).any() or not finite.any():
        raise SurfaceError(f"{path}: nodes must be finite points (or NaN for none)")
    if np.abs(data[finite]).max() > 1e5:
        raise SurfaceError(f"{path}: a node lies {float(np.abs(data[finite]).max()):.3g} m from the CAVE origin; "
                           "expected CAVE metres")  # fmt: skip
    return data.astype(np.float64)


def points_from_nodes(nodes: np.ndarray, u: Any, v: Any) -> np.ndarray:
    """The points (..., 3) at output (u, v) in [0, 1]^2, bilinear between the grid's nodes
    (:func:`read_point_nodes`); NaN where a node of the cell is NaN or (u, v) is outside."""
    u, v = np.asarray(u, dtype=np.float64), np.asarray(v, dtype=np.float64)
    ny, nx, _ = nodes.shape
    x, y = u * (nx - 1), v * (ny - 1)
    i = np.clip(np.floor(x).astype(np.int64), 0, nx - 2)
    j = np.clip(np.floor(y).astype(np.int64), 0, ny - 2)
    fx, fy = (x - i)[..., None], (y - j)[..., None]
    out = ((1 - fx) * (1 - fy) * nodes[j, i] + fx * (1 - fy) * nodes[j, i + 1]
           + (1 - fx) * fy * nodes[j + 1, i] + fx * fy * nodes[j + 1, i + 1])  # fmt: skip
    out[(u < 0) | (u > 1) | (v < 0) | (v > 1)] = np.nan
    return out


def write_point_nodes(path: str | Path, nodes: np.ndarray) -> None:
    """Write a grid of surface points (rows from the bottom, x y z per node) as :func:`read_point_nodes` reads it."""
    write_pfm(path, np.asarray(nodes, dtype=np.float32))
