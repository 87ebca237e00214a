"""The wheel's contents as pyproject.toml declares them: every package, and the bundled CAVE.

pyproject.toml lists its packages by hand (a mapped package, ``cave._bundled`` = ``config/``,
cannot be combined with automatic discovery), so this test fails when a package folder is
added without being listed. ``.ci/wheel_check.sh`` builds and installs the real wheel.
"""

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TOP = ("cave", "cluster", "master", "tools", "tracking", "wall_node")


def setuptools_table() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_listed():
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in TOP
        for init in (ROOT / top).rglob("__init__.py")
        if "__pycache__" not in init.parts
    }
    listed = set(setuptools_table()["packages"])
    assert found, "no packages found"
    assert found - listed == set(), "add these to [tool.setuptools] packages in pyproject.toml"
    assert listed - found == {"cave._bundled"}, "listed but not in the tree"


def test_the_bundled_cave_is_package_data():
    table = setuptools_table()
    assert table["package-dir"] == {"cave._bundled": "config"}
    patterns = table["package-data"]["cave._bundled"]
    for name in ("walls.yaml", "demo_tracklog.jsonl"):
        assert (ROOT / "config" / name).is_file()
        assert any(Path(name).match(p) for p in patterns), name


def test_distribution_name_is_free_and_the_command_stays():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["name"] == "cave-cluster"
    assert project["scripts"] == {"cave": "tools.cli:main"}
