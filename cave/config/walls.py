"""The walls of walls.yaml: resolution, window, projector outputs, and the walls' shape, facing and seams.

Field readers and rules (see :mod:`cave.config.sections`) for ``walls[]``: a wall's
``resolution`` and ``window``, its ``outputs`` (region, warp: keystone corners or a warp-map
file, blend, sizes that fit the wall), and the rules across walls: names, corners that make a
rectangle facing the CAVE's centre, seams that meet. Each registers itself when this module is
imported (:mod:`cave.config.load` imports it).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from cave.config.model import (
    Config,
    Corners,
    Keystone,
    Output,
    Wall,
    Warp,
    WarpMap,
)
from cave.config.reader import Reader, show
from cave.config.sections import _FIELD_WRITERS, _check_names, _checks, _read_list, _reads, _resolve
from cave.files.numbers import finite
from cave.geometry.screens import ScreenBasis, ScreenGeometryError, find_seams
from cave.projectors import (
    LAYOUTS,
    MpcdiRegion,
    WarpError,
    check_blend_mask,
    coverage,
    keystone,
    read_package,
    read_warp_map,
    region_size,
    uncovered_box,
)

#: The largest framebuffer side (pixels) a wall or output may ask for (GL_MAX_TEXTURE_SIZE of large GPUs).
MAX_RESOLUTION = 32768


@_reads(Wall, "resolution")
def _read_resolution(r: Reader, w: dict, p: str, base: Path) -> tuple[int, int]:
    resolution = r.vector(w, "resolution", p, size=2)
    res_ok = all(math.isfinite(v) for v in resolution)
    if res_ok and (min(resolution) < 1 or any(v != int(v) for v in resolution)):
        r.error(f"{p}.resolution", f"expected two positive integers, got {list(w['resolution'])}")
        res_ok = False
    elif res_ok and max(resolution) > MAX_RESOLUTION:
        r.error(f"{p}.resolution", f"{list(w['resolution'])} has a side over {MAX_RESOLUTION} pixels, more than "
                "a GPU framebuffer holds")  # fmt: skip
        res_ok = False
    return (int(resolution[0]), int(resolution[1])) if res_ok else (1, 1)


@_reads(Wall, "window")
def _read_window(r: Reader, w: dict, p: str, base: Path) -> tuple[int, int, int, int] | None:
    if w.get("window") is None:
        return None
    win = r.vector(w, "window", p, size=4)
    if all(math.isfinite(v) for v in win) and (win[2] < 1 or win[3] < 1):
        r.error(f"{p}.window", f"width and height must be positive, got {list(win)}")
    elif all(math.isfinite(v) for v in win) and any(v != int(v) for v in win):
        r.error(f"{p}.window", f"expected whole pixels x, y, width, height, got {list(w['window'])}")
    x, y, width, height = (int(v) if math.isfinite(v) else 0 for v in win)
    return (x, y, width, height)


_reads(Output, "window")(_read_window)


@_reads(Output, "resolution")
def _read_output_resolution(r: Reader, o: dict, p: str, base: Path) -> tuple[int, int] | None:
    if o.get("resolution") is None:
        return None
    return _read_resolution(r, o, p, base)


@_reads(Output, "warp")
def _read_warp(r: Reader, o: dict, p: str, base: Path) -> Warp:
    """A warp map's or package's path resolves against the config file's folder; the file is read once at load."""
    raw = o.get("warp", "")
    where = f"{p}.warp"
    if raw is None or raw == "":
        return None
    if isinstance(raw, str):
        return _read_map(r, where, _resolve(base, raw), "cave")
    if isinstance(raw, dict):
        return _read_warp_mapping(r, raw, where, base)
    ok = isinstance(raw, list) and len(raw) == 4 and all(
        isinstance(c, list) and len(c) == 2 and all(finite(v) is not None for v in c) for c in raw)
    if not ok:
        r.error(where, f"expected four [u, v] corners, a warp map path, {{map: PFM, layout: ...}} or "
                f"{{mpcdi: PACKAGE, region: ID}}, got {show(raw)}")  # fmt: skip
        return None
    corners = tuple((float(u), float(v)) for u, v in raw)
    try:
        keystone(corners)
    except WarpError as exc:
        r.error(where, str(exc))
    return Keystone(corners)


def _read_map(r: Reader, where: str, path: str, layout: str) -> WarpMap:
    try:
        read_warp_map(path, layout)
    except WarpError as exc:
        r.error(where, str(exc))
    return WarpMap(path, layout)


#: The keys of each mapping form of ``warp``.
_WARP_KEYS = {"map": ("map", "layout"), "mpcdi": ("mpcdi", "region", "layout")}


def _read_warp_mapping(r: Reader, raw: dict, where: str, base: Path) -> Warp:
    """``{map: PFM, layout: L}`` or ``{mpcdi: PACKAGE, region: ID, layout: L}``."""
    kind = next((k for k in _WARP_KEYS if k in raw), None)
    if kind is None:
        r.error(where, f"a warp mapping is {{map: PFM, layout: cave | mpcdi}} or {{mpcdi: PACKAGE, region: ID, "
                f"layout: mpcdi | cave}}, got keys {sorted(map(str, raw))}")  # fmt: skip
        return None
    extra = sorted(str(k) for k in raw if k not in _WARP_KEYS[kind])
    if extra:
        r.error(where, f"unknown key(s) {', '.join(extra)} in a {kind} warp (its keys: {', '.join(_WARP_KEYS[kind])})")
        return None
    default = "cave" if kind == "map" else "mpcdi"
    layout, path = raw.get("layout", default), raw.get(kind)
    if layout not in LAYOUTS:
        r.error(f"{where}.layout", f"expected one of {', '.join(LAYOUTS)}, got {show(layout)}")
        return None
    if not isinstance(path, str) or not path:
        r.error(f"{where}.{kind}", f"expected a file path, got {show(path)}")
        return None
    resolved = _resolve(base, path)
    if kind == "map":
        return _read_map(r, where, resolved, layout)
    region = raw.get("region")
    if isinstance(region, int) and not isinstance(region, bool):
        region = str(region)
    if not isinstance(region, str) or not region:
        r.error(f"{where}.region", f"expected the id of a region of the package, got {show(region)}")
        return None
    try:
        read_package(resolved, region, layout)
    except WarpError as exc:
        r.error(where, str(exc))
    return MpcdiRegion(resolved, region, layout)


def _write_warp(value: Warp) -> Any:
    """The YAML form of a warp: the corners, the path (a mapping where not the default layout),
    the package mapping, or ``""`` for none."""
    if isinstance(value, Keystone):
        return [list(c) for c in value.corners]
    if isinstance(value, WarpMap):
        return value.path if value.layout == "cave" else {"map": value.path, "layout": value.layout}
    if isinstance(value, MpcdiRegion):
        return {"mpcdi": value.path, "region": value.region, "layout": value.layout}
    return ""


_FIELD_WRITERS[(Output, "warp")] = _write_warp


@_reads(Output, "luminance")
def _read_luminance(r: Reader, o: dict, p: str, base: Path) -> tuple[float, float] | None:
    """``[peak, black]`` cd/m², as ``cave calibrate photometric`` measures them; null or absent: not measured."""
    raw = o.get("luminance")
    if raw is None:
        return None
    values = [finite(v) for v in raw] if isinstance(raw, list) and len(raw) == 2 else None
    if values is None or None in values or not 0.0 <= values[1] < values[0]:  # type: ignore[operator]
        r.error(f"{p}.luminance", f"expected [peak, black] in cd/m² with 0 <= black < peak, got {show(raw)}")
        return None
    return (float(values[0]), float(values[1]))  # type: ignore[arg-type]


@_reads(Output, "blend")
def _read_blend(r: Reader, o: dict, p: str, base: Path) -> str:
    """A mask's path resolves against the config file's folder."""
    text = r.string(o, "blend", p, "auto")
    if text in ("auto", "none", ""):
        return text or "auto"
    path = _resolve(base, text)
    if not Path(path).is_file():
        what = "is a folder, not a PNG file" if Path(path).is_dir() else "does not exist"
        r.error(f"{p}.blend", f"blend mask {path!r} {what} (or give auto or none)")
    return path


@_checks(Output)
def _check_output(r: Reader, out: Output, p: str) -> None:
    x0, y0, x1, y1 = out.region
    if all(math.isfinite(v) for v in out.region) and not (x0 < x1 and y0 < y1):
        r.error(f"{p}.region", f"empty region {list(out.region)}: need x0 < x1 and y0 < y1")




@_reads(Wall, "outputs")
def _read_outputs(r: Reader, w: dict, p: str, base: Path) -> tuple[Output, ...]:
    outputs = _read_list(r, r.items(w, "outputs", p), f"{p}.outputs", Output, base)
    _check_names(r, [o.name for o in outputs], f"{p}.outputs", "output", "(it names files)")
    wall_host = w.get("host", Wall.__dataclass_fields__["host"].default)
    for i, out in enumerate(outputs):
        if out.host and isinstance(wall_host, str) and out.host != wall_host:
            r.error(f"{p}.outputs[{i}].host", f"{out.host!r} is not the wall's host {wall_host!r}: an output on "
                    "another host is not supported yet (one wall process drives all of its wall's outputs); "
                    "leave host out or split the wall")  # fmt: skip
    regions = [o.region for o in outputs]
    if outputs and all(math.isfinite(v) and 0 <= v <= 1 for reg in regions for v in reg) and all(
            reg[0] < reg[2] and reg[1] < reg[3] for reg in regions):  # fmt: skip
        gap = coverage(regions).uncovered
        if gap > 1e-9:
            gx0, gy0, gx1, gy1 = uncovered_box(regions)
            r.error(f"{p}.outputs", f"the outputs' regions leave {gap * 100:.3g} % of the wall uncovered "
                    f"(within x {gx0:.3g}..{gx1:.3g}, y {gy0:.3g}..{gy1:.3g} of it); every part of the wall "
                    "needs an output")  # fmt: skip
    _check_output_sizes(r, w, p, outputs)
    return tuple(outputs)


def _check_output_sizes(r: Reader, w: dict, p: str, outputs: list[Output]) -> None:
    """Each blend mask a grey PNG of its output's shape (the output's pixels as
    :func:`cave.projectors.plan_outputs` sizes it)."""
    res = w.get("resolution")
    wall_res = tuple(res) if isinstance(res, list) and len(res) == 2 and all(
        isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in res) else None  # fmt: skip
    for i, out in enumerate(outputs):
        where = f"{p}.outputs[{i}]"
        if out.blend in ("auto", "none") or not Path(out.blend).is_file():
            continue
        size: tuple[int, int] | None = out.resolution or (
            (int(out.window[2]), int(out.window[3])) if out.window is not None else None)
        if size is None and wall_res is not None and all(math.isfinite(v) for v in out.region):
            try:
                size = region_size(out.region, wall_res)
            except WarpError:
                size = None  # an empty region: reported already
        try:
            check_blend_mask(out.blend, size)
        except WarpError as exc:
            r.error(f"{where}.blend", str(exc))





@_reads(Config, "walls")
def _read_walls(r: Reader, root: dict, p: str, base: Path) -> tuple[Wall, ...]:
    raw_walls = r.items(root, "walls", p)
    if not raw_walls and not any(e.startswith("config.walls") for e in r.errors):
        r.error("walls", "missing value (at least one wall is needed)")
    walls = _read_list(r, raw_walls, "walls", Wall, base)
    _check_names(r, [w.name for w in walls], "walls", "wall", "(it names files, processes and keys)")
    _check_walls(r, walls)
    return tuple(walls)


def _check_walls(r: Reader, walls: list[Wall]) -> None:
    """Each wall a rectangle facing the CAVE's centre; shared edges meet without gap or overlap."""
    bases: list[tuple[int, str, ScreenBasis]] = []
    for i, wall in enumerate(walls):
        if wall.surface is not None:
            continue  # a curved wall: its own rules (cave.config.surfaces)
        corners = wall.corners
        if not all(math.isfinite(v) for c in dataclasses.astuple(corners) for v in c):
            continue  # already reported
        try:
            basis = wall.basis
        except ScreenGeometryError as exc:
            r.error(f"walls[{i}].corners", f"{exc}; got {_corner_text(corners)}")
            continue
        bases.append((i, wall.name, basis))
    centre = _cave_centre([b for _, _, b in bases])
    for i, name, basis in bases:
        if (centre - basis.centre) @ basis.normal <= 0:
            r.error(
                f"walls[{i}].corners",
                f"wall {name!r} faces away from the CAVE centre (normal "
                f"{_fmt(basis.normal)}); list the corners as seen from inside: lower_left, "
                "lower_right, upper_left",
            )
    _seams, problems = find_seams([(name, b) for _, name, b in bases])
    for pr in problems:
        r.error(f"walls[{bases[pr.index_a][0]}]/walls[{bases[pr.index_b][0]}]", pr.message())


def _cave_centre(bases: list[ScreenBasis]) -> np.ndarray:
    """The point the walls must face: (0, half the height of the tallest corner, 0)."""
    top = max((max(b.pa[1], b.pd[1], b.pb[1], b.pc[1]) for b in bases), default=2.0)
    return np.array([0.0, 0.5 * top, 0.0])


def _fmt(v: Any) -> str:
    return "[" + ", ".join(f"{float(x):.3g}" for x in v) + "]"


def _corner_text(c: Corners) -> str:
    return (
        f"lower_left {list(c.lower_left)}, lower_right {list(c.lower_right)}, upper_left {list(c.upper_left)}"
    )
