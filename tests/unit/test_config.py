import copy
import math
from pathlib import Path

import pytest
import yaml

from cave.config import ConfigError, load_config, parse_config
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
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2 and all(line.startswith("error: ") for line in lines)
    assert any("walls[0].stereo" in line for line in lines)



def test_more_lights_than_the_renderer_draws_are_refused():
    from cave.config import MAX_LIGHTS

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
