"""Reading ``walls.yaml`` into the schema of :mod:`cave.config.model`, and writing it back.

:func:`parse_config` reads a parsed document section by section (:mod:`cave.config.sections`,
with the field readers and rules of :mod:`cave.config.keys` and :mod:`cave.config.walls`). Every
problem is collected (see :class:`~cave.config.reader.Reader`), so a
:class:`~cave.config.model.ConfigError` lists them all, one line each, named by path. The
sections at the top of the file are named by their key alone (``render.far``); scalars and
lists there by ``config.`` (``config.version``).

:func:`dump_config` writes a :class:`~cave.config.model.Config` back as YAML with every key
and every path absolute, so ``parse_config(yaml.safe_load(dump_config(c)), base=ANY)`` equals
``c``. The bundled CAVE and demo log are package data, found with :mod:`importlib.resources`
(see :func:`bundled_path`).
"""

from __future__ import annotations

import dataclasses
import sys
from enum import Enum
from pathlib import Path
from typing import IO, Any

import yaml

from cave.config import keys, surfaces, walls  # noqa: F401  (importing them registers their field readers and rules)
from cave.config.model import (
    Config,
    ConfigError,
)
from cave.config.reader import Reader
from cave.config.sections import _FIELD_WRITERS, TOP, keys_of, read_values, yaml_fields
from cave.files.yamlfile import YamlFileError, read_yaml

#: The keys at the top of the file.
TOP_KEYS = keys_of(Config)


# --------------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------------


def parse_config(data: Any, base: Path | str = ".", path: str = "<memory>") -> Config:
    """Validate an already-parsed YAML document; relative paths resolve against ``base``."""
    base = Path(base)
    r = Reader()
    root = r.mapping(data, TOP, TOP_KEYS)
    if data is None:
        r.error(TOP, "the file is empty")
    values = read_values(r, root, TOP, Config, base)
    config = Config(**values, path=path, warnings=tuple(r.warnings))
    if r.errors:
        raise ConfigError([f"{path}: {e}" for e in r.errors])
    return config


def load_config(path: str | Path) -> Config:
    """Read and validate a walls.yaml file; raises :class:`ConfigError` listing every problem."""
    path = Path(path)
    try:
        data = read_yaml(path, "the configuration")
    except YamlFileError as exc:
        raise ConfigError([str(exc)]) from None
    return parse_config(data, base=path.resolve().parent, path=str(path))


def load_config_or_report(path: str | Path, stream: IO[str] | None = None) -> Config | None:
    """For commands: the configuration, or None after printing one ``error:`` line per problem."""
    try:
        return load_config(path)
    except ConfigError as exc:
        for line in exc.errors:
            print(f"error: {line}", file=stream or sys.stderr)
        return None


def config_data(config: Config) -> dict[str, Any]:
    """A :class:`Config` as plain YAML data (mappings, lists, strings, numbers, booleans)."""
    return _plain(config)


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        out = {}
        for f in yaml_fields(type(value)):
            item = getattr(value, f.name)
            writer = _FIELD_WRITERS.get((type(value), f.name))
            if writer is not None:
                item = writer(item)
            if item is not None:
                out[f.name] = _plain(item)
        return out
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def dump_config(config: Config) -> str:
    """``config`` as YAML text that :func:`parse_config` reads back equal, from any folder.

    Every key is written, paths as the config holds them (absolute once loaded).
    """
    header = "# written by cave.config.dump_config: every key, paths absolute\n"
    return header + yaml.dump(config_data(config), Dumper=_Dumper, sort_keys=False, width=110)


class _Dumper(yaml.SafeDumper):
    """Block mappings, with lists of numbers on one line (``position: [0.0, 1.3, -0.2]``)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(isinstance(v, int | float | str | bool) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)
