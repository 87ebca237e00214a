"""The installation's configuration, ``config/walls.yaml``, as frozen dataclasses.

One function, :func:`load_config`, reads the file every process shares (see DESIGN §3). The
loader collects *all* problems before it fails: :class:`ConfigError` carries one line per
problem, each naming the path (``walls[1].corners.upper_left``) and the offending value.
Unknown keys, wrong types, missing values and impossible geometry are errors; doubtful but
usable values (an eye separation outside 0.04-0.08 m) are warnings kept in
``Config.warnings``. :func:`dump_config` writes a config back so that it loads equal.

Units: metres, seconds, radians unless a key says otherwise (``rotate_deg``,
``barrier_timeout_ms``). Coordinates are in the CAVE frame described in :mod:`cave.geometry.screens`.

The package:

* :mod:`~cave.config.model` -- the schema: dataclasses, bounds, enums;
* :mod:`~cave.config.reader` -- typed, error-collecting access to YAML values;
* :mod:`~cave.config.sections` -- section reading derived from the schema, and the registries
  of field readers, rules and field writers;
* :mod:`~cave.config.keys` -- the keys with a special form and the rules across keys;
* :mod:`~cave.config.walls` -- the walls' keys and rules: resolution, window, outputs, shape, seams;
* :mod:`~cave.config.load` -- :func:`load_config`, :func:`parse_config`, :func:`dump_config`;
* :mod:`~cave.config.bundled` -- the bundled CAVE and demo log (package data in a wheel).

May import: :mod:`cave.errors`, :mod:`cave.files`, :mod:`cave.geometry`, :mod:`cave.model`
(darkening tables), :mod:`cave.projectors` (outputs are checked as they will be drawn) and
:mod:`cave.wire` (the FRAME's limits).
"""

from cave.config.bundled import BUNDLED_PACKAGE, bundled_path, default_config_path, demo_log_path
from cave.config.load import (
    TOP_KEYS,
    config_data,
    dump_config,
    load_config,
    load_config_or_report,
    parse_config,
)
from cave.config.model import (
    BUILTIN_MESHES,
    DISPLAYS,
    FILTER_KINDS,
    MAX_LIGHTS,
    SAMPLE_POINTS,
    SOURCES,
    STEREO_MODES,
    App,
    Calibration,
    Cluster,
    Config,
    ConfigError,
    Corners,
    ExtraViewer,
    Eye,
    FilterConfig,
    HighlightConfig,
    Keystone,
    Light,
    Material,
    MpcdiRegion,
    Navigation,
    Output,
    Render,
    Scene,
    SceneObject,
    Security,
    StereoMode,
    Tracking,
    Vec3,
    Viewer,
    Vrpn,
    Wall,
    Warp,
    WarpMap,
)

__all__ = [
    "BUILTIN_MESHES", "BUNDLED_PACKAGE", "DISPLAYS", "FILTER_KINDS", "MAX_LIGHTS", "SAMPLE_POINTS", "SOURCES",
    "STEREO_MODES", "TOP_KEYS", "App", "Calibration", "Cluster", "Config", "ConfigError", "Corners", "ExtraViewer", "Eye",
    "FilterConfig", "HighlightConfig", "Keystone", "Light", "Material", "MpcdiRegion", "Navigation", "Output", "Render", "Scene", "SceneObject", "Security",
    "StereoMode", "Tracking", "Vec3", "Viewer", "Vrpn", "Wall", "Warp", "WarpMap", "bundled_path", "config_data",
    "default_config_path", "demo_log_path", "dump_config", "load_config", "load_config_or_report", "parse_config",
]  # fmt: skip
