"""The import rules of DESIGN.md §1, checked on the source (every import, also inside functions).

Floors: ``cave`` (pure core) < ``cluster`` (the one ZeroMQ layer) < ``tracking``, ``wall_node``
< ``master`` < ``tools``. Imports point down only; ``master`` and ``wall_node`` never import
each other; only ``cluster`` imports zmq; the core imports no GL, sockets, serial or processes.

Inside the core the same holds between its subpackages (``cave/__init__.py`` draws them):
``errors`` < ``files`` < ``geometry`` < ``wire``, ``projectors``, ``model`` <
``config`` < ``frame``; ``app`` and ``study`` beside ``frame``. :data:`CORE` says which unit of
the core may import which; every module of ``cave/`` belongs to one of them.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PARTS = ("cave", "cluster", "tracking", "wall_node", "master", "tools")
#: part -> the project parts it may import
ALLOWED = {
    "cave": {"cave"},
    "cluster": {"cave", "cluster"},
    "tracking": {"cave", "cluster", "tracking"},
    "wall_node": {"cave", "cluster", "wall_node"},
    "master": {"cave", "cluster", "tracking", "master"},
    "tools": set(PARTS),
}
#: third-party or standard modules a part must not import
FORBIDDEN = {
    "cave": {"zmq", "moderngl", "glfw", "serial", "PIL", "subprocess", "socket", "matplotlib"},
    "cluster": {"moderngl", "glfw", "serial", "PIL"},
    "tracking": {"zmq", "moderngl", "glfw", "PIL"},
    "wall_node": {"zmq", "serial"},
    "master": {"zmq", "moderngl", "glfw", "serial", "PIL"},
    "tools": set(),
}
#: unit of the core (a subpackage, or a top-level module) -> the other units it may import
CORE = {
    "__init__": set(),
    "errors": set(),
    "files": {"errors"},
    "geometry": {"errors", "files"},
    "wire": {"errors", "files", "geometry"},
    "projectors": {"errors", "files", "geometry"},
    "model": {"errors", "files", "geometry"},
    "config": {"errors", "files", "geometry", "wire", "projectors", "model"},
    "frame": {"errors", "files", "geometry", "wire", "projectors", "model", "config"},
    "app": {"errors", "files", "geometry", "model"},
    "study": {"errors", "files", "geometry", "model", "config"},
}
#: single files allowed a module their part forbids: the desktop simulator's window (imported lazily)
EXCEPTIONS = {"tracking/simulator.py": {"glfw", "moderngl"}}


def imports_of(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
    return out


def violations(part: str) -> list[str]:
    bad = []
    for path in sorted((ROOT / part).rglob("*.py")):
        for line, name in imports_of(path):
            top = name.split(".")[0]
            where = f"{path.relative_to(ROOT)}:{line} imports {name}"
            excused = top in EXCEPTIONS.get(str(path.relative_to(ROOT)), ())
            if top in PARTS and top not in ALLOWED[part] or top in FORBIDDEN[part] and not excused:
                bad.append(where)
    return bad


def core_imports_of(path: Path) -> list[tuple[int, str]]:
    """(line, ``cave.X...``) of every import of the core, ``from cave import X`` as ``cave.X``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"cave.{a.name}" for a in node.names] if node.module == "cave" else [node.module]
            out += [(node.lineno, n) for n in names]
    return [(line, n) for line, n in out if n.startswith("cave.")]


def unit_of(rel: tuple[str, ...]) -> str:
    """The core's unit a path below ``cave/`` belongs to: its subpackage, or its module."""
    return rel[0] if len(rel) > 1 else rel[0].removesuffix(".py")


def core_violations() -> list[str]:
    bad = []
    for path in sorted((ROOT / "cave").rglob("*.py")):
        rel = path.relative_to(ROOT / "cave").parts
        unit = unit_of(rel)
        where = path.relative_to(ROOT).as_posix()
        if unit not in CORE:
            bad.append(f"{where} is in no unit of the core (add it to CORE and to cave/__init__.py)")
            continue
        for line, name in core_imports_of(path):
            target = name.split(".")[1]
            if target != unit and target not in CORE[unit]:
                bad.append(f"{where}:{line} imports {name} ({unit} may not import {target})")
    return bad


@pytest.mark.parametrize("part", PARTS)
def test_imports_point_down_only(part):
    assert violations(part) == []


def test_the_checker_sees_a_broken_rule(tmp_path, monkeypatch):
    fake = tmp_path / "wall_node"
    fake.mkdir()
    (fake / "x.py").write_text("def f():\n    from master.master import Master\n    import zmq\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert violations("wall_node") == ["wall_node/x.py:2 imports master.master", "wall_node/x.py:3 imports zmq"]


def test_no_part_but_cluster_imports_zmq():
    users = {p.relative_to(ROOT).parts[0] for part in PARTS for p in (ROOT / part).rglob("*.py")
             if any(n.split(".")[0] == "zmq" for _, n in imports_of(p))}  # fmt: skip
    assert users <= {"cluster"}, users


def test_the_core_units_import_down_only():
    assert core_violations() == []


def test_every_core_unit_is_a_folder_or_module_of_the_core():
    units = {unit_of(p.relative_to(ROOT / "cave").parts) for p in (ROOT / "cave").rglob("*.py")}
    assert units == set(CORE)
    for unit in CORE:
        if (ROOT / "cave" / unit).is_dir():  # each subpackage says what it holds and may import
            assert "May import" in (ROOT / "cave" / unit / "__init__.py").read_text(), unit


def test_the_core_checker_sees_a_broken_rule(tmp_path, monkeypatch):
    model = tmp_path / "cave" / "model"
    model.mkdir(parents=True)
    (model / "x.py").write_text(
        "from cave.geometry.meshes import Mesh\n"
        "from cave.wire.protocol import Frame\n"
        "def f():\n"
        "    from cave import app\n"
        "    import cave.study.tables\n"
    )
    (tmp_path / "cave" / "stray.py").write_text("")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert core_violations() == [
        "cave/model/x.py:2 imports cave.wire.protocol (model may not import wire)",
        "cave/model/x.py:4 imports cave.app (model may not import app)",
        "cave/model/x.py:5 imports cave.study.tables (model may not import study)",
        "cave/stray.py is in no unit of the core (add it to CORE and to cave/__init__.py)",
    ]
