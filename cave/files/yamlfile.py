"""Reading a YAML file the user wrote: one line naming the file and what is wrong with it.

Every YAML file the project reads (walls.yaml, study files, darkening tables) goes through
:func:`read_yaml`, so a missing file, a file that is not UTF-8 and a YAML syntax error read the
same everywhere: ``PATH: cannot read WHAT: reason``, ``PATH: not UTF-8 text (reason at byte N)``,
``PATH: invalid YAML at line L, column C: problem``.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path
from typing import Any

import yaml

from cave.errors import CaveError

#: PyYAML's SafeLoader on libyaml (``yaml.CSafeLoader``: the same constructors and resolver,
#: the scanner and parser in C; 4 ms for walls.yaml against 40 ms), where PyYAML has it; None
#: where it does not. :func:`read_yaml` tries it first for plain :class:`yaml.SafeLoader` reads
#: of text without tabs (libyaml takes a tab after a value or in a flow list, which PyYAML
#: refuses); anything it refuses is read again by PyYAML, whose error is the one reported.
FAST_LOADER: type | None = getattr(yaml, "CSafeLoader", None)
#: Python's limit on the digits of an integer read from text (``sys.get_int_max_str_digits``).
MAX_DIGITS = sys.get_int_max_str_digits()


class YamlFileError(CaveError, ValueError):
    """A YAML file could not be read or parsed; the message is one line naming the file."""


def read_yaml(path: str | Path, what: str, loader: type = yaml.SafeLoader) -> Any:
    """The data of the YAML file ``path`` (``what`` names it in errors, e.g. "the study").

    ``loader`` must be :class:`yaml.SafeLoader` or a subclass of it; a :class:`CaveError` it
    raises while constructing (a duplicate key, say) comes back as one line naming the file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise YamlFileError(f"{path}: cannot read {what}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise YamlFileError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    if loader is yaml.SafeLoader and FAST_LOADER is not None and "\t" not in text:
        try:
            return yaml.load(text, Loader=FAST_LOADER)  # noqa: S506 - libyaml's SafeLoader
        except (yaml.YAMLError, TypeError, ValueError, RecursionError):
            pass  # the pure-Python parser below decides, and says what is wrong as it always did
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 - SafeLoader or a subclass of it
    except CaveError as exc:
        raise YamlFileError(f"{path}: {exc}") from None
    except RecursionError:  # collections nested deeper than the interpreter's stack
        raise YamlFileError(f"{path}: invalid YAML: lists or mappings nested too deeply") from None
    except ValueError as exc:  # an integer of more digits than Python converts (int's own limit)
        digits = re.search(r"\d{" + str(MAX_DIGITS + 1) + ",}", text)
        where = f" at line {text.count(chr(10), 0, digits.start()) + 1}" if digits else ""
        problem = f"a number of more than {MAX_DIGITS} digits" if digits else str(exc)[:80]
        raise YamlFileError(f"{path}: invalid YAML{where}: {problem}") from None
    except (yaml.YAMLError, TypeError) as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or (str(exc).splitlines() or ["?"])[0]
        raise YamlFileError(f"{path}: invalid YAML{where}: {problem}") from None
