"""The keys of walls.yaml the model cannot state, and the rules across keys (all but the walls').

* **field readers** for keys with a special YAML form: ``tracking.vrpn`` (an address string
  or a mapping), ``tracking.sensors``, ``tracking.log`` (the bundled demo log when empty),
  ``highlight.darkening`` (``auto``, ``{from_study: FILE}``), ``highlight.sample_points``,
  ``app.name`` and ``app.options``, an object's ``mesh``, the lists of objects, lights and
  viewers, ``render.msaa`` and ``version``;
* **rules** across fields, run once a section is built: ``render.far > render.near``,
  ``curve: true`` needs both keys, ``readmit_frames_max >= readmit_frames``, at most
  :data:`~cave.config.model.MAX_LIGHTS` lights, the navigation tools' buttons.

Each registers itself with :mod:`cave.config.sections` when this module is imported
(:mod:`cave.config.load` imports it). The walls' keys and rules: :mod:`cave.config.walls`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from cave.config.bundled import bundled_path, demo_log_path
from cave.config.model import (
    BUILTIN_MESHES,
    MAX_LIGHTS,
    App,
    Cluster,
    Config,
    DarkeningTable,
    ExtraViewer,
    HighlightConfig,
    Light,
    Navigation,
    Render,
    Scene,
    SceneObject,
    Security,
    Tracking,
    Viewer,
    Vrpn,
)
from cave.config.reader import Reader, show
from cave.config.sections import (
    _FIELD_WRITERS,
    _check_names,
    _checks,
    _field,
    _read_list,
    _read_value,
    _reads,
    _resolve,
    default_of,
    read_section,
)
from cave.files.numbers import brief, finite
from cave.model.darkening import DarkeningTableError, read_darkening_table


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
    """grid:K tests K*K barycentric points per face (K 1..16); exact: every point of the triangle, with the
    display's interpolated normal (cave.model.exact)."""
    f = _field(HighlightConfig, "sample_points")
    text = r.string(m, "sample_points", p, default_of(f))
    if text and text not in f.metadata["choices"]:
        r.error(f"{p}.sample_points", f"expected one of vertices+centroid, vertices, centroid, exact or grid:K with K an "
                f"integer 1..16, got {text!r}")  # fmt: skip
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
