"""One assembler per role (issue 22.1, 22.2), checked on the source (every import and call).

* A wall's stack — computer, renderer, outputs, application host — is built in
  ``wall_node/local.py`` only: no module under ``tools/`` names those classes or imports the
  modules that define them for that; none imports an entry module (``*/main.py``,
  ``tracking/server.py``) but ``tools/roles.py``, the roles' command lines, and that one takes
  their ``run`` only.
* The master's frame loop (open, wait while the barrier is not complete, close) is written once,
  in ``master/conductor.py``: no other module calls a barrier's ``open``/``complete``/``close``.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the classes and factories of a wall's stack that only the assembler builds
STACK = {"GLRenderer", "NullRenderer", "WallComputer", "WallAppHost", "OffscreenOutput", "PngOutput",
         "WindowOutput", "ProjectorOutputs", "headless_output", "EyeRenderer", "Barrier", "CurvedRenderer",
         "CurvedComputer"}  # fmt: skip
ENTRY_MODULES = {"wall_node.main", "master.main", "tracking.server"}
#: the one tool that calls into the entry modules: the roles' command lines, which call ``run`` only
ROLES = "tools/roles.py"
#: tools that run the application's wall side without drawing (the input fuzzer feeds payloads)
EXCUSED = {"tools/fuzz_inputs.py": {"WallAppHost"}}
BARRIER_CALLS = {"open", "complete", "close", "remaining"}


def _names(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, name) of every imported name and every name or attribute read."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.Name):
            out.append((node.lineno, node.id))
        elif isinstance(node, ast.Attribute):
            out.append((node.lineno, node.attr))
    return out


def _imports(tree: ast.AST) -> list[tuple[int, str]]:
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def stack_violations(root: Path = ROOT) -> list[str]:
    bad = []
    for path in sorted((root / "tools").rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        tree = ast.parse(path.read_text(), rel)
        for line, name in _names(tree):
            if name in STACK and name not in EXCUSED.get(rel, ()):
                bad.append(f"{rel}:{line} builds {name} (ask wall_node.local)")
        for line, module in _imports(tree):
            if rel == ROLES and (module in ENTRY_MODULES or module.rpartition(".")[0] in ENTRY_MODULES):
                if module in ENTRY_MODULES or module.endswith(".run"):
                    continue
                bad.append(f"{rel}:{line} takes {module} from an entry module (only run)")
            elif module in ENTRY_MODULES:
                bad.append(f"{rel}:{line} imports the entry module {module}")
    return bad


def barrier_loops(root: Path = ROOT) -> list[str]:
    """Calls of ``<...>barrier.open/complete/close/remaining`` outside master/conductor.py."""
    bad = []
    for part in ("cave", "cluster", "tracking", "wall_node", "master", "tools"):
        for path in sorted((root / part).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            if rel in ("master/conductor.py", "master/barrier.py"):
                continue
            for node in ast.walk(ast.parse(path.read_text(), rel)):
                if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                    continue
                target = node.func.value
                owner = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
                if node.func.attr in BARRIER_CALLS and owner == "barrier":
                    bad.append(f"{rel}:{node.lineno} runs the barrier ({owner}.{node.func.attr})")
    return bad


def test_no_tool_builds_a_wall_stack_or_imports_an_entry_module():
    assert stack_violations() == []


def test_the_frame_loop_is_written_once():
    assert barrier_loops() == []


def test_the_checks_see_a_planted_copy(tmp_path, monkeypatch):
    (tmp_path / "tools").mkdir()
    (tmp_path / "master").mkdir()
    (tmp_path / "tools" / "x.py").write_text(
        "def f(config, wall, items):\n"
        "    from wall_node.gl import GLRenderer\n"
        "    from wall_node.main import choose_msaa\n"
        "    return GLRenderer(config, wall, items)\n"
        "def g(self):\n"
        "    while not self.barrier.complete(0.0):\n"
        "        pass\n"
    )
    (tmp_path / "tools" / "roles.py").write_text(
        "def wall(argv):\n"
        "    from wall_node.main import run\n"
        "    from tracking.server import Relay, run as track\n"
        "    return run(argv)\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert stack_violations(tmp_path) == [
        "tools/roles.py:3 takes tracking.server.Relay from an entry module (only run)",
        "tools/x.py:2 builds GLRenderer (ask wall_node.local)",
        "tools/x.py:4 builds GLRenderer (ask wall_node.local)",
        "tools/x.py:3 imports the entry module wall_node.main",
    ]
    assert barrier_loops(tmp_path) == ["tools/x.py:6 runs the barrier (barrier.complete)"]
