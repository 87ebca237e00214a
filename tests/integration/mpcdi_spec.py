"""MPCDI packages written by hand from the specification (not by cave.projectors.mpcdi), for tests.

The layout (VESA MPCDI v2.0, 2D media profile, as Scalable Display's reader and PyMPCDI read it):
a zip of ``mpcdi.xml`` and the PFM/PNG files its ``<fileset>`` elements name. Warp nodes in
VESA's layout: the first stored PFM row is the top of the projector's framebuffer, node ``i``
of ``n`` at ``(i + 0.5) / n``; each node ``(x, y, 0)`` with ``x = s``, ``y = 1 - t``.
"""

from __future__ import annotations

import io
import struct
import zipfile
import zlib

import numpy as np

from cave.projectors import apply_homography


def pfm(data: np.ndarray, little: bool = True) -> bytes:
    """A PFM file: ``data`` (rows as stored, columns, 3) floats."""
    data = np.asarray(data, dtype="<f4" if little else ">f4")
    h, w, c = data.shape
    return f"{'PF' if c == 3 else 'Pf'}\n{w} {h}\n{-1.0 if little else 1.0}\n".encode() + data.tobytes()


def vesa_nodes(to_image: np.ndarray, n: tuple[int, int]) -> np.ndarray:
    """Nodes in VESA's layout of the warp ``to_image`` (3x3, output (u, v) -> image (s, t)):
    ``(rows stored top first, columns, 3)`` float32 ``(s, 1 - t, 0)`` at the cell centres."""
    nx, ny = n
    rows = []
    for r in range(ny):  # stored row r: the (r + 0.5)/ny-th from the top
        v = 1.0 - (r + 0.5) / ny
        u = (np.arange(nx) + 0.5) / nx
        st = apply_homography(to_image, np.stack([u, np.full(nx, v)], axis=-1))
        rows.append(np.stack([st[:, 0], 1.0 - st[:, 1], np.zeros(nx)], axis=-1))
    return np.array(rows, dtype=np.float32)


def cave_nodes(to_image: np.ndarray, n: tuple[int, int]) -> np.ndarray:
    """Nodes in this project's layout (first row at the bottom, node i at i/(n-1)), (s, 1 - t, 0)."""
    nx, ny = n
    u, v = np.meshgrid(np.linspace(0, 1, nx), np.linspace(0, 1, ny))
    st = apply_homography(to_image, np.stack([u, v], axis=-1))
    return np.stack([st[..., 0], 1.0 - st[..., 1], np.zeros_like(u)], axis=-1).astype(np.float32)


def png_grey(values: np.ndarray, depth: int = 8, colour: int = 0) -> bytes:
    """A grey PNG of ``values`` in [0, 1] (rows top first), 8 or 16 bit (colour 2: RGB of it)."""
    top = 255 if depth == 8 else 65535
    v = np.round(np.clip(values, 0, 1) * top).astype(">u1" if depth == 8 else ">u2")
    if colour == 2:
        v = np.repeat(v[..., None], 3, axis=-1)
    rows = b"".join(b"\0" + row.tobytes() for row in v)

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", v.shape[1], v.shape[0], depth, colour, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")


def region_xml(rid: str, size, rect, res: str = "xResolution") -> str:
    x, y, w, h = rect
    yres = res.replace("x", "y").replace("X", "Y")
    return f'<region id="{rid}" {res}="{size[0]}" {yres}="{size[1]}" x="{x}" y="{y}" xsize="{w}" ysize="{h}"/>'


def fileset_xml(rid: str, warp: str = "warp.pfm", alpha: str | None = None, beta: str | None = None,
                gamma: float = 2.2, depth: int = 8, interpolation: str = "linear") -> str:  # fmt: skip
    maps = ""
    if alpha:
        maps += (f"<alphaMap><path>{alpha}</path><componentDepth>1</componentDepth><bitDepth>{depth}</bitDepth>"
                 f"<gammaEmbedded>{gamma}</gammaEmbedded></alphaMap>")  # fmt: skip
    if beta:
        maps += f"<betaMap><path>{beta}</path><componentDepth>1</componentDepth><bitDepth>{depth}</bitDepth></betaMap>"
    return (f'<fileset region="{rid}"><geometryWarpFile><path>{warp}</path><geometricUnit>mm</geometricUnit>'
            f"<interpolation>{interpolation}</interpolation><originOf3DData>idealEyePoint</originOf3DData>"
            f"</geometryWarpFile>{maps}</fileset>")  # fmt: skip


def mpcdi_xml(regions: str, filesets: str, buffer=(1400, 1120), profile: str = "2d", res: str = "xResolution") -> str:
    yres = res.replace("x", "y").replace("X", "Y")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<MPCDI profile="{profile}" geometry="1" version="2.0" '
            f'date="2026-12-24 00:00:00"><display><buffer id="b" {res}="{buffer[0]}" {yres}="{buffer[1]}">'
            f"{regions}</buffer></display><files>{filesets}</files></MPCDI>\n")  # fmt: skip


def package(members: dict[str, bytes | str]) -> bytes:
    """A zip of ``members`` (text is UTF-8)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, body in members.items():
            z.writestr(name, body.encode() if isinstance(body, str) else body)
    return buf.getvalue()


def one_region(rid: str, to_image: np.ndarray, n=(33, 27), size=(1280, 1024), rect=(0.0, 0.0, 0.6, 1.0),
               layout: str = "mpcdi", alpha: np.ndarray | None = None, beta: np.ndarray | None = None,
               res: str = "xResolution", depth: int = 16, gamma: float = 2.2) -> bytes:  # fmt: skip
    """A package of one region ``rid`` whose warp is ``to_image`` at ``n`` nodes in ``layout``;
    ``alpha`` (weights in light) and ``beta`` (black, light) over the output's pixels, rows bottom up."""
    nodes = vesa_nodes(to_image, n) if layout == "mpcdi" else cave_nodes(to_image, n)
    members: dict[str, bytes | str] = {"warp.pfm": pfm(nodes)}
    if alpha is not None:
        members["alpha.png"] = png_grey((alpha ** (1.0 / gamma))[::-1], depth)
    if beta is not None:
        members["beta.png"] = png_grey(beta[::-1], depth)
    xml = mpcdi_xml(region_xml(rid, size, rect, res),
                    fileset_xml(rid, "warp.pfm", "alpha.png" if alpha is not None else None,
                                "beta.png" if beta is not None else None, gamma, depth), res=res)  # fmt: skip
    return package({"mpcdi.xml": xml, **members})
