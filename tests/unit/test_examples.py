"""The example configs under ``examples/``: they load, and the three-cow scene shows highlights.

``examples/three_cows.yaml`` reads the cow from a path relative to itself; the test writes a
copy with the path of the test cow (``../shared/data/cow.obj`` beside the checkout) put in,
and skips only when that file is absent.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cave.config import ConfigError, default_config_path, load_config
from cave.model.highlight import table2_darkening

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "three_cows.yaml"
COW = ROOT.parent / "shared" / "data" / "cow.obj"
MESH_LINE = "mesh: cow.obj"


def _with_cow(tmp_path: Path) -> Path:
    text = EXAMPLE.read_text(encoding="utf-8")
    assert text.count(MESH_LINE) == 3, "the example names cow.obj once per cow"
    copy = tmp_path / "three_cows.yaml"
    copy.write_text(text.replace(MESH_LINE, f"mesh: {COW}"), encoding="utf-8")
    return copy


def test_three_cows_without_the_cow_names_the_missing_file(tmp_path):
    alone = tmp_path / "three_cows.yaml"  # a copy with no cow.obj beside it, whatever the checkout holds
    alone.write_text(EXAMPLE.read_text(encoding="utf-8"), encoding="utf-8")
    with pytest.raises(ConfigError) as caught:
        load_config(alone)
    errors = caught.value.errors
    assert len(errors) == 3  # one line per cow, nothing else wrong with the file
    for i, line in enumerate(errors):
        assert (
            f"scene.objects[{i}].mesh: mesh file " in line and "cow.obj" in line and "does not exist" in line
        )


def test_three_cows_mesh_path_is_relative_to_the_example(tmp_path):
    """The same file, moved next to a cow.obj, loads it from there (not from the working folder)."""
    if not COW.is_file():
        pytest.skip(f"the test cow is not at {COW}")
    (tmp_path / "cow.obj").write_bytes(COW.read_bytes())
    moved = tmp_path / "three_cows.yaml"
    moved.write_text(EXAMPLE.read_text(encoding="utf-8"), encoding="utf-8")
    config = load_config(moved)
    assert [o.mesh for o in config.scene.objects] == [str((tmp_path / "cow.obj").resolve())] * 3


def test_three_cows_validate_with_the_papers_reflectivities(tmp_path):
    if not COW.is_file():
        pytest.skip(f"the test cow is not at {COW}")
    config = load_config(_with_cow(tmp_path))
    assert config.warnings == ()
    assert [w.name for w in config.walls] == ["left", "front", "right"]
    assert config.walls == load_config(default_config_path()).walls  # the bundled CAVE's walls
    assert [o.material.diffuse for o in config.scene.objects] == [(0.7,) * 3, (0.5,) * 3, (0.3,) * 3]
    assert config.highlight.darkening is None  # auto: Table 2 per cow
    xs = [o.position[0] for o in config.scene.objects]
    assert xs == sorted(xs) and len(set(xs)) == 3  # side by side, left to right


def test_three_cows_show_emphasised_highlights_on_the_front_wall(tmp_path):
    """Compute only (no GL): for a head at the bundled default, every cow on the front wall has
    highlighted faces and darkened neighbours, each cow with its own Table 2 darkening."""
    if not COW.is_file():
        pytest.skip(f"the test cow is not at {COW}")
    from cave.frame.compose import FrameComposer
    from cave.geometry.samples import make_sample
    from wall_node.compute import WallComputer, load_scene

    config = load_config(_with_cow(tmp_path))
    items = load_scene(config)
    assert [len(i.mesh.faces) for i in items] == [5804] * 3
    darkening = [i.darkening for i in items]
    assert darkening == [table2_darkening(d) for d in ((0.7,) * 3, (0.5,) * 3, (0.3,) * 3)]
    assert darkening[0] < darkening[1] < darkening[2]  # darker cows are darkened more (Table 2)
    composer = FrameComposer(config)
    composer.update(make_sample(0.0, "head", (0.0, 1.65, 0.3)))
    frame = composer.compose(0)
    front = WallComputer(config, config.wall("front"), items).compute(0, frame)
    for ev in front.eyes:
        assert ev.visible == [True, True, True]
        for name, c in zip(("A", "B", "C"), ev.classes):
            assert c is not None, f"cow {name}, {ev.eye} eye: not classified"
            highlighted, neighbours = c.counts
            assert highlighted > 0 and neighbours > 0, f"cow {name}, {ev.eye} eye: {c.counts}"
