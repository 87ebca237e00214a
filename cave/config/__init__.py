"""The installation's configuration, ``config/walls.yaml``, as frozen dataclasses.

One function, :func:`load_config`, reads the file every process shares (see DESIGN §3). The
loader collects *all* problems before it fails: :class:`ConfigError` carries one line per
problem, each naming the path (``walls[1].corners.upper_left``) and the offending value.
Unknown keys, wrong types, missing values and impossible geometry are errors; doubtful but
usable values (an eye separation outside 0.04-0.08 m) are warnings kept in
``Config.warnings``. :func:`dump_config` writes a config back so that it loads equal.

Units: metres, seconds, radians unless a key says otherwise (``rotate_deg``,
``barrier_timeout_ms``). Coordinates are in the CAVE frame described in :mod:`cave.geometry.screens`.

The package: :mod:`~cave.config.model` (the schema: dataclasses, bounds, enums),
:mod:`~cave.config.reader` (typed, error-collecting access to YAML values) and
:mod:`~cave.config.load` (section readers derived from the schema, cross-field rules,
:func:`dump_config`, the bundled files).
"""

from cave.config.load import (
    BUNDLED_PACKAGE,
    TOP_KEYS,
    bundled_path,
    config_data,
    default_config_path,
    demo_log_path,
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
    Light,
    Material,
    Navigation,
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
)

__all__ = [
    "BUILTIN_MESHES", "BUNDLED_PACKAGE", "DISPLAYS", "FILTER_KINDS", "MAX_LIGHTS", "SAMPLE_POINTS", "SOURCES",
    "STEREO_MODES", "TOP_KEYS", "App", "Calibration", "Cluster", "Config", "ConfigError", "Corners", "ExtraViewer", "Eye",
    "FilterConfig", "HighlightConfig", "Light", "Material", "Navigation", "Render", "Scene", "SceneObject", "Security",
    "StereoMode", "Tracking", "Vec3", "Viewer", "Vrpn", "Wall", "bundled_path", "config_data",
    "default_config_path", "demo_log_path", "dump_config", "load_config", "load_config_or_report", "parse_config",
]  # fmt: skip
