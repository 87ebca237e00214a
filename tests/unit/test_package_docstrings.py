"""Every package of the project says what it holds in its own ``__init__.py`` docstring.

A package's docstring is read by ``help(package)`` and by whoever opens the folder: it must be
a real one (at least a few lines: what the package holds, its entry points, what it may import),
never a pointer elsewhere such as "see the README". Read with :mod:`ast`, so no package is
imported (a GL or zmq package needs nothing installed to be checked).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PARTS = ("cave", "cluster", "tracking", "wall_node", "master", "tools")
MIN_LINES = 3
POINTER = re.compile(r"\bsee\s+(the\s+)?readme\b", re.IGNORECASE)


def packages(root: Path = ROOT) -> list[Path]:
    """The ``__init__.py`` of every package and subpackage of the project's parts."""
    return sorted(p for part in PARTS for p in (root / part).rglob("__init__.py") if "__pycache__" not in p.parts)


def docstring_problem(init: Path) -> str | None:
    """Why ``init``'s docstring is not a real one, or None."""
    doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"), str(init)))
    if not doc:
        return "no docstring"
    lines = [line for line in doc.splitlines() if line.strip()]
    if len(lines) < MIN_LINES:
        return f"a docstring of {len(lines)} line(s); say what the package holds, its entry points, its imports"
    if POINTER.search(doc):
        return "the docstring points to the README instead of saying what the package holds"
    return None


def test_every_part_is_a_package():
    found = {p.parent.relative_to(ROOT).parts[0] for p in packages()}
    assert found == set(PARTS)


@pytest.mark.parametrize("init", packages(), ids=lambda p: str(p.parent.relative_to(ROOT)))
def test_every_package_has_a_real_docstring(init):
    assert docstring_problem(init) is None, f"{init.relative_to(ROOT)}: {docstring_problem(init)}"


def test_the_checker_refuses_a_pointer_or_a_stub(tmp_path):
    cases = {
        "none": ("x = 1\n", "no docstring"),
        "stub": ('"""master: see the README."""\n', "a docstring of 1 line(s)"),
        "pointer": ('"""A package.\n\nIt holds things.\nFor the rest, see the README.\n"""\n', "points to the README"),
        "real": ('"""A package.\n\nIt holds things: a, b.\nIt imports cave only.\n"""\n', None),
    }
    for name, (text, expected) in cases.items():
        init = tmp_path / name / "__init__.py"
        init.parent.mkdir()
        init.write_text(text)
        problem = docstring_problem(init)
        assert (problem is None) if expected is None else (problem is not None and expected in problem), name
