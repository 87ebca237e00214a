"""Shared fixtures: paths to the bundled config and to ../shared/data test meshes."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture
def default_config_path() -> Path:
    return ROOT / "config" / "walls.yaml"


def shared_mesh(name: str) -> Path:
    """A test mesh from ../shared/data, read by path (never copied into the project)."""
    path = SHARED_DATA / name
    if not path.is_file():
        pytest.skip(f"test mesh {path} is not present beside this checkout")
    return path
