"""Command-line values every entry point checks the same way: numbers, paths, ``--help``.

Each ``argparse`` *type* here turns a bad value into :class:`argparse.ArgumentTypeError`, so
argparse prints one line that names the option (``argument --duration: must be above 0, got
0``) and exits with status 2. Paths are checked for what the command will do with them
(read a file, write a file, fill a folder) before anything starts, so a bad path never becomes
a traceback half-way through a run. :func:`parser` makes an ``ArgumentParser`` whose ``--help``
shows every option's default. Units are those of the option (seconds for ``--duration``).

Every command line is in ``tools/``: the roles' (``cave master``, ``cave wall``, ``cave track``)
in :mod:`tools.roles`, which calls their ``run(args)``. It imports nothing of the project.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``(default: X)`` after each option's help, except where there is no default to show
    (None, a flag's False) or the help names it already."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action) or text


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` whose ``--help`` shows each option's default."""
    return argparse.ArgumentParser(prog=prog, description=description, formatter_class=DefaultsFormatter)


def _number(text: str, kind: type) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """A finite number above 0 (``--duration``, ``--wait-walls`` …)."""
    value = _number(text, float)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number of at least 0 (``--speed``: 0 = as fast as possible)."""
    value = _number(text, float)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {text}")
    return value


def positive_int(text: str) -> int:
    """An integer of at least 1 (``--frames``, ``--every``, ``--count``)."""
    value = int(_number(text, int))
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def input_file(text: str) -> str:
    """A file that exists and is a file (not a folder)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"cannot read {text!r}: it is a folder, not a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"cannot read {text!r}: it does not exist")
    return text


def output_file(text: str) -> str:
    """A file to write: not a folder, in a folder that exists."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder; give a file name")
    parent = path.parent
    if not parent.is_dir():
        what = "is a file" if parent.exists() else "does not exist"
        raise argparse.ArgumentTypeError(f"{text!r}: the folder {str(parent)!r} {what}")
    return text


def output_folder(text: str) -> str:
    """A folder to write into: an existing folder, or a path that can be made one.

    Refused: an existing file, or a path with a file where a parent folder should be.
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a file, not a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{text!r}: {str(parent)!r} is a file, not a folder")
            break
    return text


def size(text: str) -> tuple[int, int]:
    """``WxH`` in pixels, both at least 1 (``--resolution 640x512``)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WxH like 640x512, got {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1x1 pixels, got {text!r}")
    return w, h



#: ``--help`` of ``--app-option`` (every command that takes ``--app`` has it)
APP_OPTION_HELP = ("an option for the application, KEY=VALUE (repeatable; VALUE read as a YAML scalar "
                   "such as 3, 0.5, true, [1, 0, 0], else as text), over walls.yaml's app.options")  # fmt: skip


def app_option(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` (``--app-option``): the key, and the value read by ``yaml.safe_load`` when it
    is a JSON value (number, boolean, null, text, list, mapping), else the text as given."""
    import yaml

    key, sep, value_text = text.partition("=")
    if not sep or not key or key != key.strip() or any(c.isspace() for c in key):
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (a key without spaces), got {text!r}")
    try:
        value = yaml.safe_load(value_text) if value_text.strip() else value_text
    except yaml.YAMLError:
        return key, value_text
    if not _json(value):
        return key, value_text  # a date, a set, ...: the text as given
    if not _finite(value):
        raise argparse.ArgumentTypeError(f"{text!r}: the value must be finite (JSON has no NaN or infinity)")
    return key, value


def _json(value: object) -> bool:
    if value is None or isinstance(value, bool | int | float | str):
        return True
    if isinstance(value, list):
        return all(_json(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _json(v) for k, v in value.items())
    return False


def _finite(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    return True
