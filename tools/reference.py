"""The configuration reference, generated from the schema: ``python -m tools.reference``.

Every key of ``walls.yaml`` is read from :mod:`cave.config.model` (the schema, written once):
its dotted path (``tracking.vrpn.buttons``; list items as ``walls[].stereo``), its type from
the dataclass field's annotation, its YAML default (:func:`cave.config.sections.default_of`, and
the field writers of :mod:`cave.config.sections` where the YAML form differs, ``darkening: auto``),
its bounds and choices from the field's ``metadata`` (``lo``, ``hi``, ``positive``, ``choices``,
``path``; an enum's values), and its unit and meaning:

* from ``metadata["unit"]`` and ``metadata["doc"]`` where a field has them;
* else from the field's trailing comment in the model's source (read with :mod:`tokenize`, so
  a ``#`` inside a string is never taken for a comment), or from the comment lines right above
  it. A comment that starts with a unit (``# m; a head farther outside is reported``, ``# Hz``,
  ``# eye midpoint ..., m``) gives that unit; names ending ``_deg``, ``_ms``, ``_s`` give
  degrees, ms and s. A field with no meaning gets "—" (:func:`undocumented` lists them).

A section's description is its class docstring's first paragraph (the dataclass-generated
signature is never used); a key with a special YAML form adds the docstring of its reader in
:mod:`cave.config.keys` or :mod:`cave.config.walls` (``tracking.vrpn``: an address string or a mapping).

``python -m tools.reference > docs/config-reference.md`` regenerates the committed reference;
``python -m tools.reference --check docs/config-reference.md`` exits 1 when it is out of date.
The output depends on the schema only (no paths of this machine, no dates).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import io
import re
import sys
import tokenize
import types
from dataclasses import dataclass
from enum import Enum, StrEnum
from functools import cache
from pathlib import Path
from typing import Any, Union, get_args, get_origin, get_type_hints

from cave.config import model, sections
from cave.config.reader import MISSING

#: Units a comment may start with (longest first, so "rad/s" wins over "s").
UNITS = ("linear RGB", "degrees", "pixels", "bytes", "bit/s", "rad/s", "Hz", "ms", "m", "s")
#: Units implied by a field's name when its comment names none.
NAME_UNITS = (("_deg", "degrees"), ("_ms", "ms"), ("_s", "s"))
NO_TEXT = "—"

HEADER = """\
# Configuration reference (`walls.yaml`)

Generated from the schema, `cave/config/model.py`, by `python -m tools.reference >
docs/config-reference.md`; do not edit by hand (`tests/unit/test_reference.py` fails when the
schema and this page disagree). `cave check --dump CONFIG` prints every key with the value a
given file gives it.

Conventions: metres, seconds, radians unless the unit column says otherwise; positions are in
the CAVE frame (+y up, origin on the floor at the centre, the user faces the front wall toward
−z). A key left out takes its default; a key marked *required* must be given. Relative paths
are resolved against the folder of the config file. An unknown key, a wrong type or a value out
of bounds is an error naming the key's path (`walls[1].corners.upper_left`), and every error of
a file is reported at once.

Rules across keys (checked by `cave/config/keys.py` and `cave/config/walls.py`): `render.far` > `render.near`;
`render.msaa` is 0, 1, 2, 4, 8 or 16; `cluster.security.curve: true` needs `master_key` and
`wall_keys`; `cluster.readmit_frames_max` ≥ `cluster.readmit_frames`; `cluster.master` and
`cluster.ready` are ZeroMQ addresses (`tcp://`, `ipc://`, `inproc://`); `tracking.sensors` names
a `head`; at most {max_lights} `scene.lights`; object and wall names are unique; at least one
wall; each wall is a rectangle facing the CAVE's centre and walls that share an edge meet
without gap or overlap.
"""


@dataclass(frozen=True)
class Row:
    """One key of the reference."""

    path: str  # dotted path, list items as "name[]"
    type: str
    default: str
    unit: str
    bounds: str
    meaning: str
    section: bool = False  # a mapping (or list of mappings) with its own table


# --------------------------------------------------------------------------------------------
# Comments and docstrings of the schema's source
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Source:
    field_comments: dict[tuple[str, str], tuple[str, str]]  # (class, field) -> (lines above, trailing)
    class_docs: dict[str, str]  # class -> first paragraph of its docstring


@cache
def _source(module_name: str) -> _Source:
    module = sys.modules[module_name]
    text = Path(inspect.getsourcefile(module) or "").read_text(encoding="utf-8")
    comments: dict[int, str] = {}  # line -> comment text
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
        elif tok.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
                              tokenize.ENDMARKER):  # fmt: skip
            code_lines.update(range(tok.start[0], tok.end[0] + 1))
    field_comments: dict[tuple[str, str], tuple[str, str]] = {}
    class_docs: dict[str, str] = {}
    for node in ast.walk(ast.parse(text)):
        if not isinstance(node, ast.ClassDef):
            continue
        doc = ast.get_docstring(node)
        if doc:
            class_docs[node.name] = " ".join(doc.split("\n\n")[0].split())
        for stmt in node.body:
            name = _assigned_name(stmt)
            if name is None:
                continue
            end = stmt.end_lineno or stmt.lineno
            parts: list[str] = []
            line = stmt.lineno - 1  # comment-only lines right above the statement
            while line in comments and line not in code_lines:
                parts.insert(0, comments[line])
                line -= 1
            trailing = comments.get(end, "") if end in code_lines else ""
            if parts or trailing:
                field_comments[(node.name, name)] = (" ".join(parts), trailing)
    return _Source(field_comments, class_docs)


def _assigned_name(stmt: ast.stmt) -> str | None:
    if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
        return stmt.target.id
    if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
        return stmt.targets[0].id
    return None


def _comment(cls: type, name: str) -> tuple[str, str]:
    """(comment lines right above, trailing comment) of field or member ``name`` of ``cls``."""
    for klass in cls.__mro__:
        if dataclasses.is_dataclass(klass) or (issubclass(klass, Enum) and klass.__module__ != "enum"):
            text = _source(klass.__module__).field_comments.get((klass.__name__, name))
            if text:
                return text
    return "", ""


def class_doc(cls: type) -> str:
    """The first paragraph of ``cls``'s own docstring in its source ("" if it has none)."""
    return _source(cls.__module__).class_docs.get(cls.__name__, "")


def split_unit(name: str, comment: str) -> tuple[str, str]:
    """(unit, meaning) of a field's comment: a leading unit, or one after the last comma."""
    text = comment.strip()
    for unit in UNITS:
        m = re.match(rf"{re.escape(unit)}(?![\w/])\s*(?:[;:,]\s*|$)", text)
        if m:
            return unit, text[m.end() :].strip()
        m = re.search(rf",\s*{re.escape(unit)}$", text)
        if m:
            return unit, text[: m.start()].strip()
        m = re.search(rf"\s*\({re.escape(unit)}\)", text)
        if m:
            return unit, (text[: m.start()] + text[m.end() :]).strip()
        if re.match(rf"{re.escape(unit)} of ", text):  # "s of pose prediction"
            return unit, text[len(unit) + 4 :].strip()
    for suffix, unit in NAME_UNITS:
        if name.endswith(suffix):
            return unit, "" if text == unit else text
    return "", text


# --------------------------------------------------------------------------------------------
# Types, defaults and bounds
# --------------------------------------------------------------------------------------------


def _is_dataclass_type(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _optional_inner(hint: Any) -> Any | None:
    """``X`` for ``X | None``, else None."""
    if get_origin(hint) in (Union, types.UnionType):
        args = [a for a in get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(get_args(hint)) == 2:
            return args[0]
    return None


def _list_item(hint: Any) -> Any | None:
    """The item type of ``tuple[X, ...]`` (a YAML list), else None."""
    args = get_args(hint)
    if get_origin(hint) is tuple and len(args) == 2 and args[1] is Ellipsis:
        return args[0]
    return None


def type_text(hint: Any) -> str:
    inner = _optional_inner(hint)
    if inner is not None:
        return f"{type_text(inner)} or null"
    if get_origin(hint) in (Union, types.UnionType):  # e.g. number, mapping or null
        return " or ".join("null" if a is type(None) else type_text(a) for a in get_args(hint))
    form = getattr(hint, "YAML_FORM", None)
    if _is_dataclass_type(hint) and form:  # a variant written in its own form, not as a mapping
        return str(form)
    if hint is bool:
        return "boolean"
    if hint is int:
        return "integer"
    if hint is float:
        return "number"
    if hint is str:
        return "text"
    if isinstance(hint, type) and issubclass(hint, Enum):
        return "text (choice)"
    item = _list_item(hint)
    if item is not None:
        return "list of mappings" if _is_dataclass_type(item) else f"list of {type_text(item)}"
    if get_origin(hint) is tuple:
        args = get_args(hint)
        kinds = {type_text(a) for a in args}
        kind = "numbers" if kinds == {"number"} else "integers" if kinds == {"integer"} else "values"
        return f"[{len(args)} {kind}]"
    if get_origin(hint) is dict:
        key, value = get_args(hint)
        return f"mapping {type_text(key)} → {type_text(value)}"
    if _is_dataclass_type(hint):
        return "mapping"
    return str(hint)


def _yaml_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, str):
        return '""' if value == "" else value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_yaml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def default_text(cls: type, f: dataclasses.Field) -> str:
    value = sections.default_of(f)
    hint = get_type_hints(cls)[f.name]
    if _is_dataclass_type(hint):  # an absent section takes its keys' defaults unless one is required
        return "*required*" if sections._required(hint) else "its keys' defaults"
    if value is MISSING:
        return "*required*"
    writer = sections._FIELD_WRITERS.get((cls, f.name))
    if writer is not None:
        value = writer(value)
    return f"`{_yaml_value(value)}`"


def _num(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def bounds_text(f: dataclasses.Field, hint: Any) -> str:
    meta = f.metadata
    parts = []
    lo, hi = meta.get("lo"), meta.get("hi")
    each = "each " if get_origin(hint) is tuple else ""
    if lo is not None and hi is not None:
        parts.append(f"{each}{_num(lo)} … {_num(hi)}")
    elif lo is not None:
        parts.append(f"{each}≥ {_num(lo)}")
    elif hi is not None:
        parts.append(f"{each}≤ {_num(hi)}")
    if meta.get("positive"):
        parts.append("> 0")
    choices = list(meta.get("choices", ()))
    enum = _optional_inner(hint) or hint
    if not choices and isinstance(enum, type) and issubclass(enum, StrEnum):
        choices = [e.value for e in enum]
    if choices:
        parts.append("one of " + ", ".join(f"`{c}`" for c in choices))
    if meta.get("path"):
        parts.append("a path, relative to the config file")
    return "; ".join(parts)


def _enum_meanings(hint: Any) -> str:
    """``value`` = the member's comment, for each member of a StrEnum that has one."""
    enum = _optional_inner(hint) or hint
    if not (isinstance(enum, type) and issubclass(enum, StrEnum)):
        return ""
    texts = {e.value: " ".join(t for t in _comment(enum, e.name) if t) for e in enum}
    items = [f"`{value}`: {text}" for value, text in texts.items() if text]
    return "; ".join(items)


def _reader_doc(cls: type, name: str) -> str:
    fn = sections._FIELD_READERS.get((cls, name))
    doc = inspect.getdoc(fn) if fn is not None else None
    if not doc:
        return ""
    text = " ".join(doc.split("\n\n")[0].split())
    return re.sub(rf"^``[\w.]*{re.escape(name)}``:\s*", "", text)  # drop a leading "``tracking.vrpn``:"


# --------------------------------------------------------------------------------------------
# The walk over the schema
# --------------------------------------------------------------------------------------------


def _child_path(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def rows(root: type = model.Config) -> list[tuple[str, str, list[Row]]]:
    """(section path, section description, its rows) for ``root`` and every section below it."""
    out: list[tuple[str, str, list[Row]]] = []

    def visit(cls: type, prefix: str) -> None:
        hints = get_type_hints(cls)
        table: list[Row] = []
        below: list[tuple[type, str]] = []
        for f in sections.yaml_fields(cls):
            hint = hints[f.name]
            path = _child_path(prefix, f.name)
            item = _list_item(hint)
            above, trailing = _comment(cls, f.name)
            unit, meaning = split_unit(f.name, trailing)
            meaning = " ".join(t for t in (above, meaning) if t)
            unit = f.metadata.get("unit", unit)
            meaning = f.metadata.get("doc", meaning)
            extra = [t for t in (_enum_meanings(hint), _reader_doc(cls, f.name)) if t]
            section = False
            if _is_dataclass_type(hint):
                below.append((hint, path))
                section = True
                meaning = meaning or class_doc(hint)
            elif item is not None and _is_dataclass_type(item):
                below.append((item, f"{path}[]"))
                section = True
            if section:
                heading = below[-1][1]
                extra.append(f"its keys: [{heading}](#{_anchor(heading)})")
            meaning = ". ".join(t.rstrip(".") for t in [meaning, *extra] if t) if (meaning or extra) else ""
            table.append(Row(path, type_text(hint), default_text(cls, f), unit, bounds_text(f, hint),
                             meaning, section))  # fmt: skip
        out.append((prefix, class_doc(cls) if prefix else "", table))
        for sub, sub_path in below:
            visit(sub, sub_path)

    visit(root, "")
    return out


def _anchor(path: str) -> str:
    """The GitHub-style anchor of the heading ``path`` (lower case, punctuation dropped)."""
    return re.sub(r"[^\w\- ]", "", f"{path}".lower()).replace(" ", "-")


def undocumented(root: type = model.Config) -> list[str]:
    """Paths of the keys whose meaning is missing (shown as "—")."""
    return [r.path for _, _, table in rows(root) for r in table if not r.meaning]


def _cell(text: str) -> str:
    text = (text or NO_TEXT).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return text.replace("|", "\\|").replace("\n", " ")


def render(root: type = model.Config) -> str:
    """The whole reference as Markdown."""
    lines = [HEADER.replace("{max_lights}", str(model.MAX_LIGHTS)).rstrip("\n")]
    for prefix, doc, table in rows(root):
        lines += ["", f"## {prefix or 'top level'}", ""]
        if doc:
            lines += [doc, ""]
        lines += ["| key | type | default | unit | bounds / choices | meaning |",
                  "|---|---|---|---|---|---|"]  # fmt: skip
        for r in table:
            lines.append(f"| `{r.path}` | {_cell(r.type)} | {_cell(r.default)} | {_cell(r.unit)} | "
                         f"{_cell(r.bounds)} | {_cell(r.meaning)} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="cave reference", description=__doc__.splitlines()[0])
    p.add_argument("--check", metavar="FILE", help="exit 1 if FILE differs from the generated reference")
    a = p.parse_args(argv)
    text = render()
    if a.check:
        try:
            committed = Path(a.check).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            print(f"error: cannot read {a.check}: {exc}", file=sys.stderr)
            return 2
        if committed != text:
            print(f"{a.check} is out of date: run python -m tools.reference > {a.check}", file=sys.stderr)
            return 1
        return 0
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
