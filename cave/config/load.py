"""Reading ``walls.yaml`` into the schema of :mod:`cave.config.model`, and writing it back.

The section readers derive each section's allowed keys, defaults, bounds and choices from the
dataclass fields of the model (:func:`dataclasses.fields` and their ``metadata``). Only what
the model cannot say is written here:

* **field readers** for keys with a special YAML form: ``tracking.vrpn`` (an address string
  or a mapping), ``tracking.sensors``, ``tracking.log`` (the bundled demo log when empty),
  ``highlight.darkening`` (``auto``, ``{from_study: FILE}``), an object's ``mesh``, a wall's ``resolution`` and
  ``window``, the lists of objects, lights and walls, and ``version``;
* **rules** across fields, run once a section is built: ``render.far > render.near``,
  ``curve: true`` needs both keys, ``readmit_frames_max >= readmit_frames``, at most
  :data:`~cave.config.model.MAX_LIGHTS` lights, and the walls' shape, facing and seams.

Every problem is collected (see :class:`~cave.config.reader.Reader`), so a
:class:`~cave.config.model.ConfigError` lists them all, one line each, named by path. The
sections at the top of the file are named by their key alone (``render.far``); scalars and
lists there by ``config.`` (``config.version``).

:func:`dump_config` writes a :class:`~cave.config.model.Config` back as YAML with every key
and every path absolute, so ``parse_config(yaml.safe_load(dump_config(c)), base=ANY)`` equals
``c``. The bundled CAVE and demo log are package data, found with :mod:`importlib.resources`
(see :func:`bundled_path`).
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Callable
from enum import Enum, StrEnum
from functools import cache
from importlib import resources
from pathlib import Path
from typing import IO, Any, get_args, get_origin, get_type_hints

import numpy as np
import yaml

from cave.config.model import (
    BUILTIN_MESHES,
    MAX_LIGHTS,
    App,
    Cluster,
    Config,
    ConfigError,
    Corners,
    DarkeningTable,
    ExtraViewer,
    HighlightConfig,
    Light,
    Navigation,
    Output,
    Render,
    Scene,
    SceneObject,
    Security,
    Tracking,
    Viewer,
    Vrpn,
    Wall,
)
from cave.config.reader import MISSING, Reader, show
from cave.files.numbers import brief, finite
from cave.files.yamlfile import YamlFileError, read_yaml
from cave.geometry.screens import ScreenBasis, ScreenGeometryError, find_seams
from cave.model.darkening import DarkeningTableError, read_darkening_table
from cave.projectors import (
    WarpError,
    check_blend_mask,
    coverage,
    keystone,
    read_warp_map,
    region_size,
    uncovered_box,
)

#: The path of the top-level mapping in messages (``config.version``, ``config.walls``).
TOP = "config"

FieldReader = Callable[[Reader, dict, str, Path], Any]
Rule = Callable[[Reader, Any, str], None]

_FIELD_READERS: dict[tuple[type, str], FieldReader] = {}
_RULES: dict[type, Rule] = {}
_FIELD_WRITERS: dict[tuple[type, str], Callable[[Any], Any]] = {}


# --------------------------------------------------------------------------------------------
# The schema, as the model states it
# --------------------------------------------------------------------------------------------


@cache
def yaml_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    """The fields of ``cls`` that are keys of the file, in the model's order."""
    return tuple(f for f in dataclasses.fields(cls) if f.metadata.get("yaml", True))


@cache
def keys_of(cls: type) -> tuple[str, ...]:
    """The allowed keys of the section ``cls`` describes."""
    return tuple(f.name for f in yaml_fields(cls))


@cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _field(cls: type, name: str) -> dataclasses.Field:
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def default_of(f: dataclasses.Field) -> Any:
    """A field's YAML default, or :data:`~cave.config.reader.MISSING` if the key is required."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return f.metadata.get("default", MISSING)


def _required(cls: type) -> bool:
    """A section must be present when one of its keys has no default (``corners``)."""
    return any(default_of(f) is MISSING for f in yaml_fields(cls))


def _reads(cls: type, name: str) -> Callable[[FieldReader], FieldReader]:
    def register(fn: FieldReader) -> FieldReader:
        _FIELD_READERS[(cls, name)] = fn
        return fn

    return register


def _checks(cls: type) -> Callable[[Rule], Rule]:
    def register(fn: Rule) -> Rule:
        _RULES[cls] = fn
        return fn

    return register


# --------------------------------------------------------------------------------------------
# Generic section reading
# --------------------------------------------------------------------------------------------


def _resolve(base: Path, text: str) -> str:
    return str((base / text).resolve()) if text and not Path(text).is_absolute() else text


def _child(path: str, key: str) -> str:
    return key if path == TOP else f"{path}.{key}"


def _read_value(r: Reader, m: dict, path: str, f: dataclasses.Field, hint: Any, base: Path) -> Any:
    """One key, read as the field's type and metadata say."""
    meta, default, key = f.metadata, default_of(f), f.name
    if hint is bool:
        return r.boolean(m, key, path, default)
    if hint is int:
        return r.integer(m, key, path, default, lo=meta.get("lo"), hi=meta.get("hi"))
    if hint is float:
        return r.number(m, key, path, default, meta.get("lo"), meta.get("hi"), meta.get("positive", False))
    if isinstance(hint, type) and issubclass(hint, StrEnum):
        values = tuple(e.value for e in hint)
        text = r.string(m, key, path, default, values)
        return hint(text) if text in values else text
    if hint is str:
        text = r.string(m, key, path, default, meta.get("choices", ()))
        return _resolve(base, text) if meta.get("path") else text
    if get_origin(hint) is tuple and get_args(hint) and all(a is float for a in get_args(hint)):
        return r.vector(m, key, path, default, len(get_args(hint)), meta.get("lo"), meta.get("hi"))
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        sub = _child(path, key)
        if _required(hint) and key not in m:
            r.error(sub, "missing value")
            r.mute(sub)  # one line for the section, not one more per key inside it
        return read_section(r, m, key, sub, hint, base)
    raise TypeError(f"{f.name}: no reader for {hint!r}; register one with @_reads")


def read_values(r: Reader, m: dict, path: str, cls: type, base: Path) -> dict[str, Any]:
    """Every key of section ``cls`` from mapping ``m`` (already checked for unknown keys)."""
    hints = _hints(cls)
    out = {}
    for f in yaml_fields(cls):
        custom = _FIELD_READERS.get((cls, f.name))
        out[f.name] = custom(r, m, path, base) if custom else _read_value(r, m, path, f, hints[f.name], base)
    return out


def build(r: Reader, m: dict, path: str, cls: type, base: Path) -> Any:
    """Section ``cls`` from its mapping ``m``, then the section's cross-field rule."""
    value = cls(**read_values(r, m, path, cls, base))
    rule = _RULES.get(cls)
    if rule is not None:
        rule(r, value, path)
    return value


def read_section(r: Reader, parent: Any, key: str, path: str, cls: type, base: Path) -> Any:
    """Section ``cls`` under ``parent[key]``; an absent section takes every default."""
    return build(r, r.section(parent, key, path, keys_of(cls)), path, cls, base)


def _read_list(r: Reader, raw_items: list, prefix: str, cls: type, base: Path) -> list:
    """Sections ``cls`` from a YAML list, named ``prefix[i]``."""
    return [build(r, r.mapping(raw, f"{prefix}[{i}]", keys_of(cls)), f"{prefix}[{i}]", cls, base)
            for i, raw in enumerate(raw_items)]  # fmt: skip


# --------------------------------------------------------------------------------------------
# Keys with a special form, and the rules across keys
# --------------------------------------------------------------------------------------------


@_checks(Viewer)
def _check_viewer(r: Reader, viewer: Viewer, path: str) -> None:
    if math.isfinite(viewer.eye_separation) and not 0.04 <= viewer.eye_separation <= 0.08:
        r.warnings.append(
            f"viewer.eye_separation: {viewer.eye_separation:g} m is outside the usual adult range 0.04-0.08 m"
        )


@_reads(Tracking, "sensors")
def _read_sensors(r: Reader, m: dict, p: str, base: Path) -> dict[str, int]:
    sensors_raw = m.get("sensors", default_of(_field(Tracking, "sensors")))
    sensors: dict[str, int] = {}
    if not isinstance(sensors_raw, dict):
        r.error(f"{p}.sensors", f"expected a mapping of role to station, got {show(sensors_raw)}")
        return sensors
    for role, station in sensors_raw.items():
        if not isinstance(station, int) or isinstance(station, bool) or station < 0:
            r.error(f"{p}.sensors.{role}", f"expected a station number >= 0, got {station!r}")
        else:
            sensors[str(role)] = station
    if "head" not in sensors and not any(e.startswith(f"{p}.sensors.head") for e in r.errors):
        r.error(f"{p}.sensors.head", "missing value (the head sensor's station)")
    return sensors


@_reads(Tracking, "log")
def _read_log(r: Reader, m: dict, p: str, base: Path) -> str:
    """``tracking.log``: relative to the file; a bare file name that is not there but is one of
    the bundled files (a copied walls.yaml naming ``demo_tracklog.jsonl``) is the bundled one.
    A log that does not exist is a warning (only a replay needs it: ``cave run``, ``--source
    replay``)."""
    log = _read_value(r, m, p, _field(Tracking, "log"), str, base)
    if not log:
        return str(demo_log_path())  # no log named: the bundled demo session
    raw = m.get("log")
    if Path(log).exists() or not isinstance(raw, str):
        return log
    if Path(raw).name == raw and bundled_path(raw).is_file():
        r.warnings.append(f"{p}.log: {raw!r} is not next to this file; using the bundled {bundled_path(raw)}")
        return str(bundled_path(raw).resolve())
    r.warnings.append(f"{p}.log: {log!r} does not exist (a replay needs it: cave run, --source replay)")
    return log


@_reads(Tracking, "vrpn")
def _read_vrpn(r: Reader, m: dict, p: str, base: Path) -> Vrpn:
    """``tracking.vrpn``: an address string, or a mapping of address and device names."""
    raw = m.get("vrpn")
    if isinstance(raw, str):
        return Vrpn(address=raw)
    return read_section(r, m, "vrpn", f"{p}.vrpn", Vrpn, base)


@_checks(Security)
def _check_security(r: Reader, security: Security, path: str) -> None:
    if security.curve and not (security.master_key and security.wall_keys):
        r.error(path, "curve: true needs master_key and wall_keys (make them with `cave keys DIR`)")


#: GLX_NV_swap_group's group and barrier numbers are GLuint.
GL_UINT_MAX = 2**32 - 1


@_checks(Cluster)
def _check_cluster(r: Reader, cluster: Cluster, p: str) -> None:
    if cluster.readmit_frames_max < cluster.readmit_frames:
        r.error(f"{p}.readmit_frames_max", f"must be at least readmit_frames ({cluster.readmit_frames})")
    for key in ("master", "ready"):
        address = getattr(cluster, key)
        if address and not address.startswith(("tcp://", "ipc://", "inproc://")):
            r.error(f"{p}.{key}", f"expected a ZeroMQ address like tcp://HOST:PORT, got {address!r}")
    for key in ("swap_group", "swap_barrier"):
        if getattr(cluster, key) > GL_UINT_MAX:
            r.error(f"{p}.{key}", f"{getattr(cluster, key)} is beyond the driver's range (at most {GL_UINT_MAX})")
    if cluster.swap_barrier and not cluster.swap_group:
        r.error(f"{p}.swap_barrier", f"{cluster.swap_barrier} needs a cluster.swap_group to bind to (swap_group is 0)")


@_reads(HighlightConfig, "darkening")
def _read_darkening(r: Reader, m: dict, p: str, base: Path) -> float | DarkeningTable | None:
    """A fraction in [0, 1], ``auto`` (None: from the paper's Table 2), or ``{from_study: FILE}``."""
    raw = m.get("darkening", "auto")
    if raw == "auto" or raw is None:
        return None
    if isinstance(raw, dict):
        where = f"{p}.darkening"
        study = r.string(r.mapping(raw, where, ("from_study",)), "from_study", where)
        if isinstance(raw.get("from_study"), str) and not study.strip():
            r.error(f"{where}.from_study", f"expected a darkening table file, got {study!r}")
        if not study.strip():
            return None
        source = _resolve(base, study)
        try:
            return DarkeningTable(from_study=source, points=read_darkening_table(source))
        except DarkeningTableError as exc:
            r.error(f"{where}.from_study", str(exc))
            return None
    if isinstance(raw, str):
        r.error(f"{p}.darkening", f"expected a fraction in [0, 1], auto or {{from_study: FILE}}, got {raw!r}")
        return None
    meta = _field(HighlightConfig, "darkening").metadata
    return r.number(m, "darkening", p, lo=meta["lo"], hi=meta["hi"])


@_reads(HighlightConfig, "sample_points")
def _read_sample_points(r: Reader, m: dict, p: str, base: Path) -> str:
    """grid:K tests K*K barycentric points per face (K 1..16)."""
    f = _field(HighlightConfig, "sample_points")
    text = r.string(m, "sample_points", p, default_of(f))
    if text and text not in f.metadata["choices"]:
        r.error(f"{p}.sample_points", f"expected one of vertices+centroid, vertices, centroid or grid:K with K an integer "
                f"1..16, got {text!r}")  # fmt: skip
    return text


def _write_darkening(value: float | DarkeningTable | None) -> Any:
    if isinstance(value, DarkeningTable):
        return {"from_study": value.from_study}
    return "auto" if value is None else value


_FIELD_WRITERS[(HighlightConfig, "darkening")] = _write_darkening


def _json_value(r: Reader, value: Any, path: str) -> bool:
    """Whether ``value`` is strict JSON (finite numbers, string keys); reports the first bad part."""
    if value is None or isinstance(value, bool | str):
        return True
    if isinstance(value, int | float):
        if finite(value) is None:  # NaN, inf, or an integer no float holds
            r.error(path, f"expected a finite number, got {brief(value)}")
            return False
        return True
    if isinstance(value, list):
        return all(_json_value(r, v, f"{path}[{k}]") for k, v in enumerate(value))
    if isinstance(value, dict):
        for key, v in value.items():
            if not isinstance(key, str):
                r.error(path, f"keys must be strings, got {key!r}")
                return False
            if not _json_value(r, v, f"{path}.{key}"):
                return False
        return True
    r.error(path, f"expected a JSON value (number, string, list, mapping), got {show(value)}")
    return False


@_reads(App, "options")
def _read_app_options(r: Reader, m: dict, p: str, base: Path) -> dict[str, Any]:
    raw = m.get("options", {})
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        r.error(f"{p}.options", f"expected a mapping, got {show(raw)}")
        return {}
    return dict(raw) if _json_value(r, raw, f"{p}.options") else {}


@_reads(App, "name")
def _read_app_name(r: Reader, m: dict, p: str, base: Path) -> str:
    name = r.string(m, "name", p, "")
    if not name:
        return ""
    target, sep, cls = name.rpartition(":")
    if not sep or not target or not cls.isidentifier():
        r.error(f"{p}.name", f"expected MODULE:CLASS or FILE.py:CLASS, got {name!r}")
        return name
    if target.endswith(".py"):
        path = Path(target) if Path(target).is_absolute() else (base / target).resolve()
        if not path.is_file():
            r.error(f"{p}.name", f"no application file {str(path)!r}")
        return f"{path}:{cls}"
    if not all(part.isidentifier() for part in target.split(".")):
        r.error(f"{p}.name", f"{target!r} is neither a module name nor a .py file")
    return name


@_reads(SceneObject, "mesh")
def _read_mesh(r: Reader, o: dict, p: str, base: Path) -> str:
    mesh = r.string(o, "mesh", p)
    if mesh and not mesh.startswith("builtin:"):
        path = Path(mesh) if Path(mesh).is_absolute() else (base / mesh).resolve()
        if not path.is_file():
            r.error(f"{p}.mesh", f"mesh file {str(path)!r} does not exist")
        mesh = str(path)
    elif mesh and mesh not in BUILTIN_MESHES:
        r.error(f"{p}.mesh", f"unknown builtin mesh {mesh!r} ({', '.join(BUILTIN_MESHES)})")
    return mesh


@_reads(Scene, "objects")
def _read_objects(r: Reader, m: dict, p: str, base: Path) -> tuple[SceneObject, ...]:
    objects = _read_list(r, r.items(m, "objects", p), f"{p}.objects", SceneObject, base)
    names: set[str] = set()
    for i, obj in enumerate(objects):
        if obj.name in names:
            r.error(f"{p}.objects[{i}].name", f"duplicate object name {obj.name!r}")
        names.add(obj.name)
    return tuple(objects)


@_reads(Scene, "lights")
def _read_lights(r: Reader, m: dict, p: str, base: Path) -> tuple[Light, ...]:
    return tuple(_read_list(r, r.items(m, "lights", p), f"{p}.lights", Light, base))


@_checks(Scene)
def _check_scene(r: Reader, scene: Scene, path: str) -> None:
    if len(scene.lights) > MAX_LIGHTS:
        r.error("scene.lights", f"{len(scene.lights)} lights; the renderer draws at most {MAX_LIGHTS}")
    if scene.objects and not scene.lights:
        r.warnings.append("scene.lights: no lights; every object will be drawn black")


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
def _read_warp(r: Reader, o: dict, p: str, base: Path) -> tuple[tuple[float, float], ...] | str:
    """A warp map's path resolves against the config file's folder; the file is read once at load."""
    raw = o.get("warp", "")
    where = f"{p}.warp"
    if raw is None or raw == "":
        return ""
    if isinstance(raw, str):
        path = _resolve(base, raw)
        try:
            read_warp_map(path)
        except WarpError as exc:
            r.error(where, str(exc))
        return path
    ok = isinstance(raw, list) and len(raw) == 4 and all(
        isinstance(c, list) and len(c) == 2 and all(finite(v) is not None for v in c) for c in raw)
    if not ok:
        r.error(where, f"expected four [u, v] corners or a warp map path, got {show(raw)}")
        return ""
    corners = tuple((float(u), float(v)) for u, v in raw)
    try:
        keystone(corners)
    except WarpError as exc:
        r.error(where, str(exc))
    return corners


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


def _check_names(r: Reader, names: list[str], p: str, what: str, why: str) -> None:
    """Each name usable (``WALL_NAME``) and unique in its list ``p``; one error line per problem."""
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name and not WALL_NAME.fullmatch(name):
            r.error(f"{p}[{i}].name", f"{name!r} is not a usable {what} name: letters, digits, '_', '.' and '-', "
                    f"not starting with '-' or '.' {why}")  # fmt: skip
        if name in seen:
            r.error(f"{p}[{i}].name", f"duplicate {what} name {name!r} (also {p.rsplit('.', 1)[-1]}[{seen[name]}])")
        seen.setdefault(name, i)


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


#: a wall's name becomes file names, key names and a command-line argument
WALL_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")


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


@_reads(Render, "msaa")
def _read_msaa(r: Reader, m: dict, p: str, base: Path) -> int | None:
    """``render.msaa``: unset (or null): 4, but 0 on a software GL renderer (llvmpipe) under
    ``cave run`` and ``cave replay --render`` (the policy is ``wall_node.host``'s)."""
    if m.get("msaa") is None:
        return None
    return r.integer(m, "msaa", p, lo=_field(Render, "msaa").metadata.get("lo"))


@_checks(Render)
def _check_render(r: Reader, render: Render, path: str) -> None:
    if math.isfinite(render.near) and math.isfinite(render.far) and render.far <= render.near:
        r.error("render.far", f"must exceed render.near ({render.near:g}), got {render.far:g}")
    if render.msaa is not None and render.msaa not in (0, 1, 2, 4, 8, 16):
        r.error("render.msaa", f"expected 0, 1, 2, 4, 8 or 16 samples, got {render.msaa}")


@_checks(Navigation)
def _check_navigation(r: Reader, nav: Navigation, p: str) -> None:
    seen: dict[int, str] = {}
    for key in ("grab_world_button", "scale_button", "reset_button"):
        button = getattr(nav, key)
        if button == 0:
            r.error(f"{p}.{key}", "button 0 is the object grab (cave.frame.scene); expected 1..31 or -1 (off)")
        elif button > 31:
            r.error(f"{p}.{key}", f"expected a wand button 1..31 or -1 (off), got {button}")
        elif button > 0 and button in seen:
            r.error(f"{p}.{key}", f"button {button} is already navigation.{seen[button]}")
        seen.setdefault(button, key)
    if math.isfinite(nav.scale_min) and math.isfinite(nav.scale_max) and nav.scale_max < nav.scale_min:
        r.error(f"{p}.scale_max", f"must be at least scale_min ({nav.scale_min:g}), got {nav.scale_max:g}")


#: names the FRAME's own (head-tracked) viewer goes by, so no extra viewer may take them
MAIN_VIEWER_NAMES = ("head", "main")


@_checks(ExtraViewer)
def _check_extra_viewer(r: Reader, viewer: ExtraViewer, p: str) -> None:
    if math.isfinite(viewer.eye_separation) and not 0.04 <= viewer.eye_separation <= 0.08:
        r.warnings.append(f"{p}.eye_separation: {viewer.eye_separation:g} m is outside the usual adult range 0.04-0.08 m")


@_reads(Config, "viewers")
def _read_viewers(r: Reader, root: dict, p: str, base: Path) -> tuple[ExtraViewer, ...]:
    """A list of extra viewers (docs/viewers.md); each ``sensor`` must be a role of ``tracking.sensors``."""
    from cave.wire.protocol import MAX_VIEWERS

    viewers = _read_list(r, r.items(root, "viewers", p), "viewers", ExtraViewer, base)
    _check_names(r, [v.name for v in viewers], "viewers", "viewer", "(cave view --viewer names it)")
    if len(viewers) > MAX_VIEWERS:
        r.error("viewers", f"{len(viewers)} extra viewers; a FRAME carries at most {MAX_VIEWERS}")
    tracking = root.get("tracking")
    raw = tracking.get("sensors") if isinstance(tracking, dict) else None
    roles = [str(k) for k in raw] if isinstance(raw, dict) else list(default_of(_field(Tracking, "sensors")))
    for i, v in enumerate(viewers):
        if v.name in MAIN_VIEWER_NAMES:
            r.error(f"viewers[{i}].name", f"{v.name!r} is the head-tracked viewer's name; give the extra viewer another")
        if v.sensor == "head":
            r.error(f"viewers[{i}].sensor", "'head' is the main viewer's sensor; give the second viewer's own role "
                    "(a key of tracking.sensors, e.g. viewer2) or \"\" for a fixed head")  # fmt: skip
        elif v.sensor and v.sensor not in roles:
            r.error(f"viewers[{i}].sensor", f"{v.sensor!r} is not a role of tracking.sensors ({', '.join(roles)}); "
                    "add it there with its station, or give \"\" for a fixed head")  # fmt: skip
    return tuple(viewers)


@_reads(Config, "version")
def _read_version(r: Reader, root: dict, p: str, base: Path) -> int:
    version = r.integer(root, "version", p, default_of(_field(Config, "version")))
    if version != 1:
        r.error("config.version", f"this cave reads version 1, got {version}")
    return version


#: The keys at the top of the file.
TOP_KEYS = keys_of(Config)


# --------------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------------


def parse_config(data: Any, base: Path | str = ".", path: str = "<memory>") -> Config:
    """Validate an already-parsed YAML document; relative paths resolve against ``base``."""
    base = Path(base)
    r = Reader()
    root = r.mapping(data, TOP, TOP_KEYS)
    if data is None:
        r.error(TOP, "the file is empty")
    values = read_values(r, root, TOP, Config, base)
    config = Config(**values, path=path, warnings=tuple(r.warnings))
    if r.errors:
        raise ConfigError([f"{path}: {e}" for e in r.errors])
    return config


def load_config(path: str | Path) -> Config:
    """Read and validate a walls.yaml file; raises :class:`ConfigError` listing every problem."""
    path = Path(path)
    try:
        data = read_yaml(path, "the configuration")
    except YamlFileError as exc:
        raise ConfigError([str(exc)]) from None
    return parse_config(data, base=path.resolve().parent, path=str(path))


def load_config_or_report(path: str | Path, stream: IO[str] | None = None) -> Config | None:
    """For commands: the configuration, or None after printing one ``error:`` line per problem."""
    try:
        return load_config(path)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=stream or sys.stderr)
        return None


def config_data(config: Config) -> dict[str, Any]:
    """A :class:`Config` as plain YAML data (mappings, lists, strings, numbers, booleans)."""
    return _plain(config)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in yaml_fields(type(value)):
            item = getattr(value, f.name)
            writer = _FIELD_WRITERS.get((type(value), f.name))
            if writer is not None:
                item = writer(item)
            if item is not None:
                out[f.name] = _plain(item)
        return out
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def dump_config(config: Config) -> str:
    """``config`` as YAML text that :func:`parse_config` reads back equal, from any folder.

    Every key is written, paths as the config holds them (absolute once loaded).
    """
    header = "# written by cave.config.dump_config: every key, paths absolute\n"
    return header + yaml.dump(config_data(config), Dumper=_Dumper, sort_keys=False, width=110)


class _Dumper(yaml.SafeDumper):
    """Block mappings, with lists of numbers on one line (``position: [0.0, 1.3, -0.2]``)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(isinstance(v, int | float | str | bool) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


# --------------------------------------------------------------------------------------------
# The bundled CAVE
# --------------------------------------------------------------------------------------------

#: The package the wheel ships the repository's ``config/`` folder as (see pyproject.toml).
BUNDLED_PACKAGE = "cave._bundled"
_CHECKOUT_CONFIG = Path(__file__).resolve().parents[2] / "config"


def bundled_path(name: str) -> Path:
    """A file of the bundled ``config/`` folder: package data in a wheel, or the checkout's folder.

    An installed wheel carries ``config/`` as the package :data:`BUNDLED_PACKAGE`; a checkout
    on ``sys.path`` (or an editable install made before that mapping existed) has no such
    package, and then the checkout's own ``config/`` is the bundled folder.
    """
    try:
        root = resources.files(BUNDLED_PACKAGE)
    except ModuleNotFoundError:
        return _CHECKOUT_CONFIG / name
    return Path(str(root.joinpath(name)))


def default_config_path() -> Path:
    """The bundled ``config/walls.yaml`` (the three-wall CAVE)."""
    return bundled_path("walls.yaml")


def demo_log_path() -> Path:
    """The bundled demo tracking log, ``config/demo_tracklog.jsonl``."""
    return bundled_path("demo_tracklog.jsonl")
