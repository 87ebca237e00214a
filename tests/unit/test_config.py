import copy
import dataclasses
import math
import re
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from cave.config import (
    MAX_LIGHTS,
    STEREO_MODES,
    Cluster,
    Config,
    ConfigError,
    ExtraViewer,
    Eye,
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
    Viewer,
    Vrpn,
    Wall,
    default_config_path,
    demo_log_path,
    dump_config,
    load_config,
    parse_config,
)
from cave.config.sections import default_of, keys_of, yaml_fields
from tools.check import main as check_main

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "config" / "walls.yaml"


def base() -> dict:
    return yaml.safe_load(DEFAULT.read_text())


def errors_of(data) -> list[str]:
    with pytest.raises(ConfigError) as info:
        parse_config(data, base=ROOT / "config", path="t.yaml")
    return info.value.errors


def test_default_config_loads_as_three_wall_cave():
    c = load_config(DEFAULT)
    assert [w.name for w in c.walls] == ["left", "front", "right"]
    for w in c.walls:
        b = w.basis
        assert b.width == pytest.approx(3.0) and b.height == pytest.approx(2.4)
        assert w.stereo != "mono"
    assert c.highlight.threshold_omega == pytest.approx(2 * math.pi)
    assert c.highlight.switch_step == 0.2 and c.highlight.darkening is None
    assert c.scene.objects[0].mesh.startswith("builtin:")
    assert len(c.scene.lights) == 1 and c.warnings == ()


def test_dataclasses_are_frozen():
    c = load_config(DEFAULT)
    with pytest.raises(AttributeError):
        c.walls[0].name = "x"  # type: ignore[misc]


def test_unknown_key_names_path():
    d = base()
    d["walls"][1]["colour"] = "red"
    (e,) = errors_of(d)
    assert "walls[1].colour" in e and "unknown key" in e


def test_wrong_type_and_missing_value():
    d = base()
    d["walls"][0]["corners"]["upper_left"] = "up"
    del d["walls"][2]["corners"]["lower_right"]
    errs = errors_of(d)
    assert any("walls[0].corners.upper_left" in e and "'up'" in e for e in errs)
    assert any("walls[2].corners.lower_right: missing value" in e for e in errs)


def test_every_error_is_reported_not_only_the_first():
    d = base()
    d["cluster"]["frame_rate"] = "fast"
    d["walls"][0]["resolution"] = [0, 10]
    d["walls"][1]["name"] = "left"
    errs = errors_of(d)
    assert len(errs) == 3
    assert any("cluster.frame_rate" in e for e in errs)
    assert any("walls[0].resolution" in e and "[0, 10]" in e for e in errs)
    assert any("walls[1].name" in e and "duplicate" in e for e in errs)


def test_not_a_rectangle_within_1mm():
    d = base()
    d["walls"][1]["corners"]["upper_left"] = [-1.498, 2.4, -1.5]  # 2 mm out of square
    (e,) = [x for x in errors_of(d) if "walls[1].corners" in x]
    assert "not a rectangle" in e
    d["walls"][1]["corners"]["upper_left"] = [-1.4995, 2.4, -1.5]  # 0.5 mm: orthogonalised
    parse_config(d, base=ROOT / "config")


def test_degenerate_corners():
    d = base()
    d["walls"][0]["corners"]["lower_right"] = d["walls"][0]["corners"]["lower_left"]
    assert any("degenerate" in e and "walls[0].corners" in e for e in errors_of(d))


def test_gap_at_shared_edge():
    d = base()
    d["walls"][0]["corners"]["lower_right"] = [-1.5, 0.0, -1.49]  # left wall stops 1 cm short
    errs = errors_of(d)
    assert any("gap of 10.0 mm" in e and "'left'" in e and "'front'" in e for e in errs)


def test_overlap_at_shared_edge():
    d = base()
    d["walls"][2]["corners"]["lower_left"] = [1.5, 0.0, -1.52]
    d["walls"][2]["corners"]["upper_left"] = [1.5, 2.4, -1.52]
    errs = errors_of(d)
    assert any("overlap of 20.0 mm" in e for e in errs)


def test_wall_facing_away():
    d = base()
    c = d["walls"][1]["corners"]
    c["lower_left"], c["lower_right"] = c["lower_right"], c["lower_left"]
    c["upper_left"] = [1.5, 2.4, -1.5]
    assert any("faces away" in e and "walls[1]" in e for e in errors_of(d))


def test_eye_separation_warning_not_error():
    d = base()
    d["viewer"]["eye_separation"] = 0.09
    c = parse_config(d, base=ROOT / "config")
    assert len(c.warnings) == 1 and "0.09" in c.warnings[0]


def test_darkening_fraction_and_range():
    d = base()
    d["highlight"]["darkening"] = 0.2
    assert parse_config(d, base=ROOT / "config").highlight.darkening == 0.2
    d["highlight"]["darkening"] = 1.5
    assert any("highlight.darkening" in e for e in errors_of(d))


def test_missing_mesh_file_named():
    d = base()
    d["scene"]["objects"][0]["mesh"] = "no/such/mesh.obj"
    assert any("scene.objects[0].mesh" in e and "does not exist" in e for e in errors_of(d))


def test_bad_yaml_gives_line(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text("walls: [\n  {name: a\n")
    with pytest.raises(ConfigError) as info:
        load_config(p)
    assert str(p) in str(info.value) and "line" in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_check_command_ok_and_broken(tmp_path, capsys):
    assert check_main([str(DEFAULT)]) == 0
    out = capsys.readouterr().out
    assert "left.right = front.left" in out and "front.right = right.left" in out
    assert "2.14x2.14" in out
    d = copy.deepcopy(base())
    d["walls"][0]["stereo"] = "anaglyph"
    d["walls"][1]["resolution"] = [-3, 2]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d))
    assert check_main([str(bad)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # errors go to stderr, only the summary to stdout
    lines = captured.err.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("error: ") for line in lines)
    assert any("walls[0].stereo" in line for line in lines)



def test_more_lights_than_the_renderer_draws_are_refused():
    d = base()
    d["scene"]["lights"] = [{"position": [0, 2, i]} for i in range(MAX_LIGHTS + 1)]
    assert errors_of(d) == [f"t.yaml: scene.lights: {MAX_LIGHTS + 1} lights; the renderer draws at most {MAX_LIGHTS}"]
    d["scene"]["lights"] = d["scene"]["lights"][:MAX_LIGHTS]
    assert len(parse_config(d, base=ROOT / "config").scene.lights) == MAX_LIGHTS


def test_vrpn_is_an_address_or_a_mapping_of_devices():
    d = base()
    d["tracking"]["vrpn"] = "Head@tracker.lab:3883"
    assert parse_config(d, base=ROOT / "config").tracking.vrpn.address == "Head@tracker.lab:3883"
    d["tracking"]["vrpn"] = {"address": "tcp://tracker.lab:3883", "head": "Tracker0", "buttons": "Wand0"}
    v = parse_config(d, base=ROOT / "config").tracking.vrpn
    assert (v.address, v.head, v.wand, v.buttons, v.axes) == ("tcp://tracker.lab:3883", "Tracker0", "", "Wand0", "")
    d["tracking"]["vrpn"] = {"adress": "x"}
    assert errors_of(d)[0].startswith("t.yaml: tracking.vrpn.adress: unknown key")


def test_readmit_back_off_must_not_shrink():
    d = base()
    d["cluster"].update(readmit_frames=20, readmit_frames_max=5)
    assert errors_of(d) == ["t.yaml: cluster.readmit_frames_max: must be at least readmit_frames (20)"]


# --------------------------------------------------------------------------------------------
# The schema written once: keys, defaults and enums come from cave/config/model.py
# --------------------------------------------------------------------------------------------


def only_walls() -> dict:
    """Only what has no default: each wall's name, corners and resolution."""
    return {"walls": [{k: w[k] for k in ("name", "corners", "resolution")} for w in base()["walls"]]}


def test_every_default_comes_from_the_model():
    c = parse_config(only_walls(), base=ROOT / "config")
    assert (c.version, c.units) == (1, "m")
    assert c.viewer == Viewer() and c.cluster == Cluster() and c.render == Render()
    assert c.highlight == HighlightConfig() and c.scene == Scene()
    assert c.tracking == replace(Tracking(), log=str(demo_log_path()))
    w = c.walls[0]
    assert (w.display, w.stereo, w.host, w.monitor, w.window) == ("headless", "quad_buffer", "localhost", 0, None)


def test_allowed_keys_are_the_model_fields():
    for cls in (Viewer, Tracking, Cluster, HighlightConfig, SceneObject, Material, Wall, Render):
        assert keys_of(cls) == tuple(f.name for f in dataclasses.fields(cls))
    assert keys_of(Config) == ("version", "units", "viewer", "tracking", "cluster", "highlight", "scene",
                               "walls", "render", "app", "navigation", "viewers")  # fmt: skip
    d = base()
    d["render"]["bogus"] = 1
    assert errors_of(d) == ["t.yaml: render.bogus: unknown key (allowed: near, far, msaa, overlay)"]


def test_bounds_in_the_model_metadata_are_applied():
    d = base()
    d["render"]["near"] = 0
    d["tracking"]["predict_s"] = 0.5
    d["cluster"]["max_message_bytes"] = 100
    d["tracking"]["filter"] = {"kind": "kalman"}
    assert sorted(errors_of(d)) == sorted([
        "t.yaml: render.near: must be positive, got 0",
        "t.yaml: tracking.predict_s: must be within [0.0, 0.2], got 0.5",
        "t.yaml: cluster.max_message_bytes: must be at least 4096, got 100",
        "t.yaml: tracking.filter.kind: expected one of none, one_euro, got 'kalman'",
    ])  # fmt: skip


def test_stereo_modes_and_eyes_are_enums_equal_to_their_names():
    d = base()
    d["walls"][1]["stereo"] = "mono"
    c = parse_config(d, base=ROOT / "config")
    left, front = c.walls[0], c.walls[1]
    assert left.stereo is StereoMode.QUAD_BUFFER and left.stereo == "quad_buffer" and f"{left.stereo}" == "quad_buffer"
    assert left.eyes == (Eye.LEFT, Eye.RIGHT) == ("left", "right")
    assert front.stereo is StereoMode.MONO and front.eyes == (Eye.CENTRE,) == ("centre",)
    assert STEREO_MODES == ("quad_buffer", "frame_sequential", "side_by_side", "mono")
    d["walls"][1]["stereo"] = "anaglyph"
    assert errors_of(d) == [
        "t.yaml: walls[1].stereo: expected one of quad_buffer, frame_sequential, side_by_side, mono, got 'anaglyph'"
    ]


def test_an_output_on_another_host_than_its_wall_is_one_clear_error_in_cave_check(tmp_path, capsys):
    d = copy.deepcopy(base())
    front = d["walls"][1]
    ok = [{"name": "a", "region": [0, 0, 0.6, 1]}, {"name": "b", "region": [0.4, 0, 1, 1], "host": front["host"]}]
    front["outputs"] = ok  # no host, or the wall's own: accepted
    assert parse_config(d, base=ROOT / "config").wall("front").outputs[1].host == front["host"]
    front["outputs"] = [dict(ok[0]), dict(ok[1], host="render9")]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(d))
    assert check_main([str(bad)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    assert "walls[1].outputs[1].host" in lines[0] and "'render9'" in lines[0] and repr(front["host"]) in lines[0]
    assert "not supported" in lines[0]


# --------------------------------------------------------------------------------------------
# dump_config round trips
# --------------------------------------------------------------------------------------------


def not_defaults(tmp_path: Path) -> dict:
    """A config that sets every key of the schema to a value other than its default."""
    (tmp_path / "cup.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "nodes.pfm").write_bytes(b"PF\n2 2\n-1.0\n" + bytes(48))  # outputs[].surface_points: 2x2 points
    walls = base()["walls"]
    for wall, stereo in zip(walls, ("frame_sequential", "side_by_side", "mono"), strict=True):
        wall.update(display="window", stereo=stereo, monitor=1, window=[10, 20, 640, 480])
        wall.update(swap_eyes=True, crosstalk=[0.03, 0.04])
        wall["surface"] = {"cylinder": {"radius": 2.5, "angle_range_deg": [-30, 30], "height_range": [0.1, 2.3],
                                        "axis_point": [0.1, 0.0, 0.2], "axis_dir": [0.0, 2.0, 0.1]}}  # a curved wall
        wall["outputs"] = [{"name": f"p{k}", "region": region, "resolution": [320, 240], "host": wall["host"], "monitor": 2,
                            "window": [0, 0, 320, 240], "warp": [[0.01, 0], [1, 0.02], [0.98, 1], [0, 0.97]],
                            "mirror": "x", "blend": "none", "blend_exponent": 2.0, "black_level": 0.01,
                            "gain": [0.9, 0.8, 0.7], "gamma": 2.4, "surface_points": "nodes.pfm",
                            "luminance": [180.0, 0.3]}
                           for k, region in enumerate(([0, 0, 0.6, 1], [0.4, 0, 1, 1]))]  # fmt: skip
    return {
        "version": 1,
        "units": "m",
        "viewer": {"eye_separation": 0.07, "head_to_eyes": [0.01, -0.1, -0.04], "outside_margin": 0.5,
                   "protect_distance": 0.25},
        "tracking": {
            "source": "fastrak", "port": "loop://", "baudrate": 9600, "format": "ascii", "log": "session.jsonl",
            "server": "tcp://10.0.0.2:5600", "udp_port": 5001,
            "vrpn": {"address": "Head@tracker:3883", "head": "Head", "wand": "Wand", "buttons": "Btn", "axes": "Ax"},
            "natnet": {"server": "10.0.0.9", "mode": "unicast", "multicast_group": "239.1.2.3", "command_port": 1600,
                       "data_port": 1601, "interface": "10.0.0.2", "version": "4.1", "stamp": "arrival"},
            "sensors": {"head": 3, "wand": 4, "prop": 5},
            "tracker_to_cave": {"translate": [0.1, 0.2, 0.3], "rotate_deg": [1, 2, 3], "scale": 0.0254},
            "wand_to_tip": [0.0, 0.0, -0.2],
            "filter": {"kind": "one_euro", "min_cutoff": 2.0, "beta": 0.1, "d_cutoff": 1.5},
            "predict_s": 0.01, "watchdog_s": 2.0, "stale_s": 0.25, "silent_warn_s": 5.0, "reconnect_max_s": 20.0,
        },
        "cluster": {
            "master": "tcp://10.0.0.1:6000", "ready": "tcp://10.0.0.1:6001", "frame_rate": 90,
            "barrier_timeout_ms": 150, "max_message_bytes": 65536,
            "security": {"curve": True, "master_key": "keys/master", "wall_keys": "keys/walls", "plaintext": True},
            "readmit_frames": 5, "readmit_frames_max": 80, "swap_group": 1, "swap_barrier": 1,
        },
        "highlight": {
            "threshold_omega": 3.0, "switch_step": 0.1, "darkening": 0.3, "neighbour_rings": 2,
            "sample_points": "centroid", "omega_min_dt": 0.01, "hysteresis": 0.2, "whole_steps": False,
            "omega_tau": 0.05, "classify": "gpu", "coverage": "all", "mode": "zero_disparity", "microdisparity": 0.3,
        },
        "scene": {
            "objects": [{
                "name": "cup", "mesh": "cup.obj", "position": [0.1, 1.0, -0.3], "rotate_deg": [10, 20, 30],
                "scale": 2.0, "grab_radius": 0.2,
                "material": {"diffuse": [0.5, 0.4, 0.3], "specular": [0.9, 0.8, 0.7], "shininess": 20,
                             "ambient": [0.1, 0.1, 0.1]},
            }],
            "lights": [{"position": [0, 2.5, 0], "intensity": [0.8, 0.8, 0.8]}],
            "background": [0.1, 0.2, 0.3],
        },
        "walls": walls,
        "render": {"near": 0.1, "far": 50.0, "msaa": 8, "overlay": True},
        "app": {"name": "cave.app:HighlightViewer", "options": {"level": 0.3, "menu": ["a", "b"]},
                "max_payload_bytes": 4096, "seed": 42},
        "navigation": {"mode": "walk", "speed": 2.5, "turn_rate": 30.0, "dead_zone": 0.2, "grab_world_button": 1,
                       "scale_button": 2, "reset_button": 3, "scale_rate": 1.5, "scale_min": 0.1, "scale_max": 10.0,
                       "translate": [0.5, 0.0, -1.0], "rotate_deg": [0, 90, 0], "scale": 2.0},
        "viewers": [{"name": "second", "sensor": "prop", "position": [0.2, 1.5, 0.8], "rotate_deg": [0, 15, 0],
                     "eye_separation": 0.07, "head_to_eyes": [0.0, -0.1, -0.04]}],
    }  # fmt: skip


def defaulted(value, where="config") -> list[str]:
    """The keys (with defaults, recursively) whose value in ``value`` equals the default."""
    out = []
    for f in yaml_fields(type(value)):
        item, default = getattr(value, f.name), default_of(f)
        if dataclasses.is_dataclass(item):
            out += defaulted(item, f"{where}.{f.name}")
        elif isinstance(item, tuple) and item and dataclasses.is_dataclass(item[0]):
            for i, x in enumerate(item):
                out += defaulted(x, f"{where}.{f.name}[{i}]")
        elif item == default and f.name not in ("version", "units"):  # the only values allowed
            out.append(f"{where}.{f.name}")
    return out


def test_dump_round_trips_the_bundled_cave(tmp_path):
    c = load_config(DEFAULT)
    data = yaml.safe_load(dump_config(c))
    assert parse_config(data, base=tmp_path, path=c.path) == c  # from an unrelated folder
    assert data["tracking"]["log"] == str(demo_log_path()) and data["highlight"]["darkening"] == "auto"


def test_dump_round_trips_a_config_with_every_key_changed(tmp_path):
    c = parse_config(not_defaults(tmp_path), base=tmp_path, path="nd.yaml")
    assert defaulted(c) == []  # the test covers every key
    assert c.tracking.log == str(tmp_path / "session.jsonl") and c.scene.objects[0].mesh == str(tmp_path / "cup.obj")
    assert c.cluster.security.master_key == str(tmp_path / "keys" / "master")
    text = dump_config(c)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert parse_config(yaml.safe_load(text), base=elsewhere, path="nd.yaml") == c
    written = tmp_path / "run.yaml"
    written.write_text(text)
    assert replace(load_config(written), path="nd.yaml") == c


def test_dump_writes_the_vrpn_mapping_and_omits_no_key(tmp_path):
    c = parse_config(not_defaults(tmp_path), base=tmp_path)
    data = yaml.safe_load(dump_config(c))
    assert data["tracking"]["vrpn"] == dataclasses.asdict(c.tracking.vrpn)
    assert list(data) == list(keys_of(Config)) and list(data["walls"][0]) == list(keys_of(Wall))
    assert data["walls"][2]["stereo"] == "mono" and type(data["walls"][2]["stereo"]) is str


def test_check_dump_prints_a_config_that_loads_equal(capsys, tmp_path):
    assert check_main(["--dump", str(DEFAULT)]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    assert parse_config(data, base=tmp_path, path=str(DEFAULT)) == load_config(DEFAULT)


# --------------------------------------------------------------------------------------------
# The bundled CAVE and its documentation
# --------------------------------------------------------------------------------------------


def test_bundled_files_are_the_checkouts_config_folder():
    assert default_config_path().resolve() == DEFAULT.resolve()
    assert demo_log_path().resolve() == (ROOT / "config" / "demo_tracklog.jsonl").resolve()
    assert load_config(DEFAULT).tracking.log == str((ROOT / "config" / "demo_tracklog.jsonl").resolve())


DOCUMENTED = re.compile(r"^(\s*)# ([a-z_]+: .*)$")


def test_walls_yaml_documents_every_key_with_its_true_default():
    text = DEFAULT.read_text()
    documented = [m.group(2).split(":")[0] for m in map(DOCUMENTED.match, text.splitlines()) if m]
    assert len(documented) >= 15
    uncommented = "\n".join(DOCUMENTED.sub(r"\1\2", line) for line in text.splitlines())
    # Every "# key: value" line states the key's default: uncommenting them all changes nothing.
    assert parse_config(yaml.safe_load(uncommented), base=ROOT / "config", path=str(DEFAULT)) == load_config(DEFAULT)
    for cls in (Config, Viewer, Tracking, Vrpn, Cluster, Security, HighlightConfig, SceneObject, Material, Light,
                Scene, Wall, Render, Navigation, ExtraViewer):  # fmt: skip
        for key in keys_of(cls):
            assert re.search(rf"\b{key}\b", text), f"config/walls.yaml does not mention {cls.__name__}.{key}"
    assert f"at most {MAX_LIGHTS} lights" in text


def _renamed(mapping: dict, old: str, new: str) -> None:
    mapping[new] = mapping.pop(old)


@pytest.mark.parametrize(
    "where, old, new",
    [
        ("walls[0]", "corners", "corner"),  # a misspelt section: no missing value inside it
        ("walls[0].corners", "lower_left", "lowerleft"),
        ("top", "walls", "wals"),
        ("scene.objects[0]", "mesh", "mseh"),
        ("tracking", "sensors", "sensor"),
    ],
)
def test_one_typo_is_one_error_with_did_you_mean(where, old, new):
    d = base()
    target = {
        "walls[0]": lambda: d["walls"][0],
        "walls[0].corners": lambda: d["walls"][0]["corners"],
        "top": lambda: d,
        "scene.objects[0]": lambda: d["scene"]["objects"][0],
        "tracking": lambda: d["tracking"],
    }[where]()
    _renamed(target, old, new)
    errors = errors_of(d)
    assert len(errors) == 1, errors
    assert f".{new}: unknown key; did you mean {old!r}?" in errors[0]


def test_a_missing_section_is_one_error_and_an_unlike_key_is_not_guessed():
    d = base()
    del d["walls"][0]["corners"]
    assert errors_of(d) == ["t.yaml: walls[0].corners: missing value"]
    d = base()
    _renamed(d["walls"][0], "corners", "zzz")
    errors = errors_of(d)
    assert "did you mean" not in errors[0] and errors[1] == "t.yaml: walls[0].corners: missing value"


def test_a_misspelt_choice_gets_did_you_mean():
    d = base()
    d["walls"][0]["stereo"] = "quadbuffer"
    (error,) = errors_of(d)
    assert "walls[0].stereo" in error and "did you mean 'quad_buffer'?" in error
