"""The import rules of DESIGN.md §1, checked on the source (every import, also inside functions).

Floors: ``cave`` (pure core) < ``cluster`` (the one ZeroMQ layer) < ``tracking``, ``wall_node``
< ``master`` < ``tools``. Imports point down only; ``master`` and ``wall_node`` never import
each other; only ``cluster`` imports zmq; the core imports no GL, sockets, serial or processes.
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
