"""Section reading derived from the schema: keys, defaults, bounds and choices from the model's fields.

A section of walls.yaml is read from the dataclass that describes it (:mod:`cave.config.model`):
its allowed keys are the fields (:func:`keys_of`), their defaults, bounds and choices the
fields' ``metadata``; a key the model cannot state registers a **field reader**
(:func:`_reads`), a rule across keys a **rule** (:func:`_checks`), a YAML form other than the
field's value a **field writer** (in :data:`_FIELD_WRITERS`, used by :func:`cave.config.dump_config`).
Those are in :mod:`cave.config.keys` and :mod:`cave.config.walls`.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from enum import StrEnum
from functools import cache
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from cave.config.reader import MISSING, Reader

#: The path of the top-level mapping in messages (``config.version``, ``config.walls``).
TOP = "config"

FieldReader = Callable[[Reader, dict, str, Path], Any]
Rule = Callable[[Reader, Any, str], None]

_FIELD_READERS: dict[tuple[type, str], FieldReader] = {}
_RULES: dict[type, Rule] = {}
_FIELD_WRITERS: dict[tuple[type, str], Callable[[Any], Any]] = {}


# --------------------------------------------------------------------------------------------
# The schema, as the model states it
# --------------------------------------------------------------------------------------------


@cache
def yaml_fields(cls: type) -> tuple[dataclasses.Field, ...]:
    """The fields of ``cls`` that are keys of the file, in the model's order."""
    return tuple(f for f in dataclasses.fields(cls) if f.metadata.get("yaml", True))


@cache
def keys_of(cls: type) -> tuple[str, ...]:
    """The allowed keys of the section ``cls`` describes."""
    return tuple(f.name for f in yaml_fields(cls))


@cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _field(cls: type, name: str) -> dataclasses.Field:
    return next(f for f in dataclasses.fields(cls) if f.name == name)


def default_of(f: dataclasses.Field) -> Any:
    """A field's YAML default, or :data:`~cave.config.reader.MISSING` if the key is required."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return f.metadata.get("default", MISSING)


def _required(cls: type) -> bool:
    """A section must be present when one of its keys has no default (``corners``)."""
    return any(default_of(f) is MISSING for f in yaml_fields(cls))


def _reads(cls: type, name: str) -> Callable[[FieldReader], FieldReader]:
    def register(fn: FieldReader) -> FieldReader:
        _FIELD_READERS[(cls, name)] = fn
        return fn

    return register


def _checks(cls: type) -> Callable[[Rule], Rule]:
    def register(fn: Rule) -> Rule:
        _RULES[cls] = fn
        return fn

    return register


# --------------------------------------------------------------------------------------------
# Generic section reading
# --------------------------------------------------------------------------------------------


def _resolve(base: Path, text: str) -> str:
    return str((base / text).resolve()) if text and not Path(text).is_absolute() else text


def _child(path: str, key: str) -> str:
    return key if path == TOP else f"{path}.{key}"


def _read_value(r: Reader, m: dict, path: str, f: dataclasses.Field, hint: Any, base: Path) -> Any:
    """One key, read as the field's type and metadata say."""
    meta, default, key = f.metadata, default_of(f), f.name
    if hint is bool:
        return r.boolean(m, key, path, default)
    if hint is int:
        return r.integer(m, key, path, default, lo=meta.get("lo"), hi=meta.get("hi"))
    if hint is float:
        return r.number(m, key, path, default, meta.get("lo"), meta.get("hi"), meta.get("positive", False))
    if isinstance(hint, type) and issubclass(hint, StrEnum):
        values = tuple(e.value for e in hint)
        text = r.string(m, key, path, default, values)
        return hint(text) if text in values else text
    if hint is str:
        text = r.string(m, key, path, default, meta.get("choices", ()))
        return _resolve(base, text) if meta.get("path") else text
    if get_origin(hint) is tuple and get_args(hint) and all(a is float for a in get_args(hint)):
        return r.vector(m, key, path, default, len(get_args(hint)), meta.get("lo"), meta.get("hi"))
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        sub = _child(path, key)
        if _required(hint) and key not in m:
            r.error(sub, "missing value")
            r.mute(sub)  # one line for the section, not one more per key inside it
        return read_section(r, m, key, sub, hint, base)
    raise TypeError(f"{f.name}: no reader for {hint!r}; register one with @_reads")


def read_values(r: Reader, m: dict, path: str, cls: type, base: Path) -> dict[str, Any]:
    """Every key of section ``cls`` from mapping ``m`` (already checked for unknown keys)."""
    hints = _hints(cls)
    out = {}
    for f in yaml_fields(cls):
        custom = _FIELD_READERS.get((cls, f.name))
        out[f.name] = custom(r, m, path, base) if custom else _read_value(r, m, path, f, hints[f.name], base)
    return out


def build(r: Reader, m: dict, path: str, cls: type, base: Path) -> Any:
    """Section ``cls`` from its mapping ``m``, then the section's cross-field rule."""
    value = cls(**read_values(r, m, path, cls, base))
    rule = _RULES.get(cls)
    if rule is not None:
        rule(r, value, path)
    return value


def read_section(r: Reader, parent: Any, key: str, path: str, cls: type, base: Path) -> Any:
    """Section ``cls`` under ``parent[key]``; an absent section takes every default."""
    return build(r, r.section(parent, key, path, keys_of(cls)), path, cls, base)


def _read_list(r: Reader, raw_items: list, prefix: str, cls: type, base: Path) -> list:
    """Sections ``cls`` from a YAML list, named ``prefix[i]``."""
    return [build(r, r.mapping(raw, f"{prefix}[{i}]", keys_of(cls)), f"{prefix}[{i}]", cls, base)
            for i, raw in enumerate(raw_items)]  # fmt: skip




#: a wall's name becomes file names, key names and a command-line argument
WALL_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")


def _check_names(r: Reader, names: list[str], p: str, what: str, why: str) -> None:
    """Each name usable (``WALL_NAME``) and unique in its list ``p``; one error line per problem."""
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if name and not WALL_NAME.fullmatch(name):
            r.error(f"{p}[{i}].name", f"{name!r} is not a usable {what} name: letters, digits, '_', '.' and '-', "
                    f"not starting with '-' or '.' {why}")  # fmt: skip
        if name in seen:
            r.error(f"{p}[{i}].name", f"duplicate {what} name {name!r} (also {p.rsplit('.', 1)[-1]}[{seen[name]}])")
        seen.setdefault(name, i)
