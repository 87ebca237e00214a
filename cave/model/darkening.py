"""Darkening tables: the fraction of HLS lightness removed on neighbour faces, per reflectivity.

``highlight.darkening: {from_study: FILE}`` in walls.yaml names a file of this format (``cave
study report`` writes one, ``darkening.yaml``); the renderer then takes each object's darkening
from it instead of from the paper's Table 2. The file is YAML::

    kind: cave darkening table
    version: 1
    darkening:            # diffuse reflectivity (mean of r, g, b) -> fraction in [0, 1]
      0.3: 0.1667
      0.5: 0.1333
      0.7: 0.1133

Reflectivities and fractions are plain numbers in [0, 1]; at least one row. Between the rows
the fraction is interpolated linearly in the mean of the object's diffuse r, g, b and held at
the end values outside them, exactly as :func:`cave.model.highlight.table2_darkening` does with the
paper's Table 2 (it is that function, given this table as data).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import yaml

from cave.errors import CaveError
from cave.files.yamlfile import YamlFileError, read_yaml

KIND = "cave darkening table"
VERSION = 1

#: (reflectivity, fraction) rows, ascending reflectivity.
Points = tuple[tuple[float, float], ...]


class DarkeningTableError(CaveError, ValueError):
    """A darkening table file could not be used; the message is one line naming file and key."""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key given twice in one mapping is an error (PyYAML
    keeps the last silently: ``{0.3: 0.2, 0.30: 0.1}`` would lose a row)."""


def _mapping(loader: _Loader, node: yaml.MappingNode) -> dict:
    loader.flatten_mapping(node)
    out: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            again = key in out
        except TypeError:  # an unhashable key: let the reader report it
            again = False
        if again:
            raise DarkeningTableError(f"line {key_node.start_mark.line + 1}: key {key!r} given twice")
        out[key] = loader.construct_object(value_node, deep=True)
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def parse_darkening_table(data: Any, where: str) -> Points:
    """The rows of an already-parsed table; raises :class:`DarkeningTableError` naming ``where``."""
    if data is None:
        raise DarkeningTableError(f"{where}: the file is empty (expected kind, version and darkening)")
    if not isinstance(data, dict):
        raise DarkeningTableError(f"{where}: expected a mapping with kind, version and darkening, got {type(data).__name__}")
    unknown = sorted(str(k) for k in data if k not in ("kind", "version", "darkening", "source"))
    if unknown:
        raise DarkeningTableError(f"{where}: {unknown[0]}: unknown key (allowed: kind, version, darkening, source)")
    if data.get("kind") != KIND:
        raise DarkeningTableError(f"{where}: kind: expected {KIND!r}, got {data.get('kind')!r}")
    if data.get("version") != VERSION:
        raise DarkeningTableError(f"{where}: version: this cave reads version {VERSION}, got {data.get('version')!r}")
    rows = data.get("darkening")
    if not isinstance(rows, dict) or not rows:
        raise DarkeningTableError(f"{where}: darkening: expected a mapping of reflectivity to fraction, got {rows!r}")
    points: list[tuple[float, float]] = []
    for key, value in rows.items():
        x, y = _number(key), _number(value)
        if x is None or not 0.0 <= x <= 1.0:
            raise DarkeningTableError(f"{where}: darkening.{key}: the reflectivity must be a number in [0, 1]")
        if y is None or not 0.0 <= y <= 1.0:
            raise DarkeningTableError(f"{where}: darkening.{key}: expected a fraction in [0, 1], got {value!r}")
        points.append((x, y))
    points.sort()
    for (a, _), (b, _) in zip(points, points[1:], strict=False):
        if a == b:
            raise DarkeningTableError(f"{where}: darkening.{a:g}: reflectivity given twice")
    return tuple(points)


def read_darkening_table(path: str | Path) -> Points:
    """The rows of a darkening table file; one-line :class:`DarkeningTableError` on any problem."""
    try:
        data = read_yaml(path, "the darkening table", _Loader)
    except YamlFileError as exc:
        raise DarkeningTableError(str(exc)) from None
    return parse_darkening_table(data, str(path))


def darkening_table_text(points: Points, source: str = "") -> str:
    """The YAML text of a table (what :func:`read_darkening_table` reads back equal)."""
    lines = [
        "# darkening of neighbour faces per diffuse reflectivity; use it with",
        "# highlight.darkening: {from_study: THIS_FILE} in walls.yaml",
        f"kind: {KIND}",
        f"version: {VERSION}",
    ]
    if source:
        lines.append(f"source: {json.dumps(source)}")  # a JSON string is a YAML string
    lines.append("darkening:            # diffuse reflectivity (mean of r, g, b) -> fraction")
    lines += [f"  {x!r}: {y!r}" for x, y in sorted(points)]
    return "\n".join(lines) + "\n"
