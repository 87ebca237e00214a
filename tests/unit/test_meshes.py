"""Mesh files as ``cave check`` and the walls read them: bad files refused in one line, STL
welded so its triangles have neighbours, open seams and non-manifold edges counted."""

import os
import struct
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.geometry.meshes import MeshError, cube, inspect_mesh, load_mesh, make_mesh, sphere
from tools.check import main as check_main

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT.parent / "shared" / "data"
TEAPOT = DATA / "teapot.obj"


def binary_stl(path: Path, triangles: np.ndarray) -> Path:
    """A binary STL of ``triangles`` (T, 3, 3): every triangle with its own three vertices."""
    rows = [struct.pack("<12fH", 0, 0, 0, *t.ravel().tolist(), 0) for t in triangles]
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(rows)) + b"".join(rows))
    return path


def test_random_bytes_as_stl_name_the_file_and_the_format(tmp_path):
    bad = tmp_path / "noise.stl"
    bad.write_bytes(np.random.default_rng(3).bytes(5000))
    with pytest.raises(MeshError) as info:
        load_mesh(str(bad))
    text = str(info.value)
    assert str(bad) in text and "not STL" in text and "charset" not in text
    assert len(text.splitlines()) == 1


@pytest.mark.parametrize("name", ["README.obj", "README.md", "noise.obj"])
def test_text_or_noise_as_a_mesh_is_refused(tmp_path, name):
    bad = tmp_path / name
    if name.startswith("README"):
        bad.write_text((ROOT / "README.md").read_text())
    else:
        bad.write_bytes(os.urandom(4000))
    with pytest.raises(MeshError, match=str(bad).replace(".", r"\.")):
        load_mesh(str(bad))


def test_stl_is_welded_so_its_triangles_have_neighbours(tmp_path):
    solid = cube()
    soup = solid.vertices[solid.faces]  # (12, 3, 3): what an STL file holds
    loaded = load_mesh(str(binary_stl(tmp_path / "cube.stl", soup)))
    assert len(loaded.faces) == 12 and len(loaded.vertices) == 8
    report = inspect_mesh(loaded)
    assert report.isolated_faces == 0 and report.boundary_edges == 0 and report.warnings() == []
    unwelded = inspect_mesh(make_mesh(soup.reshape(-1, 3), np.arange(36).reshape(12, 3)))
    assert unwelded.isolated_faces == 12 and unwelded.boundary_edges == 36


def test_a_closed_mesh_has_no_warnings_and_an_open_one_counts_its_edges():
    assert inspect_mesh(sphere(2)).warnings() == []
    s = cube()
    open_box = make_mesh(s.vertices, s.faces[2:])  # one side (two triangles) taken away
    report = inspect_mesh(open_box)
    assert report.boundary_edges == 4 and report.nonmanifold_edges == 0
    assert report.extent == pytest.approx((1.0, 1.0, 1.0))
    fan = make_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, -1, 0]], [[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    assert inspect_mesh(fan).nonmanifold_edges == 1  # edge 0-1 shared by three triangles


@pytest.mark.skipif(not TEAPOT.is_file(), reason="the shared teapot is not in this checkout")
def test_the_teapot_reports_its_open_seams():
    report = inspect_mesh(load_mesh(str(TEAPOT)))
    assert report.boundary_edges == 1036
    assert any("1036 boundary edges" in w for w in report.warnings())


def _config_with_mesh(tmp_path: Path, mesh: Path, scale: float = 1.0) -> Path:
    d = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    d["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    d["scene"]["objects"][0]["mesh"] = str(mesh)
    d["scene"]["objects"][0]["scale"] = scale
    path = tmp_path / "walls.yaml"
    path.write_text(yaml.safe_dump(d))
    return path


def test_check_refuses_a_readme_as_mesh_on_stderr(tmp_path, capsys):
    readme = tmp_path / "model.obj"
    readme.write_text((ROOT / "README.md").read_text())
    assert check_main([str(_config_with_mesh(tmp_path, readme))]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    (line,) = err.strip().splitlines()
    assert line.startswith("error: ") and "scene.objects[0] 'metal'" in line and str(readme) in line


def test_check_prints_size_in_metres_and_mesh_warnings(tmp_path, capsys):
    s = cube(2.0)
    open_box = tmp_path / "open.stl"
    binary_stl(open_box, s.vertices[s.faces[2:]])
    assert check_main([str(_config_with_mesh(tmp_path, open_box, scale=0.25))]) == 0
    out, err = capsys.readouterr()
    assert "0.5x0.5x0.5" in out  # 2 units x scale 0.25
    assert "4 boundary edges" in out and "warnings: 1" in out


@pytest.mark.skipif(not TEAPOT.is_file(), reason="the shared teapot is not in this checkout")
def test_check_warns_about_the_teapots_seams(tmp_path, capsys):
    assert check_main([str(_config_with_mesh(tmp_path, TEAPOT, scale=0.1))]) == 0
    out = capsys.readouterr().out
    assert "1036 boundary edges" in out and "0.643x0.315x0.4" in out
