"""VESA MPCDI packages: the ``.mpcdi`` zip that projector calibration tools export, read and written.

A package is a zip holding ``mpcdi.xml`` (some writers name it ``mpacs.xml``) and the files it
names. The XML's root is ``<MPCDI profile=".." version="1.0|2.0">``; ``<display>`` holds
``<buffer id xResolution yResolution>`` elements (an image generator's framebuffer, here: the
wall), each holding ``<region id xResolution yResolution x y xsize ysize>`` (one projector: its
pixels, and its place in the buffer as fractions, origin top-left, y down); ``<files>`` holds
one ``<fileset region=ID>`` per region with ``<geometryWarpFile><path>`` (a PFM),
``<alphaMap><path>`` (a grey PNG of blend weights over the projector's pixels, light =
``(value / max) ^ gammaEmbedded``) and ``<betaMap><path>`` (a grey PNG: the light added per
projector pixel, the black level). Attribute names are matched without case (writers spell
``xResolution``, ``XResolution`` and ``Xresolution``).

Only the 2D media profile (``profile="2d"``) is read: each warp node ``(x, y, 0)`` is the image
point shown at that projector pixel, in the region's own normalised coordinates (origin
top-left, y down): ``s = x``, ``t = 1 - y``. Its node layout is VESA's (first stored row at the
top of the framebuffer, node ``i`` of ``n`` at ``(i + 0.5) / n``; :mod:`cave.projectors.warpmap`)
unless the config says ``layout: cave``. Sources: docs/projectors.md, "MPCDI packages".

Reading is pure (zipfile, ElementTree, numpy; nothing evaluated or unpickled) and bounded: at
most :data:`MAX_MEMBERS` members, :data:`MAX_TOTAL_BYTES` uncompressed in all (as the zip's
directory declares them; zipfile stops each member at its declared size and checks its CRC),
:data:`MAX_XML_BYTES` of ASCII-compatible XML with no DTD (so no entity can be declared, let
alone expanded, whatever the Expat version),
PFM sides up to :data:`~cave.projectors.warpmap.MAX_PFM_SIDE`. Every problem is one
:class:`WarpError` line naming the package and the element. The PNG maps' pixels are decoded by
the wall (the core decodes no images): the core checks their headers and keeps their bytes.
"""

from __future__ import annotations

import io
import math
import posixpath
import re
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar
from xml.etree import ElementTree

import numpy as np

from cave.projectors.blend import NO_OVERLAP, PNG_COLOUR_TYPES, PNG_SIGNATURE
from cave.projectors.keystone import WARP_REACH, apply_homography
from cave.projectors.regions import WarpError
from cave.projectors.warpmap import LAYOUTS, WarpMesh, cell_centre_grid, mesh_from_pfm, parse_pfm, pfm_bytes

#: The most members a package may hold.
MAX_MEMBERS = 1024
#: The most bytes its members may hold in all, uncompressed (a 16384x16384 PFM alone is 3 GiB: refused).
MAX_TOTAL_BYTES = 1024 * 1024 * 1024
#: The most bytes of ``mpcdi.xml``.
MAX_XML_BYTES = 8 * 1024 * 1024
#: The largest buffer or region side, pixels.
MAX_SIDE = 32768
#: The names of the package's XML, in the order looked for.
XML_NAMES = ("mpcdi.xml", "mpacs.xml")
#: Slack on a region's edges against its buffer's (fractions).
REGION_SLACK = 1e-6


@dataclass(frozen=True)
class MpcdiRegion:
    """``outputs[].warp: {mpcdi: FILE.mpcdi, region: ID}``: one region of a VESA MPCDI package,
    read at load by :func:`read_package` (a variant of the schema's ``Warp``)."""

    YAML_FORM: ClassVar[str] = "MPCDI package: {mpcdi: FILE.mpcdi, region: ID, layout: mpcdi | cave}"
    path: str  # the package, resolved against the config file's folder
    region: str  # the region's id in the package's mpcdi.xml
    layout: str = "mpcdi"  # how its warp file's nodes lie: mpcdi (VESA's, the default) or cave


@dataclass(frozen=True)
class PackageMap:
    """An alpha or beta map of a package: a grey PNG over the region's pixels (not decoded here)."""

    name: str  # "package.mpcdi:member.png", for messages
    png: bytes
    size: tuple[int, int]  # pixels, width x height
    gamma: float = 1.0  # light = (value / max) ^ gamma (an alpha map's gammaEmbedded; 1 for a beta map)

    def light(self, read_png, size: tuple[int, int]) -> np.ndarray:
        """The map's light (h, w) at ``size``, rows bottom up; ``read_png(bytes, name, size)`` decodes
        the PNG into values in [0, 1] (rows bottom up)."""
        v = np.asarray(read_png(self.png, self.name, size), dtype=np.float64)
        return v if self.gamma == 1.0 else v**self.gamma


@dataclass(frozen=True)
class PackageRegion:
    """One region of a package, read: its place, its pixels, its warp mesh and maps."""

    package: str
    id: str
    buffer: str
    buffer_size: tuple[int, int]
    size: tuple[int, int]  # the region's pixels (the projector's framebuffer)
    rect: tuple[float, float, float, float]  # x, y, xsize, ysize in the buffer: fractions, origin top-left
    nodes: np.ndarray  # the warp file's data (rows as stored, (x, y, z) per node)
    mesh: WarpMesh
    alpha: PackageMap | None = None
    beta: PackageMap | None = None

    @property
    def wall_region(self) -> tuple[float, float, float, float]:
        """The rectangle as an ``outputs[].region``: x0, y0, x1, y1 from the lower-left."""
        x, y, w, h = self.rect
        return (x, 1.0 - y - h, x + w, 1.0 - y)


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _local(tag: str) -> str:
    """An element's name without its namespace, in lower case."""
    return tag.rsplit("}", 1)[-1].lower()


def _attrs(el: ElementTree.Element) -> dict[str, str]:
    return {_local(k): v for k, v in el.attrib.items()}


def _children(el: ElementTree.Element, name: str) -> list[ElementTree.Element]:
    return [c for c in el if _local(c.tag) == name.lower()]


def _child(el: ElementTree.Element, name: str) -> ElementTree.Element | None:
    found = _children(el, name)
    return found[0] if found else None


def _text(el: ElementTree.Element | None) -> str:
    return (el.text or "").strip() if el is not None else ""


def _describe(el: ElementTree.Element) -> str:
    a = _attrs(el)
    key = "id" if "id" in a else ("region" if "region" in a else None)
    return f'<{_local(el.tag) if el.tag else "?"}{f" {key}={a[key]!r}" if key else ""}>'


class _Package:
    """An open package: its members, bounded, and errors that name it."""

    def __init__(self, path: str | Path):
        self.path = str(path)
        try:
            self.zip = zipfile.ZipFile(path)
        except FileNotFoundError:
            raise WarpError(f"{path}: the MPCDI package does not exist") from None
        except IsADirectoryError:
            raise WarpError(f"{path}: the MPCDI package is a folder, not a .mpcdi file") from None
        except OSError as exc:
            raise WarpError(f"{path}: cannot read the MPCDI package: {exc.strerror or exc}") from None
        except (zipfile.BadZipFile, ValueError, EOFError):
            raise WarpError(f"{path}: not an MPCDI package (not a zip file)") from None
        except NotImplementedError as exc:  # a damaged or unknown zip version
            raise WarpError(f"{path}: the MPCDI package cannot be read as a zip: {exc}") from None
        infos = self.zip.infolist()
        if len(infos) > MAX_MEMBERS:
            raise WarpError(f"{path}: the MPCDI package has {len(infos)} members, more than {MAX_MEMBERS}")
        total = sum(i.file_size for i in infos)
        if total > MAX_TOTAL_BYTES:
            raise WarpError(f"{path}: the MPCDI package holds {total} bytes uncompressed, more than "
                            f"{MAX_TOTAL_BYTES}")  # fmt: skip
        self.members = {i.filename: i for i in infos if i.filename and not i.filename.endswith("/")}

    def fail(self, what: str) -> WarpError:
        return WarpError(f"{self.path}: {what}")

    def name(self, raw: str, where: str) -> str:
        """The member a ``<path>`` names (relative to the package's root; ``./`` and ``\\`` allowed)."""
        clean = posixpath.normpath(raw.strip().replace("\\", "/")).lstrip("/")
        if clean in self.members:
            return clean
        lower = {k.lower(): k for k in self.members}
        if clean.lower() in lower:
            return lower[clean.lower()]
        raise self.fail(f"{where} names {raw.strip()!r}, which is not in the package")

    def read(self, member: str, limit: int, where: str) -> bytes:
        info = self.members[member]
        if info.file_size > limit:
            raise self.fail(f"{where}: {member} is {info.file_size} bytes uncompressed, more than {limit}")
        try:
            return self.zip.read(info)
        except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:  # OSError: a bad offset
            raise self.fail(f"{where}: {member} is damaged in the zip: {exc}") from None
        except (NotImplementedError, RuntimeError) as exc:  # unknown compression, encrypted
            raise self.fail(f"{where}: {member} cannot be unpacked: {exc}") from None

    def close(self) -> None:
        self.zip.close()


def _parse_xml(pkg: _Package) -> tuple[str, ElementTree.Element]:
    name = next((m for want in XML_NAMES for m in pkg.members if m.lower() == want), None)
    if name is None:
        some = ", ".join(sorted(pkg.members)[:6]) or "none"
        raise pkg.fail(f"no mpcdi.xml in the MPCDI package (members: {some})")
    raw = pkg.read(name, MAX_XML_BYTES, name)
    if b"\0" in raw:  # UTF-16 or -32: the DTD check below reads ASCII-compatible bytes only
        raise pkg.fail(f"{name} is not UTF-8 (or another ASCII-compatible encoding)")
    if re.search(rb"<!\s*(DOCTYPE|ENTITY)", raw, re.IGNORECASE):
        raise pkg.fail(f"{name} declares a DTD or entities (MPCDI has none): refused")
    try:
        root = ElementTree.fromstring(raw)
    except (ElementTree.ParseError, LookupError, ValueError) as exc:  # LookupError: an unknown encoding
        raise pkg.fail(f"{name} is not well-formed XML: {exc}") from None
    if _local(root.tag) != "mpcdi":
        raise pkg.fail(f"{name}: the root element is <{_local(root.tag)}>, not <MPCDI>")
    return name, root


def _number(pkg: _Package, xml: str, el: ElementTree.Element, key: str, integer: bool = False) -> float:
    a = _attrs(el)
    where = f"{xml}: {_describe(el)}"
    if key.lower() not in a:
        raise pkg.fail(f"{where} has no {key} attribute")
    text = a[key.lower()].strip()
    try:
        value = float(text)
    except ValueError:
        raise pkg.fail(f"{where} {key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise pkg.fail(f"{where} {key}={text!r} is not finite")
    if integer and (value != int(value) or not 1 <= value <= MAX_SIDE):
        raise pkg.fail(f"{where} {key}={text!r}: expected a whole number of pixels, 1..{MAX_SIDE}")
    return value


def _find_region(pkg: _Package, xml: str, root: ElementTree.Element, region_id: str
                 ) -> tuple[ElementTree.Element, ElementTree.Element]:  # fmt: skip
    display = _child(root, "display")
    if display is None:
        raise pkg.fail(f"{xml}: <MPCDI> has no <display> element")
    ids = []
    for buffer in _children(display, "buffer"):
        for region in _children(buffer, "region"):
            rid = _attrs(region).get("id")
            if rid is None:
                raise pkg.fail(f"{xml}: a <region> of {_describe(buffer)} has no id attribute")
            if rid == region_id:
                return buffer, region
            ids.append(rid)
    listed = ", ".join(repr(i) for i in ids[:8]) or "none"
    raise pkg.fail(f"{xml}: no <region id={region_id!r}> in <display> (its regions: {listed})")


def _fileset(pkg: _Package, xml: str, root: ElementTree.Element, region_id: str) -> ElementTree.Element:
    files = _child(root, "files")
    if files is None:
        raise pkg.fail(f"{xml}: <MPCDI> has no <files> element")
    for fs in _children(files, "fileset"):
        if _attrs(fs).get("region") == region_id:
            return fs
    raise pkg.fail(f"{xml}: <files> has no <fileset region={region_id!r}>")


def png_bytes_header(data: bytes, name: str, what: str) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` of PNG bytes; :class:`WarpError` naming ``name``."""
    if not data.startswith(PNG_SIGNATURE):
        raise WarpError(f"{name}: the {what} is not a PNG image (starts {data[:8]!r})")
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise WarpError(f"{name}: the {what} is a broken PNG (no IHDR header chunk)")
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big"), data[24], data[25]


def _map(pkg: _Package, xml: str, fs: ElementTree.Element, kind: str, size: tuple[int, int]) -> PackageMap | None:
    el = _child(fs, kind)
    if el is None:
        return None
    where = f"{xml}: {_describe(fs)} <{kind}>"
    raw = _text(_child(el, "path"))
    if not raw:
        raise pkg.fail(f"{where} has no <path>")
    member = pkg.name(raw, where)
    data = pkg.read(member, MAX_TOTAL_BYTES, where)
    name = f"{pkg.path}:{member}"
    w, h, depth, colour = png_bytes_header(data, name, kind)
    if colour != 0 or depth not in (8, 16):
        got = PNG_COLOUR_TYPES.get(colour, f"colour type {colour}")
        raise WarpError(f"{name}: <{kind}> is a grey PNG of 8 or 16 bits, this one is {got}, {depth} bit")
    for tag, want in (("componentDepth", 1), ("bitDepth", depth)):
        text = _text(_child(el, tag))
        if text and text not in (str(want), f"{want}.0"):
            raise pkg.fail(f"{where} <{tag}>{text}</{tag}> does not match {member} ({depth} bit grey)")
    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise WarpError(f"{name}: <{kind}> is {w}x{h} pixels")
    if abs((w / h) / (size[0] / size[1]) - 1.0) > 0.01:
        raise WarpError(f"{name}: <{kind}> is {w}x{h} pixels, not the shape of its region ({size[0]}x{size[1]})")
    gamma = 1.0
    text = _text(_child(el, "gammaEmbedded"))
    if text and kind == "alphaMap":
        try:
            gamma = float(text)
        except ValueError:
            gamma = float("nan")
        if not (math.isfinite(gamma) and 0.1 <= gamma <= 10.0):
            raise pkg.fail(f"{where} <gammaEmbedded>{text}</gammaEmbedded>: expected a number, 0.1..10")
    return PackageMap(name, data, (w, h), gamma)


def read_package(path: str | Path, region_id: str, layout: str = "mpcdi") -> PackageRegion:
    """Region ``region_id`` of the MPCDI package at ``path``: place, pixels, warp mesh, maps.

    ``layout``: how the warp file's nodes lie (:data:`~cave.projectors.warpmap.LAYOUTS`; VESA's
    ``mpcdi`` by default). Raises :class:`WarpError` (one line naming the package and the element).
    """
    if layout not in LAYOUTS:
        raise WarpError(f"{path}: unknown warp layout {layout!r} (expected one of {', '.join(LAYOUTS)})")
    pkg = _Package(path)
    try:
        xml, root = _parse_xml(pkg)
        profile = _attrs(root).get("profile", "")
        if profile.strip().lower() != "2d":
            raise pkg.fail(f"{xml}: <MPCDI profile={profile!r}> is not supported: only the 2D media profile "
                           "('2d') is read")  # fmt: skip
        buffer, region = _find_region(pkg, xml, root, region_id)
        bsize = (int(_number(pkg, xml, buffer, "xResolution", True)), int(_number(pkg, xml, buffer, "yResolution", True)))
        size = (int(_number(pkg, xml, region, "xResolution", True)), int(_number(pkg, xml, region, "yResolution", True)))
        x, y, w, h = (_number(pkg, xml, region, k) for k in ("x", "y", "xsize", "ysize"))
        if w <= 0 or h <= 0:
            raise pkg.fail(f"{xml}: {_describe(region)} is empty: xsize {w:g}, ysize {h:g}")
        if x < -REGION_SLACK or y < -REGION_SLACK or x + w > 1 + REGION_SLACK or y + h > 1 + REGION_SLACK:
            raise pkg.fail(f"{xml}: {_describe(region)} x {x:g}..{x + w:g}, y {y:g}..{y + h:g} lies outside its "
                           f"buffer {_attrs(buffer).get('id', '?')!r} (fractions 0..1)")  # fmt: skip
        fs = _fileset(pkg, xml, root, region_id)
        geo = _child(fs, "geometryWarpFile")
        where = f"{xml}: {_describe(fs)} <geometryWarpFile>"
        if geo is None:
            raise pkg.fail(f"{xml}: {_describe(fs)} has no <geometryWarpFile>")
        raw_path = _text(_child(geo, "path"))
        if not raw_path:
            raise pkg.fail(f"{where} has no <path>")
        interp = _text(_child(geo, "interpolation")).lower()
        if interp not in ("", "linear"):
            raise pkg.fail(f"{where} <interpolation>{interp}</interpolation> is not supported (linear only)")
        member = pkg.name(raw_path, where)
        name = f"{pkg.path}:{member} (<geometryWarpFile> of region {region_id!r})"
        nodes = parse_pfm(pkg.read(member, MAX_TOTAL_BYTES, where), name)
        mesh = mesh_from_pfm(nodes, name, layout)
        alpha = _map(pkg, xml, fs, "alphaMap", size)
        beta = _map(pkg, xml, fs, "betaMap", size)
    finally:
        pkg.close()
    return PackageRegion(str(path), region_id, _attrs(buffer).get("id", ""), bsize, size, (x, y, w, h),
                         nodes, mesh, alpha, beta)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


def png_grey16(values: np.ndarray) -> bytes:
    """A 16-bit grey PNG of ``values`` in [0, 1] (h, w), rows top to bottom (filter 0, no interlace)."""
    v = np.round(np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0) * 65535.0).astype(">u2")
    h, w = v.shape
    rows = b"".join(b"\0" + v[r].tobytes() for r in range(h))

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    return PNG_SIGNATURE + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(rows, 6)) + chunk(b"IEND", b"")


def _bilinear(values: np.ndarray, st: np.ndarray) -> np.ndarray:
    """``values`` (h, w; texel centres, rows bottom up) at image points ``st``; 0 outside or at NaN."""
    ih, iw = values.shape
    ok = np.isfinite(st).all(axis=-1) & (st >= 0).all(axis=-1) & (st <= 1).all(axis=-1)
    s = np.where(ok, st[..., 0], 0.0)
    t = np.where(ok, st[..., 1], 0.0)
    x = np.clip(s * iw - 0.5, 0.0, iw - 1.0)
    y = np.clip(t * ih - 0.5, 0.0, ih - 1.0)
    x0, y0 = np.minimum(x.astype(int), max(iw - 2, 0)), np.minimum(y.astype(int), max(ih - 2, 0))
    x1, y1 = np.minimum(x0 + 1, iw - 1), np.minimum(y0 + 1, ih - 1)
    fx, fy = x - x0, y - y0
    out = ((values[y0, x0] * (1 - fx) + values[y0, x1] * fx) * (1 - fy)
           + (values[y1, x0] * (1 - fx) + values[y1, x1] * fx) * fy)  # fmt: skip
    return np.where(ok, out, 0.0)


def image_points(plan, uv: np.ndarray) -> np.ndarray:
    """The image points ``(s, t)`` an output plan shows at its framebuffer points ``uv`` (..., 2)."""
    uv = np.asarray(uv, dtype=np.float64)
    if plan.mesh is not None:
        m = uv.copy()
        if plan.mirror[0]:
            m[..., 0] = 1.0 - m[..., 0]
        if plan.mirror[1]:
            m[..., 1] = 1.0 - m[..., 1]
        return plan.mesh.sample(m)
    if plan.to_image is not None:
        return apply_homography(plan.to_image, uv)
    return uv.copy()


def package_xml(buffer: str, buffer_size: tuple[int, int], regions: list[dict]) -> bytes:
    """``mpcdi.xml`` (2D media profile, version 2.0) for ``regions``: dicts of id, size, rect,
    warp, alpha, alpha_gamma, beta (member names; alpha and beta may be None)."""
    root = ElementTree.Element("MPCDI", profile="2d", geometry="1", version="2.0")
    display = ElementTree.SubElement(root, "display")
    buf = ElementTree.SubElement(display, "buffer", id=buffer, xResolution=str(buffer_size[0]),
                                 yResolution=str(buffer_size[1]))  # fmt: skip
    files = ElementTree.SubElement(root, "files")
    for r in regions:
        x, y, w, h = r["rect"]
        ElementTree.SubElement(buf, "region", id=r["id"], xResolution=str(r["size"][0]), yResolution=str(r["size"][1]),
                               x=repr(x), y=repr(y), xsize=repr(w), ysize=repr(h))  # fmt: skip
        fs = ElementTree.SubElement(files, "fileset", region=r["id"])
        geo = ElementTree.SubElement(fs, "geometryWarpFile")
        ElementTree.SubElement(geo, "path").text = r["warp"]
        ElementTree.SubElement(geo, "geometricUnit").text = "mm"
        ElementTree.SubElement(geo, "interpolation").text = "linear"
        ElementTree.SubElement(geo, "originOf3DData").text = "idealEyePoint"
        for kind, member in (("alphaMap", r["alpha"]), ("betaMap", r["beta"])):
            if member is None:
                continue
            el = ElementTree.SubElement(fs, kind)
            ElementTree.SubElement(el, "path").text = member
            ElementTree.SubElement(el, "componentDepth").text = "1"
            ElementTree.SubElement(el, "bitDepth").text = "16"
            if kind == "alphaMap":
                ElementTree.SubElement(el, "gammaEmbedded").text = repr(float(r["alpha_gamma"]))
    ElementTree.indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ElementTree.tostring(root, encoding="utf-8") + b"\n"


def write_package(path: str | Path, wall, nodes: tuple[int, int] | None = None, alpha_gamma: float = 2.2,
                  read_image=None) -> list[str]:  # fmt: skip
    """``wall``'s outputs (a :class:`cave.config.Wall`) as an MPCDI package (2D media profile) at ``path``.

    One buffer (the wall, its resolution), one region per output (its id the output's name, its
    rectangle the output's region, its pixels the output's): the warp file holds, at the cell
    centres of ``nodes`` (default: one node per output pixel) over the framebuffer, the image
    point the output shows there (its keystone, warp map and mirror; VESA's layout: first row
    at the top); the alpha map the blend weights over the output's pixels (``blend`` auto or a
    mask read by ``read_image(path, size)``; 16 bit, ``gammaEmbedded`` ``alpha_gamma``); the beta
    map the black level where the output overlaps no other. Gain and the projector's gamma have
    no place in the 2D profile and are not written. Returns the region ids written.
    """
    from cave.projectors.outputs import plan_outputs  # outputs imports this module

    plans = plan_outputs(wall)
    members: dict[str, bytes] = {}
    regions: list[dict] = []
    for plan in plans:
        if plan.alpha is not None or plan.beta is not None:
            raise WarpError(f"output {plan.name}: its warp is a region of an MPCDI package already; "
                            "use that package")  # fmt: skip
        ow, oh = plan.size
        n = nodes or (ow, oh)
        st = image_points(plan, cell_centre_grid(n))
        far = ~((st >= -WARP_REACH) & (st <= 1.0 + WARP_REACH)).all(axis=-1)
        st[far] = np.nan  # beyond any image: black, as it is drawn
        data = np.zeros((*st.shape[:2], 3), np.float32)
        data[..., 0], data[..., 1] = st[..., 0], 1.0 - st[..., 1]
        warp = f"{plan.name}/warp.pfm"
        members[warp] = pfm_bytes(data[::-1])  # VESA's layout: the top row first
        pixel_st = image_points(plan, cell_centre_grid((ow, oh)))
        weights = plan.weights((ow, oh), read_image)  # image-space weights of an image of the output's size
        w_out = None if weights is None else _bilinear(weights, pixel_st)
        alpha = beta = None
        if w_out is not None:
            alpha = f"{plan.name}/alpha.png"
            members[alpha] = png_grey16((w_out ** (1.0 / alpha_gamma))[::-1])
        if plan.black > 0.0:
            b = np.full((oh, ow), plan.black) if w_out is None else np.where(w_out >= NO_OVERLAP, plan.black, 0.0)
            beta = f"{plan.name}/beta.png"
            members[beta] = png_grey16(b[::-1])
        x0, y0, x1, y1 = plan.region
        regions.append({"id": plan.name, "size": (ow, oh), "rect": (x0, 1.0 - y1, x1 - x0, y1 - y0), "warp": warp,
                        "alpha": alpha, "alpha_gamma": alpha_gamma, "beta": beta})  # fmt: skip
    xml = package_xml(wall.name, tuple(wall.resolution), regions)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("mpcdi.xml", xml)
        for name, body in members.items():
            z.writestr(name, body)
    Path(path).write_bytes(buf.getvalue())
    return [str(r["id"]) for r in regions]
