"""The installation's configuration, ``config/walls.yaml``, as frozen dataclasses.

One function, :func:`load_config`, reads the file every process shares (see DESIGN §3). The
loader collects *all* problems before it fails: :class:`ConfigError` carries one line per
problem, each naming the path (``walls[1].corners.upper_left``) and the offending value.
Unknown keys, wrong types, missing values and impossible geometry are errors; doubtful but
usable values (an eye separation outside 0.04-0.08 m) are warnings kept in
``Config.warnings``.

Units: metres, seconds, radians unless a key says otherwise (``rotate_deg``,
``barrier_timeout_ms``). Coordinates are in the CAVE frame described in :mod:`cave.screens`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from cave.errors import CaveError
from cave.screens import ScreenBasis, ScreenGeometryError, find_seams, screen_basis

Vec3 = tuple[float, float, float]

#: The most lights the renderer draws (its shaders' light arrays have this size); more are refused.
MAX_LIGHTS = 8
SOURCES = ("replay", "fastrak", "isense", "flock", "dtrack", "vrpn", "server")
STEREO_MODES = ("quad_buffer", "frame_sequential", "side_by_side", "mono")
DISPLAYS = ("window", "headless")
FILTER_KINDS = ("none", "one_euro")
SAMPLE_POINTS = ("centroid", "vertices", "vertices+centroid")
BUILTIN_MESHES = ("builtin:torus", "builtin:ring", "builtin:beads", "builtin:sphere", "builtin:cube")


class ConfigError(CaveError, ValueError):
    """A configuration file could not be used; ``errors`` holds one line per problem."""

    def __init__(self, errors: list[str]):
        self.errors = list(errors)
        super().__init__("\n".join(self.errors))


@dataclass(frozen=True)
class Viewer:
    eye_separation: float = 0.064
    head_to_eyes: Vec3 = (0.0, -0.08, -0.05)  # eye midpoint in the head sensor's frame, m
    outside_margin: float = 0.3  # m; a head farther than this outside the walls is reported


@dataclass(frozen=True)
class Calibration:
    """Tracker frame -> CAVE frame: ``p_cave = R @ p_tracker + translate``.

    ``R = Rz(z) @ Ry(y) @ Rx(x)`` for ``rotate_deg = [x, y, z]`` (x applied first).
    """

    translate: Vec3 = (0.0, 0.0, 0.0)
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)
    scale: float = 1.0  # tracker units -> metres (e.g. 0.0254 for inches)


@dataclass(frozen=True)
class FilterConfig:
    kind: str = "none"
    min_cutoff: float = 1.0  # Hz
    beta: float = 0.5
    d_cutoff: float = 1.0  # Hz


@dataclass(frozen=True)
class Vrpn:
    """A VRPN server and the devices of the head and the wand on it (one server often serves both)."""

    address: str = "Tracker0@127.0.0.1:3883"  # DEVICE@HOST[:PORT]; tcp://HOST:PORT forms too
    head: str = ""  # vrpn_Tracker device of the head ("" = the address's device)
    wand: str = ""  # vrpn_Tracker device of the wand pose ("" = the address's device)
    buttons: str = ""  # vrpn_Button device of the wand ("" = none)
    axes: str = ""  # vrpn_Analog device of the wand's joystick ("" = none)


@dataclass(frozen=True)
class Tracking:
    source: str = "replay"
    port: str = "/dev/ttyUSB0"
    baudrate: int = 115200
    format: str = "binary"
    log: str = ""  # replay file, resolved relative to the config file
    server: str = "tcp://127.0.0.1:5560"
    udp_port: int = 5000
    vrpn: Vrpn = Vrpn()
    sensors: dict[str, int] = field(default_factory=lambda: {"head": 1, "wand": 2})
    tracker_to_cave: Calibration = Calibration()
    wand_to_tip: Vec3 = (0.0, 0.0, 0.0)  # tip in the wand sensor's frame, m
    filter: FilterConfig = FilterConfig()
    predict_s: float = 0.0
    watchdog_s: float = 1.0
    stale_s: float = 0.5  # s; frames whose newest head sample is older are flagged stale
    silent_warn_s: float = 3.0  # s; a source that delivers nothing this long is warned about
    reconnect_max_s: float = 10.0  # s; longest wait between two reconnection attempts


@dataclass(frozen=True)
class Security:
    curve: bool = False
    master_key: str = ""  # key file stem: "<dir>/master" -> master.key / master.key_secret
    wall_keys: str = ""  # folder holding "<wall>.key" and "<wall>.key_secret"


@dataclass(frozen=True)
class Cluster:
    master: str = "tcp://127.0.0.1:5550"
    ready: str = "tcp://127.0.0.1:5551"
    frame_rate: float = 60.0
    barrier_timeout_ms: float = 200.0
    max_message_bytes: int = 1 << 20
    security: Security = Security()
    readmit_frames: int = 10  # a dropped wall must meet the barrier this many frames in a row
    readmit_frames_max: int = 640  # the count doubles with each drop (back-off), up to this


@dataclass(frozen=True)
class HighlightConfig:
    threshold_omega: float = 2.0 * math.pi  # rad/s
    switch_step: float = 0.2  # s
    darkening: float | None = None  # None = "auto" (Table 2 of the paper)
    neighbour_rings: int = 1
    sample_points: str = "vertices+centroid"
    omega_min_dt: float = 0.005  # s; shorter intervals are accumulated (see cave.switching)
    hysteresis: float = 0.0  # fraction of the threshold omega must fall below to stop switching
    whole_steps: bool = True  # switching lasts whole switch_steps (see cave.switching)
    omega_tau: float = 0.0  # s; exponential smoothing of omega, 0 = none


@dataclass(frozen=True)
class Material:
    diffuse: Vec3 = (0.7, 0.7, 0.7)
    specular: Vec3 = (1.0, 1.0, 1.0)
    shininess: float = 60.0
    ambient: Vec3 = (0.0, 0.0, 0.0)

    @property
    def has_specular(self) -> bool:
        return max(self.specular) > 0.0


@dataclass(frozen=True)
class SceneObject:
    name: str
    mesh: str  # "builtin:torus" / "builtin:sphere" or a path resolved against the config file
    position: Vec3 = (0.0, 1.2, -0.5)
    rotate_deg: Vec3 = (0.0, 0.0, 0.0)
    scale: float = 1.0
    material: Material = Material()
    grab_radius: float = 0.3


@dataclass(frozen=True)
class Light:
    position: Vec3
    intensity: Vec3 = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Scene:
    objects: tuple[SceneObject, ...] = ()
    lights: tuple[Light, ...] = ()
    background: Vec3 = (0.05, 0.05, 0.08)


@dataclass(frozen=True)
class Corners:
    lower_left: Vec3
    lower_right: Vec3
    upper_left: Vec3


@dataclass(frozen=True)
class Wall:
    name: str
    corners: Corners
    resolution: tuple[int, int]
    display: str = "headless"
    stereo: str = "quad_buffer"
    host: str = "localhost"
    monitor: int = 0
    window: tuple[int, int, int, int] | None = None  # x, y, width, height; None = full screen

    @property
    def basis(self) -> ScreenBasis:
        c = self.corners
        return screen_basis(c.lower_left, c.lower_right, c.upper_left)

    @property
    def eyes(self) -> tuple[str, ...]:
        """The eyes this wall renders: a mono wall renders only the centre eye."""
        return ("centre",) if self.stereo == "mono" else ("left", "right")


@dataclass(frozen=True)
class Render:
    near: float = 0.05
    far: float = 100.0
    msaa: int = 4


@dataclass(frozen=True)
class Config:
    version: int
    units: str
    viewer: Viewer
    tracking: Tracking
    cluster: Cluster
    highlight: HighlightConfig
    scene: Scene
    walls: tuple[Wall, ...]
    render: Render = Render()
    path: str = ""
    warnings: tuple[str, ...] = ()

    def wall(self, name: str) -> Wall:
        for wall in self.walls:
            if wall.name == name:
                return wall
        names = ", ".join(w.name for w in self.walls)
        raise ConfigError([f"walls: no wall named {name!r} (configured: {names})"])


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------

_MISSING = object()


class _Reader:
    """Typed access to nested YAML values that records errors instead of stopping at the first."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self.warnings: list[str] = []

    def error(self, path: str, message: str) -> None:
        self.errors.append(f"{path}: {message}")

    def section(self, parent: dict, key: str, path: str, allowed: tuple[str, ...]) -> dict:
        value = parent.get(key, {}) if isinstance(parent, dict) else {}
        return self.mapping(value, path, allowed)

    def mapping(self, value: Any, path: str, allowed: tuple[str, ...]) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.error(path, f"expected a mapping, got {_show(value)}")
            return {}
        for key in value:
            if key not in allowed:
                self.error(f"{path}.{key}", f"unknown key (allowed: {', '.join(allowed)})")
        return value

    def _fetch(self, m: dict, key: str, path: str, default: Any) -> Any:
        if key in m and m[key] is not None:
            return m[key]
        if default is _MISSING:
            self.error(f"{path}.{key}", "missing value")
        return default

    def number(self, m, key, path, default=_MISSING, lo=None, hi=None, positive=False) -> float:
        value = self._fetch(m, key, path, default)
        if value is _MISSING:
            return math.nan
        where = f"{path}.{key}"
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.error(where, f"expected a number, got {_show(value)}")
            return math.nan
        value = float(value)
        if not math.isfinite(value):
            self.error(where, f"expected a finite number, got {value}")
        elif positive and value <= 0:
            self.error(where, f"must be positive, got {value:g}")
        elif lo is not None and value < lo or hi is not None and value > hi:
            self.error(where, f"must be within [{lo}, {hi}], got {value:g}")
        return value

    def integer(self, m, key, path, default=_MISSING, lo=None) -> int:
        value = self._fetch(m, key, path, default)
        if value is _MISSING:
            return 0
        where = f"{path}.{key}"
        if isinstance(value, bool) or not isinstance(value, int):
            self.error(where, f"expected an integer, got {_show(value)}")
            return 0
        if lo is not None and value < lo:
            self.error(where, f"must be at least {lo}, got {value}")
        return value

    def boolean(self, m, key, path, default=_MISSING) -> bool:
        value = self._fetch(m, key, path, default)
        if value is _MISSING:
            return False
        if not isinstance(value, bool):
            self.error(f"{path}.{key}", f"expected true or false, got {_show(value)}")
            return False
        return value

    def string(self, m, key, path, default=_MISSING, choices: tuple[str, ...] = ()) -> str:
        value = self._fetch(m, key, path, default)
        if value is _MISSING:
            return ""
        where = f"{path}.{key}"
        if not isinstance(value, str):
            self.error(where, f"expected a string, got {_show(value)}")
            return ""
        if choices and value not in choices:
            self.error(where, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def vector(self, m, key, path, default=_MISSING, size=3, lo=None, hi=None) -> tuple:
        value = self._fetch(m, key, path, default)
        if value is _MISSING:
            return (math.nan,) * size
        where = f"{path}.{key}"
        ok = isinstance(value, list | tuple) and len(value) == size
        ok = ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        if not ok:
            self.error(where, f"expected a list of {size} numbers, got {_show(value)}")
            return (math.nan,) * size
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            self.error(where, f"expected finite numbers, got {list(value)}")
        elif lo is not None and min(out) < lo or hi is not None and max(out) > hi:
            self.error(where, f"values must be within [{lo}, {hi}], got {list(value)}")
        return out

    def items(self, m, key, path) -> list:
        value = m.get(key, []) if isinstance(m, dict) else []
        if value is None:
            return []
        if not isinstance(value, list):
            self.error(f"{path}.{key}", f"expected a list, got {_show(value)}")
            return []
        return value


def _show(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def _read_viewer(r: _Reader, root: dict) -> Viewer:
    m = r.section(root, "viewer", "viewer", ("eye_separation", "head_to_eyes", "outside_margin"))
    viewer = Viewer(
        eye_separation=r.number(m, "eye_separation", "viewer", 0.064, positive=True),
        head_to_eyes=r.vector(m, "head_to_eyes", "viewer", (0.0, -0.08, -0.05)),
        outside_margin=r.number(m, "outside_margin", "viewer", 0.3, lo=0.0),
    )
    if math.isfinite(viewer.eye_separation) and not 0.04 <= viewer.eye_separation <= 0.08:
        r.warnings.append(
            f"viewer.eye_separation: {viewer.eye_separation:g} m is outside the usual adult range 0.04-0.08 m"
        )
    return viewer


def _read_tracking(r: _Reader, root: dict, base: Path) -> Tracking:
    p = "tracking"
    keys = (
        "source", "port", "baudrate", "format", "log", "server", "udp_port", "vrpn", "sensors",
        "tracker_to_cave", "wand_to_tip", "filter", "predict_s", "watchdog_s", "stale_s", "silent_warn_s",
        "reconnect_max_s",
    )  # fmt: skip
    m = r.section(root, "tracking", p, keys)
    sensors_raw = m.get("sensors", {"head": 1, "wand": 2})
    sensors: dict[str, int] = {}
    if not isinstance(sensors_raw, dict):
        r.error(f"{p}.sensors", f"expected a mapping of role to station, got {_show(sensors_raw)}")
    else:
        for role, station in sensors_raw.items():
            if not isinstance(station, int) or isinstance(station, bool) or station < 0:
                r.error(f"{p}.sensors.{role}", f"expected a station number >= 0, got {station!r}")
            else:
                sensors[str(role)] = station
        if "head" not in sensors and not any(e.startswith(f"{p}.sensors.head") for e in r.errors):
            r.error(f"{p}.sensors.head", "missing value (the head sensor's station)")
    cal_m = r.section(m, "tracker_to_cave", f"{p}.tracker_to_cave", ("translate", "rotate_deg", "scale"))
    cp = f"{p}.tracker_to_cave"
    calibration = Calibration(
        translate=r.vector(cal_m, "translate", cp, (0.0, 0.0, 0.0)),
        rotate_deg=r.vector(cal_m, "rotate_deg", cp, (0.0, 0.0, 0.0)),
        scale=r.number(cal_m, "scale", cp, 1.0, positive=True),
    )
    fm = r.section(m, "filter", f"{p}.filter", ("kind", "min_cutoff", "beta", "d_cutoff"))
    fp = f"{p}.filter"
    filt = FilterConfig(
        kind=r.string(fm, "kind", fp, "none", FILTER_KINDS),
        min_cutoff=r.number(fm, "min_cutoff", fp, 1.0, positive=True),
        beta=r.number(fm, "beta", fp, 0.5, lo=0.0),
        d_cutoff=r.number(fm, "d_cutoff", fp, 1.0, positive=True),
    )
    log = r.string(m, "log", p, "")
    if log:
        log = str((base / log).resolve()) if not Path(log).is_absolute() else log
    else:  # no log named: the bundled demo session
        log = str(Path(__file__).resolve().parent.parent / "config" / "demo_tracklog.jsonl")
    return Tracking(
        source=r.string(m, "source", p, "replay", SOURCES),
        port=r.string(m, "port", p, "/dev/ttyUSB0"),
        baudrate=r.integer(m, "baudrate", p, 115200, lo=300),
        format=r.string(m, "format", p, "binary", ("ascii", "binary")),
        log=log,
        server=r.string(m, "server", p, "tcp://127.0.0.1:5560"),
        udp_port=r.integer(m, "udp_port", p, 5000, lo=1),
        vrpn=_read_vrpn(r, m, p),
        sensors=sensors,
        tracker_to_cave=calibration,
        wand_to_tip=r.vector(m, "wand_to_tip", p, (0.0, 0.0, 0.0)),
        filter=filt,
        predict_s=r.number(m, "predict_s", p, 0.0, lo=0.0, hi=0.2),
        watchdog_s=r.number(m, "watchdog_s", p, 1.0, positive=True),
        stale_s=r.number(m, "stale_s", p, 0.5, positive=True),
        silent_warn_s=r.number(m, "silent_warn_s", p, 3.0, positive=True),
        reconnect_max_s=r.number(m, "reconnect_max_s", p, 10.0, positive=True),
    )


def _read_vrpn(r: _Reader, m: dict, p: str) -> Vrpn:
    """``tracking.vrpn``: an address string, or a mapping of address and device names."""
    raw = m.get("vrpn")
    if isinstance(raw, str):
        return Vrpn(address=raw)
    vm = r.section(m, "vrpn", f"{p}.vrpn", ("address", "head", "wand", "buttons", "axes"))
    vp = f"{p}.vrpn"
    return Vrpn(
        address=r.string(vm, "address", vp, "Tracker0@127.0.0.1:3883"),
        head=r.string(vm, "head", vp, ""),
        wand=r.string(vm, "wand", vp, ""),
        buttons=r.string(vm, "buttons", vp, ""),
        axes=r.string(vm, "axes", vp, ""),
    )


def _read_cluster(r: _Reader, root: dict, base: Path) -> Cluster:
    p = "cluster"
    keys = ("master", "ready", "frame_rate", "barrier_timeout_ms", "max_message_bytes", "security",
            "readmit_frames", "readmit_frames_max")  # fmt: skip
    m = r.section(root, "cluster", p, keys)
    sm = r.section(m, "security", f"{p}.security", ("curve", "master_key", "wall_keys"))
    sp = f"{p}.security"

    def resolve(text: str) -> str:
        return str((base / text).resolve()) if text and not Path(text).is_absolute() else text

    security = Security(
        curve=r.boolean(sm, "curve", sp, False),
        master_key=resolve(r.string(sm, "master_key", sp, "")),
        wall_keys=resolve(r.string(sm, "wall_keys", sp, "")),
    )
    if security.curve and not (security.master_key and security.wall_keys):
        r.error(sp, "curve: true needs master_key and wall_keys (make them with `cave keys DIR`)")
    cluster = Cluster(
        master=r.string(m, "master", p, "tcp://127.0.0.1:5550"),
        ready=r.string(m, "ready", p, "tcp://127.0.0.1:5551"),
        frame_rate=r.number(m, "frame_rate", p, 60.0, lo=1.0, hi=1000.0),
        barrier_timeout_ms=r.number(m, "barrier_timeout_ms", p, 200.0, lo=1.0, hi=60000.0),
        max_message_bytes=r.integer(m, "max_message_bytes", p, 1 << 20, lo=4096),
        security=security,
        readmit_frames=r.integer(m, "readmit_frames", p, 10, lo=1),
        readmit_frames_max=r.integer(m, "readmit_frames_max", p, 640, lo=1),
    )
    if cluster.readmit_frames_max < cluster.readmit_frames:
        r.error(f"{p}.readmit_frames_max", f"must be at least readmit_frames ({cluster.readmit_frames})")
    for key in ("master", "ready"):
        address = getattr(cluster, key)
        if address and not address.startswith(("tcp://", "ipc://", "inproc://")):
            r.error(f"{p}.{key}", f"expected a ZeroMQ address like tcp://HOST:PORT, got {address!r}")
    return cluster


def _read_highlight(r: _Reader, root: dict) -> HighlightConfig:
    p = "highlight"
    keys = (
        "threshold_omega", "switch_step", "darkening", "neighbour_rings", "sample_points",
        "omega_min_dt", "hysteresis", "whole_steps", "omega_tau",
    )  # fmt: skip
    m = r.section(root, "highlight", p, keys)
    darkening_raw = m.get("darkening", "auto")
    darkening: float | None = None
    if darkening_raw != "auto" and darkening_raw is not None:
        darkening = r.number(m, "darkening", p, lo=0.0, hi=1.0)
    return HighlightConfig(
        threshold_omega=r.number(m, "threshold_omega", p, 2.0 * math.pi, positive=True),
        switch_step=r.number(m, "switch_step", p, 0.2, positive=True),
        darkening=darkening,
        neighbour_rings=r.integer(m, "neighbour_rings", p, 1, lo=0),
        sample_points=r.string(m, "sample_points", p, "vertices+centroid", SAMPLE_POINTS),
        omega_min_dt=r.number(m, "omega_min_dt", p, 0.005, lo=0.0, hi=1.0),
        hysteresis=r.number(m, "hysteresis", p, 0.0, lo=0.0, hi=0.99),
        whole_steps=r.boolean(m, "whole_steps", p, True),
        omega_tau=r.number(m, "omega_tau", p, 0.0, lo=0.0, hi=5.0),
    )


def _read_scene(r: _Reader, root: dict, base: Path) -> Scene:
    m = r.section(root, "scene", "scene", ("objects", "lights", "background"))
    objects = []
    names: set[str] = set()
    for i, raw in enumerate(r.items(m, "objects", "scene")):
        p = f"scene.objects[{i}]"
        keys = ("name", "mesh", "position", "rotate_deg", "scale", "material", "grab_radius")
        o = r.mapping(raw, p, keys)
        name = r.string(o, "name", p)
        if name in names:
            r.error(f"{p}.name", f"duplicate object name {name!r}")
        names.add(name)
        mesh = r.string(o, "mesh", p)
        if mesh and not mesh.startswith("builtin:"):
            path = Path(mesh) if Path(mesh).is_absolute() else (base / mesh).resolve()
            if not path.is_file():
                r.error(f"{p}.mesh", f"mesh file {str(path)!r} does not exist")
            mesh = str(path)
        elif mesh and mesh not in BUILTIN_MESHES:
            r.error(f"{p}.mesh", f"unknown builtin mesh {mesh!r} ({', '.join(BUILTIN_MESHES)})")
        mm = r.section(o, "material", f"{p}.material", ("diffuse", "specular", "shininess", "ambient"))
        mp = f"{p}.material"
        material = Material(
            diffuse=r.vector(mm, "diffuse", mp, (0.7, 0.7, 0.7), lo=0.0, hi=1.0),
            specular=r.vector(mm, "specular", mp, (1.0, 1.0, 1.0), lo=0.0, hi=1.0),
            shininess=r.number(mm, "shininess", mp, 60.0, lo=0.0),
            ambient=r.vector(mm, "ambient", mp, (0.0, 0.0, 0.0), lo=0.0, hi=1.0),
        )
        objects.append(
            SceneObject(
                name=name,
                mesh=mesh,
                position=r.vector(o, "position", p, (0.0, 1.2, -0.5)),
                rotate_deg=r.vector(o, "rotate_deg", p, (0.0, 0.0, 0.0)),
                scale=r.number(o, "scale", p, 1.0, positive=True),
                material=material,
                grab_radius=r.number(o, "grab_radius", p, 0.3, lo=0.0),
            )
        )
    lights = []
    for i, raw in enumerate(r.items(m, "lights", "scene")):
        p = f"scene.lights[{i}]"
        lm = r.mapping(raw, p, ("position", "intensity"))
        lights.append(
            Light(
                position=r.vector(lm, "position", p),
                intensity=r.vector(lm, "intensity", p, (1.0, 1.0, 1.0), lo=0.0),
            )
        )
    if len(lights) > MAX_LIGHTS:
        r.error("scene.lights", f"{len(lights)} lights; the renderer draws at most {MAX_LIGHTS}")
    if objects and not lights:
        r.warnings.append("scene.lights: no lights; every object will be drawn black")
    return Scene(
        objects=tuple(objects),
        lights=tuple(lights),
        background=r.vector(m, "background", "scene", (0.05, 0.05, 0.08), lo=0.0, hi=1.0),
    )


def _read_walls(r: _Reader, root: dict) -> tuple[Wall, ...]:
    raw_walls = r.items(root, "walls", "config")
    if not raw_walls and not any(e.startswith("config.walls") for e in r.errors):
        r.error("walls", "missing value (at least one wall is needed)")
    walls: list[Wall] = []
    seen: dict[str, int] = {}
    bases: list[tuple[str, ScreenBasis]] = []
    for i, raw in enumerate(raw_walls):
        p = f"walls[{i}]"
        keys = ("name", "corners", "resolution", "display", "stereo", "host", "monitor", "window")
        w = r.mapping(raw, p, keys)
        name = r.string(w, "name", p)
        if name in seen:
            r.error(f"{p}.name", f"duplicate wall name {name!r} (also walls[{seen[name]}])")
        seen.setdefault(name, i)
        cm = r.section(w, "corners", f"{p}.corners", ("lower_left", "lower_right", "upper_left"))
        cp = f"{p}.corners"
        if "corners" not in w:
            r.error(cp, "missing value")
        n_errors = len(r.errors)
        corners = Corners(
            lower_left=r.vector(cm, "lower_left", cp),
            lower_right=r.vector(cm, "lower_right", cp),
            upper_left=r.vector(cm, "upper_left", cp),
        )
        corners_ok = len(r.errors) == n_errors
        resolution = r.vector(w, "resolution", p, size=2)
        res_ok = all(math.isfinite(v) for v in resolution)
        if res_ok and (min(resolution) < 1 or any(v != int(v) for v in resolution)):
            r.error(f"{p}.resolution", f"expected two positive integers, got {list(w['resolution'])}")
            res_ok = False
        window = None
        if w.get("window") is not None:
            win = r.vector(w, "window", p, size=4)
            window = tuple(int(v) if math.isfinite(v) else 0 for v in win)
            if all(math.isfinite(v) for v in win) and (win[2] < 1 or win[3] < 1):
                r.error(f"{p}.window", f"width and height must be positive, got {list(win)}")
        wall = Wall(
            name=name,
            corners=corners,
            resolution=(int(resolution[0]), int(resolution[1])) if res_ok else (1, 1),
            display=r.string(w, "display", p, "headless", DISPLAYS),
            stereo=r.string(w, "stereo", p, "quad_buffer", STEREO_MODES),
            host=r.string(w, "host", p, "localhost"),
            monitor=r.integer(w, "monitor", p, 0, lo=0),
            window=window,
        )
        walls.append(wall)
        if not corners_ok:
            continue
        try:
            basis = wall.basis
        except ScreenGeometryError as exc:
            r.error(cp, f"{exc}; got {_corner_text(corners)}")
            continue
        bases.append((i, name, basis))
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
    return tuple(walls)


def _cave_centre(bases: list[ScreenBasis]):
    """The point the walls must face: (0, half the height of the tallest corner, 0)."""
    top = max((max(b.pa[1], b.pd[1], b.pb[1], b.pc[1]) for b in bases), default=2.0)
    return np.array([0.0, 0.5 * top, 0.0])


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.3g}" for x in v) + "]"


def _corner_text(c: Corners) -> str:
    return (
        f"lower_left {list(c.lower_left)}, lower_right {list(c.lower_right)}, upper_left {list(c.upper_left)}"
    )


def _read_render(r: _Reader, root: dict) -> Render:
    m = r.section(root, "render", "render", ("near", "far", "msaa"))
    render = Render(
        near=r.number(m, "near", "render", 0.05, positive=True),
        far=r.number(m, "far", "render", 100.0, positive=True),
        msaa=r.integer(m, "msaa", "render", 4, lo=0),
    )
    if math.isfinite(render.near) and math.isfinite(render.far) and render.far <= render.near:
        r.error("render.far", f"must exceed render.near ({render.near:g}), got {render.far:g}")
    if render.msaa not in (0, 1, 2, 4, 8, 16):
        r.error("render.msaa", f"expected 0, 1, 2, 4, 8 or 16 samples, got {render.msaa}")
    return render


TOP_KEYS = (
    "version", "units", "viewer", "tracking", "cluster", "highlight", "scene", "walls", "render",
)  # fmt: skip


def parse_config(data: Any, base: Path | str = ".", path: str = "<memory>") -> Config:
    """Validate an already-parsed YAML document; relative paths resolve against ``base``."""
    base = Path(base)
    r = _Reader()
    root = r.mapping(data, "config", TOP_KEYS)
    if data is None:
        r.error("config", "the file is empty")
    version = r.integer(root, "version", "config", 1)
    if version != 1:
        r.error("config.version", f"this cave reads version 1, got {version}")
    units = r.string(root, "units", "config", "m", ("m",))
    config = Config(
        version=version,
        units=units,
        viewer=_read_viewer(r, root),
        tracking=_read_tracking(r, root, base),
        cluster=_read_cluster(r, root, base),
        highlight=_read_highlight(r, root),
        scene=_read_scene(r, root, base),
        walls=_read_walls(r, root),
        render=_read_render(r, root),
        path=path,
        warnings=tuple(r.warnings),
    )
    if r.errors:
        raise ConfigError([f"{path}: {e}" for e in r.errors])
    return config


def load_config(path: str | Path) -> Config:
    """Read and validate a walls.yaml file; raises :class:`ConfigError` listing every problem."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError([f"{path}: cannot read the configuration: {exc.strerror}"]) from None
    except UnicodeDecodeError as exc:
        raise ConfigError([f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError([f"{path}: invalid YAML{where}: {problem}"]) from None
    return parse_config(data, base=path.resolve().parent, path=str(path))


def load_config_or_report(path: str | Path, stream=None) -> Config | None:
    """For commands: the configuration, or None after printing one ``error:`` line per problem."""
    import sys

    try:
        return load_config(path)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=stream or sys.stderr)
        return None


def default_config_path() -> Path:
    """The bundled ``config/walls.yaml`` of this checkout."""
    return Path(__file__).resolve().parent.parent / "config" / "walls.yaml"
